"""`T_0`: a physical model's local coordinate frame (paper sec. 3.2, Fig. 6b).

What leaves a model's dynamics unchanged is a property of the model, so each model names its
frame in its `Layout` and every emulator of it uses that frame:

- `TZero`: a model fixed in the world (the pendulum): the local frame is the world frame.
- `LocalFrame`: a free body under gravity along -z (the lander, the truck): horizontal
  position and heading are removed.
- `PlanarFrame`: a body moved by horizontal slide joints (and a vertical hinge after them)
  on flat ground: the slides' positions (and that heading) are removed.
- `NodeFrame`: a body of point masses free in still water (the dolphin): the nodes are seen
  from the body's own centre and axes.

Every frame answers `AbstractFrame`: `__call__(state)` moves network inputs into the local
frame, `change_to_local(state, change)` moves a world state change into it (training
targets), `change_to_world(state, change)` moves a predicted local change back. Frames are
stored in checkpoints and datasets through `to_json` / `frame_from_json`.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .. import rotations


class AbstractFrame(eqx.Module):
    """A model's `T_0`: states and state changes into its local frame and back (one sample)."""

    kind: ClassVar[str]

    @abc.abstractmethod
    def __call__(self, state):
        """The state as the network sees it, `(state_size,)`."""

    @abc.abstractmethod
    def change_to_local(self, state, change):
        """A world-frame state change at `state` in the local frame."""

    @abc.abstractmethod
    def change_to_world(self, state, change):
        """A local-frame state change at `state` back in the world frame."""

    def to_start_frame(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Float64 states `(batch, S)` moved to their own start frame before a float32
        emulation, and the frames that `from_start_frame` undoes (None: nothing moved)."""
        return np.asarray(states, np.float64), None

    def from_start_frame(self, states: np.ndarray, frames: np.ndarray | None) -> np.ndarray:
        """Trajectories `(batch, T, S)` from their start frames back to the world."""
        return states

    def to_json(self) -> dict:
        # A field left unset (None) is left out, so that layouts written before it was added
        # compare equal (and keep their cache keys).
        fields = {name: getattr(self, name) for name in self.__dataclass_fields__ if getattr(self, name) is not None}
        return {"kind": self.kind, **{k: list(v) if isinstance(v, tuple) else v for k, v in fields.items()}}


class TZero(AbstractFrame):
    """`T_0` for a model fixed in the world: the local frame is the world frame."""

    kind: ClassVar[str] = "world"

    def __call__(self, state):
        return state

    def change_to_local(self, state, change):
        return change

    def change_to_world(self, state, change):
        return change


def _turned_pairs(states: np.ndarray, pairs, angle: np.ndarray) -> np.ndarray:
    """Float64 `states` `(..., S)` (changed in place and returned) with each pair of entries
    `(x, y)` in `pairs` turned by `angle` (broadcast against `states[..., x]`) about the
    vertical."""
    c, s = np.cos(angle), np.sin(angle)
    for x, y in pairs:
        px, py = states[..., x].copy(), states[..., y].copy()
        states[..., x], states[..., y] = c * px - s * py, s * px + c * py
    return states


class LocalFrame(AbstractFrame):
    """`T_0` for a free body under gravity along -z (paper sec. 3.2, Fig. 6b).

    On flat ground, moving the body horizontally or turning it about the vertical changes
    nothing in its future motion, so the network sees the state with those removed: position
    `(0, 0, z)`, the orientation with its heading taken off, the linear velocity in the
    heading frame; the body-frame angular velocity and rotation change need nothing. Its
    outputs (position and velocity changes) are turned back by the heading and moved back.

    - `position`, `quaternion`, `velocity`, `angular_velocity`: state indices of the root's
      position (3), quaternion (4), linear velocity (3, world frame) and angular velocity
      (3, body frame); `change_position`, `change_velocity`: where the position and velocity
      changes sit in a state change (each quaternion's 4 entries become 3 there).
    - `ceiling` (None: none): a height above which the ground is out of reach within a
      super step, so that moving the body up or down changes nothing either: the network
      sees any height above it as the ceiling itself (an option beyond the paper; a body
      that climbs beyond the heights of its data is then still within them).
    """

    kind: ClassVar[str] = "free-body"
    position: int = eqx.field(static=True)
    quaternion: int = eqx.field(static=True)
    velocity: int = eqx.field(static=True)
    angular_velocity: int = eqx.field(static=True)
    change_position: int = eqx.field(static=True)
    change_velocity: int = eqx.field(static=True)
    ceiling: float | None = eqx.field(static=True, default=None)

    @property
    def root(self) -> tuple[int, int, int, int]:
        """The root's state indices: position, quaternion, velocity, angular velocity."""
        return self.position, self.quaternion, self.velocity, self.angular_velocity

    def _heading(self, state):
        return rotations.yaw(state[self.quaternion : self.quaternion + 4])

    def __call__(self, state):
        heading = self._heading(state)
        p, q, v = self.position, self.quaternion, self.velocity
        state = state.at[p : p + 2].set(0.0)
        if self.ceiling is not None:
            state = state.at[p + 2].set(jnp.minimum(state[p + 2], self.ceiling))
        local = rotations.turn_about_z(state[q : q + 4], -heading)
        local = jnp.where(local[0] < 0, -local, local)  # q and -q: one orientation
        # Taking the heading off leaves the body x axis with no y component: 2 (x y + w z) = 0,
        # so z = -x y / w. Computed as the product it is, z is the difference of two products
        # near 1 and keeps their rounding (1e-7), which is 2-4% of what the second-order
        # entries of a slightly tilted body's matrix vary by. Near w = 0 (upside down) the
        # product is kept.
        upright = local[0] > 0.5
        z = jnp.where(upright, -local[1] * local[2] / jnp.where(upright, local[0], 1.0), local[3])
        state = state.at[q : q + 4].set(local.at[3].set(z))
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

    def from_start_frame(self, states: np.ndarray, frames: np.ndarray | None) -> np.ndarray:
        """Trajectories `(batch, T, S)` in frames `(batch, 3)` (x, y, heading of each frame in
        the world) back to the world: turned by the heading, then shifted."""
        if frames is None:
            return states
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
        states = _turned_pairs(np.array(states, dtype=np.float64, copy=True),
                               [(b, b + 1) for b in (self.position, self.velocity)], angle)
        q = self.quaternion
        states[:, q : q + 4] = rotations.turn_about_z_numpy(states[:, q : q + 4], angle)
        return states


class PlanarFrame(AbstractFrame):
    """`T_0` for a body moved by slide joints along the horizontal axes, and where it slides
    along both by a hinge about the vertical after them (paper sec. 3.2): on flat ground its
    horizontal position (and that heading) change nothing in its future motion.

    - gymnasium's walker-style models (slide x, slide z, hinge about y): only world x is
      horizontal and free, so only it is removed; height and pitch stay.
    - a swimmer-style model (slide x, slide y, hinge about z): position and heading are
      removed, the slide velocities turned into the heading frame, and the outputs'
      position and velocity changes turned back.

    `slides`: state indices of the horizontal slides' positions, `axes` the world axis of
    each (0: x, 1: y), `slide_velocities` their velocities; `heading`, `heading_velocity`:
    the vertical hinge's (-1: none; only with slides along x and y, in that order);
    `change_slides`, `change_slide_velocities`: where those sit in a state change.
    """

    kind: ClassVar[str] = "planar"
    slides: tuple[int, ...] = eqx.field(static=True)
    axes: tuple[int, ...] = eqx.field(static=True)
    slide_velocities: tuple[int, ...] = eqx.field(static=True)
    heading: int = eqx.field(static=True, default=-1)
    heading_velocity: int = eqx.field(static=True, default=-1)
    change_slides: tuple[int, ...] = eqx.field(static=True, default=())
    change_slide_velocities: tuple[int, ...] = eqx.field(static=True, default=())

    def __call__(self, state):
        state = state.at[jnp.asarray(self.slides, dtype=jnp.int32)].set(0.0)
        if self.heading < 0:
            return state
        angle = state[self.heading]
        vx, vy = self.slide_velocities
        turned = rotations.rotate_z(-angle, jnp.stack([state[vx], state[vy], 0.0 * angle]))
        return state.at[self.heading].set(0.0).at[vx].set(turned[0]).at[vy].set(turned[1])

    def _turn(self, state, change, sign: float):
        if self.heading < 0:
            return change
        angle = sign * state[self.heading]
        for x, y in (self.change_slides, self.change_slide_velocities):
            turned = rotations.rotate_z(angle, jnp.stack([change[x], change[y], 0.0 * angle]))
            change = change.at[x].set(turned[0]).at[y].set(turned[1])
        return change

    def change_to_local(self, state, change):
        return self._turn(state, change, -1.0)

    def change_to_world(self, state, change):
        return self._turn(state, change, 1.0)

    # -- whole trajectories, in float64 numpy (as `LocalFrame`'s) ----------------------------
    def to_start_frame(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States `(batch, S)` moved to their own start frame (horizontal position 0, heading
        0), and the frames `(batch, 3)`: x, y, heading (0 where the model has none)."""
        states = np.asarray(states, dtype=np.float64)
        frames = np.zeros((len(states), 3))
        for index, axis in zip(self.slides, self.axes):
            frames[:, axis] = states[:, index]
        if self.heading >= 0:
            frames[:, 2] = states[:, self.heading]
        return self.into_frames(states[:, None], frames)[:, 0], frames

    def into_frames(self, states: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """World trajectories `(batch, T, S)` expressed in frames `(batch, 3)`: shifted
        back, then turned back."""
        states = np.array(states, dtype=np.float64, copy=True)
        for index, axis in zip(self.slides, self.axes):
            states[..., index] -= frames[:, None, axis]
        return self._turned(states, -frames[:, 2])

    def from_start_frame(self, states: np.ndarray, frames: np.ndarray | None) -> np.ndarray:
        """Trajectories `(batch, T, S)` in frames `(batch, 3)` back to the world: turned, then
        shifted."""
        if frames is None:
            return states
        states = self._turned(np.array(states, dtype=np.float64, copy=True), frames[:, 2])
        for index, axis in zip(self.slides, self.axes):
            states[..., index] += frames[:, None, axis]
        return states

    def _turned(self, states: np.ndarray, angle: np.ndarray) -> np.ndarray:
        """Trajectories `(batch, T, S)` turned by `angle` `(batch,)` about the vertical through
        the world origin (no heading: unchanged)."""
        if self.heading < 0:
            return states
        states = _turned_pairs(states, [self.slides, self.slide_velocities], angle[:, None])
        states[..., self.heading] += angle[:, None]
        return states


class NodeFrame(AbstractFrame):
    """`T_0` for a body of point masses free in space (the dolphin; paper sec. 3.2): nothing
    outside it (no gravity, still water) tells one place or orientation from another, so the
    network sees the nodes in the body's own frame, centred on their mean and turned by the
    frame its nodes carry: the forward axis from the mean of the `back` nodes to the mean of
    the `front` nodes, the up axis from the mean of `below` to the mean of `above` (made
    orthogonal); its outputs are turned back.

    State and change alike are `nodes` positions, then `nodes` velocities.
    """

    kind: ClassVar[str] = "point-masses"
    nodes: int = eqx.field(static=True)
    front: tuple[int, ...] = eqx.field(static=True)
    back: tuple[int, ...] = eqx.field(static=True)
    below: tuple[int, ...] = eqx.field(static=True)
    above: tuple[int, ...] = eqx.field(static=True)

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

    def split(self, a):
        """Positions and velocities `(nodes, 3)` each of a state or state change."""
        return a[: 3 * self.nodes].reshape(self.nodes, 3), a[3 * self.nodes :].reshape(self.nodes, 3)

    def __call__(self, state):
        r = self.axes(state)
        x, v = self.split(state)
        return jnp.concatenate([((x - jnp.mean(x, axis=0)) @ r).reshape(-1), (v @ r).reshape(-1)])

    def change_to_local(self, state, change):
        r = self.axes(state)
        dx, dv = self.split(change)
        return jnp.concatenate([(dx @ r).reshape(-1), (dv @ r).reshape(-1)])

    def change_to_world(self, state, change):
        r = self.axes(state)
        dx, dv = self.split(change)
        return jnp.concatenate([(dx @ r.T).reshape(-1), (dv @ r.T).reshape(-1)])


_FRAMES: dict[str, type[AbstractFrame]] = {f.kind: f for f in (TZero, LocalFrame, PlanarFrame, NodeFrame)}


def frame_from_json(d: dict) -> AbstractFrame:
    """The frame `AbstractFrame.to_json` wrote."""
    cls = _FRAMES[d["kind"]]
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k != "kind"}
    return cls(**fields)
