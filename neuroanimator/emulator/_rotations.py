"""Unit quaternions `(w, x, y, z)` (MuJoCo's order) for one sample, in JAX.

An orientation is never updated by adding to a quaternion: a rotation change is a rotation
vector composed onto it (`compose`), the inverse being `difference`. Both work in the body
frame, as MuJoCo's free-joint angular velocity does.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

# Below this rotation angle (rad) the series forms are used: sin(a)/a and its inverse lose
# all precision in float32 near 0.
_SMALL_ANGLE = 1e-4


def multiply(a, b):
    """The Hamilton product `a * b` (rotate by `b`, then by `a`, in world terms)."""
    aw, ax, ay, az = a[0], a[1], a[2], a[3]
    bw, bx, by, bz = b[0], b[1], b[2], b[3]
    return jnp.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])


def conjugate(q):
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def normalise(q):
    return q / jnp.linalg.norm(q)


def from_rotation_vector(r):
    """The unit quaternion of rotation vector `r` (axis times angle), shape `(3,) -> (4,)`."""
    angle = jnp.sqrt(jnp.sum(r * r))
    small = angle < _SMALL_ANGLE
    safe = jnp.where(small, 1.0, angle)
    scale = jnp.where(small, 0.5 - angle**2 / 48.0, jnp.sin(0.5 * safe) / safe)
    return jnp.concatenate([jnp.cos(0.5 * angle)[None], scale * r])


def to_rotation_vector(q):
    """The rotation vector of unit quaternion `q`, angle in [0, pi] (q and -q alike)."""
    q = jnp.where(q[0] < 0, -q, q)
    v = q[1:]
    s = jnp.sqrt(jnp.sum(v * v))
    angle = 2.0 * jnp.arctan2(s, q[0])
    small = s < 0.5 * _SMALL_ANGLE
    safe = jnp.where(small, 1.0, s)
    scale = jnp.where(small, 2.0 / jnp.maximum(q[0], 1e-12), angle / safe)
    return scale * v


def compose(q, r):
    """`q` turned by the body-frame rotation vector `r`: `q * exp(r)`, renormalised."""
    return normalise(multiply(q, from_rotation_vector(r)))


def difference(q, q_next):
    """The body-frame rotation vector `r` with `compose(q, r) == q_next`."""
    return to_rotation_vector(multiply(conjugate(q), q_next))


def to_matrix(q):
    """The rotation matrix `(3, 3)` of unit quaternion `q`: body axes as columns in world."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
    ])


def from_matrix(m):
    """The unit quaternion (w >= 0) of rotation matrix `m` `(3, 3)`."""
    w = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2]))
    x = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) * jnp.sign(m[2, 1] - m[1, 2])
    y = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) * jnp.sign(m[0, 2] - m[2, 0])
    z = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) * jnp.sign(m[1, 0] - m[0, 1])
    return normalise(jnp.stack([w, x, y, z]))


def yaw(q):
    """Heading about the world z axis: the angle of the body x axis projected on the ground."""
    m = to_matrix(q)
    return jnp.arctan2(m[1, 0], m[0, 0])


def yaw_numpy(q):
    """`yaw` in float64 numpy, for quaternions `(..., 4)` outside JAX (start frames, errors)."""
    w, x, y, z = np.moveaxis(np.asarray(q, np.float64), -1, 0)
    return np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def about_z(angle):
    """The unit quaternion of a rotation by `angle` about the world z axis."""
    zero = jnp.zeros_like(angle)
    return jnp.stack([jnp.cos(0.5 * angle), zero, zero, jnp.sin(0.5 * angle)])


def rotate_z(angle, v):
    """Vector `v` `(3,)` rotated by `angle` about the z axis."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
