"""What every `bench` command shares: the options (which emulators, where results and the
cache go), the emulator variants timed and measured, and writing a result."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TypeVar

from .._errors import NeuroAnimatorError
from .._io import atomic_write_bytes
from ..control.tasks.truck_park import TRUCK_ROLLOUT
from ..data import Dataset, Map
from ..emulator import AbstractEmulator
from ..physics import INPUT_FAMILIES, AbstractModel, load_model, model_names
from ._report import write_report
from ._suite import MODELS, PAPER_SUPER_STEPS, SUPER_STEPS, cached_dataset, default_spec, trained_emulator

_E = TypeVar("_E", bound=AbstractEmulator)

# The multi-step variant of each benchmark emulator (`bench fig12`, `bench train`): its one-step
# emulator trained on through 4-step rollouts (`train.train_multistep`) on windows from the
# same starts; `rollout` settings of `default_spec`.
# Adam at 3e-3: every variant's Fig. 12 error was lower than at 3e-4 (docs/design.md, "The rollout
# stage's rate").
MULTISTEP = {"steps": 4, "max_epochs": 20, "learning_rate": 3e-3, "window_runs": 400, "window_seconds": 10.0}
# What a model's multi-step variant changes from `MULTISTEP`: the truck's is the one its parking
# task's emulator ends with (errors per state group; with it the 20 s drift of the benchmark's
# emulator from rest fell from 1.12 to 0.74 m, docs/design.md "Errors counted in metres and radians").
# The active pendulum's windows run under all three control families, three times as many
# for three times the epochs: its worst error over six control families fell from 0.063-0.096
# to 0.039-0.046, its error on the smooth trials rose from 0.019-0.036 to 0.024-0.037
# (docs/design.md, "Beyond the data's controls"; on the truck the same windows did worse).
MULTISTEP_PER_MODEL: dict[str, dict] = {
    "truck": TRUCK_ROLLOUT,
    "pendulum-active": {"window_families": INPUT_FAMILIES, "window_runs": 1200, "max_epochs": 60},
}


@dataclasses.dataclass
class BenchOptions:
    """What every `bench` command shares: which emulators, where results and the cache go."""

    models: tuple[str, ...] = MODELS
    super_steps: tuple[int, ...] | None = None  # default: the paper's for each model
    out: Path = Path("benchmarks")
    report: Path | None = Path("BENCHMARKS.md")
    cache: Path | None = None  # default: <out>/cache
    retrain: bool = False
    seed: int = 0
    overrides: dict = dataclasses.field(default_factory=dict)  # examples, hidden, max_epochs, ...
    command: str = "neuroanimator bench"
    progress: bool = True
    multistep: dict | None = dataclasses.field(default_factory=lambda: dict(MULTISTEP))  # None: no such variant
    # Where independent physical runs go (trials, validation runs, populations, the data of
    # emulators trained now): an ordered map such as `distributed.RayRunner.map`; None: here.
    map: Map | None = None

    def multistep_settings(self, model_name: str) -> dict | None:
        """The `rollout` settings of `model_name`'s multi-step variant (None: no such variant)."""
        if self.multistep is None:
            return None
        return {**self.multistep, **MULTISTEP_PER_MODEL.get(model_name, {})}

    def __post_init__(self):
        self.out = Path(self.out)
        self.cache = Path(self.cache) if self.cache else self.out / "cache"
        known = set(model_names())
        for m in self.models:
            if m not in known:
                raise NeuroAnimatorError(f"unknown model {m!r} for bench: use one of {', '.join(sorted(known))}")
        for n in self.super_steps or ():
            if n < 1:
                raise NeuroAnimatorError(f"super timesteps must be positive, got {n}")

    def steps_for(self, model: str) -> tuple[int, ...]:
        return tuple(self.super_steps or PAPER_SUPER_STEPS.get(model, SUPER_STEPS))

    def tasks(self):
        return [(m, n) for m in self.models for n in self.steps_for(m)]

    def emulator(self, model: str, n: int, *, retrain: bool | None = None, **settings):
        spec = default_spec(model, n, seed=self.seed, **{**self.overrides, **settings})
        assert self.cache is not None  # __post_init__ sets it
        return trained_emulator(spec, self.cache, retrain=self.retrain if retrain is None else retrain,
                                progress=self.progress, map=self.map)

    def emulator_dataset(self, model: str, n: int) -> Dataset:
        """The training data of the benchmark emulator for `model` and `n` (from the cache,
        or sampled now and cached)."""
        spec = default_spec(model, n, seed=self.seed, **self.overrides)
        assert self.cache is not None  # __post_init__ sets it
        return cached_dataset(spec, self.cache, load_model(model), progress=self.progress, map=self.map)[0]


def write_result(options: BenchOptions, name: str, result: dict) -> Path:
    """Write `<out>/<name>.json` atomically and rebuild the report."""
    path = options.out / f"{name}.json"
    atomic_write_bytes(path, json.dumps(result, indent=1).encode())
    if options.report is not None:
        write_report(options.out, options.report)
    return path


def variants(model: AbstractModel, emulator: _E) -> dict[str, _E]:
    """The emulator, and where the model has regularisation steps (a deformable model, paper
    sec. 5.3; Table 2 has both for the dolphin) the same with them."""
    regulariser = model.regulariser()
    if regulariser is None:
        return {"": emulator}
    return {"": emulator, "regularisation": emulator.with_regulariser(regulariser)}


def earlier_result(options: BenchOptions, name: str) -> dict:
    """The result an earlier run wrote to `<out>/<name>.json` ({} if none), for a run over
    some models or tasks that keeps the others'."""
    path = options.out / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else {}


def with_origin(row: dict, earlier: dict) -> dict:
    """A row kept from an earlier result, with the command and machine that produced it
    (the earlier result's, unless the row names its own command)."""
    if "command" not in row:
        row = {"command": earlier.get("command"), **row}
    if "machine" not in row and row["command"] == earlier.get("command"):
        row = {"machine": earlier.get("machine"), **row}
    return row


