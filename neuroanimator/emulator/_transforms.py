"""The paper's fixed operators around the network (sec. 3.2, Fig. 6 and Fig. 9).

Each is a small module fitted once from data (or derived from the model), stored with the
weights, with an exact inverse:

- `TDelta`: the network predicts the state change; `s[t+DT] = s[t] + ds`.
- `TZero`: the model's local coordinate frame (`T_0`). The pendulum is fixed in the world,
  so its frame is the identity; free-moving bodies (lander, truck) fill this slot.
- `AngleEmbedding`: a hinge angle and the same angle + 2 pi are one physical state, so the
  network sees `(sin, cos)` of each angle; outputs stay angle changes.
- `TSigma`: normalisation to zero mean and unit variance (`T^sigma_x`, `T^sigma_y`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np


class TDelta(eqx.Module):
    """`T_Delta`: map a transition to the state change the network predicts, and back."""

    def __call__(self, state, next_state):
        """The state change, shape `(state_size,)`."""
        return next_state - state

    def inverse(self, state, change):
        """The next state from a state and its predicted change."""
        return state + change


class TZero(eqx.Module):
    """`T_0` for a model fixed in the world: the local frame is the world frame.

    The interface the free-body frame implements: `__call__(state) -> local_state` moves
    network inputs into the local frame, `change_to_local(state, change)` moves a world
    state change into it (for training targets), `change_to_world(state, change)` moves a
    predicted local change back.
    """

    def __call__(self, state):
        return state

    def change_to_local(self, state, change):
        return change

    def change_to_world(self, state, change):
        return change


class AngleEmbedding(eqx.Module):
    """Hinge angles enter the network as `(sin, cos)`; other entries pass unchanged.

    - `__call__`: `(state_size,)` -> `(state_size + len(angle_indices),)`, laid out as
      `[sin(angles), cos(angles), others]`.
    - `inverse`: back to the state, angles in `(-pi, pi]` (the same physical state).
    """

    angle_indices: tuple[int, ...] = eqx.field(static=True)
    other_indices: tuple[int, ...] = eqx.field(static=True)

    def __init__(self, state_size: int, angle_indices: tuple[int, ...]):
        self.angle_indices = tuple(int(i) for i in angle_indices)
        self.other_indices = tuple(i for i in range(state_size) if i not in self.angle_indices)

    @property
    def size(self) -> int:
        return 2 * len(self.angle_indices) + len(self.other_indices)

    def __call__(self, state):
        angles = state[jnp.asarray(self.angle_indices, dtype=jnp.int32)]
        others = state[jnp.asarray(self.other_indices, dtype=jnp.int32)]
        return jnp.concatenate([jnp.sin(angles), jnp.cos(angles), others])

    def inverse(self, embedded):
        k = len(self.angle_indices)
        angles = jnp.arctan2(embedded[:k], embedded[k : 2 * k])
        size = k + len(self.other_indices)
        state = jnp.zeros(size, dtype=embedded.dtype)
        state = state.at[jnp.asarray(self.angle_indices, dtype=jnp.int32)].set(angles)
        return state.at[jnp.asarray(self.other_indices, dtype=jnp.int32)].set(embedded[2 * k :])


class TSigma(eqx.Module):
    """`T^sigma`: `(x - mean) / std`, and its inverse `y * std + mean`.

    - `mean`, `std`: shape `(size,)`.
    """

    mean: jnp.ndarray
    std: jnp.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, *, pooled: bool = False) -> TSigma:
        """Fit to samples `x` of shape `(examples, size)`.

        `pooled=True` is the paper's Appendix A: one mean and one variance over all of the
        group's variables. The default fits each variable on its own.
        """
        x = np.asarray(x, dtype=np.float64)
        size = x.shape[1]
        if size == 0:
            return cls.identity(0)
        if pooled:
            mean = np.full(size, x.mean())
            std = np.full(size, x.std())
        else:
            mean, std = x.mean(axis=0), x.std(axis=0)
        std = np.where(std > 1e-8, std, 1.0)  # a constant variable is passed through centred
        return cls(jnp.asarray(mean, jnp.float32), jnp.asarray(std, jnp.float32))

    @classmethod
    def identity(cls, size: int) -> TSigma:
        return cls(jnp.zeros(size, jnp.float32), jnp.ones(size, jnp.float32))

    def __call__(self, x):
        return (x - self.mean) / self.std

    def inverse(self, y):
        return y * self.std + self.mean
