"""A control task (paper sec. 6): a physical model, a start, a goal given as a parameter, an
objective built from the goal, and the goal errors measured on the physical model's replay;
with the settings synthesis and the task's emulator use. Tasks live in a registry, by name:
`register_task`, `get_task`, `task_names` and the read-only `TASKS` (the shipped tasks are
registered by `neuroanimator.control.tasks`).

A task written for any model of a kind (`travel`, `reach`: any MJCF with actuators) is a
`TaskFactory` instead, in a registry of its own (`register_task_factory`, `TASK_FACTORIES`):
it builds the `Task` for a given model (`task_for(name, model, ...)`), whose goal, horizon and
objective then follow that model's joints, actuators and root."""

from __future__ import annotations

import dataclasses
import re
import types
from collections.abc import Callable, Mapping
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._checks import Range, check_fields
from .._errors import NeuroAnimatorError
from ..physics import AbstractModel, Group
from ..render import Marker
from ._objective import Objective
from ._refine_settings import CalibrateSettings, RefineSettings, StartsChoice
from ._synthesis import SynthesisSettings


@dataclasses.dataclass(frozen=True)
class EmulatorSettings:
    """The emulator a task runs on. `training`: its settings beyond the benchmark defaults
    (keyword arguments of `bench.default_spec`: examples, hidden, starts, loss, ...);
    `regularise`: run it with the model's regularisation steps (deformable models, sec. 5.3);
    `refine`: refine it by data aggregation on the task (`control.refine`; None: not);
    `rollout`: then train it on through rollouts, the last stage (`RolloutConfig` fields and
    the windows' `window_runs`, `window_seconds`, as `bench.default_spec` takes them; None: not);
    `refine_rollout`: after that, refine it by data aggregation through rollouts on the
    replays' windows (`control.refine_through_rollouts`; None: not; needs `rollout`);
    `members`: how many emulators the task has, this one and `members - 1` more made the same
    way from the seeds after its own (data and weights); correction turns to the next when one's
    corrected controller misses the goal (`solve(members=)`); `ensemble`: plan on the mean of
    the `members` emulators (`emulator.Ensemble`), correction turning to each of them in turn
    where the mean's corrected controller misses; `each`: plan on every one of the `members`
    kept apart instead (`emulator.Members`: the mean of their objectives, each on its own
    emulated animation, the goal met on every one), correction correcting each by the same
    replays and then turning to each of them in turn; `calibrate`: correct each super step of the
    plans by the planning emulator's mean error there along replays of plans for goals of its
    own (`control.calibrate`; None: not); `choose_starts`: the number of starts side by side to
    plan from, chosen per emulator on physical replays of plans for goals of its own
    (`control.choose_starts`; None: `SynthesisSettings.starts`)."""

    training: dict[str, Any] = dataclasses.field(default_factory=dict)
    regularise: bool = False
    refine: RefineSettings | None = None
    rollout: dict[str, Any] | None = None
    refine_rollout: RefineSettings | None = None
    members: int = dataclasses.field(default=1, metadata=Range(1, 100, integer=True).field())
    ensemble: bool = False
    calibrate: CalibrateSettings | None = None
    each: bool = False
    choose_starts: StartsChoice | None = None

    def __post_init__(self):
        check_fields(self)
        if self.refine_rollout is not None and self.rollout is None:
            raise ValueError("refine_rollout refines an emulator trained through rollouts: give rollout too")
        if self.each and self.ensemble:
            raise ValueError("each plans on the members kept apart: not with ensemble (their mean)")


@dataclasses.dataclass(frozen=True)
class Task:
    """A control task. `goal_low`/`goal_high` bound the goals accepted; `goal_sampler` draws
    the random goals of the benchmark; `errors` measures a physical animation (states at the
    super steps, and at every simulator step) against the goal; `met` says whether those
    errors are within the task's tolerances. The horizon is `seconds` of super steps of `n`
    simulator steps of `dt`, the controller `knots` variables per actuator; `synthesis` and
    `emulator` hold how the task is optimised and on which emulator."""

    name: str
    model: str
    description: str
    goal_names: tuple[str, ...]
    default_goal: tuple[float, ...]
    goal_low: tuple[float, ...]
    goal_high: tuple[float, ...]
    goal_sampler: Callable[[np.random.Generator], np.ndarray]
    initial_state: Callable[[AbstractModel], np.ndarray]
    # (model, goal) -> Objective; written with jnp so that the goal may be traced: synthesis
    # compiles once per task and emulator, the goal an argument.
    objective: Callable[[AbstractModel, jnp.ndarray], Objective]
    # (model, goal, states, fine, planned) -> errors; `planned` is the emulated animation the
    # controller was synthesised on (None on the emulator itself).
    errors: Callable[..., dict[str, float]]
    tolerances: dict[str, float]
    knots: int = 20
    seconds: float = 20.0
    n: int = 50
    dt: float = 0.01  # the model's simulator step (checked against it)
    paper_iterations: int = 15
    # Per actuator, the fraction of its range (about the middle) the controller may use:
    # the task's actuator limits, inside the model's (and the emulator's training range).
    control_fraction: tuple[float, ...] | None = None
    # (model, emulator) -> (goal, emulated states) -> errors: how synthesis judges an emulated
    # animation, where the emulator's world differs from the model's in a way the errors
    # measure (the lander's emulated ground); None: `errors` on the super steps.
    emulated_errors: Callable | None = None
    # A goal of the hard kind (the truck parking behind its start), solved by `bench control`
    # beside the example goal; None: none.
    hard_goal: tuple[float, ...] | None = None
    # (model, goal) -> the markers that show the goal in videos, glTF files and the viewer
    # (`render.Marker`: a spot on the ground, a heading arrow, a ghost pose); None: none.
    goal_markers: Callable[[AbstractModel, np.ndarray], tuple[Marker, ...]] | None = None
    # Whether videos add a top-down view (physical and emulated together, with the goal)
    # beside the follow camera: for tasks whose goal is a place on the ground.
    top_down: bool = False
    # (goal) -> None: a one-line error for a goal inside the bounds that the model cannot
    # pursue (a heading across the only axis a root slides along); None: every goal in the
    # bounds is one.
    goal_check: Callable[[np.ndarray], None] | None = None
    # (goals (L, G), goal (G,)) -> (L,): how far apart goals are, for the calibration library's
    # nearest plan (`control.PlanLibrary`); None: the Euclidean distance with each goal value in
    # units of its accepted range.
    goal_distance: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
    synthesis: SynthesisSettings = dataclasses.field(default_factory=SynthesisSettings)
    emulator: EmulatorSettings = dataclasses.field(default_factory=EmulatorSettings)

    def __post_init__(self):
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", self.name):
            raise NeuroAnimatorError(f"task name {self.name!r}: use letters, digits, '.', '_' and '-'")
        sizes = {len(self.goal_names), len(self.default_goal), len(self.goal_low), len(self.goal_high)}
        if len(sizes) != 1:
            raise NeuroAnimatorError(f"{self.name}: goal_names, default_goal, goal_low and goal_high must have "
                                     "one value per goal")
        if self.hard_goal is not None:
            self.check_goal(self.hard_goal)

    def markers(self, model: AbstractModel, goal) -> tuple[Marker, ...]:
        """The markers that show `goal` (none where the task draws none)."""
        if self.goal_markers is None:
            return ()
        return tuple(self.goal_markers(model, np.asarray(goal, np.float64)))

    def emulated_check(self, model, emulator) -> Callable[[np.ndarray, np.ndarray], dict[str, float]]:
        """`(goal, states) -> errors` for animations on `emulator`."""
        if self.emulated_errors is not None:
            return self.emulated_errors(model, emulator)
        return lambda goal, states: self.errors(model, goal, states, states)

    def control_group(self, model: AbstractModel) -> Group:
        group = model.layout.control
        if self.control_fraction is None:
            return group
        low, high = np.asarray(group.low), np.asarray(group.high)
        middle, half = 0.5 * (low + high), 0.5 * (high - low) * np.asarray(self.control_fraction)
        return dataclasses.replace(group, low=tuple((middle - half).tolist()), high=tuple((middle + half).tolist()))

    @property
    def steps(self) -> int:
        return round(self.seconds / self.dt / self.n)

    def check_goal(self, goal) -> np.ndarray:
        """The goal as an array, or a one-line error: wrong size, not finite, out of range."""
        try:
            goal = np.asarray(goal, np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise NeuroAnimatorError(f"{self.name}: the goal must be numbers ({', '.join(self.goal_names)})") from None
        if goal.size != len(self.goal_names):
            raise NeuroAnimatorError(f"{self.name}: the goal has {len(self.goal_names)} values "
                                     f"({', '.join(self.goal_names)}), got {goal.size}")
        if not np.all(np.isfinite(goal)):
            raise NeuroAnimatorError(f"{self.name}: the goal must be finite, got {goal.tolist()}")
        for name, value, low, high in zip(self.goal_names, goal, self.goal_low, self.goal_high):
            if not low <= value <= high:
                raise NeuroAnimatorError(f"{self.name}: goal {name} = {value:g} is outside the reachable "
                                         f"range [{low:g}, {high:g}]")
        if self.goal_check is not None:
            self.goal_check(goal)
        return goal

    def goal_distances(self, goals, goal) -> np.ndarray:
        """`(L,)`: how far each of `goals` `(L, G)` is from `goal` (`goal_distance`)."""
        goals, goal = np.asarray(goals, np.float64), np.asarray(goal, np.float64)
        if self.goal_distance is not None:
            return np.asarray(self.goal_distance(goals, goal), np.float64)
        span = np.asarray(self.goal_high, np.float64) - np.asarray(self.goal_low, np.float64)
        return np.sqrt(np.sum(((goals - goal) / np.where(span > 0, span, 1.0)) ** 2, axis=-1))

    def met(self, errors: dict[str, float], margin: float = 1.0) -> bool:
        """Whether the errors are within the tolerances (scaled by `margin`)."""
        return all(errors[k] <= margin * v for k, v in self.tolerances.items())


_REGISTRY: dict[str, Task] = {}
# The registered tasks by name, in registration order: a read-only view that follows
# `register_task`.
TASKS: Mapping[str, Task] = types.MappingProxyType(_REGISTRY)
_FACTORIES: dict[str, TaskFactory] = {}
# The registered task factories (`TaskFactory`) by name: a read-only view that follows
# `register_task_factory`. A name is a task's or a factory's, never both.
TASK_FACTORIES: Mapping[str, TaskFactory] = types.MappingProxyType(_FACTORIES)


def register_task(task: Task, *, replace: bool = False) -> Task:
    """Add `task` to the registry under its name, where `get_task`, `neuroanimator control` and
    `neuroanimator bench control --tasks` find it; a name already taken is refused unless
    `replace`. Returns the task."""
    if not isinstance(task, Task):
        raise NeuroAnimatorError(f"register_task takes a Task, got {type(task).__name__}")
    if task.name in _FACTORIES:
        raise NeuroAnimatorError(f"{task.name!r} names a task for any model (a TaskFactory); give the task "
                                 "another name")
    if task.name in _REGISTRY and not replace:
        raise NeuroAnimatorError(f"a task named {task.name!r} is already registered "
                                 "(register_task(task, replace=True) replaces it)")
    _REGISTRY[task.name] = task
    return task


def get_task(name: str) -> Task:
    """The registered task `name`, or a one-line error naming the known tasks (and, for the
    name of a `TaskFactory`, saying that it is built for a model)."""
    if name in _FACTORIES:
        raise NeuroAnimatorError(f"{name} is a task for any model: build it for one with "
                                 f"task_for({name!r}, model) (on the command line: --model NAME_OR_FILE.xml)")
    if name not in _REGISTRY:
        factories = f", or one for any model: {', '.join(_FACTORIES)} (with --model)" if _FACTORIES else ""
        raise NeuroAnimatorError(f"unknown task {name!r}: use one of {', '.join(_REGISTRY)}{factories}")
    return _REGISTRY[name]


def task_names() -> tuple[str, ...]:
    """The registered tasks' names, in registration order."""
    return tuple(_REGISTRY)


@dataclasses.dataclass(frozen=True)
class TaskFactory:
    """A task for any model of a kind: `build(model, **options)` returns the `Task` for that
    model (an `AbstractModel`), or a one-line error where the model cannot have it (no
    actuators, a root that does not move). `options` names the keyword options `build` takes
    (`seconds`, `n`, and for `reach` `joints`); `goal` says what its goal is, for help texts."""

    name: str
    description: str
    goal: str
    build: Callable[..., Task]
    options: tuple[str, ...] = ("seconds", "n")

    def __post_init__(self):
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", self.name):
            raise NeuroAnimatorError(f"task name {self.name!r}: use letters, digits, '.', '_' and '-'")


def register_task_factory(factory: TaskFactory, *, replace: bool = False) -> TaskFactory:
    """Add `factory` to the registry of tasks for any model, where `task_for` and
    `neuroanimator control NAME --model ...` find it; a name already taken is refused (a
    factory's unless `replace`). Returns the factory."""
    if not isinstance(factory, TaskFactory):
        raise NeuroAnimatorError(f"register_task_factory takes a TaskFactory, got {type(factory).__name__}")
    if factory.name in _REGISTRY:
        raise NeuroAnimatorError(f"{factory.name!r} names a registered task; give the factory another name")
    if factory.name in _FACTORIES and not replace:
        raise NeuroAnimatorError(f"a task named {factory.name!r} is already registered "
                                 "(register_task_factory(factory, replace=True) replaces it)")
    _FACTORIES[factory.name] = factory
    return factory


def task_for(name: str, model: AbstractModel, **options) -> Task:
    """The task `name` (a `TaskFactory`'s) built for `model`, with its `options` (`seconds`,
    `n`, ...; None values keep the factory's defaults), or a one-line error."""
    if name not in _FACTORIES:
        known = ", ".join(_FACTORIES) or "none"
        raise NeuroAnimatorError(f"unknown task for any model {name!r}: use one of {known}")
    factory = _FACTORIES[name]
    unknown = sorted(k for k, v in options.items() if v is not None and k not in factory.options)
    if unknown:
        raise NeuroAnimatorError(f"{name} takes no {', '.join(unknown)} "
                                 f"(its options: {', '.join(factory.options)})")
    return factory.build(model, **{k: v for k, v in options.items() if v is not None})
