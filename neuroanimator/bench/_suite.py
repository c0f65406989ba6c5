"""The emulators the benchmarks use: what each is trained on and how, cached as checkpoints.

A checkpoint is keyed by everything that produced it (model and its MJCF hash, `n`, the
sampling and training settings, the seeds), so a rerun reuses it and any change retrains.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .. import _io
from .._errors import NeuroAnimatorError
from ..control import (
    TASK_FACTORIES,
    PlanLibrary,
    Planner,
    TaskProblem,
    calibrate,
    choose_starts,
    refine,
    refine_through_rollouts,
)
from ..data import Dataset, Map, generate
from ..emulator import AbstractEmulator, Emulator, load_checkpoint, save_checkpoint
from ..physics import check_input_families, load_model
from ..train import RolloutConfig, TrainConfig, train, train_multistep, training_record
from ._machine import machine_info

PENDULUMS = ("pendulum-passive", "pendulum-active")
RIGID_BODIES = ("lander", "truck")
MODELS = PENDULUMS + RIGID_BODIES
SUPER_STEPS = (25, 50, 100)
# The super timesteps the paper's Table 2 has for each model.
PAPER_SUPER_STEPS = {"pendulum-passive": (25, 50, 100), "pendulum-active": (25, 50, 100), "lander": (50,),
                     "truck": (50,), "dolphin": (50,)}

# Per model: examples and training settings of the benchmark emulators (docs/design.md,
# "Emulators and their training", says how these were chosen). One hidden sigmoid layer and
# one-step training as in the paper; Adam instead of gradient descent with momentum (it
# reached a lower Fig. 12 error at equal data, see there).
_DEFAULTS: dict[str, dict[str, Any]] = {
    "pendulum-passive": {"examples": 150_000, "hidden": 64},
    # The active pendulum (random torques) is the harder map: 96 units for every N.
    "pendulum-active": {"examples": 150_000, "hidden": 96},
    # Paper Table 1 sizes as the baseline: lander 50 hidden units, truck 40.
    "lander": {"examples": 60_000, "hidden": 50},
    # Noise injection keeps the truck's emulation stable: without it the N^50 truck runs away
    # within the 60 s of a Fig. 12 trial (docs/design.md, noise injection).
    "truck": {"examples": 60_000, "hidden": 40, "input_noise": 0.1},
    # The dolphin (`bench dolphin`): the monolithic N^50 over the full state with noise
    # injection, the one that kept its shape (the hierarchical one lost at equal training
    # time). 10 s runs of typical strokes.
    "dolphin": {"examples": 40_000, "hidden": 128, "input_noise": 0.03, "run_seconds": 10.0, "max_epochs": 400,
                "patience": 400},
}
# N^25 takes twice the steps of N^50 for the same motion, so its one-step error compounds
# twice as often: the passive N^25 gets 96 units, which it has the speed to spare for (Table 2).
# The passive N^50 too: with 64 units, trained on an AMD EPYC, it drifted 2.7x as far over 60 s as
# the N^25 (0.0438 against 0.0162), past the flatness target across super timesteps.
# The active N^50 and N^100 had the largest errors and missed the Fig. 12 target at 150k
# examples, so they get 300k; noise injection helps the active N^50 only (it did not help
# N^100 and made the passive N^25 worse). The figures are in docs/design.md.
_PER_SUPER_STEP: dict[str, dict[int, dict[str, Any]]] = {
    "pendulum-passive": {25: {"hidden": 96}, 50: {"hidden": 96}},
    "pendulum-active": {50: {"examples": 300_000, "input_noise": 0.03}, 100: {"examples": 300_000}},
}
_TRAINING = {"method": "adam", "activation": "sigmoid", "max_epochs": 300, "patience": 40}


@dataclasses.dataclass(frozen=True)
class EmulatorSpec:
    """How one benchmark emulator is made: data (`examples`, `data_seed`, `run_seconds`) and
    training (`config`)."""

    model: str
    n: int
    examples: int
    config: TrainConfig
    data_seed: int = 0
    run_seconds: float = 5.0
    angle_range: tuple[float, float] | None = None  # None: the model's training ranges
    velocity_range: tuple[float, float] | None = None
    rest_fraction: float = 0.0  # runs that start at rest (see `data.generate`)
    control_amplitude: tuple[float, float] = (1.0, 1.0)  # per-run control amplitudes (ditto)
    starts: str | None = None  # one of the model's named start distributions (ditto)
    control_families: tuple[str, ...] | None = None  # None: the model's own, else smooth (ditto)
    # Multi-step training after the one-step emulator (None: none): `RolloutConfig` fields and
    # the windows' `window_runs`, `window_seconds` (see `data.generate`) and `window_families`
    # (their controls' families, where they differ from the spec's).
    rollout: dict[str, Any] | None = None

    def to_json(self) -> dict:
        spec = {
            "model": self.model, "n": self.n, "examples": self.examples, "data_seed": self.data_seed,
            "run_seconds": self.run_seconds, "angle_range": self.angle_range, "velocity_range": self.velocity_range,
            "training": _training_json(self.config),
        }
        if self.rest_fraction:  # only when set, so that earlier cache keys stay valid
            spec["rest_fraction"] = self.rest_fraction
        if tuple(self.control_amplitude) != (1.0, 1.0):
            spec["control_amplitude"] = list(self.control_amplitude)
        if self.starts is not None:
            spec["starts"] = self.starts
        if self.control_families is not None:
            spec["control_families"] = list(self.control_families)
        if self.rollout is not None:
            spec["rollout"] = dict(sorted(self.rollout.items()))
        return spec

    def sampling(self) -> dict[str, Any]:
        """`data.generate`'s start and control settings of this spec."""
        return {"angle_range": self.angle_range, "velocity_range": self.velocity_range,
                "rest_fraction": self.rest_fraction, "control_amplitude": self.control_amplitude,
                "control_families": self.control_families, "starts": self.starts}

    def keyed(self) -> dict:
        """`to_json` as cache keys take it: an MJCF file by its resolved path, so that the
        same file named from another folder, relatively or absolutely, finds the same data and
        emulators (a registered model by its name, as before)."""
        return {**self.to_json(), "model": model_identity(self.model)}

    def cache_key(self, model_hash: str) -> str:
        return _key({**self.keyed(), "model_hash": model_hash})

    def data_key(self, model_hash: str) -> str:
        """The key of the training data alone: emulators that differ only in training
        share their dataset."""
        data = {k: v for k, v in self.keyed().items() if k != "training"}
        return _key({**data, "model_hash": model_hash})


def is_mjcf_file(model: str) -> bool:
    """Whether a benchmark's model is named by an MJCF file (else: a registered name)."""
    return model.lower().endswith(".xml")


def model_identity(model: str) -> str:
    """A model as cache keys name it: an MJCF file's resolved path, a registered name as it is."""
    return str(Path(model).resolve()) if is_mjcf_file(model) else model


def _key(payload: dict) -> str:
    """A cache file's key: the first 12 hex digits of the SHA-256 of `payload` as sorted JSON."""
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:12]


def _training_json(config: TrainConfig) -> dict:
    """The training settings of a spec; settings added later are left out at their defaults,
    so that the cache keys of emulators trained before them stay valid."""
    training = training_record(config)
    if training.get("loss") == "mse":
        del training["loss"]
    return training


def default_spec(model: str, n: int, *, seed: int = 0, **overrides) -> EmulatorSpec:
    """The benchmark emulator for `model` and `n`; `overrides` (examples, hidden, max_epochs,
    method, activation, ...) replace the defaults, `None` values are ignored."""
    # Values of every type (counts, rates, ranges, names): checked by TrainConfig and EmulatorSpec.
    settings: dict[str, Any] = {"examples": 100_000, "hidden": 64, **_TRAINING, **_DEFAULTS.get(model, {})}
    settings.update(_PER_SUPER_STEP.get(model, {}).get(int(n), {}))
    settings.update({k: v for k, v in overrides.items() if v is not None})
    examples = int(settings.pop("examples"))
    data: dict[str, Any] = {}  # the sampling settings, ranges as tuples (JSON gives lists)
    for k in ("run_seconds", "angle_range", "velocity_range", "rest_fraction", "control_amplitude", "control_families",
              "starts", "rollout"):
        if k in settings:
            v = settings.pop(k)
            data[k] = tuple(v) if isinstance(v, list) else v
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = set(settings) - fields
    if unknown:
        raise NeuroAnimatorError(f"unknown training settings: {', '.join(sorted(unknown))}")
    return EmulatorSpec(model, int(n), examples, TrainConfig(**settings, seed=seed), data_seed=seed, **data)


def cached_dataset(spec: EmulatorSpec, cache_dir: Path, model, *, retrain: bool = False,
                   progress: bool = True, map: Map | None = None) -> tuple[Dataset, float]:
    """The training data of `spec`, from the cache (`<model>-N<n>-data-<key>.npz`) or sampled
    now (its shards through `map`, as `data.generate` takes it) and cached; returns it and the
    seconds its sampling took (0 when cached)."""
    path = Path(cache_dir) / f"{cache_stem(model.name)}-N{spec.n}-data-{spec.data_key(model.cache_key)}.npz"
    return _cached_data(path, lambda: generate(
        model, spec.n, spec.examples, seed=spec.data_seed, run_seconds=spec.run_seconds, **spec.sampling(),
        progress=progress, map=map), retrain=retrain)


def _warn_unreadable(path: Path, error: Exception, remedy: str) -> None:
    """One line on stderr (on a line of its own beside progress bars): a cache entry could
    not be used and is made again."""
    reason = str(error).replace(str(path), "").strip(" :") if isinstance(error, NeuroAnimatorError) else repr(error)
    tqdm.write(f"neuroanimator: warning: cache entry {path} is unusable ({reason}); {remedy}", file=sys.stderr)


def _cached_data(path: Path, sample, *, retrain: bool) -> tuple[Dataset, float]:
    """The dataset at `path`, or `sample()`d now and saved there (also when the file is
    unreadable, or with `retrain`); returns it and the seconds sampling took (0 when cached)."""
    if path.exists() and not retrain:
        try:
            return Dataset.load(path), 0.0
        except (NeuroAnimatorError, KeyError, OSError, ValueError) as e:
            _warn_unreadable(path, e, "sampling it again")
    t = time.perf_counter()
    dataset = sample()
    seconds = time.perf_counter() - t
    dataset.save(path)
    return dataset, seconds


def _check_current(emulator: AbstractEmulator) -> None:
    """A one-line error where a cached emulator is one training no longer makes from its
    settings (`Emulator.rounding_prone`)."""
    if isinstance(emulator, Emulator) and emulator.rounding_prone():
        raise NeuroAnimatorError("it scales an input of little more than its float32 rounding to unit spread, "
                                 "which training no longer does")


def cache_stem(model_name: str) -> str:
    """A model's name as the cache's file names begin: a registered name as it is, an MJCF
    file's by its stem (the key after it holds the file's contents)."""
    return Path(model_name).stem if is_mjcf_file(model_name) else model_name


def _trained_on() -> dict:
    """Where and when an emulator is trained now (its record's `trained_on`)."""
    machine = machine_info()
    return {k: machine[k] for k in ("cpu", "cores", "date")}


def trained_emulator(spec: EmulatorSpec, cache_dir: str | Path, *, retrain: bool = False,
                     progress: bool = True, map: Map | None = None) -> tuple[AbstractEmulator, dict]:
    """The emulator for `spec`, from the cache or trained now (and then cached); data
    sampled now go through `map` (see `cached_dataset`).

    Returns the emulator and its record: `path`, `cached`, `data_seconds` (sampling),
    `train_seconds` (training wall time, compilation included), `validation_loss`, `epochs`.
    """
    model = load_model(spec.model)
    cache_dir = Path(cache_dir)
    path = cache_dir / f"{cache_stem(model.name)}-N{spec.n}-{spec.cache_key(model.cache_key)}.npz"
    cached = _cached_checkpoint(path, retrain, "training it again")
    if cached is not None:
        return cached
    cache_dir.mkdir(parents=True, exist_ok=True)
    if spec.rollout is not None:
        return _multistep_emulator(spec, model, cache_dir, path, retrain=retrain, progress=progress, map=map)
    dataset, data_seconds = cached_dataset(spec, cache_dir, model, retrain=retrain, progress=progress, map=map)
    scratch = path.with_name(path.stem + ".training.npz")
    scratch.unlink(missing_ok=True)
    t = time.perf_counter()
    emulator, meta = train(dataset, scratch, spec.config, progress=progress)
    train_seconds = time.perf_counter() - t
    record = {
        "trained_on": _trained_on(),
        "data_seconds": data_seconds,
        "train_seconds": train_seconds,
        "validation_loss": meta["validation_loss"],
        "epochs": meta["progress"]["epoch"],
        "spec": spec.to_json(),
    }
    save_checkpoint(path, emulator, {**meta, "benchmark": record})
    scratch.unlink(missing_ok=True)
    return emulator, {**record, "cached": False, "path": str(path)}


def _rollout_settings(settings: dict[str, Any], seed: int) -> tuple[RolloutConfig, dict[str, Any]]:
    """A spec's `rollout` dict as a `RolloutConfig` (seeded by the data seed) and its windows'
    settings: `window_runs`, `window_seconds` and, where the dict names them
    (`window_families`), the windows' own `control_families` in place of the spec's."""
    settings = dict(settings)
    windows: dict[str, Any] = {"window_runs": settings.pop("window_runs", 500),
                               "window_seconds": settings.pop("window_seconds", 10.0)}
    families = settings.pop("window_families", None)
    if families is not None:
        windows["control_families"] = tuple(check_input_families(families, "window_families"))
    try:
        return RolloutConfig(**{**settings, "seed": seed}), windows
    except TypeError as e:
        raise NeuroAnimatorError(f"unknown rollout settings: {e}") from None


def _cached_windows(spec: EmulatorSpec, model, cache_dir: Path, rollout: RolloutConfig, windows: dict[str, Any], *,
                    retrain: bool, progress: bool, map: Map | None) -> tuple[Dataset, float]:
    """Windows of `rollout.steps` super steps from `spec`'s starts and controls (`windows`:
    `_rollout_settings`' windows settings, whose `control_families` replace the spec's), from
    the cache (`<model>-N<n>-windows-<key>.npz`) or sampled now; and the seconds sampling took."""
    sampling = {**spec.sampling(), **windows}
    window_spec = {**{k: v for k, v in spec.keyed().items() if k not in ("training", "rollout", "examples")},
                   "windows": rollout.steps, **windows}
    key = _key({**window_spec, "model_hash": model.cache_key})
    data_path = cache_dir / f"{cache_stem(model.name)}-N{spec.n}-windows-{key}.npz"
    return _cached_data(data_path, lambda: generate(
        model, spec.n, 0, seed=spec.data_seed, **sampling, windows=rollout.steps, progress=progress, map=map),
        retrain=retrain)


def _through_rollouts(spec: EmulatorSpec, settings: dict[str, Any], model, cache_dir: Path, path: Path,
                      init: tuple[AbstractEmulator, dict], *, retrain: bool, progress: bool,
                      map: Map | None) -> tuple[AbstractEmulator, dict, dict]:
    """`init` (an emulator and its checkpoint metadata) trained on through rollouts (`settings`:
    `RolloutConfig` fields and the windows' `window_runs`, `window_seconds`, `window_families`)
    on windows from `spec`'s starts; returns the emulator, its checkpoint metadata and the
    stage's record (`data_seconds`, `rollout_seconds`, losses, `rollout_epochs`)."""
    rollout, window_settings = _rollout_settings(settings, spec.data_seed)
    windows, data_seconds = _cached_windows(spec, model, cache_dir, rollout, window_settings, retrain=retrain,
                                            progress=progress, map=map)
    scratch = path.with_name(path.stem + ".training.npz")
    scratch.unlink(missing_ok=True)
    t = time.perf_counter()
    regulariser = model.regulariser() if rollout.regularise else None
    emulator, meta = train_multistep(windows, scratch, spec.config, rollout, init=init, regulariser=regulariser,
                                     progress=progress)
    scratch.unlink(missing_ok=True)
    stage = {"data_seconds": data_seconds, "rollout_seconds": time.perf_counter() - t,
             "rollout_validation_loss": meta["rollout"]["validation_loss"],
             "rollout_initial_validation_loss": meta["rollout"]["initial_validation_loss"],
             "rollout_epochs": meta["rollout"]["epochs"]}
    return emulator, meta, stage


def _multistep_emulator(spec: EmulatorSpec, model, cache_dir: Path, path: Path, *, retrain: bool,
                        progress: bool, map: Map | None) -> tuple[AbstractEmulator, dict]:
    """`trained_emulator` for a spec with `rollout`: its one-step emulator (cached on its own)
    trained on through rollouts on windows sampled from the same starts (cached too)."""
    # The one-step emulator from the cache even under `retrain`: a run that retrains every
    # emulator has just trained it (its settings are in its key).
    base, base_record = trained_emulator(dataclasses.replace(spec, rollout=None), cache_dir, progress=progress, map=map)
    _, base_meta, _ = load_checkpoint(base_record["path"])
    emulator, meta, stage = _through_rollouts(spec, spec.rollout or {}, model, cache_dir, path, (base, base_meta),
                                              retrain=retrain, progress=progress, map=map)
    record = {
        "trained_on": _trained_on(),
        **stage,
        "data_seconds": base_record["data_seconds"] + stage["data_seconds"],
        "one_step_seconds": base_record["train_seconds"],
        "train_seconds": base_record["train_seconds"] + stage["rollout_seconds"],
        "validation_loss": base_record["validation_loss"],
        "epochs": base_record["epochs"],
        "spec": spec.to_json(),
    }
    save_checkpoint(path, emulator, {**{k: v for k, v in meta.items() if k != "rollout"}, "benchmark": record})
    return emulator, {**record, "cached": False, "path": str(path)}


def task_emulator(task, cache_dir: str | Path, *, seed: int = 0, overrides: dict | None = None,
                  retrain: bool = False, progress: bool = True, map: Map | None = None) -> tuple[AbstractEmulator, dict]:
    """The emulator a control task runs on: the benchmark emulator of its settings
    (`task.emulator.training`, then `overrides`), refined on the task by data aggregation
    where the task asks for it (`task.emulator.refine`), then trained on through rollouts
    where it asks for that (`task.emulator.rollout`), and refined again through rollouts where
    it asks for that (`task.emulator.refine_rollout`), each stage from the cache or made now.

    The record is `trained_emulator`'s, and for a refined emulator also `refinement` (its
    rounds), for a multi-step stage `rollout_seconds` and `rollout_epochs`, for refinement
    through rollouts `rollout_refinement` (its rounds); `train_seconds` covers every stage."""
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    spec = default_spec(task.model, task.n, seed=seed, **{**task.emulator.training, **given})
    emulator, record = trained_emulator(spec, cache_dir, retrain=retrain, progress=progress, map=map)
    model = load_model(spec.model)
    cache_dir = Path(cache_dir)
    settings = task.emulator.refine
    if settings is not None:
        emulator, record = _refined(task, spec, model, emulator, record, dataclasses.replace(settings, seed=seed),
                                    cache_dir, retrain=retrain, progress=progress, map=map)
    if task.emulator.rollout is None:
        return emulator, record
    key = _key({"task": task.name, "base": Path(record["path"]).name, "rollout": task.emulator.rollout})
    path = cache_dir / f"{cache_stem(model.name)}-N{spec.n}-{task.name}-multistep-{key}.npz"
    cached = _cached_checkpoint(path, retrain, "training it again")
    if cached is None:
        _, base_meta, _ = load_checkpoint(record["path"])
        tuned, meta, stage = _through_rollouts(spec, task.emulator.rollout, model, cache_dir, path,
                                               (emulator, base_meta), retrain=retrain, progress=progress, map=map)
        tuned_record = {**{k: v for k, v in record.items() if k not in ("cached", "path")}, **stage,
                        "trained_on": _trained_on(), "data_seconds": record["data_seconds"] + stage["data_seconds"],
                        "train_seconds": record["train_seconds"] + stage["rollout_seconds"]}
        save_checkpoint(path, tuned, {**{k: v for k, v in meta.items() if k != "rollout"}, "seed": seed,
                                      "base": record["path"], "benchmark": tuned_record})
        cached = tuned, {**tuned_record, "cached": False, "path": str(path)}
    if task.emulator.refine_rollout is None:
        return cached
    return _refined_through_rollouts(task, spec, model, *cached, dataclasses.replace(task.emulator.refine_rollout,
                                     seed=seed), cache_dir, retrain=retrain, progress=progress, map=map)


def task_emulators(task, cache_dir: str | Path, *, seed: int = 0, members: range | None = None,
                   **kwargs) -> list[tuple[AbstractEmulator, dict]]:
    """The task's emulators (`task.emulator.members` of them, or those of `members`, indices
    into them): `task_emulator` with `seed` for the first, and with each of the seeds after it
    for the others (`kwargs` go to it)."""
    chosen = range(task.emulator.members) if members is None else members
    return [task_emulator(task, cache_dir, seed=seed + k, **kwargs) for k in chosen]


def _objective_terms(task, model) -> list[list]:
    """The names and weights of the task's objective terms, for the cache keys of what is
    made from its plans (they depend on the terms as well)."""
    terms = task.objective(model, jnp.asarray(task.default_goal, jnp.float32))
    return [list(terms.names), list(terms.weights)]


def task_calibration(task, model, emulator: Planner, paths: Sequence[str], cache_dir: str | Path, *,
                     seed: int = 0, retrain: bool = False, progress: bool = True) -> tuple[Any, dict] | tuple[None, None]:
    """The calibration of `task`'s plans on `emulator`, the emulator it plans on, made of the
    checkpoints `paths` (`control.calibrate` with `task.emulator.calibrate`, its goals from
    `seed`'s stream), from the cache (`<model>-N<n>-<task>-calibration-<key>.npz`) or made
    now; and its record. (None, None) where the task is not calibrated."""
    if task.emulator.calibrate is None:
        return None, None
    settings = dataclasses.replace(task.emulator.calibrate, seed=seed)
    # The offsets come from plans, so they depend on the objective's terms as well.
    key = _key({"task": task.name, "emulators": [Path(p).name for p in paths], "method": task.synthesis.method,
                "calibrate": settings.to_json(), "objective": _objective_terms(task, model)})
    path = Path(cache_dir) / f"{cache_stem(model.name)}-N{task.n}-{task.name}-calibration-{key}.npz"
    if path.exists() and not retrain:
        try:
            arrays, meta = _io.load(path, "calibration")
            library = PlanLibrary.from_arrays(arrays)
            return (arrays["offsets"] if library is None else library), {**meta["calibration"], "cached": True,
                                                                          "path": str(path)}
        except (NeuroAnimatorError, KeyError) as e:
            _warn_unreadable(path, e, "calibrating again")
    offsets, record = calibrate(TaskProblem(task, model, emulator, task.default_goal), settings, progress=progress)
    record = {**record, "trained_on": _trained_on()}
    _io.save(path, "calibration", offsets.arrays() if isinstance(offsets, PlanLibrary) else {"offsets": offsets},
             {"model": model.name, "model_hash": model.content_hash, "task": task.name, "emulators": list(paths),
              "seed": settings.seed, "calibration": record})
    return offsets, {**record, "cached": False, "path": str(path)}


def task_starts(task, model, emulator: Planner, paths: Sequence[str], cache_dir: str | Path, *, seed: int = 0,
                retrain: bool = False, progress: bool = True) -> tuple[int, dict | None]:
    """How many starts side by side `task` plans from on `emulator`, made of the checkpoints
    `paths`: chosen on physical replays (`control.choose_starts` with
    `task.emulator.choose_starts`, its goals from `seed`'s stream), from the cache
    (`<model>-N<n>-<task>-starts-<key>.npz`) or measured now, with its record; the task's own
    `SynthesisSettings.starts` and None where the task does not choose."""
    if task.emulator.choose_starts is None:
        return task.synthesis.starts, None
    settings = dataclasses.replace(task.emulator.choose_starts, seed=seed)
    synthesis = {k: v for k, v in dataclasses.asdict(task.synthesis).items() if k != "starts"}
    key = _key({"task": task.name, "emulators": [Path(p).name for p in paths], "synthesis": synthesis,
                "horizon": [task.steps, task.knots], "choose": settings.to_json(),
                "objective": _objective_terms(task, model)})
    path = Path(cache_dir) / f"{cache_stem(model.name)}-N{task.n}-{task.name}-starts-{key}.npz"
    if path.exists() and not retrain:
        try:
            _, meta = _io.load(path, "starts choice")
            return int(meta["choice"]["starts"]), {**meta["choice"], "cached": True, "path": str(path)}
        except (NeuroAnimatorError, KeyError) as e:
            _warn_unreadable(path, e, "choosing again")
    starts, record = choose_starts(TaskProblem(task, model, emulator, task.default_goal), settings, progress=progress)
    record = {**record, "trained_on": _trained_on()}
    objective = np.array([[np.inf if v is None else v for v in row] for row in record["objective"]], np.float64)
    _io.save(path, "starts choice", {"objective": objective},
             {"model": model.name, "model_hash": model.content_hash, "task": task.name, "emulators": list(paths),
              "seed": settings.seed, "choice": record})
    return starts, {**record, "cached": False, "path": str(path)}


def _cached_checkpoint(path: Path, retrain: bool, remedy: str) -> tuple[AbstractEmulator, dict] | None:
    """A cached stage's emulator and record, or None where it must be made (absent,
    unreadable, `retrain`)."""
    if not path.exists() or retrain:
        return None
    try:
        emulator, meta, _ = load_checkpoint(path)
        _check_current(emulator)
        return emulator, {**meta["benchmark"], "cached": True, "path": str(path)}
    except (NeuroAnimatorError, KeyError) as e:  # unreadable, from an older layout or normalisation
        _warn_unreadable(path, e, remedy)
        return None


def _refined_through_rollouts(task, spec: EmulatorSpec, model, emulator: AbstractEmulator, record: dict, settings,
                              cache_dir: Path, *, retrain: bool, progress: bool,
                              map: Map | None) -> tuple[AbstractEmulator, dict]:
    """`task_emulator`'s last stage (`control.refine_through_rollouts`) on the windows of the
    rollout stage, cached by the task, the file it starts from and the settings."""
    key = _key({"task": task.name, "base": Path(record["path"]).name, "refine": settings.to_json(), "keep": "last",
                **_planned_with(task)})
    path = cache_dir / f"{cache_stem(model.name)}-N{spec.n}-{task.name}-refined-rollouts-{key}.npz"
    cached = _cached_checkpoint(path, retrain, "refining it again")
    if cached is not None:
        return cached
    rollout, window_settings = _rollout_settings(task.emulator.rollout, spec.data_seed)
    windows, _ = _cached_windows(spec, model, cache_dir, rollout, window_settings, retrain=False, progress=progress,
                                 map=map)
    refined, refinement = refine_through_rollouts(task, model, emulator, windows.windows("train", rollout.steps),
                                                  windows.windows("validation", rollout.steps), settings, rollout,
                                                  progress=progress)
    refined_record = {**{k: v for k, v in record.items() if k not in ("cached", "path")},
                      "trained_on": _trained_on(), "rollout_refinement": refinement,
                      "train_seconds": record["train_seconds"] + refinement["seconds"]}
    save_checkpoint(path, refined, {"model": model.name, "model_hash": model.content_hash, "seed": settings.seed,
                                    "base": record["path"], "benchmark": refined_record})
    return refined, {**refined_record, "cached": False, "path": str(path)}


def _planned_with(task) -> dict:
    """What the refinement stages' plans depend on beyond the task's name, for their cache
    keys: its starts side by side where more than one (the keys of tasks with one start stay
    as they were), and for a task built per model (`TASK_FACTORIES`: `travel`, `reach`), whose
    horizon and goal are options (`--seconds`, `--joints`), its super steps, knots and goal."""
    found: dict[str, Any] = {"starts": task.synthesis.starts} if task.synthesis.starts > 1 else {}
    if task.name in TASK_FACTORIES:
        found["plans"] = {"steps": task.steps, "knots": task.knots, "goal": list(task.goal_names)}
    return found


def _refined(task, spec: EmulatorSpec, model, emulator: AbstractEmulator, record: dict, settings, cache_dir: Path, *,
             retrain: bool, progress: bool, map: Map | None) -> tuple[AbstractEmulator, dict]:
    """`task_emulator`'s refinement stage (`control.refine`), cached by the task, the file it
    starts from and the settings."""
    key = _key({"task": task.name, "base": Path(record["path"]).name, "refine": settings.to_json(),
                **_planned_with(task)})
    path = cache_dir / f"{cache_stem(model.name)}-N{spec.n}-{task.name}-refined-{key}.npz"
    cached = _cached_checkpoint(path, retrain, "refining it again")
    if cached is not None:
        return cached
    dataset, _ = cached_dataset(spec, cache_dir, model, progress=progress, map=map)
    refined, refinement = refine(task, model, emulator, dataset, settings, config=spec.config, progress=progress)
    refined_record = {**{k: v for k, v in record.items() if k not in ("cached", "path")},
                      "trained_on": _trained_on(),
                      "one_step_seconds": record["train_seconds"], "refinement": refinement,
                      "train_seconds": record["train_seconds"] + refinement["seconds"],
                      "validation_loss": refinement["rounds"][-1]["validation_loss"]}
    save_checkpoint(path, refined, {"model": model.name, "model_hash": model.content_hash, "seed": settings.seed,
                                    "base": record["path"], "benchmark": refined_record})
    return refined, {**refined_record, "cached": False, "path": str(path)}
