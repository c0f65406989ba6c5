"""What the single and the vector environment share: the emulator, the spaces, the task and
its goal, the step's pure function, the episode length, and where episodes start."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from .._checks import COUNT
from .._errors import NeuroAnimatorError
from ..control import Task, get_task
from ..emulator import AbstractEmulator
from ..physics import AbstractModel
from . import _dynamics
from ._dynamics import Reward, Terminated, Transition
from ._source import Checkpoint, Source, load_source

# An episode's length where neither `max_steps` nor a task gives one (the tasks' horizon).
DEFAULT_SECONDS = 20.0
# Where episodes start: the task's own start, the model's animation starts (`release`), or
# its training starts (`initial`); any other name is one of the model's named start
# distributions (the lander's `landing`).
STARTS = ("task", "release", "initial")


@dataclasses.dataclass(frozen=True)
class Setup:
    """An environment's fixed parts (see `EmulatorEnv` for the options)."""

    source: Source
    task: Task | None
    goal: np.ndarray  # float32, empty without a task
    frame_skip: int
    max_steps: int
    starts: str
    observation_space: spaces.Box
    action_space: spaces.Box
    transition: Transition

    def packed_transition(self):
        """`(state, action) -> [next_state, reward, terminated]`, one float32 array of `S + 2`
        (the goal a constant): one output is the least work for a compiled call to return."""
        transition, goal = self.transition, jnp.asarray(self.goal)

        def packed(state, action):
            next_state, reward, done = transition(state, action, goal)
            return jnp.concatenate([next_state, reward[None], done.astype(jnp.float32)[None]])

        return packed

    @property
    def dt(self) -> float:
        """Simulated seconds per environment step."""
        return self.source.emulator.dt * self.frame_skip

    def sample_starts(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """`count` start states, `(count, S)` float32, drawn with `rng`."""
        model = self.source.model
        if self.starts == "task":
            assert self.task is not None
            states = np.repeat(np.asarray(self.task.initial_state(model), np.float64)[None], count, axis=0)
        elif self.starts == "release":
            states = model.sample_release_states(rng, count)
        elif self.starts == "initial":
            states = model.sample_initial_states(rng, count)
        else:
            states = model.sample_initial_states(rng, count, starts=self.starts)
        return np.asarray(states, np.float32).reshape(count, self.observation_space.shape[0])

    def check_states(self, states, count: int | None) -> np.ndarray:
        """Start states given by the user (`reset(options={"state": ...})`), `(S,)` or, for
        `count` environments, `(count, S)` (one `(S,)` state serves all), as float32."""
        size = self.observation_space.shape[0]
        return _numbers(states, size, count, "a start state", repeat=True)

    def check_actions(self, actions, count: int | None) -> np.ndarray:
        """Actions `(U,)`, or `(count, U)` for `count` environments, as float32, or a
        one-line error on a wrong shape or a NaN."""
        names = ", ".join(self.source.emulator.layout.control.names)
        return _numbers(actions, self.action_space.shape[0], count, "an action",
                        detail=f" (one value per actuator: {names})")


def _numbers(values, size: int, count: int | None, what: str, *, repeat: bool = False, detail: str = "") -> np.ndarray:
    """`values` as float32 of shape `(size,)`, or `(count, size)` for `count` environments
    (with `repeat`, one `(size,)` row serves all), finite; else a one-line error on `what`."""
    shape = (size,) if count is None else (count, size)
    try:
        a = np.asarray(values, np.float32)
    except (TypeError, ValueError):
        raise NeuroAnimatorError(f"{what} must be numbers of shape {shape}") from None
    if repeat and count is not None and a.shape == (size,):
        a = np.repeat(a[None], count, axis=0)
    if a.shape != shape:
        raise NeuroAnimatorError(f"{what} must have shape {shape}{detail}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise NeuroAnimatorError(f"{what} must be finite, got NaN or infinite values")
    return a


def _task(task: str | Task | None, source: Source) -> Task | None:
    if task is None:
        return None
    task = get_task(task) if isinstance(task, str) else task
    if not isinstance(task, Task):
        raise NeuroAnimatorError(f"task must be a registered task's name or a Task, got {type(task).__name__}")
    if task.model != source.model.name:
        raise NeuroAnimatorError(f"task {task.name!r} is for model {task.model!r}; {source.name} emulates "
                                 f"{source.model.name!r}")
    return task


def configure(checkpoint: Checkpoint | Source, *, reward: Reward | None = None, terminated: Terminated | None = None,
              task: str | Task | None = None, goal=None, frame_skip: int = 1, max_steps: int | None = None,
              starts: str | None = None, regularise: bool | None = None) -> Setup:
    """Everything an environment needs, checked; see `EmulatorEnv` for the options."""
    source = load_source(checkpoint)
    emulator, model = source.emulator, source.model
    the_task = _task(task, source)
    for name, fn in (("reward", reward), ("terminated", terminated)):
        if fn is not None and not callable(fn):
            raise NeuroAnimatorError(f"{name} must be a function written in jax.numpy, got {type(fn).__name__}")
    if goal is not None and the_task is None:
        raise NeuroAnimatorError("a goal needs a task (task=...) to be the goal of")
    goal_array = np.zeros(0, np.float32) if the_task is None else np.asarray(
        the_task.check_goal(the_task.default_goal if goal is None else goal), np.float32)
    frame_skip = int(COUNT.check("frame_skip", frame_skip))
    step_seconds = emulator.dt * frame_skip
    if max_steps is None:
        seconds = DEFAULT_SECONDS if the_task is None else the_task.seconds
        max_steps = max(1, round(seconds / step_seconds))
    max_steps = int(COUNT.check("max_steps", max_steps))
    starts = starts or ("task" if the_task is not None else "release")
    if not isinstance(starts, str) or (starts == "task" and the_task is None):
        raise NeuroAnimatorError(f"starts must be one of {', '.join(STARTS)} (task: with a task) or a name of the "
                                 f"model's own start distributions, got {starts!r}")
    if regularise is False:
        emulator = emulator.with_regulariser(None)
    elif emulator.regulariser is None:  # None: the model's regularisation steps, where it has them
        regulariser = model.regulariser()
        if regulariser is None and regularise:
            raise NeuroAnimatorError(f"model {model.name!r} has no regularisation steps (regularise=True)")
        emulator = emulator.with_regulariser(regulariser)
    source = dataclasses.replace(source, emulator=emulator)

    controls = (the_task.control_group(model) if the_task is not None else emulator.layout.control)
    low, high = np.asarray(controls.low, np.float32), np.asarray(controls.high, np.float32)
    size = emulator.layout.state.size
    observation_space = spaces.Box(-np.inf, np.inf, (size,), np.float32)
    action_space = spaces.Box(low, high, dtype=np.float32)
    animation_reward = (_dynamics.user_reward(reward) if reward is not None
                        else _dynamics.task_reward(the_task, model) if the_task is not None else None)
    transition = _dynamics.make_transition(emulator, frame_skip, low, high, animation_reward, terminated)
    _dynamics.check_transition(transition, size, low.size, goal_array.size)
    setup = Setup(source, the_task, goal_array, frame_skip, max_steps, starts, observation_space, action_space,
                  transition)
    setup.sample_starts(np.random.default_rng(0), 1)  # an unknown start distribution fails here, not at reset
    return setup


class SetupViews:
    """What the single and the vector environment show of their `Setup`."""

    setup: Setup

    @property
    def emulator(self) -> AbstractEmulator:
        """The emulator that steps the environment (with its regularisation steps, if any)."""
        return self.setup.source.emulator

    @property
    def model(self) -> AbstractModel:
        """The physical model the emulator was trained on."""
        return self.setup.source.model

    @property
    def task(self) -> Task | None:
        """The task that gives the reward, the start and the horizon (None: none)."""
        return self.setup.task

    @property
    def dt(self) -> float:
        """Simulated seconds per step."""
        return self.setup.dt

    @property
    def max_steps(self) -> int:
        """Steps of an episode before it is truncated."""
        return self.setup.max_steps
