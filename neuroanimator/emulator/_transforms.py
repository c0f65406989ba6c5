"""The paper's fixed operators around the network (sec. 3.2, Fig. 6 and Fig. 9).

Each is a small module fitted once from data (or derived from the model), stored with the
weights, with an exact inverse:

- `TDelta`: the network predicts the state change; `s[t+DT] = s[t] + ds`. An orientation
  quaternion changes by a body-frame rotation vector that is composed onto it, never added.
- `T_0`, the model's local coordinate frame, is the physical model's own
  (`physics.AbstractFrame`: `TZero`, `LocalFrame`, `NodeFrame`).
- `AngleEmbedding`: a hinge angle and the same angle + 2 pi are one physical state, so the
  network sees `(sin, cos)` of each angle; an orientation quaternion enters as its rotation
  matrix (continuous, and the same for q and -q); outputs stay changes.
- `TSigma`: normalisation to zero mean and unit variance (`T^sigma_x`, `T^sigma_y`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .. import rotations


class TDelta(eqx.Module):
    """`T_Delta`: map a transition to the state change the network predicts, and back.

    The change has the state's entries, except that each quaternion (4) becomes the
    body-frame rotation vector (3) that turns it into the next one: shape
    `(state_size - len(quaternion_indices),)`.
    """

    quaternion_indices: tuple[int, ...] = eqx.field(static=True, default=())

    def _pieces(self, size: int):
        """Consecutive `(start, stop, is_quaternion)` runs of the state."""
        runs, i = [], 0
        for q in sorted(self.quaternion_indices):
            runs += [(i, q, False), (q, q + 4, True)]
            i = q + 4
        return runs + [(i, size, False)]

    def __call__(self, state, next_state):
        """The state change from `state` to `next_state`."""
        if not self.quaternion_indices:
            return next_state - state
        parts = [rotations.difference(state[a:b], next_state[a:b]) if quaternion else next_state[a:b] - state[a:b]
                 for a, b, quaternion in self._pieces(state.shape[0])]
        return jnp.concatenate(parts)

    def inverse(self, state, change):
        """The next state from a state and its predicted change (quaternions stay unit)."""
        if not self.quaternion_indices:
            return state + change
        parts, at = [], 0
        for a, b, quaternion in self._pieces(state.shape[0]):
            width = 3 if quaternion else b - a
            piece = change[at : at + width]
            parts.append(rotations.compose(state[a:b], piece) if quaternion else state[a:b] + piece)
            at += width
        return jnp.concatenate(parts)


class AngleEmbedding(eqx.Module):
    """Hinge angles enter the network as `(sin, cos)`, quaternions as their rotation matrix
    (9 entries; `centred`: minus the identity, `rotations.to_matrix_centred`, the default of
    new emulators); other entries pass unchanged.

    - `__call__`: `(state_size,)` -> `(size,)`, laid out as
      `[sin(angles), cos(angles), matrices, others]`.
    - `inverse`: back to the state, angles in `(-pi, pi]`, quaternions with `w >= 0` (the
      same physical state).
    """

    angle_indices: tuple[int, ...] = eqx.field(static=True)
    other_indices: tuple[int, ...] = eqx.field(static=True)
    quaternion_indices: tuple[int, ...] = eqx.field(static=True, default=())
    centred: bool = eqx.field(static=True, default=False)

    def __init__(self, state_size: int, angle_indices: tuple[int, ...], quaternion_indices: tuple[int, ...] = (),
                 centred: bool = False):
        self.angle_indices = tuple(int(i) for i in angle_indices)
        self.quaternion_indices = tuple(int(i) for i in quaternion_indices)
        self.centred = bool(centred)
        inside = {q + k for q in self.quaternion_indices for k in range(4)}
        self.other_indices = tuple(i for i in range(state_size) if i not in self.angle_indices and i not in inside)

    @property
    def size(self) -> int:
        return 2 * len(self.angle_indices) + 9 * len(self.quaternion_indices) + len(self.other_indices)

    def __call__(self, state):
        angles = state[jnp.asarray(self.angle_indices, dtype=jnp.int32)]
        others = state[jnp.asarray(self.other_indices, dtype=jnp.int32)]
        matrix = rotations.to_matrix_centred if self.centred else rotations.to_matrix
        matrices = [matrix(state[q : q + 4]).reshape(-1) for q in self.quaternion_indices]
        return jnp.concatenate([jnp.sin(angles), jnp.cos(angles), *matrices, others])

    def inverse(self, embedded):
        k = len(self.angle_indices)
        angles = jnp.arctan2(embedded[:k], embedded[k : 2 * k])
        size = k + 4 * len(self.quaternion_indices) + len(self.other_indices)
        state = jnp.zeros(size, dtype=embedded.dtype)
        state = state.at[jnp.asarray(self.angle_indices, dtype=jnp.int32)].set(angles)
        at = 2 * k
        for q in self.quaternion_indices:
            matrix = embedded[at : at + 9].reshape(3, 3)
            state = state.at[q : q + 4].set(rotations.from_matrix(matrix + jnp.eye(3) if self.centred else matrix))
            at += 9
        return state.at[jnp.asarray(self.other_indices, dtype=jnp.int32)].set(embedded[at:])


# `TSigma.fit` takes as constant a variable that spans no more than this many times its float32
# rounding (where the caller measures it): scaled to unit spread, such a variable would hand
# the network its rounding as signal, which another runtime rounds differently.
ROUNDING_SPAN = 1e3


class TSigma(eqx.Module):
    """`T^sigma`: `(x - mean) / std`, and its inverse `y * std + mean`.

    - `mean`, `std`: shape `(size,)`.
    """

    mean: jnp.ndarray
    std: jnp.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, *, pooled: bool = False, robust: bool = False,
            rounding: np.ndarray | None = None) -> TSigma:
        """Fit to samples `x` of shape `(examples, size)`.

        `pooled=True` is the paper's Appendix A: one mean and one variance over all of the
        group's variables. The default fits each variable on its own. `robust=True` (an
        option beyond the paper) centres each variable on its median and scales it by its
        median absolute deviation (times 1.4826, the standard deviation of a normal sample),
        so that rare large values (a lander's touchdowns) do not set the unit of the common
        small ones (its flight). `rounding`: per variable, the largest float32 rounding error
        of its values where they are computed (`Emulator.input_rounding`; 0: passed as given).
        """
        x = np.asarray(x, dtype=np.float64)
        size = x.shape[1]
        if size == 0:
            return cls.identity(0)
        if pooled:
            mean = np.full(size, x.mean())
            std = np.full(size, x.std())
        elif robust:
            mean = np.median(x, axis=0)
            mad, spread = 1.4826 * np.median(np.abs(x - mean), axis=0), x.std(axis=0)
            std = np.where(mad > 1e-3 * spread, mad, spread)  # a spike at one value: the plain std
        else:
            mean, std = x.mean(axis=0), x.std(axis=0)
        # A variable that varies by float32 rounding only is constant: passed through centred,
        # not blown up to unit size. Where its rounding is measured, "only" is `ROUNDING_SPAN`
        # times that (a rotation entry centred on 0 keeps digits far below 1e-7); elsewhere a
        # relative precision of about 1e-7 of `max(1, |mean|)` is assumed, times ten.
        limit = 1e-6 * np.maximum(1.0, np.abs(mean))
        if rounding is not None:
            rounding = np.asarray(rounding, np.float64)
            limit = np.where(rounding > 0, ROUNDING_SPAN * rounding, limit)
        std = np.where(std > limit, std, 1.0)
        return cls(jnp.asarray(mean, jnp.float32), jnp.asarray(std, jnp.float32))

    @classmethod
    def identity(cls, size: int) -> TSigma:
        return cls(jnp.zeros(size, jnp.float32), jnp.ones(size, jnp.float32))

    def __call__(self, x):
        return (x - self.mean) / self.std

    def inverse(self, y):
        return y * self.std + self.mean
