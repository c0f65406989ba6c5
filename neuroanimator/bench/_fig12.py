"""Fig. 12: how far an emulator drifts from the physical model over 60 s.

Protocol (issue 3, pinned so that figures stay comparable): 30 trials of 6,000 physical
timesteps. Each joint angle starts uniform in [-pi/2, pi/2], velocities zero (the pendulum
released from anywhere up to horizontal). Active models get smooth random controls within
their limits, drawn per trial from a seed stream the training data never uses, and held
constant over each super timestep in the emulator and the physical model alike. The error is
|emulated - physical| (hinge angles wrapped to (-pi, pi]) averaged over trials and over all
state variables, at every super step.
"""

from __future__ import annotations

import numpy as np

from ..data import smooth_random_inputs
from ..emulate import compare
from ..emulator import Emulator
from ..physics import MujocoModel

RELEASE_ANGLE_RANGE = (-np.pi / 2, np.pi / 2)
# The trials' generator: `default_rng([seed, _STREAM])`; training data uses `default_rng(seed)`.
_STREAM = 12


def release_trials(model: MujocoModel, trials: int, seconds: float, seed: int):
    """Initial states `(trials, S)` and per-simulator-step controls and forces
    `(trials, steps, size)` for the Fig. 12 protocol."""
    rng = np.random.default_rng([seed, _STREAM])
    steps = int(round(seconds / model.dt))
    s0 = model.sample_initial_states(rng, trials, angle_range=RELEASE_ANGLE_RANGE, velocity_range=(0.0, 0.0))
    u = smooth_random_inputs(rng, model.layout.control, trials, steps, model.dt)
    f = smooth_random_inputs(rng, model.layout.force, trials, steps, model.dt)
    return s0, u, f


def drift(model: MujocoModel, emulator: Emulator, s0, u, f) -> dict:
    """One emulator's Fig. 12 curve on trials from `release_trials`.

    The inputs are sampled at the start of each super timestep and held over it. Returns
    `times` and `curve` (at each super step, `t = 0` included), `mean_abs_error` over the
    super steps after `t = 0`, and `per_variable` (the time mean of each state variable's
    error, in its own units).
    """
    n = emulator.n
    steps = u.shape[1] // n
    comparison = compare(model, emulator, s0, u[:, : steps * n : n], f[:, : steps * n : n])
    per_time = comparison.error.mean(axis=(0, 2))
    names = model.layout.state.names
    return {
        "times": (np.arange(steps + 1) * comparison.super_step_seconds).tolist(),
        "curve": per_time.tolist(),
        "mean_abs_error": float(per_time[1:].mean()),
        "per_variable": dict(zip(names, comparison.error[:, 1:].mean(axis=(0, 1)).tolist())),
    }
