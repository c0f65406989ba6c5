"""Multi-step ("rollout") training: an option beyond the paper's one-step training (sec. 3.5).

A trained emulator of any kind is fine-tuned on short windows of physical trajectories, its
networks trained through `K` of its own composed steps (and through its regularisation steps
where it has them), so that what is learnt is the error of a free-running emulation and not
of one step from the true state. The loss is the mean squared error of every predicted state
in the window, in the local frame of the true state (`T_0`: no place or heading is special),
each variable divided by the spread of its one-step change (or, with `scale="group"`, by its
state group's pooled spread: errors in metres and radians). Normalisations stay as fitted.

The window loss cannot see a small bias that only adds up over tens of seconds, so `select`
can pick the epoch by a score over long free runs instead.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _io
from .._checks import COUNT, NON_NEGATIVE, OPTIONAL_SECONDS, POSITIVE, SEED, check_fields
from .._errors import NeuroAnimatorError
from ..emulator import AbstractEmulator, TDelta, load_checkpoint
from ..physics import state_scale_by_group
from ._loop import Budget, Checkpointer, Problem, adam_over_budget, run, trainable_partition
from ._train import train

# How `train_rollout` scales each state entry's error (see there).
ROLLOUT_SCALES = ("variable", "group")


def _check_scale(scale: str) -> None:
    """A one-line error for a scale that is not one of `ROLLOUT_SCALES`."""
    if scale not in ROLLOUT_SCALES:
        raise NeuroAnimatorError(f"rollout scale must be one of {', '.join(ROLLOUT_SCALES)}, got {scale!r}")


def train_rollout(emulator: AbstractEmulator, windows: dict, validation: dict, *, max_seconds: float | None = None,
                  max_epochs: int = 20, batch_size: int = 32, learning_rate: float = 3e-3, seed: int = 0,
                  select=None, checkpoint: str | Path | None = None, resume: bool = False,
                  metadata: dict | None = None, input_noise: float = 0.0, scale: str = "variable",
                  replace: bool = False, keep: str = "best", progress: bool = True, desc: str = "rollout training"):
    """Fine-tune `emulator`'s networks through `K`-step rollouts.

    - `windows`, `validation`: `states` `(W, K + 1, S)` (the first the start), `controls`
      `(W, K, U)`, optionally `forces` `(W, K, F)` (see `data.sample_windows`).
    - Trains with Adam, its rate annealed over `max_epochs` or `max_seconds`, whichever
      ends first; keeps the networks of the best validation loss, or, where `select` is
      given (a function of the emulator, lower is better: e.g. an error over long free runs
      of validation data, which short windows cannot see), of the best `select` score among
      the emulator as given (epoch 0) and after each epoch. Scoring counts in the time budget.
    - `checkpoint`: a file written after every epoch; `resume=True` continues the run in it;
      `metadata` is recorded in it (the `model` and its `model_hash`, the data).
    - `input_noise`: noise injection, as for one-step training: each epoch the windows'
      start states are moved by Gaussian noise of this many standard deviations of each
      variable's one-step change, the targets kept, so the networks learn to pull a
      drifting emulation back onto the physical one.
    - `scale`: the unit each state entry's error is measured in, from the spread of its
      one-step change: `"variable"`, each entry its own (every entry counts alike, however
      small its motion); `"group"`, pooled within each `physics.state_groups` group, so that
      errors count in the group's unit (metres, radians, m/s, rad/s) and an entry that barely
      moves (a rolling truck's height and tilt, whose change is mostly contact jitter) weighs
      what its metres or radians are worth instead of as much as the heading.
    - `keep`: `"best"`, the epoch chosen as above; `"last"`, the last epoch's networks
      (where the validation windows do not rank epochs by what matters: refinement through
      rollouts, `control.refine_through_rollouts`).

    Returns the emulator (its regulariser as given) and a record of the training: the
    loop's `progress`, and `rollout_steps`, `windows`, `initial_validation_loss`,
    `validation_loss` (of the kept epoch), `epochs`, `best_epoch`, `seconds`, `history` (the
    validation loss after each epoch) and, with `select`, `scores` (epoch 0 first) and `score`.
    """
    arrays = lambda w: tuple(jnp.asarray(a, jnp.float32) for a in (
        w["states"], w["controls"], w.get("forces", np.zeros((*w["controls"].shape[:2], 0)))))
    data = arrays(windows)
    states = data[0]
    frame = emulator.frame
    change = jax.vmap(frame.change_to_local)(states[:, 0], states[:, 1] - states[:, 0])
    _check_scale(scale)
    spread = np.asarray(jnp.std(change, axis=0), np.float64) + 1e-6
    if scale == "group":
        spread = state_scale_by_group(emulator.layout, spread)
    error_scale = jnp.asarray(spread, jnp.float32)
    params, static = trainable_partition(emulator)

    def loss(p, batch):
        e = eqx.combine(p, static)

        def one(w, u, f):
            predicted = e.rollout(w[0], u, f)
            error = jax.vmap(frame.change_to_local)(w[1:], predicted - w[1:]) / error_scale
            return jnp.mean(error**2)

        return jnp.mean(jax.vmap(one)(*batch))

    if not input_noise >= 0:
        raise NeuroAnimatorError(f"input noise must be a non-negative number, got {input_noise}")
    refresh = None
    if input_noise > 0:
        delta = TDelta(emulator.layout.quaternion_indices)
        noise_scale = input_noise * jnp.std(jax.vmap(delta)(states[:, 0], states[:, 1]), axis=0)

        @jax.jit
        def refresh(key):
            noise = jax.random.normal(jax.random.fold_in(key, 1), (states.shape[0], noise_scale.shape[0])) * noise_scale
            return (states.at[:, 0].set(jax.vmap(delta.inverse)(states[:, 0], noise)), *data[1:])

    problem = Problem(loss=loss, data=data, validation=arrays(validation), batch_size=batch_size, refresh=refresh)
    settings = {"kind": "rollout", "steps": int(data[1].shape[1]), "max_epochs": max_epochs, "max_seconds": max_seconds,
                "batch_size": batch_size, "learning_rate": learning_rate, "seed": seed,
                **({"input_noise": input_noise} if input_noise else {}), **({"scale": scale} if scale != "variable" else {})}
    if keep not in ("best", "last"):
        raise NeuroAnimatorError(f"keep must be 'best' or 'last', got {keep!r}")
    if keep == "last" and select is not None:
        raise NeuroAnimatorError("keep='last' keeps the last epoch: give no select")
    score = (lambda p: float(select(eqx.combine(p, static)))) if select is not None else None
    state = run(problem, params, adam_over_budget(learning_rate), Budget(max_epochs, max_seconds),
                key=jax.random.PRNGKey(seed), select=score, keep_last=keep == "last", initial_is_candidate=True,
                divergence="stop",
                checkpoint=_checkpointer(checkpoint, static, {**(metadata or {}), "training": settings}, replace),
                resume=resume,
                progress=progress, desc=desc)
    p = state.progress
    history = [val for _, val in p["history"]]
    chosen = p["best_epoch"]
    return eqx.combine(state.best_params, static), {
        "progress": p, "rollout_steps": int(data[1].shape[1]), "windows": int(states.shape[0]),
        "initial_validation_loss": p["initial_validation"], "validation_loss": p["best_validation"],
        "epochs": p["epoch"], "best_epoch": chosen, "seconds": p["elapsed"], "history": history,
        **({"scores": p["scores"], "score": p["scores"][chosen]} if select is not None else {})}


def _checkpointer(path, static, metadata: dict, replace: bool = False) -> Checkpointer | None:
    """A checkpoint of the emulator with the trained networks (`trainable_partition`'s
    `static` half), resumable only with the same settings. `metadata` should name the
    `model` and its `model_hash` (unknown here: None). `replace`: the file there (a finished
    first stage) is this run's to overwrite."""
    if path is None:
        return None
    return Checkpointer(path, lambda p: eqx.combine(p, static), {"model": None, "model_hash": None, **metadata},
                        match=("training",), replace=replace)


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
    """Multi-step training (`train_rollout`) after one-step training: windows of `steps`
    super steps, the budget (`max_epochs`, `max_seconds`), Adam's `learning_rate` annealed
    over it, `batch_size` windows, `input_noise` and `scale` (see `train_rollout`), and `regularise`:
    through the model's regularisation steps (deformable models, paper sec. 5.3)."""

    steps: int = dataclasses.field(default=4, metadata=COUNT.field())
    max_epochs: int = dataclasses.field(default=20, metadata=COUNT.field())
    max_seconds: float | None = dataclasses.field(default=None, metadata=OPTIONAL_SECONDS.field())
    batch_size: int = dataclasses.field(default=32, metadata=COUNT.field())
    # 3e-3: on every benchmark emulator's multi-step variant a lower Fig. 12 error than 3e-4
    # (docs/design.md, "The rollout stage's rate")
    learning_rate: float = dataclasses.field(default=3e-3, metadata=POSITIVE.field())
    input_noise: float = dataclasses.field(default=0.0, metadata=NON_NEGATIVE.field())
    scale: str = "variable"  # of ROLLOUT_SCALES (see `train_rollout`)
    regularise: bool = False
    seed: int = dataclasses.field(default=0, metadata=SEED.field())

    def __post_init__(self):
        check_fields(self)
        _check_scale(self.scale)


def _one_step_record(meta: dict) -> dict:
    """What a multi-step checkpoint records of the one-step emulator it started from: model,
    seed and dataset, and under `one_step` its training settings, loss and epochs."""
    progress = meta.get("progress")
    return {"model": meta["model"], "model_hash": meta["model_hash"], "seed": meta.get("seed"),
            "dataset": meta.get("dataset"),
            "one_step": {"training": meta.get("training"), "validation_loss": meta.get("validation_loss"),
                         **({"epochs": progress["epoch"]} if progress else {})}}


def train_multistep(dataset, checkpoint_path: str | Path | None, config, rollout: RolloutConfig, *,
                    init: tuple[AbstractEmulator, dict] | None = None, regulariser=None, resume: bool = False,
                    progress: bool = True) -> tuple[AbstractEmulator, dict]:
    """One-step training (`train`, with `config`) and then multi-step training through
    `rollout.steps` composed steps on the dataset's windows (`Dataset.windows`), both
    checkpointed to one file: a killed run resumes in whichever stage it was.

    `init`: an emulator and its checkpoint metadata to fine-tune instead of training one
    from scratch. `regulariser`: the model's regularisation steps, used where
    `rollout.regularise`. Returns the emulator and its metadata: the one-step stage's
    (`model`, `dataset`, ...; its `training` under `one_step`) with the rollout's
    `training`, `progress` and `validation_loss`.
    """
    if rollout.regularise and regulariser is None:
        raise NeuroAnimatorError("the model has no regularisation steps to train through")
    train_w, val_w = dataset.windows("train", rollout.steps), dataset.windows("validation", rollout.steps)
    if len(train_w["states"]) < 1 or len(val_w["states"]) < 1:
        raise NeuroAnimatorError("the dataset has too few windows for training and validation")
    path = None if checkpoint_path is None else Path(checkpoint_path)
    if path is not None and path.exists() and not resume:
        raise NeuroAnimatorError(f"{path} exists; pass --resume to continue it or choose another --out")
    loaded = None
    if resume:
        if path is None or not path.exists():
            raise NeuroAnimatorError(f"nothing to resume: {path} does not exist")
        loaded = load_checkpoint(path)
    in_rollout = loaded is not None and loaded[1].get("training", {}).get("kind") == "rollout"
    if in_rollout:
        assert loaded is not None
        emulator, meta, _ = loaded
        base = {k: v for k, v in meta.items() if k not in ("training", "progress", "validation_loss")}
    else:
        if init is not None:
            emulator, meta = init
            dataset.check_matches(meta["model"], meta["model_hash"], emulator.n)
        else:
            emulator, meta = train(dataset, path, config, resume=resume, progress=progress)
        base = _one_step_record(meta)
    windows = {**dataset.metadata["windows"], "dataset_sha256": dataset.metadata.get("arrays_sha256")
               or _io.digest(dataset.arrays)}
    if in_rollout and meta.get("windows", {}).get("dataset_sha256") != windows["dataset_sha256"]:
        raise NeuroAnimatorError(f"{path} was trained on another dataset; resume with the same --data")
    base["windows"] = windows
    regularised = emulator.with_regulariser(regulariser if rollout.regularise else None)
    tuned, record = train_rollout(
        regularised, train_w, val_w, max_seconds=rollout.max_seconds, max_epochs=rollout.max_epochs,
        batch_size=rollout.batch_size, learning_rate=rollout.learning_rate, seed=rollout.seed,
        input_noise=rollout.input_noise, scale=rollout.scale, checkpoint=path, resume=in_rollout, replace=not in_rollout,
        metadata={**base, "rollout": {"regularise": rollout.regularise}}, progress=progress)
    return tuned.with_regulariser(None), {**base, "rollout": {"regularise": rollout.regularise, **record}}
