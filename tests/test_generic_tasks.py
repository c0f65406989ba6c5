"""The tasks for any MuJoCo model with actuators (`travel`, `reach`): built from the model's
root, joints and actuators, with their errors as one-line messages, on a tiny crawler written
here (a body on a slide along x with two motored legs) and a free-floating body."""

import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.cli import main
from neuroanimator.control import TASK_FACTORIES, get_task, load_controller, replay, task_for
from neuroanimator.control.tasks._generic import actuators, body_size
from neuroanimator.data import generate
from neuroanimator.physics import LocalFrame, MujocoModel, PlanarFrame
from neuroanimator.train import TrainConfig, train

_LEGS = """
      <body name="front" pos=".2 0 0">
        <joint name="front" type="hinge" axis="0 1 0" range="-1 1" damping=".05"/>
        <geom type="capsule" fromto="0 0 0 0 0 -.13" size=".02" mass=".1"/>
      </body>
      <body name="back" pos="-.2 0 0">
        <joint name="back" type="hinge" axis="0 1 0" range="-1 1" damping=".05"/>
        <geom type="capsule" fromto="0 0 0 0 0 -.13" size=".02" mass=".1"/>
      </body>"""
_MOTORS = """
  <actuator>
    <motor joint="front" gear="2" ctrlrange="-1 1"/>
    <position joint="back" kp="3" kv=".1" ctrlrange="-1 1"/>
  </actuator>"""


def _crawler(root='<joint name="rootx" type="slide" axis="1 0 0"/>', actuated=True) -> str:
    return f"""<mujoco model="crawler">
  <compiler angle="radian"/>
  <option timestep="0.01"/>
  <worldbody>
    <geom name="floor" type="plane" size="20 20 .1"/>
    <body name="torso" pos="0 0 .15">
      {root}
      <geom type="capsule" fromto="-.2 0 0 .2 0 0" size=".04" mass="1"/>{_LEGS}
    </body>
  </worldbody>{_MOTORS if actuated else ""}
</mujoco>"""


@pytest.fixture(scope="module")
def crawler_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("models") / "crawler.xml"
    path.write_text(_crawler())
    return path


@pytest.fixture(scope="module")
def crawler(crawler_file):
    return MujocoModel(crawler_file.read_text(), name="crawler")


@pytest.fixture(scope="module")
def floater():
    return MujocoModel(_crawler('<freejoint name="root"/>'), name="floater")


@pytest.fixture(scope="module")
def crawler_checkpoint(crawler, tmp_path_factory):
    """A tiny N^5 emulator of the crawler (300 examples, 8 hidden units, 2 epochs)."""
    path = tmp_path_factory.mktemp("emulator") / "crawler.npz"
    data = generate(crawler, 5, 300, seed=0, progress=False)
    train(data, path, TrainConfig(hidden=8, max_epochs=2, patience=2), progress=False)
    return path


def test_the_generic_tasks_are_factories_not_registered_tasks():
    assert set(TASK_FACTORIES) == {"travel", "reach"}
    with pytest.raises(NeuroAnimatorError, match="travel is a task for any model"):
        get_task("travel")
    with pytest.raises(NeuroAnimatorError, match="unknown task for any model 'fly'"):
        task_for("fly", None)


@pytest.mark.parametrize("heading", [0.0, 0.5, np.pi])
def test_travel_distance_is_the_roots_displacement_along_the_heading(crawler, floater, heading):
    """On hand-made animations: the planar root moved 1.5 m along x; the free root 1.5 m along
    x and -0.4 m along y. The physical errors and the objective's forward term both give the
    displacement along the heading, and a replay that covers 60% of its plan falls 40% short."""
    for model, moved in ((crawler, (1.5, 0.0)), (floater, (1.5, -0.4))):
        task = task_for("travel", model, seconds=1.0)
        s0 = task.initial_state(model)
        states = np.repeat(s0[None], task.steps + 1, axis=0)
        t = np.linspace(0.0, 1.0, task.steps + 1)
        if isinstance(model.layout.frame, LocalFrame):
            x = model.layout.frame.position
            states[:, x], states[:, x + 1] = s0[x] + moved[0] * t, s0[x + 1] + moved[1] * t
        else:
            assert model.layout.frame.slides == (0,)
            states[:, 0] = s0[0] + moved[0] * t
        expected = moved[0] * np.cos(heading) + moved[1] * np.sin(heading)
        goal = np.array([heading])
        errors = task.errors(model, goal, states, states)
        assert errors["distance"] == pytest.approx(expected, abs=1e-12)
        controls = jnp.zeros((task.steps, model.layout.control.size))
        objective = task.objective(model, jnp.asarray(goal, jnp.float32))
        parts = jax.jit(objective.parts)(jnp.asarray(states, jnp.float32), controls)
        assert float(parts["forward"]) == pytest.approx(-expected, abs=1e-5)
        assert float(parts["work"]) == 0.0  # no motion of the joints, no work
        short = states.copy()
        short[:, :] = s0 + 0.6 * (states - s0)
        shortfall = task.errors(model, goal, short, short, states)["shortfall"]
        assert shortfall == (pytest.approx(0.4) if expected > 0.1 else np.inf)  # backwards promises nothing


def test_a_plan_goes_somewhere_by_the_bodys_size_not_the_models_extent(crawler):
    """travel keeps a plan on physics only where it promised over a tenth of the body's size.
    A floor, or a `<statistic>` the MJCF sets, can make MuJoCo's extent far larger than the
    body: the size is the box around the bounding spheres of the body's own geoms."""
    stated = _crawler().replace('<option timestep="0.01"/>', '<option timestep="0.01"/><statistic extent="50"/>')
    wall = '<body name="wall" pos="3 0 1"><geom type="box" size=".1 2 1"/></body>'  # welded to the world
    stated = stated.replace('<body name="torso"', wall + '<body name="torso"')
    big = MujocoModel(stated, name="crawler")
    assert float(big.mjmodel.stat.extent) == pytest.approx(50.0)
    # torso: centre (0, 0, .15), bounding radius .2 + .04; legs: centres (+-.2, 0, .085), radius .065 + .02
    box = np.array([0.57, 0.48, 0.48])
    assert body_size(big) == pytest.approx(np.linalg.norm(box), abs=1e-6) == body_size(crawler)
    task = task_for("travel", big, seconds=1.0)
    s0 = task.initial_state(big)
    planned = np.repeat(s0[None], task.steps + 1, axis=0)
    planned[:, 0] += np.linspace(0.0, 0.5, task.steps + 1)  # 0.5 m: over 0.089, under a tenth of 50
    travelled = s0 + 0.9 * (planned - s0)
    assert task.errors(big, np.zeros(1), travelled, travelled, planned)["shortfall"] == pytest.approx(0.1)
    planned[:, 0] = s0[0] + np.linspace(0.0, 0.05, task.steps + 1)  # under a tenth of the body
    assert task.errors(big, np.zeros(1), planned, planned, planned)["shortfall"] == np.inf


def test_the_tasks_build_for_a_planar_and_a_free_root(crawler, floater):
    assert isinstance(crawler.layout.frame, PlanarFrame) and isinstance(floater.layout.frame, LocalFrame)
    for model in (crawler, floater):
        travel = task_for("travel", model)
        # 0.05 s super steps, a variable per actuator every 0.25 s
        assert (travel.n, travel.steps, travel.seconds, travel.knots) == (5, 100, 5.0, 20)
        assert travel.default_goal == (0.0,) and travel.synthesis.method == "adam" and travel.synthesis.starts == 1
        reach = task_for("reach", model, seconds=2.0, n=10)
        # the joints the actuators drive, their goal a quarter of the way to a limit
        assert reach.goal_names == ("front", "back") and (reach.n, reach.steps) == (10, 20)
        assert reach.default_goal == (0.25, 0.25) and reach.goal_low == (-1.0, -1.0)
        assert reach.synthesis.method == "levenberg-marquardt"
        assert reach.errors(model, np.zeros(2), reach.initial_state(model)[None], None) == {"position": 0.0,
                                                                                           "speed": 0.0}
    assert task_for("reach", crawler, joints=["back", "rootx"]).goal_names == ("back", "rootx")
    with pytest.raises(NeuroAnimatorError, match="more than 60 degrees off"):
        task_for("travel", crawler).check_goal([1.2])  # the crawler slides along x only
    task_for("travel", floater).check_goal([1.2])


def test_work_is_the_actuators_mechanical_power(crawler):
    """A motor's and a position servo's power, from the state and the control, is MuJoCo's
    actuator force times the actuator's velocity."""
    m, data = crawler.mjmodel, mujoco.MjData(crawler.mjmodel)
    rng = np.random.default_rng(0)
    state = crawler.rest_state() + rng.normal(0.0, 0.3, crawler.layout.state.size)
    control = rng.uniform(-1, 1, m.nu)
    data.qpos[:], data.qvel[:], data.ctrl[:] = crawler.qpos(state), state[m.nq:], control
    mujoco.mj_forward(m, data)
    acts = actuators(crawler)
    assert acts.powered.tolist() == [0, 1] and acts.others.size == 0
    np.testing.assert_allclose(acts.power(state[None], control[None])[0],
                               data.actuator_force * data.actuator_velocity, rtol=1e-5)


def _error(capsys, *argv) -> str:
    assert main(list(argv)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("neuroanimator: error: "), err
    return err


def test_bad_input_is_a_one_line_error(crawler_file, tmp_path, capsys):
    out = tmp_path / "c"
    idle = tmp_path / "idle.xml"
    idle.write_text(_crawler(actuated=False))
    crawler = ("--model", str(crawler_file))

    def error(*argv) -> str:
        return _error(capsys, "control", *argv, "--out", str(out))

    assert "has no actuators" in error("travel", "--model", str(idle))
    assert "has no hinge or slide joint 'knee'" in error("reach", *crawler, "--joints", "front,knee")
    assert "give the model with --model" in error("travel")
    assert "give the model with --model" in error("reach")
    for seconds in ("0", "-1", ""):
        assert "--seconds" in error("travel", *crawler, "--seconds", seconds)
    assert "holds no super step" in error("travel", *crawler, "--seconds", "0.01")
    assert "options of the tasks for any model" in error("pendulum-reach", *crawler)
    assert "takes no joints" in error("travel", *crawler, "--joints", "front")
    assert "unknown baseline 'annealing'" in error("travel", *crawler, "--baselines", "annealing")
    assert "MJCF file not found" in error("travel", "--model", str(tmp_path / "no.xml"))
    assert not out.exists()


def test_control_travel_runs_end_to_end_with_a_baseline(crawler, crawler_file, crawler_checkpoint, tmp_path,
                                                        capsys):
    out = tmp_path / "travel"
    assert main(["control", "travel", "--model", str(crawler_file), "--checkpoint", str(crawler_checkpoint),
                 "--seconds", "2", "--iterations", "4", "--no-video", "--no-compilation-cache",
                 "--baselines", "cma-es", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "physics, open loop" in printed and "cma-es" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task"] == "travel" and summary["model"] == str(crawler_file)
    assert summary["model_hash"] == crawler.content_hash
    assert set(summary["open_loop"]["errors"]) == {"distance", "planned_distance", "shortfall"}
    planned = summary["open_loop"]["errors"]["planned_distance"]
    assert planned == pytest.approx(summary["emulator_errors"]["distance"])
    cma = summary["baselines"]["cma-es"]
    assert cma["evaluations"] >= 1 and "distance" in cma["errors"] and "variables" not in cma
    # the controller drives the physical model to the replay's distance
    arrays, meta = load_controller(out / "controller.npz")
    assert meta["n"] == 5 and arrays["controls"].shape == (40, 2)
    states = replay(crawler, arrays["initial_state"], arrays["controls"], meta["n"])
    assert states[-1, 0] - states[0, 0] == pytest.approx(summary["open_loop"]["errors"]["distance"], abs=1e-9)


def test_control_members_plans_on_each_of_the_tasks_own_emulators(crawler, crawler_file, crawler_checkpoint,
                                                                  tmp_path, capsys, monkeypatch):
    """`--members 2 --each`: the task's own first emulator and one more from the next seed,
    planned on together; the options that name emulators themselves are refused."""
    from neuroanimator import bench
    from neuroanimator.emulator import load_checkpoint

    second = tmp_path / "second.npz"
    train(generate(crawler, 5, 300, seed=1, progress=False), second,
          TrainConfig(hidden=8, max_epochs=2, patience=2, seed=1), progress=False)
    files = {0: crawler_checkpoint, 1: second}
    asked = []

    def own(task, cache, *, seed=0, **kwargs):  # the task's emulator of `seed`, as the cache would give it
        asked.append(seed)
        return load_checkpoint(files[seed])[0], {"path": str(files[seed])}

    monkeypatch.setattr(bench, "task_emulator", own)
    monkeypatch.setattr(bench, "task_emulators",
                        lambda task, cache, *, seed=0, members=None, **kw: [own(task, cache, seed=seed + k)
                                                                            for k in members])
    out = tmp_path / "each"
    base = ["control", "travel", "--model", str(crawler_file), "--seconds", "2", "--iterations", "4", "--no-video",
            "--no-compilation-cache"]
    assert main([*base, "--members", "2", "--each", "--out", str(out)]) == 0
    capsys.readouterr()
    assert asked == [0, 1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["emulator"] == str(crawler_checkpoint) and summary["each"] is True
    assert summary["members"] == "the task's other emulators"

    def error(*argv) -> str:
        return _error(capsys, *base, *argv, "--out", str(tmp_path / "refused"))

    assert "the others serve --each, --ensemble or --correct" in error("--members", "2")
    assert "not with --checkpoint" in error("--members", "2", "--each", "--checkpoint", str(crawler_checkpoint))
    assert "not with --member" in error("--members", "2", "--each", "--member", str(second))
    assert "--members" in error("--members", "0")
    assert not (tmp_path / "refused").exists()


def test_starts_are_chosen_on_physical_replays_of_goals_of_their_own(crawler, crawler_checkpoint, tmp_path):
    """`choose_starts`: plans for goals of its own stream from every candidate number of starts,
    each replayed on physics; the lowest mean objective there wins. `bench.task_starts` caches the
    choice per task and emulator file; a task that does not choose keeps its own starts."""
    import dataclasses

    from neuroanimator.bench import task_starts
    from neuroanimator.control import StartsChoice, TaskProblem, choose_starts
    from neuroanimator.emulator import load_checkpoint

    emulator = load_checkpoint(crawler_checkpoint)[0]
    task = task_for("travel", crawler, seconds=1.0)
    task = dataclasses.replace(task, synthesis=dataclasses.replace(task.synthesis, iterations=5))
    problem = TaskProblem(task, crawler, emulator, task.default_goal)
    settings = StartsChoice(candidates=(1, 3), goals=2)
    chosen, record = choose_starts(problem, settings, progress=False)
    objective = np.asarray(record["objective"])
    assert objective.shape == (2, 2) and np.isfinite(objective).all()
    assert chosen == (1, 3)[int(np.argmin(objective.mean(axis=1)))] == record["starts"]
    goals = np.asarray(record["goals"])
    assert len(np.unique(goals)) == 2 and not np.any(goals == task.default_goal[0])
    for i, starts in enumerate((1, 3)):  # each entry is that plan's replay on physics
        for j, goal in enumerate(goals):
            p = TaskProblem(task, crawler, emulator, goal, like=problem)
            plan = p.synthesise(starts=starts)
            assert p.replay(plan.controls, 0.0, 0, plan.states).objective == pytest.approx(objective[i, j], rel=1e-6)
    again, _ = choose_starts(problem, settings, progress=False)
    assert again == chosen  # the same goals and starts every time
    with pytest.raises(NeuroAnimatorError, match="Levenberg-Marquardt synthesises from one start"):
        reach = task_for("reach", crawler, seconds=1.0)  # a sum of squares, by Levenberg-Marquardt
        choose_starts(TaskProblem(reach, crawler, emulator, reach.default_goal), settings)
    for bad in ((1,), (3, 1), (0, 2), (2, 2)):
        with pytest.raises(NeuroAnimatorError, match="two or more candidates"):
            StartsChoice(candidates=bad)

    chooser = dataclasses.replace(task, emulator=dataclasses.replace(task.emulator, choose_starts=settings))
    first, made = task_starts(chooser, crawler, emulator, [str(crawler_checkpoint)], tmp_path, progress=False)
    cached, kept = task_starts(chooser, crawler, emulator, [str(crawler_checkpoint)], tmp_path, progress=False)
    assert first == cached == chosen and not made["cached"] and kept["cached"]
    assert kept["objective"] == made["objective"] == record["objective"]
    assert len(list(tmp_path.glob("crawler-N5-travel-starts-*.npz"))) == 1
    plain = dataclasses.replace(task, emulator=dataclasses.replace(task.emulator, choose_starts=None))
    assert task_starts(plain, crawler, emulator, [str(crawler_checkpoint)], tmp_path) == (1, None)


def test_control_travel_plans_from_the_starts_chosen_for_its_own_emulator(crawler_file, crawler_checkpoint,
                                                                          tmp_path, capsys, monkeypatch):
    """On the task's own emulator, under the task's own synthesis settings, `control travel`
    plans from the starts chosen on replays (cached in --cache); `--starts`, `--iterations` or
    `--lr` leave the choice out."""
    from neuroanimator import bench
    from neuroanimator.emulator import load_checkpoint

    monkeypatch.setattr(bench, "task_emulator", lambda task, cache, *, seed=0, **kwargs: (
        load_checkpoint(crawler_checkpoint)[0], {"path": str(crawler_checkpoint)}))
    base = ["control", "travel", "--model", str(crawler_file), "--seconds", "1", "--no-video",
            "--no-compilation-cache", "--cache", str(tmp_path / "cache")]
    assert main([*base, "--out", str(tmp_path / "chosen")]) == 0
    printed = capsys.readouterr().out
    assert "chosen on 6 goals of its own replayed on physics (mean objective 1: " in printed
    summary = json.loads((tmp_path / "chosen" / "summary.json").read_text())
    (choice,) = (tmp_path / "cache").glob("crawler-N5-travel-starts-*.npz")
    assert summary["starts_choice"] == str(choice)
    starts = int(printed.split("starts: ")[1].split(",")[0])
    assert starts in (1, 6) and summary["synthesis"]["starts"] == starts
    assert main([*base, "--out", str(tmp_path / "again")]) == 0
    assert "(cached)" in capsys.readouterr().out
    for given in (["--starts", "2"], ["--iterations", "4"], ["--lr", "0.2"]):
        out = tmp_path / given[0].strip("-")
        assert main([*base, *given, "--out", str(out)]) == 0
        assert "chosen on" not in capsys.readouterr().out
        assert "starts_choice" not in json.loads((out / "summary.json").read_text())


def test_refinement_cache_keys_follow_a_per_model_tasks_horizon_and_goal(crawler):
    """A per-model task's refined emulators are cached by its horizon and goal (`--seconds`,
    `--joints`), so that travel over 2 s never gets the emulator refined on 5 s plans; a paper
    task's keys stay as they were."""
    from neuroanimator.bench._suite import _planned_with

    five, two = task_for("travel", crawler), task_for("travel", crawler, seconds=2.0)
    assert _planned_with(five)["plans"] == {"steps": 100, "knots": 20, "goal": ["heading"]}
    assert _planned_with(two)["plans"]["steps"] == 40 and _planned_with(five) != _planned_with(two)
    assert _planned_with(task_for("reach", crawler)) != _planned_with(task_for("reach", crawler, joints=["back"]))
    assert _planned_with(get_task("truck-park")) == {}
