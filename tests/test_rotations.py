"""Rotations: rotation vectors composed onto quaternions, not added, and differences taken back."""

import jax.numpy as jnp
import numpy as np
from helpers import ROUND_TRIP_TOLERANCE

from neuroanimator import rotations


def test_rotation_vector_compose_and_difference_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rotations.normalise(jnp.asarray(rng.normal(size=4), jnp.float32))
        r = rng.normal(size=3) * rng.choice([1e-6, 0.1, 2.0])
        r = jnp.asarray(r * min(1.0, 3.0 / np.linalg.norm(r)), jnp.float32)  # angles below pi are unique
        q1 = rotations.compose(q, r)
        assert abs(float(jnp.linalg.norm(q1)) - 1) < ROUND_TRIP_TOLERANCE
        assert jnp.max(jnp.abs(rotations.difference(q, q1) - r)) < 1e-4 * max(1.0, float(jnp.linalg.norm(r)))


def test_derivatives_at_no_rotation_are_finite_and_right():
    """At a zero rotation vector (a corrected rollout's zero offset) and the identity, the
    derivatives are the small-angle ones, not the NaN of a square root's derivative at 0."""
    import jax

    d = jax.jacobian(rotations.from_rotation_vector)(jnp.zeros(3, jnp.float32))
    np.testing.assert_allclose(d, np.vstack([np.zeros((1, 3)), 0.5 * np.eye(3)]), atol=1e-7)
    d = jax.jacobian(rotations.to_rotation_vector)(jnp.asarray([1.0, 0.0, 0.0, 0.0], jnp.float32))
    np.testing.assert_allclose(d, np.hstack([np.zeros((3, 1)), 2.0 * np.eye(3)]), atol=1e-7)
    # and away from it, the plain norm's
    r = jnp.asarray([0.3, -0.2, 0.1], jnp.float32)
    q = jnp.concatenate([jnp.cos(0.5 * jnp.linalg.norm(r))[None], jnp.sin(0.5 * jnp.linalg.norm(r)) * r / jnp.linalg.norm(r)])
    np.testing.assert_allclose(jax.jacobian(rotations.from_rotation_vector)(r), jax.jacobian(
        lambda r: jnp.concatenate([jnp.cos(0.5 * jnp.linalg.norm(r))[None],
                                   jnp.sin(0.5 * jnp.linalg.norm(r)) * r / jnp.linalg.norm(r)]))(r), atol=1e-6)
    np.testing.assert_allclose(rotations.from_rotation_vector(r), q, atol=1e-7)


def test_centred_matrix_is_the_matrix_minus_identity_and_keeps_small_entries():
    rng = np.random.default_rng(3)
    for q in rng.normal(size=(20, 4)):
        q = jnp.asarray(q / np.linalg.norm(q))
        np.testing.assert_allclose(rotations.to_matrix_centred(q) + jnp.eye(3), rotations.to_matrix(q), atol=1e-6)
    small = jnp.asarray([1.0, 1e-4, -2e-4, 0.0], jnp.float32)  # 0.02 degrees of tilt
    centred = np.asarray(rotations.to_matrix_centred(small))
    exact = -2 * (2e-4) ** 2
    assert abs(centred[0, 0] - exact) < 1e-6 * abs(exact)  # float32 keeps the entry's own digits
    plain = float(np.asarray(rotations.to_matrix(small))[0, 0]) - 1.0  # one float32 step below 1
    assert abs(plain - exact) > 0.2 * abs(exact)


def test_the_gathered_product_matrix_and_heading_are_the_written_out_formulas():
    """`multiply`, `to_matrix_centred`, `yaw` and `rotate_z` gather their terms (a few
    operations to compile in place of dozens); the numbers are the formulas written out, and
    `turn_about_z` is `multiply` by `about_z`."""
    rng = np.random.default_rng(5)
    for a, b in rng.normal(size=(20, 2, 4)):
        aw, ax, ay, az = a
        bw, bx, by, bz = b
        product = [aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                   aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw]
        np.testing.assert_allclose(rotations.multiply(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)),
                                   product, rtol=1e-5, atol=1e-5)
        w, x, y, z = a = a / np.linalg.norm(a)
        matrix = [[-2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), -2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), -2 * (x * x + y * y)]]
        np.testing.assert_allclose(rotations.to_matrix_centred(jnp.asarray(a, jnp.float32)), matrix, atol=1e-6)
        assert abs(float(rotations.yaw(jnp.asarray(a, jnp.float32))) - rotations.yaw_numpy(a)) < 1e-5
        angle, v = b[0], b[1:]
        turned = [np.cos(angle) * v[0] - np.sin(angle) * v[1], np.sin(angle) * v[0] + np.cos(angle) * v[1], v[2]]
        np.testing.assert_allclose(rotations.rotate_z(jnp.float32(angle), jnp.asarray(v, jnp.float32)), turned,
                                   rtol=1e-5, atol=1e-5)
        # `turn_about_z` is the product by `about_z` written out
        turn = rotations.multiply(rotations.about_z(jnp.float32(angle)), jnp.asarray(a, jnp.float32))
        np.testing.assert_allclose(rotations.turn_about_z(jnp.asarray(a, jnp.float32), jnp.float32(angle)), turn,
                                   rtol=0, atol=2e-7)
