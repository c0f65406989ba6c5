"""`EmulatorVectorEnv`: many copies of an `EmulatorEnv`, stepped together in one compiled,
batched call (`jax.jit` of `jax.vmap`), with gymnasium's autoreset modes."""

from __future__ import annotations

from typing import Any

import jax
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .._checks import COUNT
from .._errors import NeuroAnimatorError
from ..control import Task
from ._dynamics import Reward, Terminated
from ._setup import Setup, SetupViews, configure
from ._source import Checkpoint, Source


def _autoreset_mode(mode: str | AutoresetMode) -> AutoresetMode:
    try:
        return mode if isinstance(mode, AutoresetMode) else AutoresetMode(mode)
    except ValueError:
        raise NeuroAnimatorError(f"autoreset_mode must be one of {', '.join(m.value for m in AutoresetMode)}, "
                                 f"got {mode!r}") from None


class EmulatorVectorEnv(SetupViews, VectorEnv):
    """`num_envs` environments of one emulator, as `EmulatorEnv` (the same options), stepped
    as one batch: observations `(num_envs, S)`, actions `(num_envs, U)`, rewards, terminations
    and truncations `(num_envs,)`.

    `autoreset_mode` (gymnasium's `AutoresetMode`, in `metadata["autoreset_mode"]`):

    - `NEXT_STEP` (the default, as gymnasium's own vector environments): an environment
      that terminated or was truncated is reset by the next `step`, which ignores its
      action and returns its start with reward 0, not terminated, not truncated;
    - `SAME_STEP`: it is reset in the same step, its last observation in
      `info["final_obs"]` (an object array, set where `info["_final_obs"]`);
    - `DISABLED`: never reset by `step`; `reset(options={"reset_mask": mask})` resets
      the environments where `mask` is True.

    `reset(seed=...)` draws every start from one generator seeded by `seed` (an int), so
    that a seed gives the same starts; `reset(options={"state": s})` starts them all from
    `s` (`(S,)` or `(num_envs, S)`).
    """

    def __init__(self, checkpoint: Checkpoint | Source, num_envs: int, reward: Reward | None = None,
                 terminated: Terminated | None = None, task: str | Task | None = None, *, goal=None,
                 frame_skip: int = 1, max_steps: int | None = None, starts: str | None = None,
                 regularise: bool | None = None, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None):
        if render_mode is not None:
            raise NeuroAnimatorError(f"emulator environments do not render (render_mode={render_mode!r})")
        COUNT.check("num_envs", num_envs)
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.setup: Setup = configure(checkpoint, reward=reward, terminated=terminated, task=task, goal=goal,
                                      frame_skip=frame_skip, max_steps=max_steps, starts=starts, regularise=regularise)
        self.num_envs = int(num_envs)
        self.single_observation_space = self.setup.observation_space
        self.single_action_space = self.setup.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"render_modes": [], "autoreset_mode": self.autoreset_mode, "render_fps": 1.0 / self.setup.dt}
        self._transition = jax.jit(jax.vmap(self.setup.packed_transition()))
        self._states: np.ndarray | None = None
        self._elapsed = np.zeros(self.num_envs, np.int64)
        self._done = np.zeros(self.num_envs, bool)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Start every environment's episode (or those of `options["reset_mask"]`)."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise NeuroAnimatorError(f"the seed of a vector environment is one int, got {type(seed).__name__}")
        super().reset(seed=seed)
        options = options or {}
        mask = options.get("reset_mask")
        if mask is None or self._states is None:
            mask = np.ones(self.num_envs, bool)
        mask = np.asarray(mask)
        if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
            raise NeuroAnimatorError(f"reset_mask must be a bool array of shape ({self.num_envs},)")
        size = self.setup.observation_space.shape[0]
        states = np.empty((self.num_envs, size), np.float32) if self._states is None else self._states.copy()
        if options.get("state") is not None:
            states[mask] = self.setup.check_states(options["state"], self.num_envs)[mask]
        else:
            states[mask] = self.setup.sample_starts(self.np_random, int(mask.sum()))
        self._states = states
        self._elapsed[mask] = 0
        self._done[mask] = False
        return states.copy(), {}

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One step of every environment (see the autoreset modes above)."""
        if self._states is None:
            raise NeuroAnimatorError("call reset() before step()")
        a = self.setup.check_actions(actions, self.num_envs)
        out = np.asarray(self._transition(self._states, a))
        states, reward, terminated = out[:, :-2].copy(), out[:, -2].astype(np.float64), out[:, -1] > 0.5
        self._elapsed += 1
        truncated = self._elapsed >= self.setup.max_steps
        info: dict[str, Any] = {}
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            restart = self._done
            if restart.any():
                states[restart] = self.setup.sample_starts(self.np_random, int(restart.sum()))
                reward[restart], terminated[restart], truncated[restart] = 0.0, False, False
                self._elapsed[restart] = 0
            self._done = terminated | truncated
        elif self.autoreset_mode == AutoresetMode.SAME_STEP:
            finished = terminated | truncated
            if finished.any():
                final = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(finished):
                    final[i] = states[i].copy()
                info = {"final_obs": final, "_final_obs": finished.copy(), "final_info": {},
                        "_final_info": finished.copy()}
                states[finished] = self.setup.sample_starts(self.np_random, int(finished.sum()))
                self._elapsed[finished] = 0
        self._states = states
        return states.copy(), reward, terminated, truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        """Release the physical model's threads (`close` calls it once)."""
        self.setup.source.model.close()
