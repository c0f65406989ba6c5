"""Training an emulator's network on one-step transitions (paper sec. 3.5), on the one
training loop (`train._loop`).

The paper's methods are here as they were: mini-batch (~30 examples) gradient descent with
momentum (`sgd-momentum`: `optax.sgd(eta, momentum=alpha)` is the paper's eq. 14-15) and a
full-batch second-order method (`lbfgs`, standing in for the paper's conjugate gradient).
The default `adam` (its rate along a cosine over the epochs, or over the time budget when
one is set, so that a run stopped by the clock ends annealed) is a modern option. All stop
early when the validation loss stops falling.

Only the inner network is trained: the data pass once through the emulator's input operators
and the inverses of its output operators (Fig. 9), giving normalised inputs `X` and targets
`Y`; the loss is the mean squared error between `network(X)` and `Y`.

With a checkpoint path, the run is written atomically after every epoch (weights, fitted
operators, optimiser state, progress), so a killed run resumes where it was.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from .. import _io
from .._checks import COUNT, NON_NEGATIVE, OPTIONAL_SECONDS, SEED, Range, check_fields, check_memory
from .._errors import NeuroAnimatorError
from ..data import Dataset
from ..emulator import Emulator, emulator_metadata
from ..physics import state_groups
from ._loop import Budget, Checkpointer, Problem, adam_over_budget, run

METHODS = ("adam", "sgd-momentum", "lbfgs")
NORMALISATIONS = ("per-variable", "pooled", "robust")
LOSSES = ("mse", "huber")
_DEFAULT_LR = {"adam": 3e-3, "sgd-momentum": 0.02, "lbfgs": 1.0}
_DEFAULT_BATCH = {"adam": 64, "sgd-momentum": 30, "lbfgs": 0}
SELECTIONS = ("variable", "group")  # `TrainConfig.selection`


@dataclasses.dataclass
class TrainConfig:
    """How to train. `None` picks the method's default (learning rate, batch size)."""

    method: str = "adam"
    hidden: int = dataclasses.field(default=20, metadata=COUNT.field())
    depth: int = dataclasses.field(default=1, metadata=Range(1, 64, integer=True).field())
    activation: str = "sigmoid"
    learning_rate: float | None = dataclasses.field(default=None, metadata=Range(0, above=True, optional=True).field())
    momentum: float = dataclasses.field(default=0.9, metadata=Range(0, 1).field())
    batch_size: int | None = dataclasses.field(default=None, metadata=Range(1, integer=True, optional=True).field())
    max_epochs: int = dataclasses.field(default=300, metadata=COUNT.field())
    patience: int = dataclasses.field(default=30, metadata=COUNT.field())
    # relative drop in validation loss that counts as progress
    min_improvement: float = dataclasses.field(default=1e-3, metadata=NON_NEGATIVE.field())
    max_seconds: float | None = dataclasses.field(default=None, metadata=OPTIONAL_SECONDS.field())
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
    input_noise: float = dataclasses.field(default=0.0, metadata=NON_NEGATIVE.field())
    # T_0: emulate a free body in its local frame (paper sec. 3.2); False keeps world
    # coordinates, to measure what the frame buys. No effect on models fixed in the world.
    local_frame: bool = True
    # A free body's input height held at most this many metres (`LocalFrame.ceiling`; None:
    # none), an option beyond the paper: above the ground's reach within a super step the
    # height changes nothing, and a body that climbs beyond its data's heights stays within them.
    ceiling: float | None = dataclasses.field(default=None, metadata=Range(0, above=True, optional=True).field())
    # Which validation loss keeps the best epoch and stops training early (an option beyond
    # the paper): "variable", the training loss, each output in units of its own spread; or
    # "group", each output's error in its state group's unit (m, rad, m/s, rad/s: the root
    # mean square of the group's spreads), so that a variable that no network can predict (a
    # truck's millimetre suspension jitter) does not choose the epoch for the position.
    selection: str = "variable"
    seed: int = dataclasses.field(default=0, metadata=SEED.field())

    def __post_init__(self):
        check_fields(self)
        if self.selection not in SELECTIONS:
            raise NeuroAnimatorError(f"unknown selection {self.selection!r}: use one of {', '.join(SELECTIONS)}")

    def resolved(self) -> TrainConfig:
        if self.method not in METHODS:
            raise NeuroAnimatorError(f"unknown training method {self.method!r}: use one of {', '.join(METHODS)}")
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


def optimizer(config: TrainConfig) -> optax.GradientTransformation:
    """The update rule of a resolved config."""
    assert config.learning_rate is not None, "optimizer() takes a resolved config (TrainConfig.resolved)"
    if config.method == "adam":
        return adam_over_budget(config.learning_rate)
    if config.method == "sgd-momentum":
        return optax.sgd(config.learning_rate, momentum=config.momentum)  # the paper's eq. 14-15
    return optax.lbfgs(learning_rate=config.learning_rate)


def _loss(params, static, x, y, kind: str = "mse", weights=None):
    """The mean loss of the normalised state change; `weights`: per output, on the squared
    error (`group_weights`)."""
    network = eqx.combine(params, static)
    residual = jax.vmap(network)(x) - y
    if kind == "huber":
        return jnp.mean(optax.huber_loss(residual, delta=1.0))
    return jnp.mean(residual ** 2 if weights is None else weights * residual ** 2)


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


# `TrainConfig` fields added after checkpoints and cache keys were first written, with their
# defaults: `training_record` leaves them out where they are at those defaults.
ADDED_LATER = {"selection": "variable", "ceiling": None}


def training_record(config: TrainConfig) -> dict:
    """`config` as checkpoints and cache keys record it: every field, except a field added
    later at its default (`ADDED_LATER`), so that a run checkpointed before it resumes, and
    keys made before it stay valid."""
    record = dataclasses.asdict(config)
    for name, default in ADDED_LATER.items():
        if record[name] == default:
            del record[name]
    return record


def group_weights(emulator: Emulator, targets: np.ndarray | None = None) -> np.ndarray:
    """Per network output, the weight `(std / group scale)^2` that turns its normalised
    squared error into one in its state group's unit (`physics.state_groups`; the group's
    scale is the root mean square of its outputs' spreads); 1 for an output in no group.

    `targets`: the normalised training targets `(examples, outputs)`. With them the spreads
    are the data's, so that an output that never changes (whose `T_sigma` scale is 1 by
    convention) neither sets its group's scale nor weighs in (weight 0)."""
    std = np.asarray(emulator.sigma_output.std, np.float64)
    spread = std if targets is None else std * np.asarray(targets, np.float64).std(axis=0)
    weights = np.ones_like(std)
    for indices in state_groups(emulator.layout).values():
        indices = list(indices)
        scale = np.sqrt(np.mean(spread[indices] ** 2))
        if scale > 0:
            weights[indices] = np.where(spread[indices] > 0, (std[indices] / scale) ** 2, 0.0)
    return weights


def _check_network_memory(dataset: Dataset, config: TrainConfig) -> None:
    """Refuse, before any work, a network whose weights, gradients, optimiser state and
    activations would not fit in this machine's memory."""
    layout = dataset.layout
    inputs, outputs = 2 * layout.state.size + layout.control.size + layout.force.size, layout.state.size
    weights = config.hidden * (inputs + outputs + 2) + (config.depth - 1) * config.hidden * (config.hidden + 1)
    batch = config.batch_size or len(dataset.split("train")["states"])  # lbfgs: the whole training set
    activations = 3 * batch * config.hidden * config.depth
    check_memory(4 * (6 * weights + activations), f"a network of {config.depth} x {config.hidden} hidden units",
                 "ask for fewer --hidden units or layers, or a smaller --batch-size")


def train(
    dataset: Dataset,
    checkpoint_path: str | Path | None = None,
    config: TrainConfig | None = None,
    *,
    resume: bool = False,
    init: Emulator | None = None,
    progress: bool = True,
) -> tuple[Emulator, dict]:
    """Train an emulator on `dataset`, checkpointing to `checkpoint_path` after every epoch
    when one is given (None: in memory only).

    `init`: fine-tune this emulator instead (its network as the start, its normalisations
    kept; the network options of `config` are then its own).

    Returns the emulator with the lowest validation loss and its metadata (what produced it,
    and the training `progress`). With `resume=True`, continues the run recorded in
    `checkpoint_path`.
    """
    config = (config or TrainConfig()).resolved()
    assert config.batch_size is not None  # resolved() fills it in
    dataset_hash = dataset.metadata.get("arrays_sha256") or _io.digest(dataset.arrays)
    key = jax.random.PRNGKey(config.seed)
    train_split, val_split = dataset.split("train"), dataset.split("validation")
    if len(train_split["states"]) < max(config.batch_size, 1) or len(val_split["states"]) == 0:
        raise NeuroAnimatorError("the dataset is too small for its batch size and validation split")
    if init is None:
        _check_network_memory(dataset, config)

    if init is not None:
        if not isinstance(init, Emulator):
            raise NeuroAnimatorError(f"one-step fine-tuning takes a monolithic emulator, not a {init.kind} one")
        if init.n != dataset.n or init.layout.to_json() != dataset.layout.to_json():
            raise NeuroAnimatorError("the emulator to fine-tune does not match the dataset's layout and super timestep")
        emulator = init
    else:
        emulator = Emulator.create(
            dataset.layout, dataset.n, dataset.metadata["dt"],
            hidden=config.hidden, depth=config.depth, activation=config.activation, local_frame=config.local_frame,
            ceiling=config.ceiling, key=key,
        )
        emulator = emulator.fit_normalisation(
            *(train_split[k] for k in ("states", "controls", "forces", "next_states")),
            pooled=config.normalisation == "pooled", robust_output=config.normalisation == "robust",
        )
    params, static = eqx.partition(emulator.network, eqx.is_inexact_array)
    refresh = None
    if config.input_noise > 0:
        change = jax.vmap(emulator.delta)(jnp.asarray(train_split["states"]), jnp.asarray(train_split["next_states"]))
        noise_scale = config.input_noise * np.asarray(jnp.std(change, axis=0))
        refresh = lambda key: _noisy_training_pairs(emulator, train_split, noise_scale, jax.random.fold_in(key, 1))
    problem = Problem(loss=lambda p, batch: _loss(p, static, batch[0], batch[1], config.loss),
                      data=prepare(emulator, train_split),
                      validation=prepare(emulator, val_split), batch_size=config.batch_size, refresh=refresh)
    budget = Budget(config.max_epochs, config.max_seconds, config.patience, config.min_improvement)
    emulator_with = lambda p: eqx.tree_at(lambda e: e.network, emulator, eqx.combine(p, static))
    metadata = {
        "model": dataset.metadata["model"],
        "model_hash": dataset.metadata["model_hash"],
        "seed": config.seed,
        "dataset": {"sha256": dataset_hash, "seed": dataset.metadata["seed"], "examples": dataset.metadata["examples"]},
        "training": training_record(config),
        **({"fine_tuned": True} if init is not None else {}),
    }
    checkpoint = None if checkpoint_path is None else Checkpointer(checkpoint_path, emulator_with, metadata,
                                                                   match=("dataset", "training"))
    select = None
    if config.selection == "group":
        weights = jnp.asarray(group_weights(emulator, np.asarray(problem.data[1])), jnp.float32)
        xv, yv = problem.validation
        grouped = jax.jit(lambda p: _loss(p, static, xv, yv, "mse", weights))
        select = lambda p: float(grouped(p))
    state = run(problem, params, optimizer(config), budget, key=key, select=select, checkpoint=checkpoint,
                resume=resume, progress=progress)
    p = state.progress
    best = emulator_with(state.best_params)
    return best, {**metadata, **emulator_metadata(best), "progress": p, "validation_loss": p["best_validation"]}
