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
