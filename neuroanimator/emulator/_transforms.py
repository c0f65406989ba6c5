"""The paper's fixed operators around the network (sec. 3.2, Fig. 6 and Fig. 9).

Each is a small module fitted once from data (or derived from the model), stored with the
weights, with an exact inverse:

- `TDelta`: the network predicts the state change; `s[t+DT] = s[t] + ds`. An orientation
  quaternion changes by a body-frame rotation vector that is composed onto it, never added.
- `TZero` / `LocalFrame`: the model's local coordinate frame (`T_0`). The pendulum is fixed
  in the world, so its frame is the identity (`TZero`); a free body under gravity moves in
  a frame without its horizontal position and its heading (`LocalFrame`), derived from the
  model's free root and the gravity direction.
- `AngleEmbedding`: a hinge angle and the same angle + 2 pi are one physical state, so the
  network sees `(sin, cos)` of each angle; an orientation quaternion enters as its rotation
  matrix (continuous, and the same for q and -q); outputs stay changes.
- `TSigma`: normalisation to zero mean and unit variance (`T^sigma_x`, `T^sigma_y`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from . import _rotations as rotations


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


class LocalFrame(eqx.Module):
    """`T_0` for a free body under gravity along -z (paper sec. 3.2, Fig. 6b).

    On flat ground, moving the body horizontally or turning it about the vertical changes
    nothing in its future motion, so the network sees the state with those removed: position
    `(0, 0, z)`, the orientation with its heading taken off, the linear velocity in the
    heading frame; the body-frame angular velocity and rotation change need nothing. Its
    outputs (position and velocity changes) are turned back by the heading and moved back.

    - `position`, `quaternion`, `velocity`, `angular_velocity`: state indices of the root's
      entries; `change_position`, `change_velocity`: where the position and velocity
      changes sit in a state change.
    """

    position: int = eqx.field(static=True)
    quaternion: int = eqx.field(static=True)
    velocity: int = eqx.field(static=True)
    change_position: int = eqx.field(static=True)
    change_velocity: int = eqx.field(static=True)

    @classmethod
    def from_layout(cls, layout) -> LocalFrame:
        p, q, v, _ = layout.root
        return cls(p, q, v, layout.change_index(p), layout.change_index(v))

    def _heading(self, state):
        return rotations.yaw(state[self.quaternion : self.quaternion + 4])

    def __call__(self, state):
        heading = self._heading(state)
        p, q, v = self.position, self.quaternion, self.velocity
        state = state.at[p : p + 2].set(0.0)
        local = rotations.multiply(rotations.about_z(-heading), state[q : q + 4])
        state = state.at[q : q + 4].set(jnp.where(local[0] < 0, -local, local))  # q and -q: one orientation
        return state.at[v : v + 3].set(rotations.rotate_z(-heading, state[v : v + 3]))

    def _turn(self, change, angle):
        p, v = self.change_position, self.change_velocity
        change = change.at[p : p + 3].set(rotations.rotate_z(angle, change[p : p + 3]))
        return change.at[v : v + 3].set(rotations.rotate_z(angle, change[v : v + 3]))

    def change_to_local(self, state, change):
        return self._turn(change, -self._heading(state))

    def change_to_world(self, state, change):
        return self._turn(change, self._heading(state))

    # -- whole trajectories, in float64 numpy ------------------------------------------------
    def to_start_frame(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States `(batch, S)` moved to their own start frame (horizontal position 0,
        heading 0), and the frames `(batch, 3)`: x, y, heading.

        An emulation runs in float32; 100 m from the origin a position carries 1e-5 m of
        rounding per step, which a long, sensitive emulation amplifies. Moving each
        trajectory to its start frame first (in float64) gives the emulator the same numbers
        wherever and however turned the body starts, so its motion is the same to float
        precision, and `from_start_frame` puts it back.
        """
        states = np.asarray(states, dtype=np.float64)
        p, q = self.position, self.quaternion
        heading = rotations.yaw_numpy(states[:, q : q + 4])
        frames = np.stack([states[:, p], states[:, p + 1], heading], axis=1)
        return self.into_frames(states[:, None], frames)[:, 0], frames

    def from_start_frame(self, states: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """Trajectories `(batch, T, S)` in frames `(batch, 3)` (x, y, heading of each frame in
        the world) back to the world: turned by the heading, then shifted."""
        states = np.array(states, dtype=np.float64, copy=True)
        batch, steps, size = states.shape
        flat = self.turned(states.reshape(-1, size), np.repeat(frames[:, 2], steps))
        flat[:, self.position] += np.repeat(frames[:, 0], steps)
        flat[:, self.position + 1] += np.repeat(frames[:, 1], steps)
        return flat.reshape(batch, steps, size)

    def into_frames(self, states: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """The inverse of `from_start_frame`: world trajectories `(batch, T, S)` expressed in
        frames `(batch, 3)`, shifted back, then turned back."""
        states = np.array(states, dtype=np.float64, copy=True)
        batch, steps, size = states.shape
        states[..., self.position] -= frames[:, None, 0]
        states[..., self.position + 1] -= frames[:, None, 1]
        return self.turned(states.reshape(-1, size), np.repeat(-frames[:, 2], steps)).reshape(batch, steps, size)

    def turned(self, states: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Float64 states `(batch, S)` turned by `angle` `(batch,)` about the vertical (about
        the world origin: position, velocity and orientation alike)."""
        states = np.array(states, dtype=np.float64, copy=True)
        c, s = np.cos(angle), np.sin(angle)
        for block in (self.position, self.velocity):
            x, y = states[:, block].copy(), states[:, block + 1].copy()
            states[:, block], states[:, block + 1] = c * x - s * y, s * x + c * y
        q = self.quaternion
        hc, hs = np.cos(0.5 * angle), np.sin(0.5 * angle)  # (hc, 0, 0, hs) * quaternion
        w, x, y, z = (states[:, q + k].copy() for k in range(4))
        states[:, q], states[:, q + 1] = hc * w - hs * z, hc * x - hs * y
        states[:, q + 2], states[:, q + 3] = hc * y + hs * x, hc * z + hs * w
        return states


class NodeFrame(eqx.Module):
    """`T_0` for a body of point masses free in space (the dolphin; paper sec. 3.2): nothing
    outside it (no gravity, still water) tells one place or orientation from another, so the
    network sees the nodes in the body's own frame, centred on their mean and turned by the
    frame its nodes carry (`Layout.body_frame`); its outputs are turned back.

    State and change alike are `nodes` positions, then `nodes` velocities.
    """

    nodes: int = eqx.field(static=True)
    front: tuple[int, ...] = eqx.field(static=True)
    back: tuple[int, ...] = eqx.field(static=True)
    below: tuple[int, ...] = eqx.field(static=True)
    above: tuple[int, ...] = eqx.field(static=True)

    @classmethod
    def from_layout(cls, layout) -> NodeFrame:
        return cls(layout.state.size // 6, *layout.body_frame)

    def axes(self, state):
        """`(3, 3)`: columns the body's forward, left and up axes in world coordinates."""
        x = state[: 3 * self.nodes].reshape(self.nodes, 3)
        mean = lambda idx: jnp.mean(x[jnp.asarray(idx)], axis=0)
        forward = mean(self.front) - mean(self.back)
        forward = forward / jnp.linalg.norm(forward)
        up = mean(self.above) - mean(self.below)
        up = up - forward * jnp.dot(up, forward)
        up = up / jnp.linalg.norm(up)
        return jnp.stack([forward, jnp.cross(up, forward), up], axis=1)

    def _split(self, a):
        return a[: 3 * self.nodes].reshape(self.nodes, 3), a[3 * self.nodes :].reshape(self.nodes, 3)

    def __call__(self, state):
        r = self.axes(state)
        x, v = self._split(state)
        return jnp.concatenate([((x - jnp.mean(x, axis=0)) @ r).reshape(-1), (v @ r).reshape(-1)])

    def change_to_local(self, state, change):
        r = self.axes(state)
        dx, dv = self._split(change)
        return jnp.concatenate([(dx @ r).reshape(-1), (dv @ r).reshape(-1)])

    def change_to_world(self, state, change):
        r = self.axes(state)
        dx, dv = self._split(change)
        return jnp.concatenate([(dx @ r.T).reshape(-1), (dv @ r.T).reshape(-1)])


class AngleEmbedding(eqx.Module):
    """Hinge angles enter the network as `(sin, cos)`, quaternions as their rotation matrix
    (9 entries); other entries pass unchanged.

    - `__call__`: `(state_size,)` -> `(size,)`, laid out as
      `[sin(angles), cos(angles), matrices, others]`.
    - `inverse`: back to the state, angles in `(-pi, pi]`, quaternions with `w >= 0` (the
      same physical state).
    """

    angle_indices: tuple[int, ...] = eqx.field(static=True)
    other_indices: tuple[int, ...] = eqx.field(static=True)
    quaternion_indices: tuple[int, ...] = eqx.field(static=True, default=())

    def __init__(self, state_size: int, angle_indices: tuple[int, ...], quaternion_indices: tuple[int, ...] = ()):
        self.angle_indices = tuple(int(i) for i in angle_indices)
        self.quaternion_indices = tuple(int(i) for i in quaternion_indices)
        inside = {q + k for q in self.quaternion_indices for k in range(4)}
        self.other_indices = tuple(i for i in range(state_size) if i not in self.angle_indices and i not in inside)

    @property
    def size(self) -> int:
        return 2 * len(self.angle_indices) + 9 * len(self.quaternion_indices) + len(self.other_indices)

    def __call__(self, state):
        angles = state[jnp.asarray(self.angle_indices, dtype=jnp.int32)]
        others = state[jnp.asarray(self.other_indices, dtype=jnp.int32)]
        matrices = [rotations.to_matrix(state[q : q + 4]).reshape(-1) for q in self.quaternion_indices]
        return jnp.concatenate([jnp.sin(angles), jnp.cos(angles), *matrices, others])

    def inverse(self, embedded):
        k = len(self.angle_indices)
        angles = jnp.arctan2(embedded[:k], embedded[k : 2 * k])
        size = k + 4 * len(self.quaternion_indices) + len(self.other_indices)
        state = jnp.zeros(size, dtype=embedded.dtype)
        state = state.at[jnp.asarray(self.angle_indices, dtype=jnp.int32)].set(angles)
        at = 2 * k
        for q in self.quaternion_indices:
            state = state.at[q : q + 4].set(rotations.from_matrix(embedded[at : at + 9].reshape(3, 3)))
            at += 9
        return state.at[jnp.asarray(self.other_indices, dtype=jnp.int32)].set(embedded[at:])


class TSigma(eqx.Module):
    """`T^sigma`: `(x - mean) / std`, and its inverse `y * std + mean`.

    - `mean`, `std`: shape `(size,)`.
    """

    mean: jnp.ndarray
    std: jnp.ndarray

    @classmethod
    def fit(cls, x: np.ndarray, *, pooled: bool = False, robust: bool = False) -> TSigma:
        """Fit to samples `x` of shape `(examples, size)`.

        `pooled=True` is the paper's Appendix A: one mean and one variance over all of the
        group's variables. The default fits each variable on its own. `robust=True` (an
        option beyond the paper) centres each variable on its median and scales it by its
        median absolute deviation (times 1.4826, the standard deviation of a normal sample),
        so that rare large values (a lander's touchdowns) do not set the unit of the common
        small ones (its flight).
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
        # A variable that varies by float32 rounding only (like the heading entry of a local-frame
        # rotation matrix, std 7e-8) is constant: passed through centred, not blown up to unit size.
        std = np.where(std > 1e-6 * np.maximum(1.0, np.abs(mean)), std, 1.0)
        return cls(jnp.asarray(mean, jnp.float32), jnp.asarray(std, jnp.float32))

    @classmethod
    def identity(cls, size: int) -> TSigma:
        return cls(jnp.zeros(size, jnp.float32), jnp.ones(size, jnp.float32))

    def __call__(self, x):
        return (x - self.mean) / self.std

    def inverse(self, y):
        return y * self.std + self.mean
