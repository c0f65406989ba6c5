"""What one environment step computes, as one pure JAX function of a single environment:
`transition(state, action, goal) -> (next_state, reward, terminated)`, which the environments
compile (`jax.jit`) and the vector environment also batches (`jax.vmap`).

One step holds the action over `frame_skip` super timesteps of the emulator (one `lax.scan`
where more than one). The reward and termination are the user's functions, written in
`jax.numpy`, `reward(state, action, next_state) -> scalar` and `terminated(next_state) ->
bool`, or the reward is a control task's: minus its objective on the step's animation.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import NeuroAnimatorError
from ..control import Task
from ..emulator import AbstractEmulator
from ..physics import AbstractModel

Reward = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]
Terminated = Callable[[jax.Array], jax.Array]
# `(animation (frame_skip + 1, S), action (U,), goal) -> scalar`: the environments' reward.
_AnimationReward = Callable[[jax.Array, jax.Array, jax.Array], jax.Array]
Transition = Callable[[jax.Array, jax.Array, jax.Array], tuple[jax.Array, jax.Array, jax.Array]]


def task_reward(task: Task, model: AbstractModel) -> _AnimationReward:
    """Minus the task's objective (its cost against the goal) on the step's animation: the
    states from the step's start to its end, the action held over it, the end its last
    state. A final-state cost thus prices the step's next state against the goal, an effort
    cost the action, the dolphin's forward distance the ground the step covered."""

    def reward(states, action, goal):
        controls = jnp.broadcast_to(action, (states.shape[0] - 1, action.shape[0]))
        return -task.objective(model, goal)(states, controls, states.shape[0] - 1)

    return reward


def user_reward(reward: Reward) -> _AnimationReward:
    return lambda states, action, goal: reward(states[0], action, states[-1])


def _zero_reward(states, action, goal):
    return jnp.zeros((), jnp.float32)


def _never(state):
    return jnp.zeros((), bool)


def make_transition(emulator: AbstractEmulator, frame_skip: int, low: np.ndarray, high: np.ndarray,
                    reward: _AnimationReward | None, terminated: Terminated | None) -> Transition:
    """The pure step of one environment. The action is clipped to `[low, high]` (the
    actuators' limits, as MuJoCo clamps a limited control); external forces stay zero."""
    low32, high32 = jnp.asarray(low, jnp.float32), jnp.asarray(high, jnp.float32)
    force = jnp.zeros((emulator.layout.force.size,), jnp.float32)
    reward_fn = _zero_reward if reward is None else reward
    terminated_fn = _never if terminated is None else terminated

    def transition(state, action, goal):
        action = jnp.clip(action, low32, high32)
        if frame_skip == 1:
            states = emulator.step(state, action, force)[None]
        else:
            states = emulator.rollout(state, jnp.broadcast_to(action, (frame_skip, action.shape[0])),
                                      jnp.broadcast_to(force, (frame_skip, force.shape[0])))
        animation = jnp.concatenate([state[None], states])
        r = jnp.asarray(reward_fn(animation, action, goal), jnp.float32)
        done = jnp.asarray(terminated_fn(states[-1]))
        return states[-1], r, done.astype(bool)

    return transition


def check_transition(transition: Transition, state_size: int, action_size: int, goal_size: int) -> None:
    """Trace `transition` once (without compiling it) and refuse a reward that is not one
    number or a termination that is not one truth value, with a one-line error."""
    spec = lambda *shape: jax.ShapeDtypeStruct(shape, jnp.float32)
    next_state, reward, done = jax.eval_shape(transition, spec(state_size), spec(action_size), spec(goal_size))
    if reward.shape != ():
        raise NeuroAnimatorError(f"the reward must be one number per step, the function gave shape {reward.shape}")
    if done.shape != ():
        raise NeuroAnimatorError(f"terminated must be one truth value per step, the function gave shape {done.shape}")
    assert next_state.shape == (state_size,)
