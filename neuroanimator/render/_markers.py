"""Goal markers: what a control task draws into its videos, glTF files and the browser viewer
so that a viewer can see whether the goal was met (the parking spot and heading, the landing
spot, the pendulum's goal pose as a ghost, the dolphin's heading)."""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

GOAL_RGBA = (0.9, 0.15, 0.75, 0.6)  # translucent magenta: the goal, unlike any model colour
KINDS = ("spot", "arrow", "pose")


@dataclasses.dataclass(frozen=True)
class Marker:
    """A goal marker in world coordinates (z up, metres).

    - `spot`: a flat disc of radius `size` lying on the ground, centred at `position`.
    - `arrow`: a horizontal arrow `size` long from `position` along the heading `yaw` (rad
      from +x towards +y).
    - `pose`: the model itself at the state `state`, drawn translucent (a ghost).
    """

    kind: Literal["spot", "arrow", "pose"]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    size: float = 1.0
    rgba: tuple[float, float, float, float] = GOAL_RGBA
    state: tuple[float, ...] | None = None

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"marker kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.kind == "pose" and self.state is None:
            raise ValueError("a pose marker needs the state to draw")
        if len(self.position) != 3 or len(self.rgba) != 4:
            raise ValueError("a marker's position has 3 values and its rgba 4")
        object.__setattr__(self, "position", tuple(float(v) for v in self.position))
        object.__setattr__(self, "rgba", tuple(float(v) for v in self.rgba))
        if self.state is not None:
            object.__setattr__(self, "state", tuple(float(v) for v in np.asarray(self.state).reshape(-1)))

    @property
    def direction(self) -> np.ndarray:
        """The arrow's unit direction (horizontal)."""
        return np.array([np.cos(self.yaw), np.sin(self.yaw), 0.0])

    def extent(self) -> np.ndarray:
        """Points `(k, 3)` whose box holds the marker on the ground: a spot's square round
        its disc, an arrow's tail and tip; none for a pose (the model's own bodies)."""
        p = np.asarray(self.position)
        if self.kind == "spot":
            return np.array([p - [self.size, self.size, 0.0], p + [self.size, self.size, 0.0]])
        if self.kind == "arrow":
            return np.array([p, p + self.size * self.direction])
        return np.zeros((0, 3))

    def to_json(self) -> dict:
        """The marker as JSON data (glTF extras, summary.json)."""
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


def markers_extent(markers) -> np.ndarray:
    """Every marker's `Marker.extent` points together, `(k, 3)`."""
    return np.concatenate([np.zeros((0, 3)), *(marker.extent() for marker in markers)])


def markers_from_json(items) -> tuple[Marker, ...]:
    """`Marker.to_json` read back."""
    fields = {f.name for f in dataclasses.fields(Marker)}
    markers = []
    for item in items:
        values: dict = {k: tuple(v) if isinstance(v, list) else v for k, v in item.items() if k in fields}
        markers.append(Marker(**values))
    return tuple(markers)
