"""Training data sampled from a physical model as the paper says (sec. 3.4).

Many long runs from initial states where animations start, driven by smooth random controls
and forces within their ranges. At well separated times `t_k` (lags uniform in `[DT, 5 DT]`)
record the example `([s, f, u] at t_k, s at t_k + DT)`, with the control and force held
constant over `[t_k, t_k + DT)`, as they are during emulation. Runs restart often so that the
data covers the high-energy motion right after a release and not only the rest state that
damping brings every run to.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable, Generator, Sequence

import numpy as np
from tqdm.auto import tqdm

from .._checks import COUNT, SECONDS, SEED, Range, check, check_memory
from .._errors import NeuroAnimatorError
from ..physics import AbstractModel, check_input_families, check_run_band, smooth_random_inputs
from ._dataset import Dataset
from ._runs import Map, super_step_runs, worker_model

# Lags between examples of one run, in super timesteps (paper: uniform in [DT, 5 DT]).
LAG_RANGE = (1, 5)
# The windows' generator is `default_rng([seed, _WINDOW_STREAM])`; the one-step examples
# come from shards of runs, shard i drawing from child i of the seed tree of `seed`
# (`SeedSequence(seed).spawn`), and are shuffled by `default_rng(seed)`.
_WINDOW_STREAM = 78
# Runs per shard: fixed, so the data are the same however many workers simulate the shards.
# 64 dolphin runs simulate faster per run than 256 (measured: 38 against 55-68 ms a run).
SHARD_RUNS = 64

# `generate`'s numeric arguments, checked by it and used by `neuroanimator generate`'s options.
GENERATE_RANGES = {
    "n": COUNT,
    "examples": Range(0, integer=True),
    "seed": SEED,
    "run_seconds": SECONDS,
    "windows": Range(0, integer=True),
    "window_runs": Range(2, integer=True),
    "window_seconds": SECONDS,
    "shard_runs": COUNT,
}


@dataclasses.dataclass(frozen=True)
class Shard:
    """One shard of `generate`'s one-step examples: `runs` physical runs of `run_steps`
    simulator steps, drawn from child `index` of the seed tree of `seed`, examples recorded
    over super timesteps of `n` steps. `sampling` holds `generate`'s start and control
    settings. A shard's examples depend on these fields alone, wherever it is simulated."""

    index: int
    seed: int
    runs: int
    run_steps: int
    n: int
    sampling: dict

    def rng(self) -> np.random.Generator:
        """The shard's generator: child `index` of `SeedSequence(seed)`."""
        return np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(self.index,)))

    def __str__(self) -> str:
        return f"shard {self.index} (seed {self.seed}, child {self.index})"



@dataclasses.dataclass(frozen=True)
class ShardGroup:
    """Consecutive shards simulated by one task (fewer, longer tasks: a task's own cost is
    paid once per group). How shards are grouped never changes the examples."""

    shards: tuple[Shard, ...]

    def __str__(self) -> str:
        first, last = self.shards[0], self.shards[-1]
        return (str(first) if first is last else
                f"shards {first.index}-{last.index} (seed {first.seed}, children {first.index}-{last.index})")


@dataclasses.dataclass(frozen=True)
class ShardTask:
    """`sample_shard` for a model known by name, over a `ShardGroup`, picklable: a worker
    process rebuilds the model (after the user's plugins, as the command line does) once,
    checks its hash, and keeps it for the next group."""

    model: str
    model_hash: str

    def __call__(self, group: ShardGroup) -> list[dict[str, np.ndarray]]:
        model = worker_model(self.model, self.model_hash)
        return [sample_shard(model, shard) for shard in group.shards]


def sample_shard(model: AbstractModel, shard: Shard) -> dict[str, np.ndarray]:
    """The one-step examples of one shard (float32 `states`, `controls`, `forces`,
    `next_states`), or a one-line error naming the shard and its seed if the model's motion
    leaves the finite numbers."""
    rng, layout, n, sampling = shard.rng(), model.layout, shard.n, shard.sampling
    s0 = _starts(model, rng, shard.runs, sampling)
    times = _sample_times(rng, shard.runs, shard.run_steps, n)
    u = _hold_windows(typical_controls(model, rng, shard.runs, shard.run_steps, model.dt,
                                       **_control_options(sampling)), times, n)
    f = _hold_windows(smooth_random_inputs(rng, layout.force, shard.runs, shard.run_steps, model.dt), times, n)
    if sampling.get("inside") is None:
        trajectory = np.concatenate([s0[:, None], _finite(model, shard, model.simulate(s0, u, f))], axis=1)  # [t]: step t
    else:  # a run restarts where it leaves the band
        trajectory, segment, dead = _banded_runs(model, shard, rng, s0, u, f, sampling)
        at, later = np.maximum(times, 0), np.maximum(times, 0) + n
        same = np.take_along_axis(segment, at, axis=1) == np.take_along_axis(segment, later, axis=1)
        times = np.where((times >= 0) & same & ~np.take_along_axis(dead, later, axis=1), times, -1)
    r, k = np.nonzero(times >= 0)
    t = times[r, k]
    return {"states": trajectory[r, t].astype(np.float32), "controls": u[r, t].astype(np.float32),
            "forces": f[r, t].astype(np.float32), "next_states": trajectory[r, t + n].astype(np.float32)}


# A run that leaves its band restarts at the end of the chunk it left it in: chunks of at
# least this many seconds (and two super steps), one batched simulation each.
_RESTART_CHUNK_SECONDS = 0.5


def _starts(model: AbstractModel, rng: np.random.Generator, count: int, sampling: dict) -> np.ndarray:
    """`count` run starts of `generate`'s start settings."""
    ranges = {k: None if sampling[k] is None else tuple(sampling[k])  # None: the model's own starts
              for k in ("angle_range", "velocity_range")}
    s0 = model.sample_initial_states(rng, count, **ranges, starts=sampling["starts"])
    if sampling["rest_fraction"]:
        s0[rng.uniform(size=count) < sampling["rest_fraction"], model.layout.position_size:] = 0.0
    return s0


def _finite(model: AbstractModel, shard: Shard, states: np.ndarray) -> np.ndarray:
    if not np.isfinite(states).all():
        run = int(np.nonzero(~np.isfinite(states).all(axis=(1, 2)))[0][0])
        raise NeuroAnimatorError(f"{shard}: run {run} of {model.name} left the finite numbers; the model or its "
                                 "ranges need a look")
    return states


def _banded_runs(model: AbstractModel, shard: Shard, rng: np.random.Generator, s0: np.ndarray, u: np.ndarray,
                 f: np.ndarray, sampling: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The runs from `s0` under `u`, `f`, simulated in chunks (`_RESTART_CHUNK_SECONDS`); a run
    whose band variable left the band during a chunk starts afresh at the chunk's end, under
    its own later inputs. Returns the states `(runs, T + 1, S)`, each step's segment number
    (an example may not span two) and whether the step is at or after its segment's first
    step outside the band (a fallen body, whose examples are not recorded)."""
    name, low, high = sampling["inside"]
    column = model.layout.state.names.index(name)
    runs, total = u.shape[0], u.shape[1]
    chunk = max(2 * shard.n, round(_RESTART_CHUNK_SECONDS / model.dt))
    trajectory = np.empty((runs, total + 1, model.layout.state.size))
    trajectory[:, 0] = s0
    segment = np.zeros((runs, total + 1), np.int64)
    dead = np.zeros((runs, total + 1), bool)
    for c0 in range(0, total, chunk):
        c1 = min(total, c0 + chunk)
        trajectory[:, c0 + 1 : c1 + 1] = _finite(model, shard, model.simulate(trajectory[:, c0], u[:, c0:c1], f[:, c0:c1]))
        value = trajectory[:, c0 : c1 + 1, column]
        outside = (value < low) | (value > high)
        left = outside.any(axis=1)
        first = outside.argmax(axis=1)
        dead[:, c0 : c1 + 1] |= left[:, None] & (np.arange(c1 + 1 - c0)[None] >= first[:, None])
        if left.any() and c1 < total:
            trajectory[left, c1] = _starts(model, rng, int(left.sum()), sampling)
            segment[left, c1:] += 1
            dead[left, c1] = False
    return trajectory, segment, dead


def _control_options(sampling: dict) -> dict:
    """`typical_controls`' options from `generate`'s settings: the amplitude, and the families
    only where other than smooth (a model's own typical controls need not know of them)."""
    families = tuple(sampling["control_families"])
    return {"amplitude_range": tuple(sampling["control_amplitude"]),
            **({"families": families} if families != ("smooth",) else {})}


def typical_controls(model: AbstractModel, rng: np.random.Generator, batch: int, steps: int, dt: float, **kwargs) -> np.ndarray:
    """Controls where animations and data come from: the model's own typical inputs where it
    has them (the dolphin's swimming strokes, sampled every `dt`), else smooth random
    signals within the actuator limits (`smooth_random_inputs`, `kwargs` passed on)."""
    return model.typical_controls(rng, batch, steps, dt, **kwargs)


def _sample_times(rng: np.random.Generator, runs: int, run_steps: int, n: int) -> np.ndarray:
    """Example start times per run, lags uniform in [n, 5n] steps; -1 marks unused slots."""
    per_run = run_steps // (LAG_RANGE[0] * n) + 1
    lags = rng.integers(LAG_RANGE[0] * n, LAG_RANGE[1] * n + 1, size=(runs, per_run))
    lags[:, 0] = rng.integers(0, n, size=runs)  # the first example starts anywhere in [0, DT)
    times = np.cumsum(lags, axis=1)
    times[times + n > run_steps] = -1
    return times


def _hold_windows(inputs: np.ndarray, times: np.ndarray, n: int) -> np.ndarray:
    """Hold each run's input constant over `[t_k, t_k + n)` at its value at `t_k`."""
    runs, steps, _ = inputs.shape
    source = np.broadcast_to(np.arange(steps), (runs, steps)).copy()
    r, k = np.nonzero(times >= 0)
    t = times[r, k]
    window = t[:, None] + np.arange(n)[None, :]
    source[r[:, None], window] = t[:, None]
    return np.take_along_axis(inputs, source[..., None], axis=1)


def _check_generate_memory(model: AbstractModel, n: int, examples: int, run_seconds: float, chunk_runs: int,
                           windows: int, window_runs: int, window_seconds: float) -> None:
    """Refuse, before any simulation, a dataset (or a chunk of runs) larger than the memory
    this machine has."""
    layout = model.layout
    row = 2 * layout.state.size + layout.control.size + layout.force.size
    needed = 8 * 2 * examples * row  # the float64 examples, and their float32 copies with the splits
    if examples:  # one chunk of runs, simulated at every simulator step
        needed += 8 * 2 * min(chunk_runs, examples) * round(run_seconds / model.dt) * row
    if windows:
        per_run = max(0, round(window_seconds / (model.dt * n)) - windows + 1)
        needed += 4 * 2 * window_runs * per_run * (windows + 1) * row
        needed += 8 * 2 * window_runs * round(window_seconds / model.dt) * row
    check_memory(needed, f"a dataset of {examples} examples" + (f" and windows of {windows} steps" if windows else ""),
                 "ask for fewer examples or windows")


def generate(
    model: AbstractModel,
    n: int,
    examples: int,
    *,
    seed: int = 0,
    run_seconds: float = 5.0,
    fractions: tuple[float, float, float] = (0.8, 0.1, 0.1),
    shard_runs: int = SHARD_RUNS,
    angle_range: tuple[float, float] | None = None,
    velocity_range: tuple[float, float] | None = None,
    rest_fraction: float = 0.0,
    control_amplitude: tuple[float, float] = (1.0, 1.0),
    control_families: tuple[str, ...] | None = None,
    starts: str | None = None,
    inside: tuple[str, float, float] | None = None,
    windows: int = 0,
    window_runs: int = 500,
    window_seconds: float = 10.0,
    progress: bool = True,
    map: Map | None = None,
) -> Dataset:
    """Sample `examples` transitions over a super timestep of `n` simulator steps.

    Runs start from states with hinge angles in `angle_range` and velocities in
    `velocity_range`, or where neither is given from the model's own starts (its training
    ranges; near its pose where its root moves, `MujocoModel.sample_initial_states`), and
    restart every `run_seconds`.
    A `rest_fraction` of the runs start at rest instead (every velocity zero), where tasks
    such as parking start and end. Each run's random controls have an amplitude drawn from
    `control_amplitude`, and a family drawn from `control_families` (`physics.INPUT_FAMILIES`:
    smooth, bang-bang, periodic; default: the model's own `control_families`, else smooth; see
    `smooth_random_inputs`). `starts` names one of the model's own
    start distributions (`model.samplers`) to draw the runs' starts from instead. `inside`
    `(state variable, low, high)` (default: the model's `run_band`) restarts each run from a
    fresh start where that variable leaves the band (at the end of the 0.5 s chunk it left
    it in), under the run's own later controls: a fallen body's examples are not recorded, and
    no example spans a restart (the one-step examples; windows are cut from whole runs).

    With `windows` K > 0, also record windows of K consecutive super steps for multi-step
    training (`train.train_rollout`): `window_runs` runs of `window_seconds` from the same
    start distribution, their inputs held over each super step, cut into every window of K
    super steps (`window_*` arrays, `Dataset.windows`). They come from a seed stream of
    their own, so the one-step examples are the same with or without them. With
    `examples` 0, the one-step examples are the windows' first steps.

    The one-step runs are simulated in shards of `shard_runs` runs, each from a child seed
    of `seed`, here one after another, or by `map` (an ordered map such as
    `distributed.RayRunner.map`, given a picklable `ShardTask`). The examples are those of
    the fewest shards, in order, that hold `examples`: the same arrays wherever the shards
    run and however many at once. The window runs go through `map` too, `SHARD_RUNS` a task
    (`super_step_runs`).
    """
    check(GENERATE_RANGES, n=n, examples=examples, seed=seed, run_seconds=run_seconds, windows=windows,
          window_runs=window_runs, window_seconds=window_seconds, shard_runs=shard_runs)
    # Where neither range is given, the model's own starts (None passed on); the metadata
    # records its training ranges either way.
    own_starts = angle_range is None and velocity_range is None
    a_low, a_high = angle_range or model.initial_angle_range
    v_low, v_high = velocity_range or model.initial_velocity_range
    angle_range, velocity_range = (a_low, a_high), (v_low, v_high)
    if examples < 10 and not (examples == 0 and windows):
        raise NeuroAnimatorError(f"need at least 10 examples (or 0 with windows), got {examples}")
    _check_generate_memory(model, n, examples, run_seconds, shard_runs, windows, window_runs, window_seconds)
    rng = np.random.default_rng(seed)
    layout = model.layout
    run_steps = round(run_seconds / model.dt)
    if examples and run_steps < 2 * n:
        raise NeuroAnimatorError(f"runs of {run_seconds:g} s are too short for a super timestep of {n} steps")
    inside = check_run_band(layout.state.names, inside, "inside") if inside is not None else model.run_band
    families = check_input_families(control_families or model.control_families or ("smooth",), "control families")
    sampling = {"angle_range": None if own_starts else angle_range,
                "velocity_range": None if own_starts else velocity_range, "rest_fraction": rest_fraction,
                "control_amplitude": control_amplitude, "control_families": families, "starts": starts,
                "inside": inside}
    window_arrays: dict[str, np.ndarray] = {}
    window_meta: dict | None = None
    if windows:
        window_arrays, window_meta = _sample_run_windows(model, n, windows, window_runs, window_seconds, seed,
                                                         fractions, sampling, progress, map)
    shards = 0
    if examples:
        parts: dict[str, list[np.ndarray]] = {k: [] for k in ("states", "controls", "forces", "next_states")}
        collected, shards = _sample_shards(model, n, examples, seed, run_steps, shard_runs, sampling,
                                           _shard_map(model, map), parts, progress)
        order = rng.permutation(collected)[:examples]  # shuffle before training
        arrays = {k: np.concatenate(v)[order] for k, v in parts.items()}
        n_train = round(fractions[0] * examples)
        n_val = round(fractions[1] * examples)
    else:  # the windows' first steps, in the windows' splits (no test split)
        assert window_meta is not None
        first = {"states": window_arrays["window_states"][:, 0], "controls": window_arrays["window_controls"][:, 0],
                 "forces": window_arrays["window_forces"][:, 0], "next_states": window_arrays["window_states"][:, 1]}
        arrays = {k: np.ascontiguousarray(v) for k, v in first.items()}
        examples = len(arrays["states"])
        n_train, n_val = window_meta["splits"]["train"], window_meta["splits"]["validation"]
    return Dataset(
        arrays={**arrays, **window_arrays},
        metadata={
            "model": model.name,
            "model_hash": model.content_hash,
            "dt": model.dt,
            "n": n,
            "layout": layout.to_json(),
            "seed": seed,
            "examples": examples,
            "splits": {"train": n_train, "validation": n_val, "test": examples - n_train - n_val},
            "sampling": {
                "run_seconds": run_seconds,
                "lag_super_steps": list(LAG_RANGE),
                "initial_angle_range": list(angle_range),
                "initial_velocity_range": list(velocity_range),
                "rest_fraction": rest_fraction,
                "control_amplitude": list(control_amplitude),
                "control_families": list(families),
                "starts": starts,
                **({"inside": list(inside)} if inside is not None else {}),
                "shard_runs": shard_runs,
                "shards": shards,
                "seed_tree": "shard i draws from numpy SeedSequence(seed).spawn child i",
            },
            **({"windows": window_meta} if window_meta else {}),
        },
    )


def _shard_map(model: AbstractModel, map: Map | None) -> Callable[[Sequence[Shard]], Generator]:
    """`shards -> their examples, in order`: here, or through `map` with a `ShardTask` per
    group of consecutive shards (about 32 groups a batch, up to 16 shards each)."""
    if map is None:
        return lambda shards: (sample_shard(model, shard) for shard in shards)
    task = ShardTask(model.name, model.content_hash)

    def run(shards: Sequence[Shard]) -> Generator:
        size = min(16, max(1, len(shards) // 32))
        groups = [ShardGroup(tuple(shards[i:i + size])) for i in range(0, len(shards), size)]
        return (part for parts in map(task, groups) for part in parts)

    return run


def _sample_shards(model: AbstractModel, n: int, examples: int, seed: int, run_steps: int, shard_runs: int,
                   sampling: dict, runner: Callable[[Sequence[Shard]], Generator], parts: dict[str, list[np.ndarray]],
                   progress: bool) -> tuple[int, int]:
    """Simulate shards in order, a batch at a time (about as many as the examples still
    missing need), until they hold `examples`; their arrays go to `parts`. Returns the
    examples collected and the shards used."""
    per_shard = shard_runs * max(1.0, run_steps / (float(np.mean(LAG_RANGE)) * n))
    collected = used = 0
    with tqdm(total=examples, desc=f"sampling {model.label} N^{n}", unit="ex", disable=not progress) as bar:
        while collected < examples:
            count = math.ceil((examples - collected) / per_shard * 1.1)
            batch = [Shard(used + i, seed, shard_runs, run_steps, n, sampling) for i in range(count)]
            # closed on leaving: a runner's shards still under way are not needed
            before = collected
            with contextlib.closing(runner(batch)) as results:
                for part in results:
                    for key, values in parts.items():
                        values.append(part[key])
                    used += 1
                    collected += len(part["states"])
                    bar.update(min(len(part["states"]), examples - bar.n))
                    if collected >= examples:
                        break
            if collected == before:  # only a band can leave a batch without examples
                name, low, high = sampling["inside"]
                raise NeuroAnimatorError(f"no run of {len(batch)} shards stayed inside the band long enough for one "
                                         f"example ({name} in [{low:g}, {high:g}]): the runs leave it at once")
    return collected, used


def _cut_windows(trajectory: np.ndarray, inputs: list[np.ndarray], steps: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Every window of `steps` super steps of runs: states `(runs, T + 1, S)` ->
    `(runs * (T - steps + 1), steps + 1, S)`, per-super-step inputs `(runs, T, size)` ->
    `(windows, steps, size)`, a run's windows together and in order."""
    super_steps = trajectory.shape[1] - 1
    take = np.arange(super_steps - steps + 1)[:, None] + np.arange(steps + 1)[None, :]
    count = trajectory.shape[0] * take.shape[0]
    states = trajectory[:, take].reshape(count, steps + 1, trajectory.shape[-1])
    return states, [a[:, take[:, :-1]].reshape(count, steps, a.shape[-1]) for a in inputs]


def _sample_run_windows(model: AbstractModel, n: int, steps: int, runs: int, seconds: float, seed: int,
                        fractions, sampling: dict, progress: bool,
                        map: Map | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """`generate`'s windows: runs from the one-step data's start distribution, the last
    `fractions[1]` share of them (at least one) for validation."""
    super_steps = round(seconds / (model.dt * n))
    if super_steps < steps:
        raise NeuroAnimatorError(f"window runs of {seconds:g} s hold {super_steps} super steps of "
                                 f"{model.dt * n:g} s, fewer than the {steps} of a window")
    if runs < 2:
        raise NeuroAnimatorError(f"windows need at least 2 runs (training and validation), got {runs}")
    rng = np.random.default_rng([seed, _WINDOW_STREAM])
    layout = model.layout
    s0 = _starts(model, rng, runs, sampling)
    u = typical_controls(model, rng, runs, super_steps, model.dt * n, **_control_options(sampling))
    f = smooth_random_inputs(rng, layout.force, runs, super_steps, model.dt * n)
    trajectory = super_step_runs(model, s0, u, f, n, map=map, chunk=SHARD_RUNS, progress=progress,
                                 desc=f"sampling {model.label} windows")
    window_states, (window_controls, window_forces) = _cut_windows(trajectory, [u, f], steps)
    per_run = super_steps - steps + 1
    validation_runs = max(1, round(runs * fractions[1] / (fractions[0] + fractions[1])))
    train_windows = (runs - validation_runs) * per_run
    arrays = {"window_states": window_states.astype(np.float32), "window_controls": window_controls.astype(np.float32),
              "window_forces": window_forces.astype(np.float32)}
    meta = {"steps": steps, "runs": runs, "seconds": seconds, "count": int(window_states.shape[0]),
            "splits": {"train": int(train_windows), "validation": int(window_states.shape[0] - train_windows)}}
    return arrays, meta


def sample_windows(model: AbstractModel, n: int, runs: int, seconds: float, steps: int, *, seed: int = 0,
                   progress: bool = True, map: Map | None = None) -> dict[str, np.ndarray]:
    """Windows of physical trajectories for multi-step training (`train.train_rollout`):
    `runs` runs of `seconds` from where animations start (the model's release states where it
    has them), driven by its typical controls held over each super timestep of `n` steps,
    cut into every window of `steps` consecutive super steps. Returns `states`
    `(W, steps + 1, S)` (the first the window's start) and `controls` `(W, steps, U)`,
    float32, with `W = runs * (super steps per run - steps + 1)`, and the whole runs they
    were cut from: `run_states` `(runs, T + 1, S)` and `run_controls` `(runs, T, U)`.
    The runs are simulated in chunks of `SHARD_RUNS`, here or by `map` (as `generate`'s)."""
    rng = np.random.default_rng([seed, 77])  # a stream of its own: not the one-step data's
    super_steps = round(seconds / (model.dt * n))
    if super_steps < steps or steps < 1:
        raise ValueError(f"runs of {seconds} s hold fewer than {steps} super steps of {model.dt * n} s")
    s0 = model.sample_release_states(rng, runs)
    u = typical_controls(model, rng, runs, super_steps, model.dt * n)
    trajectory = super_step_runs(model, s0, u, None, n, map=map, chunk=SHARD_RUNS, progress=progress,
                                 desc=f"sampling {model.label} windows")
    window_states, (window_controls,) = _cut_windows(trajectory, [u], steps)
    return {"states": window_states.astype(np.float32), "controls": window_controls.astype(np.float32),
            "run_states": trajectory.astype(np.float32), "run_controls": u.astype(np.float32)}
