"""The one training loop that every kind of training uses: one-step training of a monolithic
emulator (paper sec. 3.5), of a hierarchical one, and multi-step ("rollout") fine-tuning.

A kind of training is a `Problem`: a loss of the trainable parameters on a mini-batch of its
data (a pytree of arrays with a leading example axis), the validation data, and optionally
fresh training data for each epoch (noise injection). The loop owns everything else:

- epochs of shuffled mini-batches, each epoch one compiled `lax.scan` (a full-batch
  optimiser, L-BFGS, takes `FULL_BATCH_ITERATIONS` iterations of the whole set instead);
- the budget (`Budget`): an epoch count, an optional time budget, early stopping after
  `patience` epochs without a relative improvement of `min_improvement`;
- the learning-rate schedule as a function of the budget spent (`budget_schedule`), given
  to the optimiser each step, so that a run stopped by the clock ends annealed;
- keeping the best epoch, by the validation loss or by a `select` score (epoch 0, the
  parameters as given, is a candidate where `initial_is_candidate`);
- a checkpoint (`Checkpointer`) written atomically after every epoch, holding the current
  and best parameters, the optimiser state and the progress, from which a killed run
  resumes where it was (epoch keys are `fold_in(key, epoch)`, so a resumed run with an
  epoch budget repeats the unkilled run exactly).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from .. import _io
from .._errors import NeuroAnimatorError
from ..emulator import load_checkpoint, save_checkpoint, tree_from_arrays

FULL_BATCH_ITERATIONS = 25  # iterations of a full-batch optimiser per epoch


@dataclasses.dataclass(frozen=True)
class Budget:
    """When training stops: after `max_epochs`, after `max_seconds` (None: no time budget),
    or after `patience` epochs (None: never) without a relative drop of `min_improvement`
    in the kept criterion."""

    max_epochs: int
    max_seconds: float | None = None
    patience: int | None = None
    min_improvement: float = 0.0

    def progress(self, epochs_done: float, elapsed: float) -> float:
        """The fraction of the budget spent: epochs or seconds, whichever runs out first."""
        spent = epochs_done / self.max_epochs
        return max(spent, elapsed / self.max_seconds) if self.max_seconds else spent


def budget_schedule(learning_rate: float, alpha: float = 0.02) -> optax.Schedule:
    """The learning rate along a cosine from `learning_rate` down to `alpha` of it, as a
    function of the budget spent (0 to 1)."""
    return optax.cosine_decay_schedule(learning_rate, decay_steps=1.0, alpha=alpha)


def scale_by_budget(schedule: optax.Schedule) -> optax.GradientTransformationExtraArgs:
    """Optax transformation: scale updates by `-schedule(budget_progress)`, the budget spent
    being passed to `update` by the loop (`budget_progress=...`)."""

    def init(params):
        return optax.EmptyState()

    def update(updates, state, params=None, *, budget_progress, **extra):
        step = -schedule(budget_progress)
        return jax.tree_util.tree_map(lambda g: step * g, updates), state

    return optax.GradientTransformationExtraArgs(init, update)


def adam_over_budget(learning_rate: float, alpha: float = 0.02) -> optax.GradientTransformationExtraArgs:
    """Adam with `budget_schedule`: `optax.adam` whose rate follows the budget spent."""
    return optax.chain(optax.scale_by_adam(), scale_by_budget(budget_schedule(learning_rate, alpha)))


@dataclasses.dataclass
class Problem:
    """A kind of training, for the loop.

    - `loss(params, batch) -> scalar`: `batch` is `data` indexed along its leading axis.
    - `data`, `validation`: pytrees of arrays with a leading example axis.
    - `refresh(key) -> data`: fresh training data for an epoch (noise injection), or None.
    - `batch_size`: 0 for a full-batch optimiser (L-BFGS).
    """

    loss: Callable[[Any, Any], jax.Array]
    data: Any
    validation: Any
    batch_size: int
    refresh: Callable[[jax.Array], Any] | None = None

    @property
    def count(self) -> int:
        return int(jax.tree_util.tree_leaves(self.data)[0].shape[0])


@dataclasses.dataclass
class LoopState:
    """Everything a resumed run needs: current and best parameters, optimiser state, and
    `progress` (JSON: `epoch`, `best_epoch`, `best_validation`, `best_score`, `history` of
    `[train loss, validation loss]` per epoch, `scores`, `elapsed` seconds, `finished`)."""

    params: Any
    best_params: Any
    opt_state: Any
    progress: dict


def fresh_progress() -> dict:
    return {"epoch": 0, "best_epoch": 0, "best_validation": float("inf"), "best_score": float("inf"),
            "history": [], "scores": [], "elapsed": 0.0, "finished": False}


def _make_epoch(problem: Problem, optimizer, budget: Budget):
    """One epoch as one compiled function: `(params, opt_state, key, data, epoch, time
    progress) -> (params, opt_state, mean train loss)`."""
    loss = problem.loss
    if problem.batch_size == 0:

        @jax.jit
        def full_batch(params, opt_state, key, data, epoch, time_progress):
            value_fn = lambda p: loss(p, data)
            value_and_grad = optax.value_and_grad_from_state(value_fn)

            def body(carry, _):
                p, s = carry
                value, grad = value_and_grad(p, state=s)
                updates, s = optimizer.update(grad, s, p, value=value, grad=grad, value_fn=value_fn)
                return (optax.apply_updates(p, updates), s), value

            (params, opt_state), values = jax.lax.scan(body, (params, opt_state), None, FULL_BATCH_ITERATIONS)
            return params, opt_state, values[-1]

        return full_batch

    count = problem.count
    batch_size = min(problem.batch_size, count)
    steps = max(1, count // batch_size)
    total = budget.max_epochs * steps

    @jax.jit
    def epoch_fn(params, opt_state, key, data, epoch, time_progress):
        order = jax.random.permutation(key, count)[: steps * batch_size].reshape(steps, batch_size)

        def body(carry, inputs):
            p, s = carry
            idx, j = inputs
            spent = jnp.maximum(time_progress, (epoch * steps + j) / total)
            value, grads = jax.value_and_grad(loss)(p, jax.tree_util.tree_map(lambda a: a[idx], data))
            updates, s = optimizer.update(grads, s, p, budget_progress=spent)
            return (optax.apply_updates(p, updates), s), value

        (params, opt_state), values = jax.lax.scan(body, (params, opt_state), (order, jnp.arange(steps)))
        return params, opt_state, jnp.mean(values)

    return epoch_fn


def run(problem: Problem, params, optimizer: optax.GradientTransformation, budget: Budget, *, key: jax.Array,
        select: Callable[[Any], float] | None = None, keep_last: bool = False, initial_is_candidate: bool = False,
        divergence: str = "raise", checkpoint: Checkpointer | None = None, resume: bool = False,
        progress: bool = True, desc: str = "training") -> LoopState:
    """Train `params` (the trainable pytree of arrays) on `problem` until the budget ends.

    - `optimizer`: any Optax transformation; the loop passes `budget_progress` to those that
      take extra arguments (`scale_by_budget`), and L-BFGS's line-search arguments where
      `problem.batch_size` is 0.
    - `select(params) -> float` (lower is better): keep the epoch it prefers instead of the
      one of the lowest validation loss (scoring counts in the time budget); `keep_last`:
      keep the last epoch instead (with no `select`).
    - `divergence`: a non-finite loss raises a one-line `NeuroAnimatorError` ("raise") or
      ends training, keeping the best epoch so far ("stop").
    - `checkpoint`: written after every epoch; `resume=True` continues the run it holds.

    Returns the final `LoopState`; its `best_params` are the kept epoch's.
    """
    if keep_last and select is not None:
        raise ValueError("keep_last keeps the last epoch: give no select")
    if problem.batch_size != 0:
        optimizer = optax.with_extra_args_support(optimizer)
    if checkpoint is not None:
        checkpoint.remove_stale_temporaries()
    opt_state = optimizer.init(params)
    state = LoopState(params, params, opt_state, fresh_progress())
    if resume:
        if checkpoint is None:
            raise NeuroAnimatorError("nothing to resume: no checkpoint file")
        state = checkpoint.read(state)
    elif checkpoint is not None:
        checkpoint.refuse_existing()
    validate = jax.jit(problem.loss)
    p = state.progress
    if p["epoch"] == 0 and not p["finished"] and initial_is_candidate:
        p["initial_validation"] = float(validate(state.params, problem.validation))
        if select is not None:
            p["scores"] = [float(select(state.params))]
            p["best_score"] = p["scores"][0]
        p["best_validation"] = p["initial_validation"]
    run_epoch = _make_epoch(problem, optimizer, budget)
    started = time.perf_counter() - p["elapsed"]
    with tqdm(total=budget.max_epochs, initial=p["epoch"], desc=desc, unit="epoch", disable=not progress) as bar:
        data = problem.data
        while not p["finished"]:
            epoch = p["epoch"]
            epoch_key = jax.random.fold_in(key, epoch)
            if problem.refresh is not None:
                data = problem.refresh(epoch_key)
            time_progress = budget.progress(0, time.perf_counter() - started)
            params, opt_state, train_loss = run_epoch(state.params, state.opt_state, epoch_key, data,
                                                      jnp.asarray(epoch, jnp.float32), jnp.asarray(time_progress, jnp.float32))
            val, train_loss = float(validate(params, problem.validation)), float(train_loss)
            if not (np.isfinite(train_loss) and np.isfinite(val)):
                if divergence == "raise":
                    raise NeuroAnimatorError(f"training diverged at epoch {epoch} (loss {train_loss}); lower the learning rate")
                p["finished"] = True
                if checkpoint is not None:
                    checkpoint.write(state)
                break
            state.params, state.opt_state = params, opt_state
            p["epoch"] = epoch + 1
            p["history"].append([train_loss, val])
            criterion, best = val, p["best_validation"]
            if select is not None:
                p["scores"].append(float(select(params)))
                criterion, best = p["scores"][-1], p["best_score"]
            if keep_last or criterion < best * (1 - budget.min_improvement):
                p["best_epoch"], p["best_validation"] = epoch + 1, val
                if select is not None:
                    p["best_score"] = criterion
                state.best_params = params
            p["elapsed"] = time.perf_counter() - started
            stalled = budget.patience is not None and p["epoch"] - p["best_epoch"] >= budget.patience
            out_of_time = budget.max_seconds is not None and p["elapsed"] >= budget.max_seconds
            p["finished"] = bool(stalled or out_of_time or p["epoch"] >= budget.max_epochs)
            bar.update(1)
            bar.set_postfix(train=f"{train_loss:.2e}", val=f"{val:.2e}", best=f"{p['best_validation']:.2e}")
            if checkpoint is not None:
                checkpoint.write(state)
    if checkpoint is not None and not resume and p["epoch"] == 0:
        checkpoint.write(state)
    return state


class Checkpointer:
    """Where the loop keeps its state: an emulator checkpoint (`emulator.save_checkpoint`) of
    the best parameters, with the current and best parameters and the optimiser state as
    extra pytrees and the progress in the metadata.

    - `emulator_of(params)`: the emulator with these trainable parameters.
    - `metadata`: what produced the run (model, dataset, settings); a resume checks that
      its `match` keys are unchanged.
    - `replace`: a file already at `path` is this run's to overwrite (the finished first
      stage of a two-stage run); otherwise a fresh run refuses it.
    """

    def __init__(self, path, emulator_of: Callable[[Any], Any], metadata: dict, *, match: tuple[str, ...] = (),
                 replace: bool = False):
        self.path = Path(path)
        self.replace = replace
        self.emulator_of = emulator_of
        self.metadata = metadata
        self.match = match
        self.mismatch = {"dataset": "on another dataset", "training": "with other settings"}

    def remove_stale_temporaries(self) -> None:
        """A write cut off by a kill leaves its temporary file; the run owns the path."""
        _io.remove_stale_temporaries(self.path)

    def refuse_existing(self) -> None:
        if self.path.exists() and not self.replace:
            raise NeuroAnimatorError(f"{self.path} exists; pass --resume to continue it or choose another --out")

    def write(self, state: LoopState) -> None:
        p = state.progress
        save_checkpoint(self.path, self.emulator_of(state.best_params),
                        {**self.metadata, "progress": p, "validation_loss": p["best_validation"]},
                        extra={"current": state.params, "best": state.best_params, "optimizer": state.opt_state})

    def read(self, template: LoopState) -> LoopState:
        if not self.path.exists():
            raise NeuroAnimatorError(f"nothing to resume: {self.path} does not exist")
        _, meta, arrays = load_checkpoint(self.path)
        for key in self.match:
            if meta.get(key) != self.metadata.get(key):
                raise NeuroAnimatorError(f"{self.path} was trained {self.mismatch.get(key, 'with other ' + key)}; "
                                         "resume with the same options")
        if "progress" not in meta:
            raise NeuroAnimatorError(f"{self.path} holds no training state to resume")
        return LoopState(
            tree_from_arrays(template.params, arrays, "current", path=self.path),
            tree_from_arrays(template.params, arrays, "best", path=self.path),
            tree_from_arrays(template.opt_state, arrays, "optimizer", path=self.path),
            {**fresh_progress(), **meta["progress"]},
        )


def trainable_partition(emulator):
    """`(params, static)`: the emulator's trainable networks' inexact arrays apart from
    everything else, so that `eqx.combine(params, static)` is the emulator again."""
    spec = eqx.tree_at(lambda e: e.trainable(), jax.tree_util.tree_map(lambda _: False, emulator),
                       replace=jax.tree_util.tree_map(eqx.is_inexact_array, emulator.trainable()))
    return eqx.partition(emulator, spec)
