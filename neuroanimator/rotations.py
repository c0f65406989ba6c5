"""Rotation maths shared by every package: unit quaternions `(w, x, y, z)` (MuJoCo's
order), rotation vectors and matrices.

The JAX functions take one sample (vmap them); the `*_numpy` functions work on float64
numpy arrays with any leading axes, outside JAX (start frames, sampling, errors).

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


# `multiply` and `to_matrix_centred` gather their terms from constant index tables: a few
# operations to trace and compile in place of dozens of scalar ones, for every rotation a step
# takes, and as fast to run for one trajectory (batched, the product by a rotation about z is
# faster written out: `turn_about_z`). The indices are unsigned, so that JAX adds no
# wrap-around of negative ones. w x y z = 0 1 2 3.
#
# `multiply(a, b)` is `L(a) @ b`, entry (k, j) of the left-multiplication matrix `L(a)` being
# `_PRODUCT_SIGN[k, j] * a[_PRODUCT_INDEX[k, j]]`.
_PRODUCT_INDEX = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]], np.uint32)
_PRODUCT_SIGN = np.array([[1, -1, -1, -1], [1, 1, -1, 1], [1, 1, 1, -1], [1, -1, 1, 1]], np.float32)
# `to_matrix_centred(q)`, row by row: each entry two products `q_i q_j` (at `4 i + j` of the
# outer product) times -2 or 2, which scale exactly, so each is the same float32 number as the
# formula written out.
_MATRIX_INDEX = np.array([[10, 15], [6, 3], [7, 2], [6, 3], [5, 15], [11, 1], [7, 2], [11, 1], [5, 10]], np.uint32)
_MATRIX_SCALE = np.array([[-2, -2], [2, -2], [2, 2], [2, 2], [-2, -2], [2, -2], [2, -2], [2, 2], [-2, -2]],
                         np.float32)
_CONJUGATE = np.array([1, -1, -1, -1], np.float32)
_PERPENDICULAR = np.array([-1, 1], np.float32)  # `rotate_z`: (x, y) turned a quarter, (-y, x)
_TURN_SIGN = np.array([-1, -1, 1, 1], np.float32)  # `turn_about_z`: (z, y, x, w) to (-z, -y, x, w)


def multiply(a, b):
    """The Hamilton product `a * b` (rotate by `b`, then by `a`, in world terms)."""
    return jnp.sum(_PRODUCT_SIGN * a[_PRODUCT_INDEX] * b, axis=1)


def conjugate(q):
    return q * _CONJUGATE


def normalise(q):
    return q / jnp.linalg.norm(q)


def _norm(v):
    """`|v|` with a finite derivative at zero (the plain square root's is 0 times infinity
    there: a NaN, which a corrected rollout's zero offset of a rotation met)."""
    square = jnp.sum(v * v)
    positive = square > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, square, 1.0)), 0.0)


def from_rotation_vector(r):
    """The unit quaternion of rotation vector `r` (axis times angle), shape `(3,) -> (4,)`."""
    angle = _norm(r)
    small = angle < _SMALL_ANGLE
    safe = jnp.where(small, 1.0, angle)
    scale = jnp.where(small, 0.5 - angle**2 / 48.0, jnp.sin(0.5 * safe) / safe)
    return jnp.concatenate([jnp.cos(0.5 * angle)[None], scale * r])


def to_rotation_vector(q):
    """The rotation vector of unit quaternion `q`, angle in [0, pi] (q and -q alike)."""
    q = jnp.where(q[0] < 0, -q, q)
    v = q[1:]
    s = _norm(v)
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
    """The rotation matrix `(3, 3)` of unit quaternion `q`: body axes as columns in world
    (`to_matrix_centred` plus the identity: the same float32 numbers as `1 - 2 (...)`)."""
    return to_matrix_centred(q) + jnp.eye(3, dtype=q.dtype)


def to_matrix_centred(q):
    """`to_matrix(q)` minus the identity, each entry computed without subtracting from 1: near
    the identity a diagonal entry of `to_matrix` rounds to a float32 step of 1 (6e-8), which
    may be all that a slightly tilted body's entry varies by; here it keeps its own precision."""
    products = (q[:, None] * q[None, :]).reshape(16)
    return jnp.sum(_MATRIX_SCALE * products[_MATRIX_INDEX], axis=1).reshape(3, 3)


def from_matrix(m):
    """The unit quaternion (w >= 0) of rotation matrix `m` `(3, 3)`."""
    w = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2]))
    x = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) * jnp.sign(m[2, 1] - m[1, 2])
    y = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) * jnp.sign(m[0, 2] - m[2, 0])
    z = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) * jnp.sign(m[1, 0] - m[0, 1])
    return normalise(jnp.stack([w, x, y, z]))


def yaw(q):
    """Heading about the world z axis: the angle of the body x axis projected on the ground."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.arctan2(2 * (x * y + w * z), -2 * (y * y + z * z) + 1)  # to_matrix(q)[1, 0] and [0, 0]


def yaw_numpy(q):
    """`yaw` in float64 numpy, for quaternions `(..., 4)` outside JAX (start frames, errors)."""
    w, x, y, z = np.moveaxis(np.asarray(q, np.float64), -1, 0)
    return np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def about_z(angle):
    """The unit quaternion of a rotation by `angle` about the world z axis."""
    zero = jnp.zeros_like(angle)
    return jnp.stack([jnp.cos(0.5 * angle), zero, zero, jnp.sin(0.5 * angle)])


def turn_about_z(q, angle):
    """Quaternion `q` turned by `angle` about the world z axis, `multiply(about_z(angle), q)`
    written out as `turn_about_z_numpy` writes it: with `c, s` the cosine and sine of half the
    angle, `(c w - s z, c x - s y, c y + s x, c z + s w)` (to float32 rounding). Batched,
    the general product's gathered table made XLA transpose it in every step: the lander's
    costliest kernel after its network (docs/design.md, Speed)."""
    half = 0.5 * angle
    return jnp.cos(half) * q + jnp.sin(half) * (_TURN_SIGN * q[::-1])


def rotate_z(angle, v):
    """Vector `v` `(3,)` rotated by `angle` about the z axis."""
    xy = v[:2]
    turned = jnp.cos(angle) * xy + jnp.sin(angle) * (_PERPENDICULAR * xy[::-1])  # c x - s y, s x + c y
    return jnp.concatenate([turned, v[2:]])


def matrix_exp(r):
    """Rotation matrix `(3, 3)` of a rotation vector `r` `(3,)` (Rodrigues), smooth at 0."""
    theta2 = jnp.sum(r * r)
    theta = jnp.sqrt(theta2 + 1e-24)
    k = jnp.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    a = jnp.where(theta2 < 1e-8, 1 - theta2 / 6, jnp.sin(theta) / theta)
    b = jnp.where(theta2 < 1e-8, 0.5 - theta2 / 24, (1 - jnp.cos(theta)) / (theta2 + 1e-24))
    return jnp.eye(3) + a * k + b * (k @ k)


def matrix_log(m):
    """Rotation vector `(3,)` of a rotation matrix `m` `(3, 3)` (angles below pi)."""
    cos = jnp.clip((jnp.trace(m) - 1) / 2, -1.0, 1.0)
    theta = jnp.arccos(cos)
    axis = jnp.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    scale = jnp.where(theta < 1e-4, 0.5 + theta**2 / 12, theta / (2 * jnp.sin(theta) + 1e-12))
    return scale * axis


def euler_quaternions_numpy(heading: np.ndarray, roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Unit quaternions `(..., 4)` of `heading` about z after `roll` about x and `pitch`
    about y (arrays of one shape)."""
    half = 0.5 * np.stack([roll, pitch, heading], axis=-1)
    c, s = np.cos(half), np.sin(half)
    cr, cp, cy, sr, sp, sy = c[..., 0], c[..., 1], c[..., 2], s[..., 0], s[..., 1], s[..., 2]
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def about_z_matrix_numpy(angle) -> np.ndarray:
    """Rotation matrices `(..., 3, 3)` by `angle` `(...)` about the z axis."""
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def turn_about_z_numpy(quaternions: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions `(..., 4)` turned by `angle` `(...)` about the world z axis:
    `(cos a/2, 0, 0, sin a/2) * q`."""
    hc, hs = np.cos(0.5 * angle), np.sin(0.5 * angle)
    w, x, y, z = np.moveaxis(np.asarray(quaternions, np.float64), -1, 0)
    return np.stack([hc * w - hs * z, hc * x - hs * y, hc * y + hs * x, hc * z + hs * w], axis=-1)


def multiply_numpy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`multiply` in float64 numpy, for quaternions `(..., 4)`."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, np.float64), -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def from_rotation_vector_numpy(r: np.ndarray) -> np.ndarray:
    """`from_rotation_vector` in float64 numpy, for rotation vectors `(..., 3)`."""
    r = np.asarray(r, np.float64)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    scale = np.where(angle < _SMALL_ANGLE, 0.5 - angle**2 / 48.0, np.sin(0.5 * angle) / np.where(angle > 0, angle, 1.0))
    return np.concatenate([np.cos(0.5 * angle), scale * r], axis=-1)


def normalise_numpy(quaternions: np.ndarray) -> np.ndarray:
    """Quaternions `(..., 4)` scaled to unit length."""
    q = np.asarray(quaternions, np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def wrap_angle_numpy(angle) -> np.ndarray:
    """Angles (any shape) wrapped into (-pi, pi], in float64: the same turn, the short way round."""
    return np.pi - np.mod(np.pi - np.asarray(angle, np.float64), 2 * np.pi)
