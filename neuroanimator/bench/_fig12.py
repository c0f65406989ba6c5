"""Fig. 12: how far an emulator drifts from the physical model over 60 s.

Protocol (pinned, so that figures stay comparable): 30 trials of 6,000 physical
timesteps. Each joint angle starts uniform in [-pi/2, pi/2], velocities zero (the pendulum
released from anywhere up to horizontal). Active models get smooth random controls within
their limits, drawn per trial from a seed stream the training data never uses, and held
constant over each super timestep in the emulator and the physical model alike. The error is
|emulated - physical| (hinge angles wrapped to (-pi, pi]) averaged over trials and over all
state variables, at every super step.
"""

from __future__ import annotations

import numpy as np

from ..data import smooth_random_inputs, typical_controls
from ..emulate import compare
from ..emulator import AbstractEmulator
from ..physics import AbstractModel, Layout, LocalFrame

# The trials' generator: `default_rng([seed, _STREAM])`; training data uses `default_rng(seed)`.
_STREAM = 12


def release_trials(model: AbstractModel, trials: int, seconds: float, seed: int):
    """Initial states `(trials, S)` and per-simulator-step controls and forces
    `(trials, steps, size)` for the Fig. 12 protocol. A free body (lander, truck) starts
    where its training runs start, from its own sampler."""
    rng = np.random.default_rng([seed, _STREAM])
    steps = round(seconds / model.dt)
    s0 = model.sample_release_states(rng, trials)
    u = typical_controls(model, rng, trials, steps, model.dt)
    f = smooth_random_inputs(rng, model.layout.force, trials, steps, model.dt)
    return s0, u, f


def drift(model: AbstractModel, emulator: AbstractEmulator, s0, u, f) -> dict:
    """One emulator's Fig. 12 curve on trials from `release_trials`.

    The inputs are sampled at the start of each super timestep and held over it. Returns
    `times` and `curve` (at each super step, `t = 0` included), `mean_abs_error` over the
    super steps after `t = 0`, and `per_variable` (the time mean of each state variable's
    error, in its own units).
    """
    n = emulator.n
    steps = u.shape[1] // n
    comparison = compare(model, emulator, s0, u[:, : steps * n : n], f[:, : steps * n : n])
    result = summarise(model, comparison)
    result["emulated"] = comparison.emulated  # not written to JSON; for the far-away check
    result["physical"] = comparison.physical
    return result


def summarise(model: AbstractModel, comparison) -> dict:
    per_time = comparison.error.mean(axis=(0, 2))
    names = model.layout.change_names
    groups = {name: float(comparison.error[:, 1:, idx].mean()) for name, idx in state_groups(model.layout).items()}
    return {
        "groups": groups,
        "times": (np.arange(comparison.error.shape[1]) * comparison.super_step_seconds).tolist(),
        "curve": per_time.tolist(),
        "mean_abs_error": float(per_time[1:].mean()),
        "per_variable": dict(zip(names, comparison.error[:, 1:].mean(axis=(0, 1)).tolist())),
    }


def state_groups(layout: Layout) -> dict[str, list[int]]:
    """Entries of a state change by kind and unit: the free root's position (m),
    orientation (rad), velocity (m/s) and angular velocity (rad/s); the other joints'
    positions and velocities."""
    names = layout.change_names
    size = len(names)
    groups = {}
    taken = set()
    if isinstance(layout.frame, LocalFrame):
        p, q, v, w = layout.frame.root
        for label, start in (("position (m)", layout.change_index(p)), ("orientation (rad)", layout.change_index(q)),
                             ("velocity (m/s)", layout.change_index(v)),
                             ("angular velocity (rad/s)", layout.change_index(w))):
            groups[label] = list(range(start, start + 3))
            taken.update(groups[label])
    positions = layout.position_size if layout.position_size is not None else layout.state.size // 2
    first_velocity = layout.change_index(positions)
    velocity = [i for i in range(first_velocity, size) if i not in taken]
    position = [i for i in range(first_velocity) if i not in taken]
    if position:
        groups["joint positions (rad)"] = position
    if velocity:
        groups["joint velocities (rad/s)"] = velocity
    return groups


def far_away(layout: Layout, states: np.ndarray, distance: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """States turned by a random heading about the vertical and moved `distance` metres in a
    random horizontal direction (each trial its own), in float64.

    Returns the moved states and the moves `(trials, 3)`: x and y shift, turn, as frames for
    `LocalFrame.from_start_frame` (which made them) and `LocalFrame.into_frames` (undoes them)."""
    rng = np.random.default_rng([seed, _STREAM, 1])
    count = states.shape[0]
    direction = rng.uniform(-np.pi, np.pi, count)
    moves = np.stack([distance * np.cos(direction), distance * np.sin(direction), rng.uniform(-np.pi, np.pi, count)], 1)
    return layout.frame.from_start_frame(np.asarray(states)[:, None], moves)[:, 0], moves


def fig12_summary(result: dict) -> str:
    """`bench fig12`'s table on the terminal (`run_fig12`'s result)."""
    lines = [f"{'model':<18}{'N':>5}{'mean |error|':>14}"]
    for model, by_n in result["models"].items():
        for n, v in by_n.items():
            lines.append(f"{model:<18}{n:>5}{v['mean_abs_error']:>14.4f}")
    lines.append(f"plot: {result['plot']}")
    return "\n".join(lines)
