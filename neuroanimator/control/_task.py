"""A control task (paper sec. 6): a physical model, a start, a goal given as a parameter, an
objective built from the goal, and the goal errors measured on the physical model's replay;
with the settings synthesis and the task's emulator use. Tasks live in a registry, by name:
`register_task`, `get_task`, `task_names` and the read-only `TASKS` (the shipped tasks are
registered by `neuroanimator.control.tasks`)."""

from __future__ import annotations

import dataclasses
import re
import types
from collections.abc import Callable, Mapping
from typing import Any

import jax.numpy as jnp
import numpy as np

from .._errors import NeuroAnimatorError
from ..physics import AbstractModel, Group
from ..render import Marker
from ._objective import Objective
from ._refine_settings import RefineSettings
from ._synthesis import SynthesisSettings


@dataclasses.dataclass(frozen=True)
class EmulatorSettings:
    """The emulator a task runs on. `training`: its settings beyond the benchmark defaults
    (keyword arguments of `bench.default_spec`: examples, hidden, starts, loss, ...);
    `regularise`: run it with the model's regularisation steps (deformable models, sec. 5.3);
    `refine`: refine it by data aggregation on the task (`control.refine`; None: not)."""

    training: dict[str, Any] = dataclasses.field(default_factory=dict)
    regularise: bool = False
    refine: RefineSettings | None = None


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
        return goal

    def met(self, errors: dict[str, float], margin: float = 1.0) -> bool:
        """Whether the errors are within the tolerances (scaled by `margin`)."""
        return all(errors[k] <= margin * v for k, v in self.tolerances.items())


_REGISTRY: dict[str, Task] = {}
# The registered tasks by name, in registration order: a read-only view that follows
# `register_task`.
TASKS: Mapping[str, Task] = types.MappingProxyType(_REGISTRY)


def register_task(task: Task, *, replace: bool = False) -> Task:
    """Add `task` to the registry under its name, where `get_task`, `neuroanimator control` and
    `neuroanimator bench control --tasks` find it; a name already taken is refused unless
    `replace`. Returns the task."""
    if not isinstance(task, Task):
        raise NeuroAnimatorError(f"register_task takes a Task, got {type(task).__name__}")
    if task.name in _REGISTRY and not replace:
        raise NeuroAnimatorError(f"a task named {task.name!r} is already registered "
                                 "(register_task(task, replace=True) replaces it)")
    _REGISTRY[task.name] = task
    return task


def get_task(name: str) -> Task:
    """The registered task `name`, or a one-line error naming the known tasks."""
    if name not in _REGISTRY:
        raise NeuroAnimatorError(f"unknown task {name!r}: use one of {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def task_names() -> tuple[str, ...]:
    """The registered tasks' names, in registration order."""
    return tuple(_REGISTRY)
