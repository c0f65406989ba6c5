"""Emulation next to the physics: `compare` over a short horizon, frame-rate resampling."""

import numpy as np

from neuroanimator.emulate import compare, resample


def test_emulator_rollout_stays_close_to_physics_over_a_short_horizon(trained, active_model, rng):
    """Over 2 s (4 super steps) after a release from up to horizontal -- the hardest, most
    energetic part of the motion -- this small emulator (20k examples, 60 epochs) tracks MuJoCo
    far better than the "nothing moves" guess: measured mean |error| 0.28 against 0.80."""
    emulator, _, _ = trained
    s0 = active_model.sample_initial_states(rng, 20, angle_range=(-np.pi / 2, np.pi / 2), velocity_range=(0, 0))
    u = rng.uniform(-1, 1, size=(20, 4, 3))
    result = compare(active_model, emulator, s0, u)
    still = np.abs(result.physical - s0[:, None]).mean()
    assert result.error.mean() < 0.4
    assert result.error.mean() < 0.5 * still


def test_resample_interpolates_linearly_to_the_frame_rate():
    states = np.array([[0.0, 10.0], [1.0, 20.0], [3.0, 20.0]])
    frames = resample(states, 0.5, 4)  # 1 s at 4 fps: t = 0, .25, .5, .75, 1
    np.testing.assert_allclose(frames[:, 0], [0, 0.5, 1, 2, 3])
    np.testing.assert_allclose(frames[:, 1], [10, 15, 20, 20, 20])
