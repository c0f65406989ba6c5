"""`EmulatorEnv`: a gymnasium environment whose dynamics are a trained emulator."""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import numpy as np

from .._errors import NeuroAnimatorError
from ..control import Task
from ._dynamics import Reward, Terminated
from ._setup import Setup, SetupViews, configure
from ._source import Checkpoint, Source


class EmulatorEnv(SetupViews, gymnasium.Env[np.ndarray, np.ndarray]):
    """A gymnasium environment stepped by a trained emulator: one step is one super timestep
    `DT = n * dt` of the emulator (`frame_skip` of them, the action held).

    - `checkpoint`: a checkpoint `.npz` path, or `(emulator, metadata)` as `train.train`
      returns it (metadata naming the `model`, and its `model_hash` where checked); the
      physical model it names gives the start states.
    - Observation: the emulator's state (`layout.state`: positions then velocities, world
      frame), float32, unbounded. Action: one control per actuator, float32, within the
      actuators' ranges (a task's own narrower ranges where it has them); actions outside
      are clipped, as MuJoCo clamps a limited control. External forces stay zero.
    - `reward(state, action, next_state) -> scalar` and `terminated(next_state) -> bool`,
      written in `jax.numpy` (they are compiled into the step). Without `reward`, a
      `task` (a registered task's name, as `neuroanimator control` takes it, or a
      `control.Task`) gives it: minus the task's objective on the step's animation against
      `goal` (default: the task's default goal), so that a final-state cost prices each
      next state. Without either, the reward is 0. Without `terminated`, episodes only end
      by truncation (the tasks judge their goals at the end of a fixed horizon).
    - `max_steps`: steps before truncation; default the task's horizon, else 20 s.
    - `starts`: where episodes start: `"task"` (the task's start; the default with a task),
      `"release"` (the model's animation starts, drawn at random; the default without),
      `"initial"` (its training starts), or one of the model's named start distributions.
      `reset(seed=...)` draws them with the environment's generator, so that a seed gives
      the same starts; `reset(options={"state": s})` starts from `s`.
    - `regularise`: run the emulator with the model's regularisation steps (the dolphin's);
      default: where the model has them.

    The step is one compiled function (`jax.jit`, compiled on the first step); bad input (an
    unknown task, a checkpoint of a model without actuators, a mis-shaped action) raises
    `NeuroAnimatorError` with a one-line message.
    """

    def __init__(self, checkpoint: Checkpoint | Source, reward: Reward | None = None,
                 terminated: Terminated | None = None, task: str | Task | None = None, *, goal=None,
                 frame_skip: int = 1, max_steps: int | None = None, starts: str | None = None,
                 regularise: bool | None = None, render_mode: str | None = None):
        if render_mode is not None:
            raise NeuroAnimatorError(f"emulator environments do not render (render_mode={render_mode!r})")
        self.setup: Setup = configure(checkpoint, reward=reward, terminated=terminated, task=task, goal=goal,
                                      frame_skip=frame_skip, max_steps=max_steps, starts=starts, regularise=regularise)
        self.observation_space = self.setup.observation_space
        self.action_space = self.setup.action_space
        self.metadata = {"render_modes": [], "render_fps": 1.0 / self.setup.dt}
        self._transition = jax.jit(self.setup.packed_transition())
        self._state: np.ndarray | None = None
        self._elapsed = 0

    @property
    def goal(self) -> np.ndarray:
        """The task's goal (empty without a task)."""
        return self.setup.goal.copy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start an episode: from `options["state"]` where given, else from a start drawn
        with the environment's generator (seeded by `seed`)."""
        super().reset(seed=seed)
        options = options or {}
        if options.get("state") is not None:
            self._state = self.setup.check_states(options["state"], None)
        else:
            self._state = self.setup.sample_starts(self.np_random, 1)[0]
        self._elapsed = 0
        return self._state.copy(), {}

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        """One step of `dt` seconds under `action`: observation, reward, terminated, truncated, info."""
        if self._state is None:
            raise NeuroAnimatorError("call reset() before step()")
        a = self.setup.check_actions(action, None)
        out = np.asarray(self._transition(self._state, a))
        self._state = out[:-2]
        self._elapsed += 1
        return out[:-2].copy(), float(out[-2]), bool(out[-1]), self._elapsed >= self.setup.max_steps, {}

    def close(self) -> None:
        """Release the physical model's threads (the environment stays usable)."""
        self.setup.source.model.close()
