"""What a physical model's or an emulator's state and inputs are (`Layout`), and the checks
and helpers that every stepper shares.

A stepper advances many trajectories at once:

    simulate(initial_states, controls, forces) -> states

- `initial_states`: shape `(batch, state_size)`.
- `controls`: shape `(batch, steps, control_size)`, one control vector per step.
- `forces`: shape `(batch, steps, force_size)`, one external-force vector per step.
- returns the states after each step, shape `(batch, steps, state_size)`.

A physical model's step is its simulator timestep `dt`; an emulator's step is the super
timestep `DT = n * dt`. `hold` repeats super-step inputs so that the two can be driven by the
same controls, and `every_super_step` picks a physical run's states at the super steps.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from .._errors import NeuroAnimatorError
from ..rotations import wrap_angle_numpy
from ._frames import AbstractFrame, LocalFrame, NodeFrame, PlanarFrame, TZero, frame_from_json


@dataclasses.dataclass(frozen=True)
class Group:
    """A named group of input or state variables (paper Fig. 5: state, force, control)."""

    name: str
    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    @property
    def size(self) -> int:
        return len(self.names)

    def to_json(self) -> dict:
        return {"name": self.name, "names": list(self.names), "low": list(self.low), "high": list(self.high)}

    @classmethod
    def from_json(cls, d: dict) -> Group:
        return cls(d["name"], tuple(d["names"]), tuple(d["low"]), tuple(d["high"]))


# The frame of a model fixed in the world; a frame is an immutable module, so one serves every layout.
_WORLD = TZero()


@dataclasses.dataclass(frozen=True)
class Layout:
    """What a stepper's state and inputs are: the groups, which state entries are angles and
    quaternions, and the model's local frame `T_0`."""

    state: Group
    control: Group
    force: Group
    # Indices into the state of hinge angles: a value and the same value + 2*pi are one
    # physical state, so emulator inputs see them through sin/cos.
    angle_indices: tuple[int, ...]
    # Start indices into the state of unit quaternions (w, x, y, z): free and ball joints.
    quaternion_indices: tuple[int, ...] = ()
    # How many leading state entries are positions (the rest are velocities); None: half.
    position_size: int | None = None
    # `T_0`: what leaves the model's dynamics unchanged (see `physics.AbstractFrame`).
    frame: AbstractFrame = _WORLD
    # Indices into the state of slide joints' positions and velocities (metres and m/s,
    # where other joints' are radians and rad/s): how fidelity reports group the state.
    slide_indices: tuple[int, ...] = ()

    def to_json(self) -> dict:
        return {
            "state": self.state.to_json(),
            "control": self.control.to_json(),
            "force": self.force.to_json(),
            "angle_indices": list(self.angle_indices),
            "quaternion_indices": list(self.quaternion_indices),
            "position_size": self.position_size,
            "frame": self.frame.to_json(),
            **({"slide_indices": list(self.slide_indices)} if self.slide_indices else {}),
        }

    @classmethod
    def from_json(cls, d: dict) -> Layout:
        quaternions = tuple(d.get("quaternion_indices", ()))
        layout = cls(
            Group.from_json(d["state"]),
            Group.from_json(d["control"]),
            Group.from_json(d["force"]),
            tuple(d["angle_indices"]),
            quaternions,
            d.get("position_size"),
            slide_indices=tuple(d.get("slide_indices", ())),
        )
        if "frame" in d:
            return dataclasses.replace(layout, frame=frame_from_json(d["frame"]))
        # Files written before frames were stored name the free root or the node frame.
        if d.get("root") is not None:
            return dataclasses.replace(layout, frame=layout.free_body_frame(*d["root"]))
        if d.get("body_frame") is not None:
            front, back, below, above = (tuple(g) for g in d["body_frame"])
            return dataclasses.replace(layout, frame=NodeFrame(layout.state.size // 6, front, back, below, above))
        return layout

    def free_body_frame(self, position: int, quaternion: int, velocity: int, angular_velocity: int) -> LocalFrame:
        """The `LocalFrame` of a free root body at these state indices."""
        return LocalFrame(position, quaternion, velocity, angular_velocity,
                          self.change_index(position), self.change_index(velocity))

    def planar_frame(self, slides: tuple[int, ...], axes: tuple[int, ...], slide_velocities: tuple[int, ...],
                     heading: int = -1, heading_velocity: int = -1) -> PlanarFrame:
        """The `PlanarFrame` of a root moved by slides at these state indices."""
        return PlanarFrame(tuple(slides), tuple(axes), tuple(slide_velocities), heading, heading_velocity,
                           tuple(self.change_index(i) for i in slides),
                           tuple(self.change_index(i) for i in slide_velocities))

    def change_index(self, state_index: int) -> int:
        """Where a state entry (not inside a quaternion) sits in a state change, in which each
        quaternion's 4 entries are replaced by a 3-entry rotation vector."""
        return state_index - sum(1 for q in self.quaternion_indices if q < state_index)

    @property
    def change_size(self) -> int:
        """The size of a state change: each quaternion's 4 entries are a 3-entry rotation vector."""
        return self.state.size - len(self.quaternion_indices)

    @property
    def change_names(self) -> tuple[str, ...]:
        """Names of the entries of a state change: a quaternion `j.qw..qz` becomes `j.rx..rz`."""
        names, i = [], 0
        for q in sorted(self.quaternion_indices):
            names += list(self.state.names[i:q])
            stem = self.state.names[q].rsplit(".", 1)[0]
            names += [f"{stem}.r{c}" for c in "xyz"]
            i = q + 4
        return tuple(names + list(self.state.names[i:]))


def state_groups(layout: Layout) -> dict[str, list[int]]:
    """Entries of a state change by kind and unit: the free root's position (m),
    orientation (rad), velocity (m/s) and angular velocity (rad/s); the other joints'
    positions and velocities, hinge angles (rad) apart from the rest (slides, and the
    point masses of a deformable body: m)."""
    names = layout.change_names
    size = len(names)
    groups = {}
    taken = set()
    if isinstance(layout.frame, LocalFrame):
        p, q, v, w = layout.frame.root
        for label, start in (("position (m)", layout.change_index(p)), ("orientation (rad)", layout.change_index(q)),
                             ("velocity (m/s)", layout.change_index(v)),
                             ("angular velocity (rad/s)", layout.change_index(w))):
            groups[label] = list(range(start, start + 3))
            taken.update(groups[label])
    positions = layout.position_size if layout.position_size is not None else layout.state.size // 2
    first_velocity = layout.change_index(positions)
    # Metres and m/s: slides, and a body of point masses; radians and rad/s: the other joints.
    slides = range(layout.state.size) if isinstance(layout.frame, NodeFrame) else layout.slide_indices
    linear = {layout.change_index(i) for i in slides}
    position = [i for i in range(first_velocity) if i not in taken]
    velocity = [i for i in range(first_velocity, size) if i not in taken]
    for label, idx in (("joint positions (rad)", [i for i in position if i not in linear]),
                       ("positions (m)", [i for i in position if i in linear]),
                       ("joint velocities (rad/s)", [i for i in velocity if i not in linear]),
                       ("velocities (m/s)", [i for i in velocity if i in linear])):
        if idx:
            groups[label] = idx
    return groups


def state_scale_by_group(layout: Layout, scale: np.ndarray) -> np.ndarray:
    """Per-state-entry scales `(state_size,)` pooled within each `state_groups` group: every
    entry of a group gets the root mean square of the group's scales, so that an error
    measured against them counts in the group's own unit (metres, radians, m/s, rad/s)
    whatever the spread of each entry. A quaternion's four entries belong to its rotation
    vector's group."""
    scale = np.array(scale, dtype=np.float64, copy=True)
    members: dict[int, list[int]] = {}  # change index -> the state entries it stands for
    for i in range(layout.state.size):
        quaternion = next((q for q in layout.quaternion_indices if q <= i < q + 4), None)
        members.setdefault(layout.change_index(quaternion) if quaternion is not None else layout.change_index(i),
                           []).append(i)
    for indices in state_groups(layout).values():
        entries = sorted({i for c in indices for i in members.get(c, [])})
        if entries:
            scale[entries] = np.sqrt(np.mean(scale[entries] ** 2))
    return scale


def hold(inputs: np.ndarray, n: int) -> np.ndarray:
    """Hold each super-step input constant over `n` simulator steps.

    - `inputs`: shape `(batch, super_steps, size)`; returns `(batch, super_steps * n, size)`.
    """
    return np.repeat(np.asarray(inputs), n, axis=1)


def every_super_step(states: np.ndarray, n: int, initial_states: np.ndarray | None = None) -> np.ndarray:
    """The states at the end of each super timestep of a physical run.

    - `states`: `(..., steps, S)`, the state after each simulator step (as `simulate` returns
      them); returns `(..., steps // n, S)`, or with `initial_states` `(..., S)` put first,
      `(..., steps // n + 1, S)`: the super-step states from time 0.
    """
    states = np.asarray(states)
    picked = states[..., n - 1 :: n, :]
    if initial_states is None:
        return picked
    return np.concatenate([np.asarray(initial_states, picked.dtype)[..., None, :], picked], axis=-2)


def check_inputs(layout: Layout, initial_states, controls, forces, steps: int | None = None):
    """Validate the shapes and values of `simulate` inputs; returns float64 numpy arrays.

    `controls` or `forces` may be `None` where the group is empty (or to mean zeros).
    Raises `NeuroAnimatorError` with a one-line message on a wrong shape or a NaN/inf.
    """
    s = np.asarray(initial_states, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != layout.state.size:
        raise NeuroAnimatorError(
            f"initial states must have shape (batch, {layout.state.size}), got {s.shape}"
        )
    batch = s.shape[0]
    out = [s]
    for group, arr in ((layout.control, controls), (layout.force, forces)):
        if arr is None:
            if steps is None:
                raise NeuroAnimatorError(f"{group.name} inputs are required to know the number of steps")
            arr = np.zeros((batch, steps, group.size))
        arr = np.asarray(arr, dtype=np.float64)
        if arr.ndim != 3 or arr.shape[0] != batch or arr.shape[2] != group.size:
            raise NeuroAnimatorError(
                f"{group.name} inputs must have shape ({batch}, steps, {group.size}), got {arr.shape}"
            )
        if steps is None:
            steps = arr.shape[1]
        elif arr.shape[1] != steps:
            raise NeuroAnimatorError(
                f"{group.name} inputs cover {arr.shape[1]} steps, expected {steps}"
            )
        out.append(arr)
    for name, arr in zip(("initial states", "controls", "forces"), out):
        if not np.all(np.isfinite(arr)):
            raise NeuroAnimatorError(f"{name} contain NaN or infinite values")
    return normalise_quaternions(layout, out[0]), out[1], out[2]


# A quaternion this far from unit length is normalised with a warning; float32 round-off
# (1e-7) and a few integration steps stay well inside it.
QUATERNION_TOLERANCE = 1e-4


def normalise_quaternions(layout: Layout, states: np.ndarray) -> np.ndarray:
    """States with every orientation quaternion scaled to unit length.

    A quaternion off unit length by more than `QUATERNION_TOLERANCE` is normalised with a
    warning (it still names an orientation); a zero one is refused with a one-line error.
    """
    if not layout.quaternion_indices:
        return states
    states = np.array(states, dtype=np.float64, copy=True)
    for q in layout.quaternion_indices:
        norm = np.linalg.norm(states[..., q : q + 4], axis=-1, keepdims=True)
        if np.any(norm < 1e-6):
            raise NeuroAnimatorError(f"state entries {q}..{q + 3} ({layout.state.names[q]}...) are a zero quaternion")
        if np.any(np.abs(norm - 1) > QUATERNION_TOLERANCE):
            warnings.warn(f"quaternion {layout.state.names[q]}... is not unit length "
                          f"(norm {float(norm.reshape(-1)[np.argmax(np.abs(norm - 1))]):.4g}); normalised", stacklevel=3)
        states[..., q : q + 4] /= norm
    return states


def wrap_angle_differences(layout: Layout, difference: np.ndarray) -> np.ndarray:
    """Wrap the hinge-angle entries of a state difference into (-pi, pi].

    `difference` is state-sized, or change-sized (quaternions as rotation vectors) for a
    model with quaternions."""
    d = np.array(difference, dtype=np.float64, copy=True)
    idx = list(layout.angle_indices)
    if layout.quaternion_indices and d.shape[-1] != layout.state.size:
        idx = [layout.change_index(i) for i in idx]
    if idx:
        d[..., idx] = wrap_angle_numpy(d[..., idx])
    return d
