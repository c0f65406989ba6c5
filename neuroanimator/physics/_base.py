"""One interface for "a thing that steps": physical models and emulators alike.

A stepper advances many trajectories at once:

    simulate(initial_states, controls, forces) -> states

- `initial_states`: shape `(batch, state_size)`.
- `controls`: shape `(batch, steps, control_size)`, one control vector per step.
- `forces`: shape `(batch, steps, force_size)`, one external-force vector per step.
- returns the states after each step, shape `(batch, steps, state_size)`.

A physical model's step is its simulator timestep `dt`; an emulator's step is the super
timestep `DT = n * dt`. `hold` repeats super-step inputs so that the two can be driven by the
same controls and compared.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np

from .._errors import NeuroAnimatorError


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


@dataclasses.dataclass(frozen=True)
class Layout:
    """What a stepper's state and inputs are: the groups, which state entries are angles."""

    state: Group
    control: Group
    force: Group
    # Indices into the state of hinge angles: a value and the same value + 2*pi are one
    # physical state, so emulator inputs see them through sin/cos.
    angle_indices: tuple[int, ...]

    def to_json(self) -> dict:
        return {
            "state": self.state.to_json(),
            "control": self.control.to_json(),
            "force": self.force.to_json(),
            "angle_indices": list(self.angle_indices),
        }

    @classmethod
    def from_json(cls, d: dict) -> Layout:
        return cls(
            Group.from_json(d["state"]),
            Group.from_json(d["control"]),
            Group.from_json(d["force"]),
            tuple(d["angle_indices"]),
        )


class Stepper(Protocol):
    """The shared interface of physical models and emulators."""

    layout: Layout

    @property
    def dt(self) -> float: ...

    def simulate(self, initial_states, controls, forces): ...


def hold(inputs: np.ndarray, n: int) -> np.ndarray:
    """Hold each super-step input constant over `n` simulator steps.

    - `inputs`: shape `(batch, super_steps, size)`; returns `(batch, super_steps * n, size)`.
    """
    return np.repeat(np.asarray(inputs), n, axis=1)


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
    return out[0], out[1], out[2]


def wrap_angle_differences(layout: Layout, difference: np.ndarray) -> np.ndarray:
    """Wrap the hinge-angle entries of a state difference into (-pi, pi]."""
    d = np.array(difference, dtype=np.float64, copy=True)
    idx = list(layout.angle_indices)
    if idx:
        d[..., idx] = np.pi - np.mod(np.pi - d[..., idx], 2 * np.pi)
    return d
