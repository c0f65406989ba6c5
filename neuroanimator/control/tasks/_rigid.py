"""Rigid bodies' heading and tilt, from the root quaternion (w, x, y, z): the terms and errors
the truck and lander tasks share."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ...rotations import wrap_angle_numpy
from .._objective import Squares


def heading_vector(q):
    """The body x axis projected on the ground, unit: `(cos yaw, sin yaw)`."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    v = jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)], -1)
    return v / jnp.sqrt(jnp.sum(v * v, -1, keepdims=True) + 1e-12)


def up_tilt(q):
    """The body z axis's horizontal components (0, 0 when upright)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack([2 * (x * z + w * y), 2 * (y * z - w * x)], -1)


def tilt_angle(q) -> float:
    """Angle between the body's z axis and the vertical."""
    _, x, y, _ = np.asarray(q)
    return float(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0)))


def angle_error(a, b) -> float:
    return float(np.abs(np.arctan2(np.sin(a - b), np.cos(a - b))))


def heading_term(root, heading, scale) -> Squares:
    """The final heading against `heading` (rad), in units of `scale`; `root` is the layout's
    `frame.root` (position, quaternion, velocity, angular velocity indices)."""
    target = jnp.stack([jnp.cos(heading), jnp.sin(heading)]).astype(jnp.float32)
    return Squares(lambda states, controls, end: (heading_vector(states[end, root[1]:root[1] + 4]) - target) / scale)


def at_rest_term(indices, scale) -> Squares:
    """The final state's `indices` (velocities) against zero, in units of `scale`."""
    indices = jnp.asarray(indices)
    return Squares(lambda states, controls, end: states[end, indices] / scale)


def place_distance(goals, goal, metres_per_radian: float = 2.0) -> np.ndarray:
    """How far goals `(L, 3)` of a place and heading (x, y, heading) are from `goal`: the
    distance between the places, with each radian of heading (wrapped) counted as
    `metres_per_radian`."""
    goals, goal = np.asarray(goals, np.float64), np.asarray(goal, np.float64)
    turn = wrap_angle_numpy(goals[:, 2] - goal[2])
    return np.sqrt(np.sum((goals[:, :2] - goal[:2]) ** 2, axis=-1) + (metres_per_radian * turn) ** 2)
