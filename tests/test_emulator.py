"""The paper's operators, the emulator built from them, and its agreement with physics."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.emulate import compare, resample
from neuroanimator.emulator import AngleEmbedding, Emulator, TDelta, TSigma, load_checkpoint
from neuroanimator.physics import hold

# float32 round trips: (x - m) / s * s + m loses at most a few ulps of max(|x|, |m|).
FLOAT32_ROUND_TRIP = 1e-5


def test_t_sigma_inverse_is_exact(rng):
    x = rng.normal(3.0, 5.0, size=(500, 7)).astype(np.float32)
    for pooled in (False, True):
        sigma = TSigma.fit(x, pooled=pooled)
        y = jax.vmap(sigma)(jnp.asarray(x))
        np.testing.assert_allclose(jax.vmap(sigma.inverse)(y), x, rtol=FLOAT32_ROUND_TRIP, atol=FLOAT32_ROUND_TRIP)
    sigma = TSigma.fit(x)
    y = np.asarray(jax.vmap(sigma)(jnp.asarray(x)))
    np.testing.assert_allclose(y.mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(y.std(0), 1, atol=1e-4)
    pooled = TSigma.fit(x, pooled=True)
    assert np.unique(np.asarray(pooled.mean)).size == 1 and np.unique(np.asarray(pooled.std)).size == 1


def test_t_sigma_passes_constant_and_empty_groups():
    sigma = TSigma.fit(np.ones((10, 2)))
    assert np.all(np.isfinite(np.asarray(sigma(jnp.ones(2)))))
    assert TSigma.fit(np.zeros((10, 0))).mean.shape == (0,)


def test_t_delta_inverse_is_exact(rng):
    s, s1 = (jnp.asarray(rng.normal(size=6)) for _ in range(2))
    delta = TDelta()
    np.testing.assert_allclose(delta.inverse(s, delta(s, s1)), s1, rtol=FLOAT32_ROUND_TRIP, atol=FLOAT32_ROUND_TRIP)


def test_angle_embedding_inverse_is_exact_modulo_two_pi(rng):
    embed = AngleEmbedding(6, (0, 1, 2))
    s = jnp.asarray(rng.uniform(-3 * np.pi, 3 * np.pi, size=6), jnp.float32)
    back = np.asarray(embed.inverse(embed(s)))
    wrapped = np.asarray(s).copy()
    wrapped[:3] = np.angle(np.exp(1j * wrapped[:3]))
    np.testing.assert_allclose(back, wrapped, atol=FLOAT32_ROUND_TRIP * 10)
    assert embed(s).shape == (9,)


def test_two_pi_equivalence(trained, rng):
    """Adding 2 pi to a hinge angle is the same physical state: the same predicted change."""
    emulator, _, _ = trained
    s = jnp.asarray(rng.uniform(-1, 1, size=6), jnp.float32)
    u = jnp.asarray(rng.uniform(-1, 1, size=3), jnp.float32)
    f = jnp.zeros(0)
    for k in range(3):
        shifted = s.at[k].add(2 * np.pi)
        a, b = emulator.step(s, u, f), emulator.step(shifted, u, f)
        np.testing.assert_allclose(b - shifted, a - s, atol=1e-4)
    # And the output is an angle change: a full turn stays unwrapped (no jump back).
    assert np.asarray(emulator.step(s.at[0].add(20 * np.pi), u, f))[0] > 60


def test_small_training_run_learns(trained):
    """Validation loss is the normalised MSE of the state change; predicting no change from the
    normalised mean scores 1.0. Measured ~0.06 on this 20k-example run; 0.2 leaves noise room."""
    _, meta, _ = trained
    history = np.array(meta["progress"]["history"])
    assert meta["validation_loss"] < 0.2
    assert history[-1, 1] < 0.5 * history[0, 1]


def test_checkpoint_round_trip(trained, rng):
    emulator, meta, path = trained
    loaded, loaded_meta, _ = load_checkpoint(path)
    s0 = rng.uniform(-1, 1, size=(2, 6))
    u = rng.uniform(-1, 1, size=(2, 5, 3))
    np.testing.assert_array_equal(loaded.simulate(s0, u), emulator.simulate(s0, u))
    for key in ("model", "model_hash", "dt", "n", "seed", "layout", "dataset"):
        assert loaded_meta[key] == meta[key]
    assert loaded_meta["n"] == 50 and loaded_meta["dt"] == 0.01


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


def test_physics_and_emulator_share_the_call_shape(trained, active_model, rng):
    emulator, _, _ = trained
    s0 = rng.uniform(-1, 1, size=(3, 6))
    u = rng.uniform(-1, 1, size=(3, 4, 3))
    assert emulator.simulate(s0, u).shape == active_model.simulate(s0, hold(u, 50)).shape[:1] + (4, 6)
    assert emulator.dt == pytest.approx(0.5)


def test_emulator_refuses_bad_inputs(trained):
    emulator, _, _ = trained
    with pytest.raises(NeuroAnimatorError, match="NaN"):
        emulator.simulate(np.zeros((1, 6)), np.full((1, 4, 3), np.nan))
    with pytest.raises(NeuroAnimatorError, match="shape"):
        emulator.simulate(np.zeros((1, 6)), np.zeros((1, 4, 4)))


def test_resample_interpolates_linearly_to_the_frame_rate():
    states = np.array([[0.0, 10.0], [1.0, 20.0], [3.0, 20.0]])
    frames = resample(states, 0.5, 4)  # 1 s at 4 fps: t = 0, .25, .5, .75, 1
    np.testing.assert_allclose(frames[:, 0], [0, 0.5, 1, 2, 3])
    np.testing.assert_allclose(frames[:, 1], [10, 15, 20, 20, 20])


def test_emulator_is_an_equinox_module_with_fig6_parts(trained):
    emulator, _, _ = trained
    assert isinstance(emulator, Emulator)
    names = {"network", "frame", "embed", "sigma_state", "sigma_force", "sigma_control", "sigma_output", "delta"}
    assert names <= set(vars(emulator))


def test_robust_t_sigma_takes_the_unit_of_the_common_values(rng):
    """Rare large values (a lander's impacts among its flight) set a plain standard deviation;
    the robust fit's median and MAD scale follow the common ones."""
    x = rng.normal(1.0, 0.01, size=(2000, 3))
    x[:100] = rng.normal(0.0, 10.0, size=(100, 3))
    plain, robust = TSigma.fit(x), TSigma.fit(x, robust=True)
    assert np.all(np.asarray(plain.std) > 1.0)
    np.testing.assert_allclose(np.asarray(robust.mean), 1.0, atol=0.005)
    np.testing.assert_allclose(np.asarray(robust.std), 0.01, rtol=0.3)
    y = jax.vmap(robust)(jnp.asarray(x, jnp.float32))
    np.testing.assert_allclose(jax.vmap(robust.inverse)(y), x, rtol=1e-4, atol=1e-4)


def test_robust_normalisation_and_huber_loss_fit_past_outliers(small_dataset, tmp_path):
    """5% of the transitions get an unfittable jump in their velocity change (like contacts).
    Against the same training on clean data, the paper's normalisation and squared error fit
    the clean transitions much worse; the robust normalisation and the Huber loss lose little
    (measured: 0.71 and 0.47 against 0.37 clean, excess ratio 0.27; bound 0.5)."""
    from neuroanimator.data import Dataset
    from neuroanimator.train import TrainConfig, train

    arrays = {k: v.copy() for k, v in small_dataset.arrays.items()}
    total = len(arrays["states"])
    corrupt = np.random.default_rng(0).uniform(size=total) < 0.05
    arrays["next_states"][corrupt, 3:] += np.random.default_rng(1).normal(0.0, 30.0, (int(corrupt.sum()), 3))
    noisy = Dataset(arrays, small_dataset.metadata)
    splits = small_dataset.metadata["splits"]
    lo, hi = splits["train"], splits["train"] + splits["validation"]
    clean = {k: v[lo:hi][~corrupt[lo:hi]] for k, v in small_dataset.arrays.items()}

    def clean_error(data=noisy, **options):
        emulator, _ = train(data, tmp_path / f"{len(options)}-{data is noisy}.npz",
                            TrainConfig(hidden=32, max_epochs=15, seed=0, **options), progress=False)
        s, u, f, s1 = (jnp.asarray(clean[k], jnp.float32) for k in ("states", "controls", "forces", "next_states"))
        return float(jnp.mean((jax.vmap(emulator.step)(s, u, f) - s1)[:, 3:] ** 2))

    reference = clean_error(small_dataset)
    plain, robust = clean_error(), clean_error(normalisation="robust", loss="huber")
    assert robust - reference < 0.5 * (plain - reference), (reference, plain, robust)
