"""Emulators: the paper's operators, the monolithic emulator, checkpoints, free bodies, the hierarchy."""

import dataclasses
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import train_small_emulator, travelling_wave

from neuroanimator import NeuroAnimatorError, rotations
from neuroanimator.emulator import (
    CHUNK_TRAJECTORIES,
    HIDDEN_ALIGNMENT,
    AngleEmbedding,
    Emulator,
    HierarchicalEmulator,
    TDelta,
    TSigma,
    batch_chunks,
    batched_compiler_options,
    batched_rollout,
    load_checkpoint,
    split_batch,
)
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


def test_inputs_that_span_little_more_than_their_rounding_are_constant(rng):
    """Where an input's float32 rounding is measured, one that spans no more than ROUNDING_SPAN
    times it is centred, not scaled to unit spread, however small the other's spread is; an
    input passed as given (rounding 0) keeps the rule relative to its size."""
    from neuroanimator.emulator import ROUNDING_SPAN

    x = np.stack([4e-6 * rng.normal(size=400), 4e-6 * rng.normal(size=400), 1.0 + 1e-7 * rng.normal(size=400)], 1)
    rounding = np.array([1e-7, 1e-12, 0.0])  # the first spans 40 times its rounding, the second 4e6 times
    std = np.asarray(TSigma.fit(x, rounding=rounding).std)
    assert std[0] == 1.0 and 3e-6 < std[1] < 5e-6 and std[2] == 1.0 and ROUNDING_SPAN == 1e3
    assert np.asarray(TSigma.fit(x).std)[0] < 1e-5  # unmeasured, the size rule would scale the first


def test_rotation_inputs_are_centred_and_earlier_checkpoints_keep_the_plain_matrix(lander, lander_emulator, tmp_path):
    from neuroanimator.emulator import save_checkpoint

    assert lander_emulator.embed.centred and lander_emulator.hyperparameters()["centred_rotations"] is True
    earlier = {k: v for k, v in lander_emulator.hyperparameters().items() if k != "centred_rotations"}
    skeleton = Emulator.skeleton(lander.layout, lander_emulator.n, lander_emulator.simulator_dt, **earlier)
    assert not skeleton.embed.centred  # files from before record no such setting
    plain = AngleEmbedding(lander.layout.state.size, (), lander.layout.quaternion_indices)
    s = jnp.asarray(lander.sample_initial_states(np.random.default_rng(0), 1)[0], jnp.float32)
    centred = lander_emulator.embed
    np.testing.assert_allclose(centred(s)[:9] + jnp.eye(3).reshape(-1), plain(s)[:9], atol=1e-6)
    np.testing.assert_allclose(centred.inverse(centred(s)), plain.inverse(plain(s)), atol=1e-5)
    save_checkpoint(tmp_path / "c.npz", lander_emulator, {"model": "lander", "model_hash": lander.content_hash})
    assert load_checkpoint(tmp_path / "c.npz")[0].embed.centred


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


def test_checkpoint_round_trip(trained, rng):
    emulator, meta, path = trained
    loaded, loaded_meta, _ = load_checkpoint(path)
    s0 = rng.uniform(-1, 1, size=(2, 6))
    u = rng.uniform(-1, 1, size=(2, 5, 3))
    np.testing.assert_array_equal(loaded.simulate(s0, u), emulator.simulate(s0, u))
    for key in ("model", "model_hash", "dt", "n", "seed", "layout", "dataset"):
        assert loaded_meta[key] == meta[key]
    assert loaded_meta["n"] == 50 and loaded_meta["dt"] == 0.01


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


def test_emulator_is_an_equinox_module_with_fig6_parts(trained):
    emulator, _, _ = trained
    assert isinstance(emulator, Emulator)
    names = {"network", "frame", "embed", "sigma_state", "sigma_force", "sigma_control", "sigma_output", "delta"}
    assert names <= set(vars(emulator))


def test_one_trajectory_rollout_is_one_kernel(trained):
    """The speed of a one-trajectory emulation rests on XLA compiling the whole scan into one
    kernel (the small-while-loop limit the package raises on import)."""
    emulator = trained[0]
    args = (jnp.zeros(6), jnp.zeros((40, 3)), jnp.zeros((40, 0)))
    text = jax.jit(lambda *a: emulator.rollout(*a)).lower(*args).compile().as_text()
    assert 'xla_cpu_small_call="true"' in text


@pytest.mark.parametrize("hidden", [64, 20])
def test_the_one_trajectory_form_is_input_major_and_emulates_the_same(trained, rng, hidden):
    """`for_one_trajectory` stores the first layer transposed, `(in, hidden)`, with the hidden
    layer padded to whole vectors (20 units to 24), and gives the same rollout to float32
    rounding; the emulator itself, and what a checkpoint keeps, is unchanged. The 20-unit
    emulator is the trained one's first 20 units."""
    emulator = trained[0]
    if hidden != emulator.network.width_size:
        first, second = emulator.network.layers
        emulator = eqx.tree_at(
            lambda e: (e.network.layers[0].weight, e.network.layers[0].bias, e.network.layers[1].weight), emulator,
            (first.weight[:hidden], first.bias[:hidden], second.weight[:, :hidden]))
    inputs = emulator.network.in_size
    padded = -(-hidden // HIDDEN_ALIGNMENT) * HIDDEN_ALIGNMENT
    one = emulator.for_one_trajectory()
    assert one.network.layers[0].weight_t.shape == (inputs, padded)
    assert one.network.layers[1].weight.shape == (emulator.network.out_size, padded)
    s0 = jnp.asarray(rng.normal(size=6), jnp.float32)
    u = jnp.asarray(rng.uniform(-1, 1, size=(40, 3)), jnp.float32)
    lowered = [jax.jit(lambda s, u, e=e: e.rollout(s, u)).lower(s0, u) for e in (emulator, one)]
    plain, input_major = (np.asarray(c.compile()(s0, u)) for c in lowered)
    np.testing.assert_allclose(input_major, plain, rtol=1e-5, atol=1e-5)
    transposed = f"tensor<{inputs}x{padded}xf32>"
    assert transposed not in lowered[0].as_text() and transposed in lowered[1].as_text()
    assert isinstance(emulator.network.layers[0], eqx.nn.Linear)
    assert emulator.network.layers[0].weight.shape == (hidden, inputs)


def _library_fusions(compiled_text: str) -> list[str]:
    """The called computations' bodies of a compiled module's library (YNNPACK) fusions."""
    names = re.findall(r"kind=kCustom, calls=(%[\w.\-]+)", compiled_text)
    return [compiled_text.split(f"\n{name} ", 1)[1].split("\n}", 1)[0] for name in names]


def test_batched_rollouts_hand_only_matrix_products_to_the_library(lander_emulator):
    """Compiled with `BATCHED_COMPILER_OPTIONS`, a batched lander rollout's library fusions are
    its network's matrix products; with XLA's own options the rotation helpers' small sums
    become library calls too at this batch size (what the options are for), and both compute the
    same states."""
    emulator = lander_emulator
    args = (jnp.tile(jnp.asarray([0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0], jnp.float32), (256, 1)),
            jnp.full((256, 5, 4), 0.3, jnp.float32), jnp.zeros((256, 5, 0), jnp.float32))
    rollout = jax.vmap(emulator.rollout)
    default, batched = (jax.jit(rollout).lower(*args).compile(compiler_options=options)
                        for options in (None, batched_compiler_options()))
    assert all("dot(" in body for body in _library_fusions(batched.as_text()))
    assert any("dot(" not in body for body in _library_fusions(default.as_text()))
    np.testing.assert_allclose(np.asarray(batched(*args)), np.asarray(default(*args)), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(batched_rollout(emulator, *args)), np.asarray(batched(*args)),
                               rtol=1e-6, atol=1e-6)


def test_a_batch_runs_in_equal_chunks_one_per_core_and_emulates_the_same(lander_emulator):
    """`batch_chunks` gives each of 2 workers a chunk where each holds `MIN_CHUNK`, at most
    `CHUNK_TRAJECTORIES` a chunk, equal sizes (the last padded); `batched_rollout` over 599
    trajectories (on 2 cores or more, 2 chunks of 300, the last padded) gives the states of one
    call."""
    assert batch_chunks(1024, 2) == (2, 512)
    assert batch_chunks(300, 2) == (1, 300)  # two chunks would hold under MIN_CHUNK each
    assert batch_chunks(65536, 2) == (65536 // CHUNK_TRAJECTORIES, CHUNK_TRAJECTORIES)
    assert batch_chunks(1001, 2) == (2, 501)
    parts = split_batch((np.arange(1001), np.arange(1001) * 2), 2, 501)
    assert [p[0].shape for p in parts] == [(501,), (501,)] and parts[1][0][-1] == 1000 == parts[1][0][-2]
    rng = np.random.default_rng(3)
    s0 = np.tile(np.asarray([0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0], np.float32), (599, 1))
    s0[:, 2] += rng.uniform(0, 1, 599)
    u = jnp.asarray(rng.uniform(0, 1, (599, 6, 4)), jnp.float32)
    f = jnp.zeros((599, 6, 0), jnp.float32)
    whole = jax.jit(jax.vmap(lander_emulator.rollout))(jnp.asarray(s0), u, f)
    chunked = batched_rollout(lander_emulator, jnp.asarray(s0), u, f)
    assert chunked.shape == whole.shape
    np.testing.assert_allclose(np.asarray(chunked), np.asarray(whole), rtol=1e-5, atol=1e-5)


def test_quaternions_stay_unit_over_1000_steps(lander, lander_emulator):
    s0 = lander.sample_initial_states(np.random.default_rng(4), 1)
    u = np.random.default_rng(5).uniform(0, 1, (1, 1000, 4))
    states = lander_emulator.simulate(s0, u)
    norms = np.linalg.norm(states[0, :, 3:7], axis=1)
    assert np.all(np.isfinite(states)) and np.max(np.abs(norms - 1)) < 1e-5


@pytest.fixture(scope="module")
def truck_emulator(truck, tmp_path_factory):
    # noise injection, as the benchmark truck: it keeps a small emulator's driving stable
    return train_small_emulator(truck, tmp_path_factory.mktemp("t"), 12000, hidden=40, max_epochs=60,
                                input_noise=0.1)


def _truck_run(stepper, truck, drive, steer, steps):
    """Start at rest, heading +x, straight wheels; return the final state."""
    s0 = truck.sample_initial_states(np.random.default_rng(0), 1)
    s0[0, :3] = [0.0, 0.0, s0[0, 2]]
    s0[0, 3:7] = [1, 0, 0, 0]
    s0[0, 7] = 0.0
    s0[0, 8:] = 0.0
    u = np.zeros((1, steps, 2))
    u[..., 0], u[..., 1] = drive, steer
    return stepper.simulate(s0, u)[0, -1]


@pytest.mark.parametrize("which", ["physics", "emulator"])
def test_truck_drives_forward_backward_and_turns(truck, truck_emulator, which):
    stepper, steps = (truck, 300) if which == "physics" else (truck_emulator, 6)  # 3 s either way
    forward = _truck_run(stepper, truck, 1.0, 0.0, steps)
    backward = _truck_run(stepper, truck, -1.0, 0.0, steps)
    left = _truck_run(stepper, truck, 1.0, 0.8, steps)
    right = _truck_run(stepper, truck, 1.0, -0.8, steps)
    assert forward[0] > 1.0 and backward[0] < -1.0
    heading = lambda s: float(rotations.yaw(jnp.asarray(s[3:7])))
    assert heading(left) > 0.2 and heading(right) < -0.2


def test_hierarchy_round_trips_the_state(dolphin):
    """Segment frames and local coordinates describe the state exactly: composing them back
    gives the state, and applying the true frame change gives the next frames."""
    e = HierarchicalEmulator.create(dolphin.layout, dolphin.segments(), 50, dolphin.dt, key=jax.random.PRNGKey(0))
    rng = np.random.default_rng(3)
    s0 = dolphin.sample_initial_states(rng, 1)
    out = dolphin.simulate(s0, travelling_wave(dolphin, 1.0))[0]
    a, b = jnp.asarray(out[40], jnp.float32), jnp.asarray(out[99], jnp.float32)
    frames = e.frames(a)
    np.testing.assert_allclose(np.asarray(e.compose(e.local_inputs(a, frames), frames)), out[40], atol=2e-4)
    moved = e.apply_frame_change(a, frames, e.frame_targets(a, frames, e.frames(b)))
    for x, y in zip(moved, e.frames(b)):  # origins, axes, velocities, spins of every segment
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=2e-4)
    g_in, g_out, l_in, l_out = e.training_pairs(a, jnp.zeros(6), b)
    assert g_in.shape == (90,) and g_out.shape == (72,) and len(l_in) == len(l_out) == 6
    assert [x.shape[0] for x in l_out] == [6 * len(seg) for seg in dolphin.structure.segments]


def test_offsets_make_the_rollout_reproduce_a_physical_animation(lander, lander_emulator, rng):
    """The model-bias correction: the offsets measured on a physical animation (a free body:
    quaternions and the local frame) take every emulated step onto the physical next state;
    without them the emulator drifts from it."""
    s0 = np.zeros(13)
    s0[2], s0[3] = 6.0, 1.0
    controls = rng.uniform(0.2, 0.8, (8, 4))
    states = lander.simulate(s0[None], np.repeat(controls, 50, axis=0)[None])[0, 49::50]
    physical = jnp.asarray(np.concatenate([s0[None], states]), jnp.float32)
    u = jnp.asarray(controls, jnp.float32)
    offsets = lander_emulator.offsets(physical, u)
    assert offsets.shape == (8, lander_emulator.layout.change_size) == (8, 12)
    corrected = lander_emulator.rollout(physical[0], u, offsets=offsets)
    plain = lander_emulator.rollout(physical[0], u)
    # float32: a rounding error of 1e-7 grows through the emulator's steps, as any error does
    off, drift = (float(jnp.max(jnp.abs(x - physical[1:]))) for x in (corrected, plain))
    np.testing.assert_allclose(corrected[:2], physical[1:3], atol=1e-5)
    assert off < 0.01 and drift > 100 * off


def test_an_ensemble_steps_by_the_mean_of_its_members_changes(lander, lander_emulator, truck_emulator, rng):
    """`Ensemble`: each step the members' state changes from one state, averaged (the
    quaternion's as body-frame rotation vectors, so it stays unit); one member twice is that
    member; emulators of other models are refused, and an ensemble has no file of its own."""
    import equinox as eqx

    from neuroanimator.control import get_task, planning_emulators
    from neuroanimator.emulator import Ensemble

    last = lambda e: e.network.layers[-1].bias
    other = eqx.tree_at(last, lander_emulator, last(lander_emulator) + 0.5)
    s = np.zeros(13, np.float32)
    s[2], s[3:7] = 6.0, rotations.from_rotation_vector_numpy(np.array([0.2, -0.15, 0.6]))
    s[7:13] = rng.normal(0, 0.5, 6)
    u, f = jnp.asarray(rng.uniform(0.2, 0.8, 4), jnp.float32), jnp.zeros(0, jnp.float32)
    a, b = (np.asarray(e.step(jnp.asarray(s), u, f)) for e in (lander_emulator, other))
    assert np.max(np.abs(a - b)) > 0.05  # two members that disagree
    ensemble = Ensemble.of([lander_emulator, other])
    mean = np.asarray(ensemble.step(jnp.asarray(s), u, f))
    # one frame for both (their networks' local changes averaged): the mean of the members' steps
    # as `T_Delta` changes
    assert ensemble.shared_frame
    delta = ensemble._t_delta()
    changes = [delta(jnp.asarray(s), jnp.asarray(x)) for x in (a, b)]
    each = np.asarray(delta.inverse(jnp.asarray(s), sum(changes) / 2))
    np.testing.assert_allclose(mean, each, atol=1e-6)
    plain = [i for i in range(13) if not 3 <= i < 7]
    np.testing.assert_allclose(mean[plain], (a[plain] + b[plain]) / 2, atol=1e-5)
    assert abs(np.linalg.norm(mean[3:7]) - 1) < 1e-6
    angle = lambda p, q: 2 * np.arccos(min(1.0, abs(float(np.dot(p, q)))))
    assert angle(mean[3:7], a[3:7]) < angle(a[3:7], b[3:7]) and angle(mean[3:7], b[3:7]) < angle(a[3:7], b[3:7])
    np.testing.assert_allclose(Ensemble.of([lander_emulator] * 2).step(jnp.asarray(s), u, f), a, atol=1e-6)
    # a task plans on its emulators' mean where it asks for one, correction turning to each
    task = get_task("lander-land")
    ensemble_task = dataclasses.replace(task, emulator=dataclasses.replace(task.emulator, ensemble=True))
    planner, fallbacks = planning_emulators(ensemble_task, [lander_emulator, other])
    assert isinstance(planner, Ensemble) and fallbacks == [lander_emulator, other]
    planner, fallbacks = planning_emulators(dataclasses.replace(task, emulator=dataclasses.replace(
        task.emulator, ensemble=False)), [lander_emulator, other])
    assert planner is lander_emulator and fallbacks == [other]
    with pytest.raises(NeuroAnimatorError, match="one model at one super timestep"):
        Ensemble.of([lander_emulator, truck_emulator])
    with pytest.raises(NeuroAnimatorError, match="checkpoints"):
        Ensemble.of([lander_emulator]).hyperparameters()


def test_members_emulate_each_animation_on_its_own(lander, lander_emulator, truck_emulator, rng):
    """`Members`: a rollout (and the correction's offsets) gives each member's own, stacked;
    members that differ only in their weights run as one `vmap` over them, others one after
    another, to the same numbers; emulators of other models are refused; a task that asks
    for it plans on them all, correction turning to each."""
    import equinox as eqx

    from neuroanimator.control import get_task, planning_emulators
    from neuroanimator.emulator import Emulator, Members

    last = lambda e: e.network.layers[-1].bias
    other = eqx.tree_at(last, lander_emulator, last(lander_emulator) + 0.5)
    wider = Emulator.create(lander.layout, lander_emulator.n, lander.dt, hidden=24, key=jax.random.PRNGKey(3))
    s0 = np.zeros(13, np.float32)
    s0[2], s0[3] = 6.0, 1.0
    u = jnp.asarray(rng.uniform(0.2, 0.8, (6, 4)), jnp.float32)
    for group in ([lander_emulator, other], [lander_emulator, wider]):
        members = Members.of(group)
        assert (members._stacked() is not None) == (group[1] is other)
        states = np.asarray(members.rollout(jnp.asarray(s0), u))
        assert states.shape == (2, 6, 13)
        for state, e in zip(states, group):
            np.testing.assert_allclose(state, e.rollout(jnp.asarray(s0), u), atol=1e-5)
        assert np.max(np.abs(states[0] - states[1])) > 0.05  # two members that disagree
        physical = jnp.asarray(np.concatenate([s0[None], states[0]]), jnp.float32)
        offsets = members.offsets(physical, u)
        assert offsets.shape == (2, 6, 12)
        corrected = np.asarray(members.rollout(physical[0], u, offsets=offsets))
        for i, e in enumerate(group):  # each member corrected by its own offsets
            np.testing.assert_allclose(offsets[i], e.offsets(physical, u), atol=1e-6)
            np.testing.assert_allclose(corrected[i], e.rollout(physical[0], u, offsets=offsets[i]), atol=1e-5)
        # which reproduces the animation (float32 rounding grows through the steps, as any error does)
        np.testing.assert_allclose(corrected[:, :2], np.stack([physical[1:3]] * 2), atol=1e-5)
    task = get_task("lander-land")
    each_task = dataclasses.replace(task, emulator=dataclasses.replace(task.emulator, ensemble=False, calibrate=None,
                                                                       each=True))
    planner, fallbacks = planning_emulators(each_task, [lander_emulator, other])
    assert isinstance(planner, Members) and planner.members == (lander_emulator, other)
    assert fallbacks == [lander_emulator, other]
    assert planning_emulators(each_task, [lander_emulator])[0] is lander_emulator
    with pytest.raises(NeuroAnimatorError, match="one model at one super timestep"):
        Members.of([lander_emulator, truck_emulator])
    with pytest.raises(ValueError, match="not with ensemble"):
        dataclasses.replace(task.emulator, each=True)


def test_a_corrected_rollout_is_its_steps_one_by_one(lander_emulator, rng):
    """A corrected rollout (a `lax.scan`) is its steps taken one at a time, for a body turned
    far from heading 0, and so is a plain one: XLA:CPU once turned each offset into the world
    wrongly inside the scan (an in-place update that read entries it had already written),
    0.12 m off in y within 10 steps of a turned truck."""
    s0 = np.zeros(13, np.float32)
    s0[2], s0[3:7] = 6.0, rotations.from_rotation_vector_numpy(np.array([0.05, -0.03, 2.0]))
    s0[7:10] = [1.0, -0.5, 0.2]
    u = jnp.asarray(rng.uniform(0.2, 0.8, (10, 4)), jnp.float32)
    offsets = jnp.asarray(rng.normal(0, 0.05, (10, 12)), jnp.float32)
    f = jnp.zeros(0, jnp.float32)
    for given in (offsets, None):
        rolled = np.asarray(lander_emulator.rollout(jnp.asarray(s0), u, offsets=given))
        s, steps = jnp.asarray(s0), []
        for t in range(10):
            s = lander_emulator.step(s, u[t], f)
            s = s if given is None else lander_emulator.corrected(s, given[t])
            steps.append(np.asarray(s))
        np.testing.assert_allclose(rolled, np.stack(steps), atol=2e-4)
