"""One interface for every emulator: `AbstractEmulator` (Equinox's abstract-module manner).

A trained NeuroAnimator `N^n` advances the state by `n` simulator steps per call. The
monolithic `Emulator` (one network, paper Fig. 6) and the `HierarchicalEmulator` (a global
network and one per body segment, paper Fig. 7) share everything but their `step`: the super
timestep, the regularisation steps, rollouts, batched simulation, and checkpoints (each kind
records the hyperparameters that rebuild its skeleton).

An emulator is also a stepper: `simulate` takes and returns the same shapes as the physical
model's, one step being a super timestep `DT = n * dt`.
"""


import abc
import functools
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from equinox import AbstractVar

from ..physics import AbstractFrame, Layout, check_inputs
from ._transforms import TDelta


class AbstractEmulator(eqx.Module):
    """What every emulator has and does.

    - `layout`: the physical model's state and inputs; `n`: simulator steps per super step;
      `simulator_dt`: the simulator timestep; `frame`: the `T_0` the networks work in.
    - `regulariser`: applied after every step where set (deformable models, paper sec.
      5.3); not saved in checkpoints: an emulation option (`with_regulariser`).
    """

    kind: ClassVar[str]
    layout: AbstractVar[Layout]
    n: AbstractVar[int]
    simulator_dt: AbstractVar[float]
    frame: AbstractVar[AbstractFrame]
    regulariser: AbstractVar[Any]

    @abc.abstractmethod
    def step(self, state, control, force):
        """`s[t+DT] = N(s[t], u[t], f[t])` for one sample: `(S,)`, `(U,)`, `(F,)` -> `(S,)`."""

    @abc.abstractmethod
    def trainable(self):
        """The networks that training changes (a sub-pytree of `self`, for `eqx.tree_at`);
        the normalisations and frames stay as fitted."""

    @abc.abstractmethod
    def hyperparameters(self) -> dict:
        """JSON settings that, with the layout, `n` and `dt`, rebuild this emulator's skeleton
        (`skeleton`)."""

    @classmethod
    @abc.abstractmethod
    def skeleton(cls, layout: Layout, n: int, simulator_dt: float, **hyperparameters) -> "AbstractEmulator":
        """An untrained emulator of the same shapes, whose array leaves a checkpoint fills."""

    def frame_parts(self) -> tuple | None:
        """`(T_0, embedding, T_Delta)` where the emulator is one network between them, which an
        `Ensemble` of emulators with equal parts computes once a step, averaging the networks'
        `local_change`s; None (the default) where it is not."""
        return None

    def for_one_trajectory(self) -> "AbstractEmulator":
        """The same emulator, computed the fastest way for one trajectory at a time (a
        `rollout` under `jax.jit`, not `vmap`ped): the monolithic emulator stores its first
        layer input-major (`input_major`). The same function to float32 rounding."""
        return self

    @property
    def dt(self) -> float:
        """The super timestep `DT = n * dt`."""
        return self.n * self.simulator_dt

    def with_regulariser(self, regulariser):
        """This emulator with regularisation steps after each step (None: without)."""
        return eqx.tree_at(lambda e: e.regulariser, self, regulariser, is_leaf=lambda x: x is None)

    def regularised(self, next_state, control):
        """`next_state` after the regularisation steps, where the emulator has them."""
        return next_state if self.regulariser is None else self.regulariser(next_state, control)

    def rollout(self, state, controls, forces=None, offsets=None):
        """Emulate `steps` super timesteps from one state with `jax.lax.scan`.

        - `state`: `(S,)`; `controls`: `(steps, U)`; `forces`: `(steps, F)` (None: zeros).
          Returns `(steps, S)`.
        - `offsets`: `(steps, D)` corrections, one added after each step (`corrected`); the
          ones `offsets` measures on a physical animation make the rollout of its controls
          reproduce it (None: the emulator's own steps).
        """
        if forces is None:
            forces = jnp.zeros((controls.shape[0], self.layout.force.size), controls.dtype)

        def body(s, inputs):
            u, f = inputs[:2]
            s_next = self.step(s, u, f)
            if offsets is not None:  # traced only where given: the plain step stays as it was
                s_next = self.corrected(s_next, inputs[2])
            return s_next, s_next

        inputs = (controls, forces) if offsets is None else (controls, forces, offsets)
        _, states = jax.lax.scan(body, state, inputs)
        return states

    # -- the model-bias correction (Abbeel, Quigley and Ng 2006, "Using inaccurate models in
    # reinforcement learning"): per step, the change that takes the emulator's prediction from a
    # physical state to the physical next one, added to the emulated step from there on. An
    # offset is a state change, `(D,)` with `D = layout.change_size`.
    def _t_delta(self) -> TDelta:
        return TDelta(tuple(self.layout.quaternion_indices))

    def corrected(self, predicted, offset):
        """A predicted state `(S,)` moved by `offset` `(D,)`: a `T_Delta` change in the `T_0`
        frame of `predicted`, so that it turns with the body when a plan turns it."""
        # Inside a `lax.scan`, XLA:CPU (jaxlib 0.10) compiled the frame's turn of an offset
        # (an in-place update of its entries by values computed from its other entries) as
        # a kernel that writes some entries before reading them; behind a barrier the offset
        # is an operand of its own and the turn is right (docs/design.md, "A miscompiled
        # in-place update"). The network's output, the plain step's change, is behind one too.
        offset = jax.lax.optimization_barrier(offset)
        return self._t_delta().inverse(predicted, self.frame.change_to_world(predicted, offset))

    def offsets(self, states, controls, forces=None):
        """What takes each emulated step from a state of `states` `(steps + 1, S)` (a physical
        animation at the super steps) to the next one, under its `controls` `(steps, U)`:
        `(steps, D)`, such that `rollout(states[0], controls, forces, offsets)` reproduces
        `states[1:]`."""
        if forces is None:
            forces = jnp.zeros((controls.shape[0], self.layout.force.size), controls.dtype)
        delta = self._t_delta()
        predicted = jax.vmap(self.step)(states[:-1], controls, forces)
        return jax.vmap(lambda p, s: self.frame.change_to_local(p, delta(p, s)))(predicted, states[1:])

    def simulate(self, initial_states, controls=None, forces=None, *, steps: int | None = None) -> np.ndarray:
        """The stepper interface, batched with `vmap`: `(batch, S)` and `(batch, steps, size)`
        inputs in, `(batch, steps, S)` float64 states out (numpy)."""
        s0, u, f = check_inputs(self.layout, initial_states, controls, forces, steps)
        s0, frames = self.frame.to_start_frame(s0)  # see LocalFrame: the same numbers anywhere
        out = batched_rollout(self, jnp.asarray(s0, jnp.float32), jnp.asarray(u, jnp.float32),
                              jnp.asarray(f, jnp.float32))
        return self.frame.from_start_frame(np.asarray(out, dtype=np.float64), frames)


# Batched rollouts compile with XLA:CPU's library fusions (YNNPACK) for matrix products only. By
# default it hands reductions to the library too, and the rotation helpers' sums of 2-4 terms
# (`rotations.multiply`, `to_matrix_centred`, a quaternion's norm) then run as library calls,
# several a step: with them, batched rollouts of 1,024 and 16,384 trajectories took 25-35% more
# time for the lander and the truck, and the same for the pendulums (docs/design.md, Speed).
BATCHED_COMPILER_OPTIONS: dict[str, str | bool] = {
    "xla_cpu_experimental_ynn_fusion_type": "LIBRARY_FUSION_TYPE_DOT,LIBRARY_FUSION_TYPE_INDIVIDUAL_DOT"}


def batched_compiler_options() -> dict[str, str | bool] | None:
    """`BATCHED_COMPILER_OPTIONS` on the CPU, None (XLA's own) elsewhere."""
    return BATCHED_COMPILER_OPTIONS if jax.default_backend() == "cpu" else None


# A batch runs as chunks of trajectories, one compiled call each, on one thread per core, as
# `mujoco.rollout` runs its batches. XLA:CPU splits each of a batched step's small kernels (about
# 30 for the lander) across its threads, and a single call kept 1.3-1.5 of 2 cores busy; calls
# on chunks of their own, side by side, keep both: in interleaved runs, 1,024 lander trajectories
# took 6.7-10 ms as two chunks on two threads against 14.6-17.5 ms as one call, the passive
# pendulum's 2.5-4.0 against 5.0-6.8 ms, and 65,536 lander trajectories 500 against 986 ms in
# chunks of 4,096 (docs/design.md, Speed). A chunk holds at most `CHUNK_TRAJECTORIES` (larger ones leave
# the cache) and at least `MIN_CHUNK` (smaller ones cost more in calls than they gain).
CHUNK_TRAJECTORIES = 4096
MIN_CHUNK = 256


def batch_chunks(batch: int, workers: int | None = None) -> tuple[int, int]:
    """`(chunks, size)` for a batch of `batch` trajectories on `workers` threads (default: one
    per core): at least one chunk per worker where each holds `MIN_CHUNK`, chunks of at most
    `CHUNK_TRAJECTORIES`, all of one size (the last padded). One chunk off the CPU, where one
    call fills the device."""
    workers = workers or os.cpu_count() or 1
    if jax.default_backend() != "cpu":
        return 1, batch
    chunks = max(1, min(max(workers, -(-batch // CHUNK_TRAJECTORIES)), batch // MIN_CHUNK))
    return chunks, -(-batch // chunks)


def split_batch(arrays: tuple, chunks: int, size: int) -> list[tuple]:
    """`arrays` (a shared leading batch axis) as `chunks` tuples of `size` entries each, the
    last padded with copies of the batch's last entry (drop them from the results)."""
    batch = arrays[0].shape[0]
    index = np.minimum(np.arange(chunks * size), batch - 1).reshape(chunks, size)
    return [tuple(a[i] for a in arrays) for i in index] if chunks > 1 else [tuple(arrays)]


_POOL: dict[int, ThreadPoolExecutor] = {}


def _threads() -> ThreadPoolExecutor:
    """The chunks' threads, one per core, made once per process (a forked child has none of
    its parent's threads, so it makes its own)."""
    pid = os.getpid()
    if pid not in _POOL:
        _POOL.clear()
        _POOL[pid] = ThreadPoolExecutor(max_workers=os.cpu_count() or 1, thread_name_prefix="neuroanimator-chunk")
    return _POOL[pid]


def run_chunks(call, chunk_args: list[tuple]) -> list:
    """`call(*args)` for every chunk's arguments, side by side on one thread per core, each
    result waited for; the results in the chunks' order."""
    if len(chunk_args) == 1:
        return [_waited(call, chunk_args[0])]
    futures = [_threads().submit(_waited, call, args) for args in chunk_args]
    return [f.result() for f in futures]


def _waited(call, args: tuple):
    return jax.block_until_ready(call(*args))


def _vmapped_rollout(emulator: AbstractEmulator, initial_states, controls, forces):
    return jax.vmap(emulator.rollout)(initial_states, controls, forces)


@functools.cache
def _batched_rollout_function():
    """The compiled batched rollout, built on first use (the backend decides its options)."""
    return eqx.filter_jit(_vmapped_rollout, compiler_options=batched_compiler_options())


def batched_rollout(emulator: AbstractEmulator, initial_states, controls, forces):
    """`rollout` over a batch, compiled once per chunk shape (`BATCHED_COMPILER_OPTIONS`), in
    chunks side by side (`batch_chunks`)."""
    batch = initial_states.shape[0]
    chunks, size = batch_chunks(batch)
    function = _batched_rollout_function()
    parts = run_chunks(lambda *a: function(emulator, *a), split_batch((initial_states, controls, forces), chunks, size))
    return parts[0] if chunks == 1 else jnp.concatenate(parts)[:batch]
