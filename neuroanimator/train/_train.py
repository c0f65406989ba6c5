"""Training an emulator's network on one-step transitions (paper sec. 3.5).

The paper's methods are here as they were: mini-batch (~30 examples) gradient descent with
momentum (`sgd-momentum`) and a full-batch second-order method (`lbfgs`, standing in for the
paper's conjugate gradient). The default `adam` (with a cosine learning-rate decay over
`max_epochs`, or over `max_seconds` when a time budget is set, so that a run stopped by the
clock ends annealed) is a modern option. All stop early when the validation loss stops falling.

Only the inner network is trained: the data pass once through the emulator's input operators
and the inverses of its output operators (Fig. 9), giving normalised inputs `X` and targets
`Y`; the loss is the mean squared error between `network(X)` and `Y`.

A checkpoint (weights, fitted operators, optimiser state, progress) is written atomically at
most every `checkpoint_seconds` and at the end, so a killed run resumes where it was.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from .. import _io
from .._errors import NeuroAnimatorError
from ..data import Dataset
from ..emulator import Emulator, load_checkpoint, save_checkpoint
from ..emulator._checkpoint import emulator_metadata, tree_from_arrays
from ._schedule import annealed_adam, budget_progress, set_progress

METHODS = ("adam", "sgd-momentum", "lbfgs")
NORMALISATIONS = ("per-variable", "pooled", "robust")
LOSSES = ("mse", "huber")
_DEFAULT_LR = {"adam": 3e-3, "sgd-momentum": 0.02, "lbfgs": 1.0}
_DEFAULT_BATCH = {"adam": 64, "sgd-momentum": 30, "lbfgs": 0}
_LBFGS_ITERATIONS_PER_EPOCH = 25


@dataclasses.dataclass
class TrainConfig:
    """How to train. `None` picks the method's default (learning rate, batch size)."""

    method: str = "adam"
    hidden: int = 20
    depth: int = 1
    activation: str = "sigmoid"
    learning_rate: float | None = None
    momentum: float = 0.9
    batch_size: int | None = None
    max_epochs: int = 300
    patience: int = 30
    min_improvement: float = 1e-3  # relative drop in validation loss that counts as progress
    max_seconds: float | None = None
    normalisation: str = "per-variable"  # or "pooled" (paper Appendix A), or "robust" (outputs by median/MAD)
    # The loss on the normalised state change: the paper's squared error ("mse"), or the Huber
    # loss ("huber": squared within one normalised unit, linear beyond), an option beyond the
    # paper for data whose rare large changes (contacts) cannot be fitted and would otherwise
    # drown the common small ones.
    loss: str = "mse"
    # Noise injection (an option beyond the paper, as in GNS / MeshGraphNets): each epoch the
    # input states are perturbed by Gaussian noise of `input_noise` times the spread of each
    # variable's one-step change, and the target becomes the change from the perturbed state
    # to the true next state, so the network learns to pull a drifting emulation back.
    input_noise: float = 0.0
    # T_0: emulate a free body in its local frame (paper sec. 3.2); False keeps world
    # coordinates, to measure what the frame buys. No effect on models fixed in the world.
    local_frame: bool = True
    seed: int = 0
    checkpoint_seconds: float = 2.0

    def resolved(self) -> TrainConfig:
        if self.method not in METHODS:
            raise NeuroAnimatorError(f"unknown training method {self.method!r}: use one of {', '.join(METHODS)}")
        if not (self.input_noise >= 0):
            raise NeuroAnimatorError("input noise must be a non-negative number")
        if self.normalisation not in NORMALISATIONS:
            raise NeuroAnimatorError(f"normalisation must be one of {', '.join(NORMALISATIONS)}")
        if self.loss not in LOSSES:
            raise NeuroAnimatorError(f"loss must be one of {', '.join(LOSSES)}")
        c = dataclasses.replace(self)
        if c.learning_rate is None:
            c.learning_rate = _DEFAULT_LR[c.method]
        if c.batch_size is None:
            c.batch_size = _DEFAULT_BATCH[c.method]
        return c


def _anneals_over_budget(config: TrainConfig) -> bool:
    """Adam under a time budget: its cosine runs over the budget spent (set each epoch)."""
    return config.method == "adam" and config.max_seconds is not None


def _optimizer(config: TrainConfig, steps_per_epoch: int) -> optax.GradientTransformation:
    if _anneals_over_budget(config):
        return annealed_adam(config.learning_rate)
    if config.method == "adam":
        schedule = optax.cosine_decay_schedule(config.learning_rate, config.max_epochs * steps_per_epoch, alpha=0.02)
        return optax.adam(schedule)
    if config.method == "sgd-momentum":
        return optax.sgd(config.learning_rate, momentum=config.momentum)
    return optax.lbfgs(learning_rate=config.learning_rate)


def _loss(params, static, x, y, kind: str = "mse"):
    network = eqx.combine(params, static)
    residual = jax.vmap(network)(x) - y
    if kind == "huber":
        return jnp.mean(optax.huber_loss(residual, delta=1.0))
    return jnp.mean(residual ** 2)


def _make_epoch(optimizer, static, batch_size: int, method: str, loss: str = "mse"):
    """One epoch as one compiled function (a `lax.scan` over mini-batches)."""

    if method == "lbfgs":

        def epoch(params, opt_state, key, x, y):
            value_fn = lambda p: _loss(p, static, x, y, loss)
            value_and_grad = optax.value_and_grad_from_state(value_fn)

            def body(carry, _):
                p, s = carry
                value, grad = value_and_grad(p, state=s)
                updates, s = optimizer.update(grad, s, p, value=value, grad=grad, value_fn=value_fn)
                return (optax.apply_updates(p, updates), s), value

            (params, opt_state), values = jax.lax.scan(body, (params, opt_state), None, _LBFGS_ITERATIONS_PER_EPOCH)
            return params, opt_state, values[-1]

        return eqx.filter_jit(epoch)

    def epoch(params, opt_state, key, x, y):
        count = x.shape[0] // batch_size
        batches = jax.random.permutation(key, x.shape[0])[: count * batch_size].reshape(count, batch_size)

        def body(carry, idx):
            p, s = carry
            value, grad = jax.value_and_grad(_loss)(p, static, x[idx], y[idx], loss)
            updates, s = optimizer.update(grad, s, p)
            return (optax.apply_updates(p, updates), s), value

        (params, opt_state), values = jax.lax.scan(body, (params, opt_state), batches)
        return params, opt_state, jnp.mean(values)

    return eqx.filter_jit(epoch)


def prepare(emulator: Emulator, split: dict[str, np.ndarray]) -> tuple[jax.Array, jax.Array]:
    """Normalised network inputs and targets for a split (Fig. 9)."""
    s, u, f, s1 = (jnp.asarray(split[k], jnp.float32) for k in ("states", "controls", "forces", "next_states"))
    x = jax.vmap(emulator.network_input)(s, u, f)
    y = jax.vmap(emulator.training_target)(s, s1)
    return x, y


@eqx.filter_jit
def _noisy_training_pairs(emulator: Emulator, split: dict[str, np.ndarray], scale: np.ndarray, key):
    """`prepare` on a copy of the split whose states are moved by Gaussian noise of standard
    deviation `scale` (per state-change variable), the targets taken to the true next states."""
    states = jnp.asarray(split["states"], jnp.float32)
    noise = jax.random.normal(key, (states.shape[0], scale.shape[0])) * jnp.asarray(scale, jnp.float32)
    noisy = jax.vmap(emulator.delta.inverse)(states, noise)
    return prepare(emulator, {**split, "states": noisy})


def validation_loss(emulator: Emulator, split: dict[str, np.ndarray]) -> float:
    """Mean squared error of the normalised state change on a split."""
    x, y = prepare(emulator, split)
    params, static = eqx.partition(emulator.network, eqx.is_inexact_array)
    return float(eqx.filter_jit(_loss)(params, static, x, y))


def train(
    dataset: Dataset,
    checkpoint_path: str | Path,
    config: TrainConfig | None = None,
    *,
    resume: bool = False,
    progress: bool = True,
) -> tuple[Emulator, dict]:
    """Train an emulator on `dataset`, checkpointing to `checkpoint_path`.

    Returns the emulator with the lowest validation loss and the checkpoint metadata.
    With `resume=True`, continues the run recorded in `checkpoint_path`.
    """
    checkpoint_path = Path(checkpoint_path)
    config = (config or TrainConfig()).resolved()
    dataset_hash = dataset.metadata.get("arrays_sha256") or _io.digest(dataset.arrays)
    key = jax.random.PRNGKey(config.seed)
    train_split, val_split = dataset.split("train"), dataset.split("validation")
    if len(train_split["states"]) < max(config.batch_size, 1) or len(val_split["states"]) == 0:
        raise NeuroAnimatorError("the dataset is too small for its batch size and validation split")

    emulator = Emulator.create(
        dataset.layout, dataset.n, dataset.metadata["dt"],
        hidden=config.hidden, depth=config.depth, activation=config.activation, local_frame=config.local_frame,
        key=key,
    )
    emulator = emulator.fit_normalisation(
        *(train_split[k] for k in ("states", "controls", "forces", "next_states")),
        pooled=config.normalisation == "pooled", robust_output=config.normalisation == "robust",
    )
    x_train, y_train = prepare(emulator, train_split)
    x_val, y_val = prepare(emulator, val_split)
    steps_per_epoch = max(1, x_train.shape[0] // max(config.batch_size, 1))
    optimizer = _optimizer(config, steps_per_epoch)
    params, static = eqx.partition(emulator.network, eqx.is_inexact_array)
    opt_state = optimizer.init(params)
    best_params = params
    state = {"epoch": 0, "best_validation": float("inf"), "best_epoch": 0, "history": [], "elapsed": 0.0,
             "finished": False}

    meta_base = {
        "model": dataset.metadata["model"],
        "model_hash": dataset.metadata["model_hash"],
        **emulator_metadata(emulator, hidden=config.hidden, depth=config.depth, activation=config.activation),
        "seed": config.seed,
        "dataset": {"sha256": dataset_hash, "seed": dataset.metadata["seed"], "examples": dataset.metadata["examples"]},
        "training": dataclasses.asdict(config),
    }
    if resume:
        if not checkpoint_path.exists():
            raise NeuroAnimatorError(f"nothing to resume: {checkpoint_path} does not exist")
        _, meta, arrays = load_checkpoint(checkpoint_path)
        if meta.get("dataset", {}).get("sha256") != dataset_hash:
            raise NeuroAnimatorError(f"{checkpoint_path} was trained on another dataset; resume with the same --data")
        if meta.get("training") != meta_base["training"]:
            raise NeuroAnimatorError(f"{checkpoint_path} was trained with other settings; resume with the same options")
        if "progress" not in meta:
            raise NeuroAnimatorError(f"{checkpoint_path} holds no training state to resume")
        params = tree_from_arrays(params, arrays, "current", path=checkpoint_path)
        best_params = tree_from_arrays(params, arrays, "best", path=checkpoint_path)
        opt_state = tree_from_arrays(opt_state, arrays, "optimizer", path=checkpoint_path)
        state = meta["progress"]
    elif checkpoint_path.exists():
        raise NeuroAnimatorError(f"{checkpoint_path} exists; pass --resume to continue it or choose another --out")

    def emulator_with(p):
        return eqx.tree_at(lambda e: e.network, emulator, eqx.combine(p, static))

    def write_checkpoint():
        save_checkpoint(
            checkpoint_path,
            emulator_with(best_params),
            {**meta_base, "progress": state, "validation_loss": state["best_validation"]},
            extra={"current": params, "best": best_params, "optimizer": opt_state},
        )

    run_epoch = _make_epoch(optimizer, static, config.batch_size, config.method, config.loss)
    if config.input_noise > 0:
        change = jax.vmap(emulator.delta)(jnp.asarray(train_split["states"]), jnp.asarray(train_split["next_states"]))
        noise_scale = config.input_noise * np.asarray(jnp.std(change, axis=0))
    val_fn = eqx.filter_jit(lambda p, st, x, y: _loss(p, st, x, y, config.loss))
    started = time.perf_counter() - state["elapsed"]
    last_write = 0.0
    bar = tqdm(total=config.max_epochs, initial=state["epoch"], desc="training", unit="epoch", disable=not progress)
    while not state["finished"]:
        epoch = state["epoch"]
        epoch_key = jax.random.fold_in(key, epoch)
        if _anneals_over_budget(config):
            opt_state = set_progress(opt_state, config.learning_rate, budget_progress(
                epoch, config.max_epochs, time.perf_counter() - started, config.max_seconds))
        if config.input_noise > 0:
            x_train, y_train = _noisy_training_pairs(emulator, train_split, noise_scale, jax.random.fold_in(epoch_key, 1))
        params, opt_state, train_loss = run_epoch(params, opt_state, epoch_key, x_train, y_train)
        val = float(val_fn(params, static, x_val, y_val))
        train_loss = float(train_loss)
        if not np.isfinite(train_loss) or not np.isfinite(val):
            bar.close()
            raise NeuroAnimatorError(f"training diverged at epoch {epoch} (loss {train_loss}); lower the learning rate")
        if val < state["best_validation"] * (1 - config.min_improvement):
            state["best_validation"], state["best_epoch"] = val, epoch
            best_params = params
        state["epoch"] = epoch + 1
        state["history"].append([train_loss, val])
        state["elapsed"] = time.perf_counter() - started
        stalled = state["epoch"] - state["best_epoch"] > config.patience
        out_of_time = config.max_seconds is not None and state["elapsed"] >= config.max_seconds
        state["finished"] = bool(stalled or out_of_time or state["epoch"] >= config.max_epochs)
        bar.update(1)
        bar.set_postfix(train=f"{train_loss:.2e}", val=f"{val:.2e}", best=f"{state['best_validation']:.2e}")
        if state["finished"] or time.perf_counter() - last_write >= config.checkpoint_seconds:
            write_checkpoint()
            last_write = time.perf_counter()
    bar.close()
    return emulator_with(best_params), {**meta_base, "progress": state, "validation_loss": state["best_validation"]}
