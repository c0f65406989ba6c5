"""Free bodies: the lander and the truck, `T_0` (LocalFrame), rotations composed, not added."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError, rotations
from neuroanimator.data import generate
from neuroanimator.emulator import TDelta, TZero
from neuroanimator.physics import load_model
from neuroanimator.train import TrainConfig, train

# One compiled float32 step 100 m from the origin: positions carry ~1e-5 m of rounding each.
EQUIVARIANCE_TOLERANCE = 2e-3
# `simulate` moves each trajectory to its start frame in float64 first, so a far, turned start
# gives the emulator the same numbers: what is left is float64 rounding of the transforms.
SIMULATE_EQUIVARIANCE_TOLERANCE = 1e-6
ROUND_TRIP_TOLERANCE = 1e-5  # float32, a handful of operations


@pytest.fixture(scope="module")
def lander():
    return load_model("lander")


@pytest.fixture(scope="module")
def truck():
    return load_model("truck")


def _move(layout, state, heading, shift):
    """A state turned by `heading` about the vertical and moved by `shift` (3,)."""
    p, q, v, _ = layout.frame.root
    state = jnp.asarray(state)
    state = state.at[p : p + 3].set(rotations.rotate_z(heading, state[p : p + 3]) + shift)
    state = state.at[q : q + 4].set(rotations.multiply(rotations.about_z(heading), state[q : q + 4]))
    return state.at[v : v + 3].set(rotations.rotate_z(heading, state[v : v + 3]))


def _trained(model, folder, examples: int, **config):
    data = generate(model, 50, examples, seed=0, progress=False)
    return train(data, folder / "emulator.npz", TrainConfig(**config), progress=False)[0]


@pytest.fixture(scope="module")
def lander_emulator(lander, tmp_path_factory):
    return _trained(lander, tmp_path_factory.mktemp("l"), 4000, hidden=50, max_epochs=20)


@pytest.fixture(scope="module")
def truck_emulator(truck, tmp_path_factory):
    # noise injection, as the benchmark truck: it keeps a small emulator's driving stable
    return _trained(truck, tmp_path_factory.mktemp("t"), 12000, hidden=40, max_epochs=60, input_noise=0.1)


def test_layouts_are_derived_from_the_models(lander, truck):
    assert lander.layout.state.size == 13 and lander.layout.frame.root == (0, 3, 7, 10)
    assert lander.layout.quaternion_indices == (3,) and lander.layout.control.size == 4
    # truck: wheel angles left out (round wheels), their spin rates kept; the limited steering
    # hinge is a plain value, not a wrapped angle
    assert truck.layout.state.size == 19 and "wheel_fl" not in truck.layout.state.names
    assert "wheel_fl.vel" in truck.layout.state.names and truck.layout.angle_indices == ()
    assert truck.layout.control.names == ("drive", "steering_rate")
    assert isinstance(load_model("pendulum-active").layout.frame, TZero)


def test_rotation_vector_compose_and_difference_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rotations.normalise(jnp.asarray(rng.normal(size=4), jnp.float32))
        r = rng.normal(size=3) * rng.choice([1e-6, 0.1, 2.0])
        r = jnp.asarray(r * min(1.0, 3.0 / np.linalg.norm(r)), jnp.float32)  # angles below pi are unique
        q1 = rotations.compose(q, r)
        assert abs(float(jnp.linalg.norm(q1)) - 1) < ROUND_TRIP_TOLERANCE
        assert jnp.max(jnp.abs(rotations.difference(q, q1) - r)) < 1e-4 * max(1.0, float(jnp.linalg.norm(r)))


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


def test_quaternions_stay_unit_over_1000_steps(lander, lander_emulator):
    s0 = lander.sample_initial_states(np.random.default_rng(4), 1)
    u = np.random.default_rng(5).uniform(0, 1, (1, 1000, 4))
    states = lander_emulator.simulate(s0, u)
    norms = np.linalg.norm(states[0, :, 3:7], axis=1)
    assert np.all(np.isfinite(states)) and np.max(np.abs(norms - 1)) < 1e-5


def test_non_unit_quaternion_is_normalised_with_a_warning_and_zero_refused(lander):
    s0 = lander.sample_initial_states(np.random.default_rng(6), 1)
    scaled = s0.copy()
    scaled[0, 3:7] *= 1.5
    with pytest.warns(UserWarning, match="not unit length"):
        out = lander.simulate(scaled, np.zeros((1, 5, 4)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(out, lander.simulate(s0, np.zeros((1, 5, 4))), atol=1e-9)
    zero = s0.copy()
    zero[0, 3:7] = 0
    with pytest.raises(NeuroAnimatorError, match="zero quaternion"):
        lander.simulate(zero, np.zeros((1, 5, 4)))
    with pytest.raises(NeuroAnimatorError, match=r"shape \(batch, 13\)"):
        lander.simulate(s0[:, :12], np.zeros((1, 5, 4)))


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


def test_landing_starts_are_low_and_gentle(lander):
    """The `landing` starts: half the runs low over the ground (standing height to 2 m above),
    nearly upright and slow; the rest the flight starts. An unknown name is a one-line error."""
    from neuroanimator.physics import LANDER_REST_HEIGHT

    rng = np.random.default_rng(0)
    flight = lander.sample_initial_states(rng, 2000)
    landing = lander.sample_initial_states(rng, 2000, starts="landing")
    # flight starts are 2-10 m up; below 2 m (0.9 m of the low starts' 2 m) only low ones
    low = landing[:, 2] < 2.0
    assert np.all(flight[:, 2] >= 2.0) and 0.15 < low.mean() < 0.3
    assert np.all(landing[:, 2] >= LANDER_REST_HEIGHT) and np.all(np.abs(landing[low, 9]) <= 1.0)
    assert np.all(np.abs(landing[low, 7:9]) <= 0.5) and np.all(np.abs(landing[low, 10:13]) <= 0.1)
    np.testing.assert_allclose(np.linalg.norm(landing[:, 3:7], axis=1), 1.0, atol=1e-12)
    with pytest.raises(NeuroAnimatorError, match="no 'gentle' starts"):
        lander.sample_initial_states(rng, 10, starts="gentle")


def test_lander_objective_prices_a_touchdown_between_super_steps(lander):
    """A super step that starts 0.4 m up falling at 0.4 m/s with the engine cut hits the
    ground at ~1.2 m/s before the next state: the touchdown term prices it from that state
    and its thrust; hovering thrust (0.5 s of deceleration-free descent at 0.4 m/s) costs
    far less, standing still on the ground and flying high cost nothing."""
    from neuroanimator.control.tasks.lander_land import _rest_height as _lander_rest_height
    from neuroanimator.control.tasks.lander_land import _soft_touchdown

    rest = _lander_rest_height(lander)
    term = _soft_touchdown(lander, rest, 0.3, 0.2)

    def cost(height, vz, thrust):
        s = np.zeros((2, 13), np.float32)
        s[:, 2], s[:, 3], s[:, 9] = rest + height, 1.0, vz
        return float(term(jnp.asarray(s), jnp.asarray([[thrust, 0, 0, 0]], jnp.float32), 1))

    cut, hover = cost(0.4, -0.4, 0.0), cost(0.4, -0.4, 0.5)
    assert cut > 20 * hover > 0
    assert cost(0.0, 0.0, 0.0) == pytest.approx(0.0, abs=1e-6) and cost(6.0, -0.4, 0.0) == 0.0


def test_lander_objective_wants_it_landed_before_the_end(lander):
    """Arriving at the goal only on the last super step costs more than being there, still,
    for the last 2 s."""
    from neuroanimator.control import get_task
    from neuroanimator.control.tasks.lander_land import _rest_height as _lander_rest_height

    task = get_task("lander-land")
    goal = np.array([2.0, 1.0, 0.0], np.float32)
    objective = task.objective(lander, jnp.asarray(goal))
    rest = _lander_rest_height(lander)
    early = np.zeros((41, 13), np.float32)
    early[:, 3] = 1.0
    early[:, 2] = np.linspace(8.0, rest, 41)
    early[:, :2] = np.linspace(0, 1, 41)[:, None] * goal[:2]
    early[30:, :3] = [goal[0], goal[1], rest]  # down at 15 s
    late = early.copy()
    late[36:40, :2] = 0.8 * goal[:2]  # still 0.45 m off at 18-19.5 s
    controls = jnp.full((40, 4), 0.5, jnp.float32)
    assert float(objective(jnp.asarray(late), controls)) > float(objective(jnp.asarray(early), controls))


def test_lander_landings_on_an_emulator_count_against_its_own_ground(lander, lander_emulator):
    """Synthesis judges an emulated landing against where that emulator stands (its ground
    sits off the real one), the physical replay against the real standing height."""
    from neuroanimator.control import get_task
    from neuroanimator.control.tasks.lander_land import _rest_height as _lander_rest_height

    task = get_task("lander-land")
    goal = np.array([1.0, 2.0, 0.0])
    check = task.emulated_check(lander, lander_emulator)
    s = np.zeros(13)
    s[2], s[3] = _lander_rest_height(lander), 1.0
    standing = lander_emulator.simulate(s[None], np.zeros((1, 10, 4)))[0, -1, 2]
    states = np.repeat(s[None], 41, axis=0)
    states[:, :2] = goal[:2]
    states[-1, 2] = standing
    assert check(goal, states)["height"] == pytest.approx(0.0, abs=1e-9)
    physical = task.errors(lander, goal, states, states)["height"]
    assert physical == pytest.approx(abs(standing - s[2]))
