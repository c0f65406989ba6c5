"""Fig. 12: how far an emulator drifts from the physical model over 60 s.

Protocol (pinned, so that figures stay comparable): 30 trials of 6,000 physical
timesteps. Each joint angle starts uniform in [-pi/2, pi/2], velocities zero (the pendulum
released from anywhere up to horizontal). Active models get smooth random controls within
their limits, drawn per trial from a seed stream the training data never uses, and held
constant over each super timestep in the emulator and the physical model alike. The error is
|emulated - physical| (hinge angles wrapped to (-pi, pi]) averaged over trials and over all
state variables, at every super step.

Beside the one curve, per emulator variant (`_run.fidelity_emulators`) and per state group
(`state_groups`): the error over time and the valid horizon (how long the group stays within
`VALID_THRESHOLDS`), and the same for the physical model against itself started 1e-6 away
(`physics_floor`: what no emulator can beat). The lander, whose release trials tumble and
bounce, is also judged in flight (`flight_trials`): 20 s from 8 m up under near-hover controls.
"""

from __future__ import annotations

import re

import numpy as np

from .._errors import NeuroAnimatorError
from ..data import Map, smooth_random_inputs, super_step_runs, typical_controls
from ..emulate import compare, state_error
from ..emulator import AbstractEmulator
from ..physics import (
    INPUT_FAMILIES,
    AbstractModel,
    Layout,
    check_input_families,
    check_inputs,
    state_groups,
)
from ..rotations import normalise_numpy

# The trials' generator: `default_rng([seed, _STREAM])`; training data uses `default_rng(seed)`.
# Sub-streams `[seed, _STREAM, k]`: far-away moves, the floor's perturbation, the flight trials
# and their floor's perturbation, each its own.
_STREAM = 12
_FAR, _FLOOR, _FLIGHT, _FLIGHT_FLOOR, _BEYOND = 1, 2, 3, 4, 5

# Input families beyond the data: no benchmark emulator's one-step data and no release trial
# draws them (the data and trials are smooth, the dolphin's its strokes; only the active
# pendulum's multi-step windows hold them). Each drives every variant from the release
# trials' starts (`family_controls`).
BEYOND_FAMILIES = ("bang-bang", "periodic")
# And starts beyond the data: where the model has them (`sample_beyond_states`: the hinge
# models released anywhere, the lander tilted and turning, the truck faster), under the
# release trials' controls.
BEYOND_STARTS = "other starts"

# The valid horizon's thresholds, by the unit that ends a `state_groups` label: positions 0.1 m,
# orientations and joint angles 0.1 rad, linear velocities 0.2 m/s, angular and joint
# velocities 0.5 rad/s.
VALID_THRESHOLDS = {"m": 0.1, "rad": 0.1, "m/s": 0.2, "rad/s": 0.5}

# The physics' own floor: the physical model against itself started this far away (the std
# of a Gaussian perturbation of every state variable).
FLOOR_PERTURBATION = 1e-6

# The lander in flight: from the landing task's start (8 m up, at rest, upright), controls
# within these bands (main engine about hover, attitude jets small), new values every
# `FLIGHT_KNOT_SECONDS`, linearly interpolated.
FLIGHT_SECONDS = 20.0
FLIGHT_KNOT_SECONDS = 2.0
FLIGHT_BANDS = {"main": (0.35, 0.65), "roll": (-0.15, 0.15), "pitch": (-0.15, 0.15), "yaw": (-0.15, 0.15)}
FLIGHT_PROTOCOL = (
    "from the landing task's start (8 m up, at rest, upright), controls uniform in "
    + ", ".join(f"{name} [{low:g}, {high:g}]" for name, (low, high) in FLIGHT_BANDS.items())
    + f" (main 0.5 hovers) at knots {FLIGHT_KNOT_SECONDS:g} s apart, linearly interpolated, held over each super step")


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


def drift(model: AbstractModel, emulator: AbstractEmulator, s0, u, f, *, physical: np.ndarray | None = None,
          map: Map | None = None) -> dict:
    """One emulator's Fig. 12 curve on trials from `release_trials`.

    The inputs are sampled at the start of each super timestep and held over it. Returns
    `times` and `curve` (at each super step, `t = 0` included), `mean_abs_error` over the
    super steps after `t = 0`, and `per_variable` (the time mean of each state variable's
    error, in its own units). `physical`: the physical super-step states where already
    simulated for these trials and `n`; `map`: where to simulate them (`emulate.compare`).
    """
    comparison = compare(model, emulator, s0, *super_step_inputs(u, f, emulator.n), physical=physical, map=map)
    result = summarise(model, comparison)
    result["emulated"] = comparison.emulated  # not written to JSON; for the far-away check
    result["physical"] = comparison.physical
    result["error"] = comparison.error  # likewise; for the per-group fidelity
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


def far_away(layout: Layout, states: np.ndarray, distance: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """States turned by a random heading about the vertical and moved `distance` metres in a
    random horizontal direction (each trial its own), in float64.

    Returns the moved states and the moves `(trials, 3)`: x and y shift, turn, as frames for
    `LocalFrame.from_start_frame` (which made them) and `LocalFrame.into_frames` (undoes them)."""
    rng = np.random.default_rng([seed, _STREAM, _FAR])
    count = states.shape[0]
    direction = rng.uniform(-np.pi, np.pi, count)
    moves = np.stack([distance * np.cos(direction), distance * np.sin(direction), rng.uniform(-np.pi, np.pi, count)], 1)
    return layout.frame.from_start_frame(np.asarray(states)[:, None], moves)[:, 0], moves


def super_step_inputs(u: np.ndarray, f: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-simulator-step inputs sampled at the start of each whole super step of `n`."""
    steps = u.shape[1] // n
    return u[:, : steps * n : n], f[:, : steps * n : n]


def threshold(label: str) -> float | None:
    """The valid horizon's threshold of a `state_groups` label, by the unit that ends it
    ("position (m)": 0.1); None for a label without a known unit."""
    unit = re.search(r"\(([^()]*)\)\s*$", label)
    return VALID_THRESHOLDS.get(unit.group(1)) if unit else None


def valid_horizon(error: np.ndarray, groups: dict[str, list[int]], step_seconds: float) -> dict[str, float]:
    """Per group, the median over trials of the time until the group's error first exceeds
    its `threshold` (seconds).

    - `error`: `(trials, super_steps + 1, change_size)`, from `t = 0`; a trial's group error
      at a super step is the largest |error| of the group's variables. A trial that never
      exceeds the threshold counts the full duration, `super_steps * step_seconds`.
    - Groups without a threshold are left out.
    """
    error = np.asarray(error)
    last = error.shape[1] - 1
    horizon = {}
    for label, idx in groups.items():
        limit = threshold(label)
        if limit is None:
            continue
        over = error[:, :, idx].max(axis=2) > limit
        first = np.where(over.any(axis=1), over.argmax(axis=1), last)
        horizon[label] = float(np.median(first) * step_seconds)
    return horizon


def fidelity(layout: Layout, error: np.ndarray, step_seconds: float) -> dict:
    """A variant's (or the floor's) fidelity from its error `(trials, super_steps + 1,
    change_size)`: `mean_abs_error` (over trials, variables and the super steps after
    `t = 0`), its `standard_error` (of the per-trial means), per `state_groups` group its
    mean (`groups`), its mean over trials and the group's variables at every super step
    (`group_curves`) and its `valid_horizon`."""
    error = np.asarray(error)
    groups = state_groups(layout)
    per_trial = error[:, 1:].mean(axis=(1, 2))
    return {
        "mean_abs_error": float(error[:, 1:].mean()),
        # how far the mean could move on other trials of the same protocol (None: one trial)
        "standard_error": float(per_trial.std(ddof=1) / np.sqrt(len(per_trial))) if len(per_trial) > 1 else None,
        "groups": {g: float(error[:, 1:, idx].mean()) for g, idx in groups.items()},
        "group_curves": {g: error[:, :, idx].mean(axis=(0, 2)).tolist() for g, idx in groups.items()},
        "valid_horizon": valid_horizon(error, groups, step_seconds),
    }


def variant_fidelity(model: AbstractModel, emulator: AbstractEmulator, s0, u, f, *,
                     physical: np.ndarray | None = None, map: Map | None = None) -> tuple[dict, np.ndarray]:
    """An emulator's `fidelity` on trials (per-simulator-step inputs, sampled at the start
    of each super step), and the physical model's super-step states `(trials, steps + 1, S)`;
    `physical`: those states where already simulated for these trials and `n`; `map`: where
    to simulate them (`emulate.compare`)."""
    comparison = compare(model, emulator, s0, *super_step_inputs(u, f, emulator.n), physical=physical, map=map)
    return fidelity(model.layout, comparison.error, comparison.super_step_seconds), comparison.physical


def family_controls(model: AbstractModel, trials: int, steps: int, family: str, seed: int) -> np.ndarray:
    """Per-simulator-step controls `(trials, steps, control_size)` of one of `INPUT_FAMILIES`
    over the whole control range (`smooth_random_inputs`: knots 0.25-2 s apart), from a seed
    stream of the family's own (its `BEYOND_FAMILIES` index; the other families' after the
    index `beyond_states` takes)."""
    (family,) = check_input_families((family,), "family_controls")
    index = (BEYOND_FAMILIES.index(family) if family in BEYOND_FAMILIES
             else len(BEYOND_FAMILIES) + 1 + INPUT_FAMILIES.index(family))
    rng = np.random.default_rng([seed, _STREAM, _BEYOND, index])
    return smooth_random_inputs(rng, model.layout.control, trials, steps, model.dt, families=(family,))


def beyond_states(model: AbstractModel, trials: int, seed: int) -> np.ndarray | None:
    """`trials` starts beyond the data (`AbstractModel.sample_beyond_states`), from a seed
    stream of their own; None where the model has none."""
    return model.sample_beyond_states(np.random.default_rng([seed, _STREAM, _BEYOND, len(BEYOND_FAMILIES)]), trials)


def perturbed(layout: Layout, states: np.ndarray, scale: float, rng: np.random.Generator) -> np.ndarray:
    """States `(batch, S)` plus Gaussian noise of std `scale` on every variable, quaternions
    renormalised (`scale == 0`: the states unchanged)."""
    states = np.array(states, np.float64, copy=True)
    if scale == 0:
        return states
    states += scale * rng.standard_normal(states.shape)
    for q in layout.quaternion_indices:
        states[:, q : q + 4] = normalise_numpy(states[:, q : q + 4])
    return states


def held_runs(model: AbstractModel, s0, u, f, n: int, *, map: Map | None = None) -> np.ndarray:
    """The physical runs from `s0` `(trials, steps + 1, S)` at every super step of `n`, under
    per-simulator-step inputs sampled at the start of each super step and held over it (as
    for the emulators); `map`: where to simulate them (`data.super_step_runs`)."""
    us, fs = super_step_inputs(u, f, n)
    s0, us, fs = check_inputs(model.layout, s0, us, fs)
    return np.asarray(super_step_runs(model, s0, us, fs, n, map=map))


def floor_error(model: AbstractModel, s0, u, f, n: int, rng: np.random.Generator, *,
                scale: float = FLOOR_PERTURBATION, reference: np.ndarray | None = None,
                map: Map | None = None) -> np.ndarray:
    """The physics' own error `(trials, steps + 1, S)`: the physical model from `s0`
    perturbed by `scale` (`perturbed`) against it from `s0`, under the same inputs (per
    simulator step, sampled at the start of each super step of `n` and held over it, as for
    the emulators), with the emulators' error measure.

    - `reference`: the unperturbed run's super-step states `(trials, steps + 1, S)` where
      already simulated (`variant_fidelity` returns them).
    - `map`: where to simulate the runs (`data.super_step_runs`); None: here."""
    if reference is None:
        reference = held_runs(model, s0, u, f, n, map=map)
    # the offset on the checked start, simulated as it is drawn (not normalised again)
    us, fs = super_step_inputs(u, f, n)
    s0, us, fs = check_inputs(model.layout, s0, us, fs)
    other = super_step_runs(model, perturbed(model.layout, s0, scale, rng), us, fs, n, map=map)
    return state_error(model.layout, np.asarray(reference), other)


def physics_floor(model: AbstractModel, s0, u, f, n: int, rng: np.random.Generator, *,
                  scale: float = FLOOR_PERTURBATION, reference: np.ndarray | None = None,
                  map: Map | None = None) -> dict:
    """The physics' own floor (`floor_error`, same arguments) as `fidelity` of it, with its
    `times`, `n` and `perturbation`."""
    error = floor_error(model, s0, u, f, n, rng, scale=scale, reference=reference, map=map)
    step_seconds = n * model.dt
    return {**fidelity(model.layout, error, step_seconds), "times": (np.arange(error.shape[1]) * step_seconds).tolist(),
            "n": n, "perturbation": scale}


def floor_rng(seed: int, flight: bool = False) -> np.random.Generator:
    """The floor's perturbation generator (the release trials' or the flight trials')."""
    return np.random.default_rng([seed, _STREAM, _FLIGHT_FLOOR if flight else _FLOOR])


def near_hover_controls(layout: Layout, rng: np.random.Generator, trials: int, steps: int, dt: float, *,
                        bands: dict[str, tuple[float, float]] = FLIGHT_BANDS,
                        knot_seconds: float = FLIGHT_KNOT_SECONDS) -> np.ndarray:
    """Controls `(trials, steps, control_size)`, one every `dt`: per actuator (by name, in
    `bands`) values uniform in its band at knots `knot_seconds` apart from `t = 0`, linearly
    interpolated between them."""
    names = layout.control.names
    missing = [name for name in names if name not in bands]
    if missing:
        raise NeuroAnimatorError(f"no flight band for the controls {', '.join(missing)}")
    low, high = (np.array([bands[name][i] for name in names]) for i in (0, 1))
    knots = int(np.ceil(steps * dt / knot_seconds - 1e-9)) + 1
    values = rng.uniform(low, high, (trials, knots, len(names)))
    position = np.arange(steps) * dt / knot_seconds
    k = np.minimum(np.floor(position).astype(int), knots - 2)
    w = (position - k)[None, :, None]
    return values[:, k] * (1 - w) + values[:, k + 1] * w


def flight_trials(model: AbstractModel, start: np.ndarray, trials: int, seconds: float, seed: int):
    """The in-flight protocol's initial states `(trials, S)` (all `start`) and per-simulator-
    step controls (`near_hover_controls`) and forces (zero) `(trials, steps, size)`."""
    rng = np.random.default_rng([seed, _STREAM, _FLIGHT])
    steps = round(seconds / model.dt)
    s0 = np.tile(np.asarray(start, np.float64), (trials, 1))
    u = near_hover_controls(model.layout, rng, trials, steps, model.dt)
    f = np.zeros((trials, steps, model.layout.force.size))
    return s0, u, f


def fig12_summary(result: dict) -> str:
    """`bench fig12`'s table on the terminal (`run_fig12`'s result): the first emulator's
    mean error, every other variant's, and the physics' floor."""
    rows = [(model, n, v) for model, by_n in result["models"].items() for n, v in by_n.items()]
    firsts = {next(iter(v["variants"])) for _, _, v in rows if v.get("variants")}
    labels = list(dict.fromkeys(label for _, _, v in rows for label in v.get("variants", {}) if label not in firsts))
    floors = result.get("floor", {})
    width = [max(10, len(label[:20]) + 2) for label in labels]

    def cell(x, w, spec=".4f"):
        return f"{x:>{w}{spec}}" if x is not None else f"{'-':>{w}}"

    lines = [f"{'model':<18}{'N':>5}{'mean |error|':>14}" + "".join(f"{label[:20]:>{w}}" for label, w in zip(labels, width))
             + f"{'floor':>10}"]
    for model, n, v in rows:
        others = [v.get("variants", {}).get(label, {}).get("mean_abs_error") for label in labels]
        lines.append(f"{model:<18}{n:>5}{v['mean_abs_error']:>14.4f}" + "".join(cell(x, w) for x, w in zip(others, width))
                     + cell(floors.get(model, {}).get("mean_abs_error"), 10, ".2g"))
    for model, n, v in rows:
        for family, measured in v.get("beyond", {}).items():
            parts = [f"{label} {r['mean_abs_error']:.4f}" for label, r in measured["variants"].items()]
            what = family if measured.get("beyond") == "starts" else f"under {family} controls"
            lines.append(f"{model} N^{n} {what}: " + ", ".join(parts) + f", floor {measured['floor']['mean_abs_error']:.2g}")
    flight = result.get("lander_flight")
    if flight:
        parts = [f"{label} {r['mean_abs_error']:.4f}" for label, r in flight["variants"].items()]
        lines.append(f"lander in flight ({flight['seconds']:g} s): " + ", ".join(parts)
                     + f", floor {flight['floor']['mean_abs_error']:.2g}")
    lines.append(f"plot: {result['plot']}" + (f", per group: {result['groups_plot']}" if "groups_plot" in result else ""))
    return "\n".join(lines)
