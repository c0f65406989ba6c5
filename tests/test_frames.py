"""The local frame `T_0` (`LocalFrame`): its round trips, and the equivariance it gives emulation."""

from pathlib import Path

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import ROUND_TRIP_TOLERANCE

from neuroanimator import NeuroAnimatorError, rotations
from neuroanimator.emulator import Emulator, TDelta, load_checkpoint, save_checkpoint
from neuroanimator.physics import Layout, PlanarFrame, load_model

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


def test_local_inputs_keep_the_precision_of_a_slight_tilt(truck, lander):
    """A slightly tilted body's local rotation, minus the identity, in float32 against the same
    computation in float64: each entry within 1e-4 of what its second-order entries vary by
    (their own size), where the plain matrix and the heading's product formula left up to 4%
    of it. A tumbling body's local orientation is the heading-free rotation either way."""
    rng = np.random.default_rng(5)
    heading = rng.uniform(-np.pi, np.pi, 200)
    tilt = rng.normal(0.0, 1e-3, (200, 2))
    quaternions = rotations.euler_quaternions_numpy(heading, tilt[:, 0], tilt[:, 1])
    layout = truck.layout
    q = layout.frame.quaternion
    states = np.zeros((200, layout.state.size))
    states[:, q : q + 4] = quaternions
    local = lambda s: jax.vmap(lambda x: rotations.to_matrix_centred(layout.frame(x)[q : q + 4]))(s)
    narrow = np.asarray(local(jnp.asarray(states, jnp.float32)), np.float64).reshape(200, 9)
    with jax.enable_x64(True):
        exact = np.asarray(local(jnp.asarray(np.float32(states), jnp.float64))).reshape(200, 9)
    second_order = np.abs(exact[:, [0, 1, 4, 8]]).mean(axis=0)
    assert np.all(second_order > 1e-7) and np.max(np.abs(exact[:, 3])) < 1e-12  # no heading left
    assert np.all(np.abs(narrow - exact).max(axis=0)[[0, 1, 4, 8]] < 1e-4 * second_order)
    s = jnp.asarray(lander.sample_initial_states(rng, 50), jnp.float32)
    p = lander.layout.frame.quaternion
    tumbling = jax.vmap(lambda x: rotations.to_matrix(lander.layout.frame(x)[p : p + 4]))(s)
    headings = jax.vmap(lambda x: rotations.yaw(x[p : p + 4]))(s)
    turned = jax.vmap(lambda a, x: rotations.to_matrix(rotations.multiply(rotations.about_z(-a), x[p : p + 4])))(headings, s)
    assert float(jnp.max(jnp.abs(tumbling - turned))) < 1e-5


GYM_ASSETS = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets"


def _planar_moved(frame, states, shift, angle):
    """Float64 states `(batch, S)` turned by `angle` about the vertical and moved by `shift`
    (x, y): what `PlanarFrame.from_start_frame` does, given one frame per state."""
    frames = np.tile(np.array([shift[0], shift[1], angle]), (len(states), 1))
    return frame.from_start_frame(np.asarray(states, np.float64)[:, None], frames)[:, 0]


@pytest.mark.parametrize("name", ["half_cheetah", "swimmer"])
def test_planar_roots_leave_out_horizontal_position_and_heading(name):
    """gymnasium's half_cheetah (slide x, slide z, hinge y) and swimmer (slide x, slide y,
    hinge z): `T_0` removes world x (and y and the heading where they are free), the physics
    does not change under those moves, the network inputs do not see them, and an emulation
    from a start 100 m away (turned, for the swimmer) is the near one moved."""
    model = load_model(str(GYM_ASSETS / f"{name}.xml"))
    frame = model.layout.frame
    assert isinstance(frame, PlanarFrame)
    names = model.layout.state.names
    if name == "half_cheetah":
        assert [names[i] for i in frame.slides] == ["rootx"] and frame.heading < 0
        shift, angle = (100.0, 0.0), 0.0
    else:
        assert [names[i] for i in frame.slides] == ["slider1", "slider2"] and names[frame.heading] == "free_body_rot"
        shift, angle = (100.0, -40.0), 2.1
    rng = np.random.default_rng(0)
    s0 = model.sample_initial_states(rng, 3)
    u = rng.uniform(-1, 1, (3, 100, model.layout.control.size))
    moved = _planar_moved(frame, s0, shift, angle)
    assert not np.allclose(moved, s0)
    # the physics: the moved start's motion is the motion moved
    near, far = model.simulate(s0, u), model.simulate(moved, u)
    frames = np.tile(np.array([shift[0], shift[1], angle]), (3, 1))
    np.testing.assert_allclose(frame.from_start_frame(near, frames), far, atol=1e-6)
    # the network inputs forget the move; a change turns into the local frame and back
    inputs = jax.vmap(frame)
    np.testing.assert_allclose(inputs(jnp.asarray(moved, jnp.float32)), inputs(jnp.asarray(s0, jnp.float32)),
                               atol=1e-4)
    change = jnp.asarray(rng.normal(size=model.layout.state.size), jnp.float32)
    state = jnp.asarray(moved[0], jnp.float32)
    np.testing.assert_allclose(frame.change_to_world(state, frame.change_to_local(state, change)), change, atol=1e-5)
    # an (untrained) emulator: the far emulation, moved back, is the near one
    emulator = Emulator.create(model.layout, 5, model.dt, hidden=16, key=jax.random.PRNGKey(0))
    us = u[:, ::5][:, :8]
    emulated_near, emulated_far = emulator.simulate(s0, us), emulator.simulate(moved, us)
    np.testing.assert_allclose(frame.from_start_frame(emulated_near, frames), emulated_far, atol=1e-6)
    assert Layout.from_json(model.layout.to_json()).frame == frame


def test_videos_of_a_moving_root_follow_each_side():
    """gymnasium's half_cheetah films with its own tracking camera, and without one with a
    camera that tracks its root: either way each side's body, at the start and 20 m along,
    fills its panel alike, where the fixed free camera shows it a few pixels wide."""
    import mujoco

    from neuroanimator.render._video import side_by_side_frames, video_camera

    text = (GYM_ASSETS / "half_cheetah.xml").read_text()
    own = mujoco.MjModel.from_xml_string(text)
    bare = mujoco.MjModel.from_xml_string("\n".join(line for line in text.splitlines() if "<camera" not in line))
    assert video_camera(own) == 0 and isinstance(video_camera(bare), mujoco.MjvCamera)
    assert video_camera(load_model("pendulum-active").mjmodel) == "front"  # the models' own stay
    qpos = np.tile(own.qpos0, (2, 1))
    qpos[1, 0] += 20.0  # rootx: the physical body moves on, the emulated one (reversed) comes back

    def body_pixels(image):  # (physical: its warm colours, emulated: the blue tint) per panel
        rgb = image.astype(int)
        r, b = rgb[..., 0], rgb[..., 2]
        return int(((r - b > 60) & (r > 120))[:, :160].sum()), int(((b - r > 80) & (b > 150))[:, 160:].sum())

    for mjmodel in (own, bare):
        counts = {}
        for label, camera in (("chosen", None), ("fixed", -1)):
            with side_by_side_frames(mjmodel, qpos, qpos[::-1].copy(), width=160, height=128, camera=camera) as frame:
                counts[label] = [body_pixels(frame(i)) for i in (0, 1)]
        for side in (0, 1):
            seen = [counts["chosen"][i][side] for i in (0, 1)]
            assert min(seen) > 150 and min(seen) > 0.7 * max(seen), counts
            assert max(counts["fixed"][i][side] for i in (0, 1)) < 0.2 * min(seen), counts


def test_a_ceiling_holds_the_input_height_above_it(lander, tmp_path):
    """With a ceiling, a free body above it emulates the same wherever it is up there (its
    height moves by the emulated change alone), below it the height is an input as before; the
    ceiling survives a checkpoint."""
    key = jax.random.PRNGKey(0)
    capped = Emulator.create(lander.layout, 50, lander.dt, hidden=8, ceiling=10.0, key=key)
    plain = Emulator.create(lander.layout, 50, lander.dt, hidden=8, key=key)
    s = jnp.asarray(lander.sample_initial_states(np.random.default_rng(4), 1)[0], jnp.float32)
    u, f = jnp.asarray([0.6, 0.1, -0.1, 0.0]), jnp.zeros(0)
    high, higher = s.at[2].set(20.0), s.at[2].set(35.0)
    lift = jnp.zeros_like(s).at[2].set(15.0)
    assert jnp.max(jnp.abs(capped.step(higher, u, f) - lift - capped.step(high, u, f))) < 1e-4
    assert jnp.max(jnp.abs(plain.step(higher, u, f) - lift - plain.step(high, u, f))) > 1e-3  # uncapped: it differs
    low = s.at[2].set(3.0)
    assert jnp.max(jnp.abs(capped.step(low, u, f) - plain.step(low, u, f))) < 1e-6  # below it: unchanged
    save_checkpoint(tmp_path / "c.npz", capped, {"model": "lander", "model_hash": lander.content_hash})
    loaded, _, _ = load_checkpoint(tmp_path / "c.npz")
    assert loaded.frame.ceiling == 10.0 and loaded.hyperparameters()["ceiling"] == 10.0
    assert jnp.max(jnp.abs(loaded.step(higher, u, f) - capped.step(higher, u, f))) < 1e-6
    with pytest.raises(NeuroAnimatorError, match="ceiling is for a free body"):
        Emulator.create(load_model("pendulum-active").layout, 50, 0.01, hidden=8, ceiling=10.0, key=key)
