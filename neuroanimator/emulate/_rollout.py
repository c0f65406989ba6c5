"""Emulation next to the physical model (paper Fig. 4), resampled to the animation frame rate."""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..emulator import Emulator, LocalFrame
from ..physics import MujocoModel, check_inputs, hold, wrap_angle_differences


def resample(states: np.ndarray, step_seconds: float, fps: float) -> np.ndarray:
    """Linear interpolation of states sampled every `step_seconds` to `fps` (paper sec. 3.7).

    - `states`: `(steps + 1, state_size)`, the first at time 0. Returns `(frames, state_size)`
      covering the same time span. Angles are interpolated as they are stored (unwrapped),
      which is the short way round between consecutive super steps.
    """
    states = np.asarray(states)
    duration = (states.shape[0] - 1) * step_seconds
    frame_times = np.arange(int(np.floor(duration * fps + 1e-9)) + 1) / fps
    step_times = np.arange(states.shape[0]) * step_seconds
    return np.asarray(
        jax.vmap(lambda column: jnp.interp(frame_times, step_times, column), in_axes=1, out_axes=1)(
            jnp.asarray(states)
        )
    )


@dataclasses.dataclass
class Comparison:
    """Physical and emulated trajectories at the super steps, both starting at `t = 0`.

    - `physical`, `emulated`: `(batch, super_steps + 1, state_size)`.
    - `error`: absolute difference, hinge angles wrapped to (-pi, pi]; an orientation's
      error is the rotation vector between the two (radians), so for a model with
      quaternions the last axis is the change size (names: `layout.change_names`).
    """

    physical: np.ndarray
    emulated: np.ndarray
    error: np.ndarray
    super_step_seconds: float


def compare(model: MujocoModel, emulator: Emulator, initial_states, controls=None, forces=None, *, steps=None) -> Comparison:
    """Drive the physical model and the emulator with the same super-step inputs.

    - `controls`: `(batch, super_steps, control_size)`, each held for `n` simulator steps on
      the physical model (as in the training data); `forces` likewise.
    """
    s0, u, f = check_inputs(emulator.layout, initial_states, controls, forces, steps)
    n = emulator.n
    physical = model.simulate(s0, hold(u, n), hold(f, n))[:, n - 1 :: n]
    emulated = emulator.simulate(s0, u, f)
    physical = np.concatenate([s0[:, None], physical], axis=1)
    emulated = np.concatenate([s0[:, None], emulated], axis=1)
    return Comparison(physical, emulated, state_error(emulator, physical, emulated), emulator.dt)


def state_error(emulator: Emulator, reference: np.ndarray, other: np.ndarray) -> np.ndarray:
    """|other - reference| per state-change entry (angles wrapped, orientations as rotation
    vectors), for arrays `(..., state_size)`.

    For a free body the position and velocity differences are taken in the reference's
    heading frame (along and across its heading), so the error does not depend on which way
    the world's axes point: the same motion turned about the vertical has the same error."""
    layout = emulator.layout
    if layout.quaternion_indices:
        ref, oth = (jnp.asarray(a.reshape(-1, a.shape[-1]), jnp.float32) for a in (reference, other))
        difference = jax.vmap(emulator.delta)(ref, oth)
        if layout.root is not None:
            difference = jax.vmap(LocalFrame.from_layout(layout).change_to_local)(ref, difference)
        difference = np.asarray(difference, np.float64).reshape(reference.shape[:-1] + (-1,))
    else:
        difference = other - reference
    return np.abs(wrap_angle_differences(emulator.layout, difference))


def median_seconds(fn, repeats: int) -> float:
    """Median wall time of `repeats` calls of `fn` (already warmed up by the caller)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def time_against_physics(model: MujocoModel, emulator: Emulator, initial_states, controls, forces, *, repeats=7) -> dict:
    """Wall time of the same motion on MuJoCo and on the emulator, measured in one run.

    Compilation is done (and timed) first; each timing is the median of `repeats`.
    """
    s0, u, f = check_inputs(emulator.layout, initial_states, controls, forces)
    n = emulator.n
    uh, fh = hold(u, n), hold(f, n)
    args = (jnp.asarray(s0, jnp.float32), jnp.asarray(u, jnp.float32), jnp.asarray(f, jnp.float32))
    t = time.perf_counter()
    # The weights are closed over, so a call passes only the three input arrays: the least
    # dispatch work, as a user who wants speed would call it.
    compiled = jax.jit(jax.vmap(emulator.rollout)).lower(*args).compile()
    compile_seconds = time.perf_counter() - t
    run = lambda: compiled(*args).block_until_ready()
    run()
    physical = median_seconds(lambda: model.simulate(s0, uh, fh), repeats)
    emulated = median_seconds(run, repeats)
    return {
        "physical_seconds": physical,
        "emulator_seconds": emulated,
        "speedup": physical / emulated,
        "compile_seconds": compile_seconds,
        "repeats": repeats,
        "simulator_steps": int(uh.shape[1]),
        "trajectories": int(s0.shape[0]),
    }
