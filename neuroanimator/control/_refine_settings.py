"""How a task's emulator is refined by data aggregation (`control.refine`), how its plans are
calibrated on physical replays (`control.calibrate`), and how its starts side by side are chosen
on them (`control.choose_starts`)."""

from __future__ import annotations

import dataclasses

from .._checks import COUNT, NON_NEGATIVE, POSITIVE, SEED, Range, check_fields
from .._errors import NeuroAnimatorError

REFINE_STREAM = 31  # refinement goals and perturbations: `default_rng([seed, REFINE_STREAM])`
REFINE_WINDOWS_STREAM = 41  # those of refinement through rollouts (`control.refine_through_rollouts`)
CALIBRATE_STREAM = 37  # calibration goals: `default_rng([seed, CALIBRATE_STREAM])`
LIBRARY_STREAM = 43  # the calibration library's goals: `default_rng([seed, LIBRARY_STREAM])`
STARTS_STREAM = 47  # the goals the starts are chosen on (`StartsChoice`): `default_rng([seed, STARTS_STREAM])`


@dataclasses.dataclass(frozen=True)
class RefineSettings:
    """`rounds` of: `goals` random goals (plus the caller's own), a controller synthesised on
    the emulator for each, replayed on the physical model with `perturbed` copies whose
    control variables are moved by Gaussian noise of `perturbation` (in the squashed
    variables' units: 1 moves a mid-range control by about a quarter of its range); the
    transitions added, repeated so that they make up `share` of the training set; then
    `epochs` epochs of fine-tuning (Adam at `learning_rate`, annealed) on the union."""

    rounds: int = dataclasses.field(default=3, metadata=COUNT.field())
    goals: int = dataclasses.field(default=8, metadata=COUNT.field())
    perturbed: int = dataclasses.field(default=4, metadata=Range(0, integer=True).field())
    perturbation: float = dataclasses.field(default=0.3, metadata=NON_NEGATIVE.field())
    share: float = dataclasses.field(default=0.3, metadata=Range(0, 1, above=True, below=True).field())
    epochs: int = dataclasses.field(default=30, metadata=COUNT.field())
    learning_rate: float = dataclasses.field(default=1e-3, metadata=POSITIVE.field())
    seed: int = dataclasses.field(default=0, metadata=SEED.field())

    def __post_init__(self):
        check_fields(self)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class CalibrateSettings:
    """`goals` random goals (from their own seed stream, never the benchmark's), a controller
    synthesised on the emulator for each and replayed on the physical model; the emulator's
    error at each super step of the horizon, averaged over the replays, corrects that step of
    every plan after it (`control.calibrate`); 0 goals: none (a task whose errors the goals do not
    share, the truck's).

    `library` more goals (0: none; from a seed stream of their own), each planned on the
    calibrated emulator and corrected with up to `replays` physical replays: a plan for a new
    goal then starts from the controls of the library's plan nearest its goal (`Task.goal_distance`)
    that met its own, on the emulator corrected by that plan's last replay
    (`control.PlanLibrary`)."""

    goals: int = dataclasses.field(default=10, metadata=Range(0, integer=True).field())
    seed: int = dataclasses.field(default=0, metadata=SEED.field())
    library: int = dataclasses.field(default=0, metadata=Range(0, integer=True).field())
    replays: int = dataclasses.field(default=10, metadata=COUNT.field())

    def __post_init__(self):
        check_fields(self)
        if not (self.goals or self.library):
            raise NeuroAnimatorError("a calibration needs goals to average over or a library (both are 0)")

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class StartsChoice:
    """The task's starts side by side (`SynthesisSettings.starts`) chosen for its emulator on
    physical replays (`control.choose_starts`): `goals` random goals (from a seed stream of
    their own, never the benchmark's), each planned from every one of `candidates` starts and
    replayed open loop; the candidate whose replays have the lowest mean objective on physics
    is kept, the fewest starts where two tie."""

    candidates: tuple[int, ...] = (1, 6)
    goals: int = dataclasses.field(default=6, metadata=COUNT.field())
    seed: int = dataclasses.field(default=0, metadata=SEED.field())

    def __post_init__(self):
        check_fields(self)
        candidates = tuple(int(c) for c in self.candidates)
        if len(candidates) < 2 or any(c < 1 for c in candidates) or list(candidates) != sorted(set(candidates)):
            raise NeuroAnimatorError(f"choosing the starts needs two or more candidates, each at least 1, in "
                                     f"increasing order; got {self.candidates}")
        object.__setattr__(self, "candidates", candidates)

    def to_json(self) -> dict:
        return {**dataclasses.asdict(self), "candidates": list(self.candidates)}
