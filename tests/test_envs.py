"""The gymnasium environments: every registered id passes gymnasium's checker, the vector
environment agrees with the single one and autoresets as gymnasium expects, resets are
reproducible, task rewards are the task's cost, the default emulator is trained once and
cached, and bad input is refused with a one-line error."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

from neuroanimator import NeuroAnimatorError, envs
from neuroanimator.control import get_task
from neuroanimator.data import generate
from neuroanimator.emulator import Emulator
from neuroanimator.envs import EmulatorEnv, EmulatorVectorEnv
from neuroanimator.physics import load_model
from neuroanimator.train import TrainConfig, train

# Unbounded states: gymnasium's checker warns about the infinite observation bounds.
pytestmark = pytest.mark.filterwarnings("ignore:.*infinity:UserWarning")


def tiny_emulator_of(name: str, **sampling):
    """An N^50 emulator of `name` on 64 examples, 2 epochs, and its metadata (train's pair);
    train and validation splits of one size, so that their preparation compiles once."""
    data = generate(load_model(name), 50, 64, seed=0, fractions=(0.5, 0.5, 0.0), progress=False, **sampling)
    return train(data, None, TrainConfig(hidden=8, max_epochs=2, batch_size=32, seed=0), progress=False)


@pytest.fixture(scope="session")
def checkpoints(trained):
    """A checkpoint for each registered id: the shared pendulum's path; (emulator, metadata)
    pairs of tiny emulators of the others."""
    return {"neuroanimator/PendulumActive-v0": trained[2], "neuroanimator/Lander-v0": tiny_emulator_of("lander"),
            "neuroanimator/Truck-v0": tiny_emulator_of("truck"),
            "neuroanimator/Dolphin-v0": tiny_emulator_of("dolphin", run_seconds=1.0)}


@pytest.mark.parametrize("env_id", list(envs.ENVIRONMENTS))
def test_every_registered_id_passes_gymnasiums_checker(env_id, checkpoints):
    env = gymnasium.make(env_id, checkpoint=checkpoints[env_id])
    check_env(env.unwrapped)
    model, task = envs.ENVIRONMENTS[env_id]
    inner = env.unwrapped
    assert inner.model.name == model and inner.task.name == task
    assert env.action_space.shape == (inner.emulator.layout.control.size,) and env.action_space.dtype == np.float32
    assert env.observation_space.shape == (inner.emulator.layout.state.size,)
    # The dolphin's emulator runs with its model's regularisation steps.
    assert (inner.emulator.regulariser is not None) == (model == "dolphin")
    env.close()


def test_make_vec_gives_the_vector_environment(trained):
    vec = gymnasium.make_vec("neuroanimator/PendulumActive-v0", num_envs=3, checkpoint=trained[2])
    assert isinstance(vec, EmulatorVectorEnv) and vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (3, 6) and obs.dtype == np.float32
    vec.close()


def test_vector_env_steps_as_the_single_env_does(trained):
    vec = EmulatorVectorEnv(trained[2], 4, task="pendulum-reach", starts="release", frame_skip=2)
    single = EmulatorEnv(trained[2], task="pendulum-reach", frame_skip=2)
    starts, _ = vec.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (3, 4, 3)).astype(np.float32)
    batch = [vec.step(a) for a in actions]
    obs, reward, terminated, truncated, info = batch[-1]
    assert obs.shape == (4, 6) and reward.shape == terminated.shape == truncated.shape == (4,)
    assert terminated.dtype == truncated.dtype == np.bool_ and info == {}
    for i in range(4):
        single.reset(options={"state": starts[i]})
        for t in range(3):
            o, r, term, trunc, _ = single.step(actions[t, i])
            np.testing.assert_allclose(o, batch[t][0][i], rtol=1e-5, atol=1e-5)
            assert r == pytest.approx(batch[t][1][i], rel=1e-5, abs=1e-4)
            assert term == batch[t][2][i] and trunc == batch[t][3][i]
    assert vec.dt == single.dt == 2 * single.emulator.dt


def test_step_is_compiled_once(trained):
    env = EmulatorEnv(trained[2])
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    assert env._transition._cache_size() == 1


def test_vector_env_autoresets_on_the_next_step(trained):
    vec = EmulatorVectorEnv(trained[2], 2, max_steps=2)
    vec.reset(seed=0)
    actions = np.zeros((2, 3), np.float32)
    assert not vec.step(actions)[3].any()
    last, reward, _, truncated, _ = vec.step(actions)
    assert truncated.all()
    obs, reward, terminated, truncated, _ = vec.step(actions)  # the reset step
    assert np.all(reward == 0) and not terminated.any() and not truncated.any()
    assert not np.allclose(obs, last)
    assert not vec.step(actions)[3].any()  # a fresh episode


def test_vector_env_same_step_autoreset_reports_the_final_observation(trained):
    vec = EmulatorVectorEnv(trained[2], 2, max_steps=1, autoreset_mode="SameStep",
                            terminated=lambda s: s[0] > 1e9)
    vec.reset(seed=0)
    obs, _, _, truncated, info = vec.step(np.zeros((2, 3), np.float32))
    assert truncated.all() and info["_final_obs"].all()
    assert info["final_obs"][0].shape == (6,) and not np.allclose(info["final_obs"][0], obs[0])


def test_reset_is_reproducible(trained):
    env, vec = EmulatorEnv(trained[2]), EmulatorVectorEnv(trained[2], 3)
    for make_starts in (lambda s: env.reset(seed=s)[0], lambda s: vec.reset(seed=s)[0]):
        first, again, other = make_starts(5), make_starts(5), make_starts(6)
        np.testing.assert_array_equal(first, again)
        assert not np.allclose(first, other)
    vec.reset(seed=5)
    vec.step(np.zeros((3, 3), np.float32))
    masked, _ = vec.reset(options={"reset_mask": np.array([True, False, False])})
    assert masked.shape == (3, 6)


def test_task_reward_is_minus_the_tasks_cost_and_user_functions_are_compiled_in(trained, active_model):
    emulator = trained[0]
    task = get_task("pendulum-reach")
    state = np.array([0.3, -0.2, 0.1, 0.5, 0.0, -0.4], np.float32)
    action = np.array([0.5, -2.0, 0.25], np.float32)  # -2 is outside the torque range: clipped to -1
    clipped = np.clip(action, -1, 1)
    env = EmulatorEnv(trained[2], task="pendulum-reach", goal=(0.4, 0.0, 0.1))
    env.reset(options={"state": state})
    obs, reward, terminated, truncated, _ = env.step(action)
    expected_state = emulator.step(jnp.asarray(state), jnp.asarray(clipped), jnp.zeros(0))
    np.testing.assert_allclose(obs, expected_state, rtol=1e-5, atol=1e-6)
    objective = task.objective(active_model, jnp.asarray([0.4, 0.0, 0.1], jnp.float32))
    cost = objective(jnp.stack([jnp.asarray(state), expected_state]), jnp.asarray(clipped)[None], 1)
    assert reward == pytest.approx(-float(cost), rel=1e-4)
    assert env.max_steps == round(task.seconds / emulator.dt) and not terminated and not truncated

    user = EmulatorEnv(trained[2], reward=lambda s, a, s1: jnp.sum(s1 - s) + jnp.sum(a),
                       terminated=lambda s: s[0] > 0.0, max_steps=3)
    user.reset(options={"state": state})
    obs, reward, terminated, _, _ = user.step(action)
    assert reward == pytest.approx(float(np.sum(obs - state) + clipped.sum()), rel=1e-4, abs=1e-5)
    assert terminated == bool(obs[0] > 0.0)
    plain = EmulatorEnv(trained[2])  # no task, no reward: a plain emulation, reward 0
    plain.reset(seed=0)
    assert plain.step(np.zeros(3, np.float32))[1] == 0.0


def test_default_emulator_is_trained_once_and_cached(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(envs.CACHE_VARIABLE, str(tmp_path))
    monkeypatch.setitem(envs.DEFAULT_TRAINING, "pendulum-active", {"examples": 300, "hidden": 8, "max_epochs": 2})
    env = gymnasium.make("neuroanimator/PendulumActive-v0")
    message = capsys.readouterr().err.strip().splitlines()
    assert len(message) == 1 and "training a small default emulator of pendulum-active" in message[0]
    cached = sorted((tmp_path / "envs").glob("*.npz"))
    assert len(cached) == 1 and envs.cache_dir() == tmp_path / "envs"
    env.reset(seed=0)
    env.step(env.action_space.sample())
    gymnasium.make("neuroanimator/PendulumActive-v0")
    assert capsys.readouterr().err == "" and sorted((tmp_path / "envs").glob("*")) == cached


def test_bad_input_is_refused_in_one_line(trained):
    path = trained[2]
    passive = load_model("pendulum-passive")
    skeleton = Emulator.create(passive.layout, 50, passive.dt, key=jax.random.PRNGKey(0))
    env = EmulatorEnv(path)
    vec = EmulatorVectorEnv(path, 2)
    vec.reset(seed=0)
    cases = {
        "unknown task": lambda: EmulatorEnv(path, task="no-such-task"),
        "is for model": lambda: EmulatorEnv(path, task="truck-park"),
        "no actuators": lambda: EmulatorEnv((skeleton, {"model": "pendulum-passive"})),
        "this environment emulates 'truck'": lambda: gymnasium.make("neuroanimator/Truck-v0", checkpoint=path),
        "checkpoint must be": lambda: EmulatorEnv(42),
        "not found": lambda: EmulatorEnv(str(path) + ".missing"),
        "call reset": lambda: env.step(np.zeros(3)),
        "action must have shape (3,)": lambda: (env.reset(seed=0), env.step(np.zeros(2))),
        "finite": lambda: env.step(np.full(3, np.nan)),
        "action must have shape (2, 3)": lambda: vec.step(np.zeros(3)),
        "one number per step": lambda: EmulatorEnv(path, reward=lambda s, a, s1: s1),
        "frame_skip": lambda: EmulatorEnv(path, frame_skip=0),
        "goal": lambda: EmulatorEnv(path, task="pendulum-reach", goal=(9.0, 0.0, 0.0)),
        "start state": lambda: env.reset(options={"state": np.zeros(4)}),
        "num_envs": lambda: EmulatorVectorEnv(path, 0),
        "autoreset_mode": lambda: EmulatorVectorEnv(path, 2, autoreset_mode="sometimes"),
    }
    for expected, call in cases.items():
        with pytest.raises(NeuroAnimatorError) as error:
            call()
        message = str(error.value)
        assert expected in message and "\n" not in message, (expected, message)


def test_benchmark_reports_env_and_physics_rates(trained):
    result = envs.env_steps_per_second(trained[2], steps=4, num_envs=3, vector_steps=2, repeats=1)
    assert result["model"] == "pendulum-active" and result["dt"] == 0.5
    for name, count in (("single", 1), ("vector", 3)):
        part = result[name]
        assert part["trajectories"] == count
        assert part["env"]["env_steps_per_second"] > 0
        for side in ("env", "physics", "emulator_rollout"):
            assert part[side]["simulated_seconds_per_second"] > 0
