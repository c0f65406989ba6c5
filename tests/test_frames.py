"""The local frame `T_0` (`LocalFrame`): its round trips, and the equivariance it gives emulation."""

import jax
import jax.numpy as jnp
import numpy as np
from helpers import ROUND_TRIP_TOLERANCE

from neuroanimator import rotations
from neuroanimator.emulator import TDelta

# One compiled float32 step 100 m from the origin: positions carry ~1e-5 m of rounding each.
EQUIVARIANCE_TOLERANCE = 2e-3
# `simulate` moves each trajectory to its start frame in float64 first, so a far, turned start
# gives the emulator the same numbers: what is left is float64 rounding of the transforms.
SIMULATE_EQUIVARIANCE_TOLERANCE = 1e-6


def _move(layout, state, heading, shift):
    """A state turned by `heading` about the vertical and moved by `shift` (3,)."""
    p, q, v, _ = layout.frame.root
    state = jnp.asarray(state)
    state = state.at[p : p + 3].set(rotations.rotate_z(heading, state[p : p + 3]) + shift)
    state = state.at[q : q + 4].set(rotations.multiply(rotations.about_z(heading), state[q : q + 4]))
    return state.at[v : v + 3].set(rotations.rotate_z(heading, state[v : v + 3]))


def test_tdelta_and_local_frame_round_trip(lander, truck):
    rng = np.random.default_rng(1)
    for model in (lander, truck):
        layout = model.layout
        delta, frame = TDelta(layout.quaternion_indices), layout.frame
        s, s1 = (jnp.asarray(x, jnp.float32) for x in model.sample_initial_states(rng, 2))
        change = delta(s, s1)
        assert change.shape == (layout.state.size - 1,)
        assert jnp.max(jnp.abs(delta.inverse(s, change) - s1)) < ROUND_TRIP_TOLERANCE
        back = frame.change_to_world(s, frame.change_to_local(s, change))
        assert jnp.max(jnp.abs(back - change)) < ROUND_TRIP_TOLERANCE
        # the local state forgets horizontal position and heading
        moved = _move(layout, s, 2.1, jnp.array([100.0, -40.0, 0.0]))
        assert jnp.max(jnp.abs(frame(moved) - frame(s))) < 1e-4


def test_emulation_is_equivariant_with_local_frame(lander, lander_emulator):
    layout = lander.layout
    s0 = jnp.asarray(lander.sample_initial_states(np.random.default_rng(2), 1)[0], jnp.float32)
    u = jnp.asarray(np.random.default_rng(3).uniform(0, 1, (40, 4)) * [1, 0.3, 0.3, 0.3], jnp.float32)
    f = jnp.zeros((40, 0))
    heading, shift = 0.9, jnp.array([70.0, -70.0, 0.0])  # about 100 m away, turned
    original = lander_emulator.rollout(s0, u, f)
    moved = lander_emulator.rollout(_move(layout, s0, heading, shift), u, f)
    expected = jax.vmap(lambda s: _move(layout, s, heading, shift))(original)
    assert jnp.max(jnp.abs(moved - expected)) < EQUIVARIANCE_TOLERANCE


def test_simulate_far_away_equals_transformed_original(lander, lander_emulator):
    """Over 300 super steps (150 s), long enough for float32 differences to grow in a
    sensitive emulation, a trajectory started far away and turned is the near one, moved."""
    frame = lander.layout.frame
    s0 = lander.sample_initial_states(np.random.default_rng(7), 3)
    u = np.random.default_rng(8).uniform(0, 1, (3, 300, 4)) * [1, 0.3, 0.3, 0.3]
    # each start moved to (x, y) and turned to a heading, in float64
    targets = np.array([[70.0, -70.0, 0.9], [-100.0, 5.0, -2.5], [0.0, 100.0, 3.0]])
    far_start = frame.from_start_frame(frame.to_start_frame(s0)[0][:, None], targets)[:, 0]
    near, far = lander_emulator.simulate(s0, u), lander_emulator.simulate(far_start, u)
    near_in_start = frame.into_frames(near, frame.to_start_frame(s0)[1])
    far_in_start = frame.into_frames(far, targets)
    assert np.max(np.abs(far_in_start - near_in_start)) < SIMULATE_EQUIVARIANCE_TOLERANCE
