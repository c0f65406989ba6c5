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
