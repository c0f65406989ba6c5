"""Controller synthesis by backpropagation through time (paper sec. 4), its tasks and their objectives."""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import travelling_wave

from neuroanimator import NeuroAnimatorError
from neuroanimator.cli import main
from neuroanimator.control import (
    BASELINES,
    CALIBRATE_STREAM,
    LIBRARY_STREAM,
    TASKS,
    CalibrateSettings,
    Controller,
    Objective,
    PlanLibrary,
    RefineSettings,
    Squares,
    SynthesisSettings,
    TaskProblem,
    actuator_work,
    animation_function,
    calibrate,
    calibration_shape,
    effort,
    final_state,
    get_task,
    jacobian_mode,
    load_controller,
    register_task,
    replay,
    run_baseline,
    save_controller,
    solve,
    synthesis_function,
    synthesise,
    task_names,
    write_outputs,
)
from neuroanimator.control._solve import RESTART_SEED
from neuroanimator.control._synthesis import STARTS_SEED
from neuroanimator.control.tasks.dolphin_swim import _muscle_work
from neuroanimator.control.tasks.lander_land import _rest_height as _lander_rest_height
from neuroanimator.control.tasks.lander_land import _soft_touchdown
from neuroanimator.physics import every_super_step

# Central differences in float32 with h = 1e-2 on an O(1) objective: ~1e-3 rounding and
# O(h^2) truncation; a wrong gradient is off by O(1).
GRADIENT_TOLERANCE = 2e-2


def _task(emulator, goal, steps=10, knots=5):
    layout = emulator.layout
    controller = Controller.create(layout.control, steps, knots)
    objective = Objective.of(effort=(1e-3, effort(layout.control.low, layout.control.high)),
                             final=(1.0, final_state(layout, range(6), np.r_[goal, 0, 0, 0], [0.3] * 3 + [1.0] * 3)))
    return controller, objective


def _at_goal(goal):
    """Success on the emulator: final angles within 0.1 rad, speeds within 0.3 rad/s."""
    def met(states):
        d = states[-1] - np.r_[goal, 0, 0, 0]
        return bool(np.all(np.abs(d[:3]) < 0.1) and np.all(np.abs(d[3:]) < 0.3))

    return met


def test_controller_maps_variables_within_limits(active_model):
    for interpolation in ("constant", "linear"):
        c = Controller.create(active_model.layout.control, 40, 20, interpolation)
        u = np.asarray(c.controls(jnp.asarray(np.random.default_rng(0).normal(size=(20, 3)) * 10)))
        assert u.shape == (40, 3) and np.all(np.abs(u) <= 1.0)
        target = np.linspace(-0.9, 0.9, 60).reshape(20, 3)
        if interpolation == "constant":
            np.testing.assert_allclose(np.asarray(c.controls(c.variables_for(target)))[::2], target, atol=1e-4)
    with pytest.raises(ValueError):
        Controller.create(active_model.layout.control, 10, 11)


def test_bptt_gradient_matches_finite_differences(trained):
    emulator = trained[0]
    controller, objective = _task(emulator, [0.4, -0.2, 0.1])
    animate = animation_function(emulator, controller, objective, np.zeros(6))
    v = jnp.asarray(np.random.default_rng(1).normal(size=controller.shape) * 0.5, jnp.float32)
    grad = np.asarray(jax.grad(lambda x: animate(x)[0])(v))
    h = 1e-2
    rng = np.random.default_rng(2)
    for _ in range(6):
        i, j = rng.integers(controller.shape[0]), rng.integers(controller.shape[1])
        e = jnp.zeros_like(v).at[i, j].set(h)
        numeric = (float(animate(v + e)[0]) - float(animate(v - e)[0])) / (2 * h)
        assert abs(numeric - grad[i, j]) <= GRADIENT_TOLERANCE * max(1.0, abs(numeric))


def test_synthesis_reaches_an_easy_goal_on_the_emulator(trained):
    emulator = trained[0]
    goal = np.array([0.3, 0.0, 0.0])
    controller, objective = _task(emulator, goal)

    met = _at_goal(goal)

    result = synthesise(emulator, controller, objective, np.zeros(6),
                        SynthesisSettings(method="momentum", learning_rate=0.3, iterations=300), success=met,
                        progress=False)
    assert result.succeeded, result.message
    assert result.history[-1] < result.history[0]
    assert result.controls.shape == (10, 3) and np.all(np.abs(result.controls) <= 1.0)


def test_diverging_synthesis_stops_and_keeps_the_best(trained):
    emulator = trained[0]
    controller, objective = _task(emulator, [0.3, 0.0, 0.0])
    with pytest.raises(ValueError, match="learning_rate must be a number > 0, got nan"):
        SynthesisSettings(method="gradient-descent", learning_rate=float("nan"))
    # a finite rate so large that the first step overflows: the objective becomes NaN
    result = synthesise(emulator, controller, objective, np.zeros(6),
                        SynthesisSettings(method="gradient-descent", learning_rate=1e300, iterations=5),
                        progress=False)
    assert "diverged" in result.message and result.iterations < 5
    assert np.all(np.isfinite(result.controls))
    with pytest.raises(NeuroAnimatorError, match="unknown synthesis method"):
        synthesise(emulator, controller, objective, np.zeros(6), SynthesisSettings(method="annealing"),
                   progress=False)


def test_controller_file_round_trips_and_replays(active_model, tmp_path):
    controls = np.random.default_rng(3).uniform(-1, 1, (8, 3))
    s0 = np.array([0.2, -0.1, 0.0, 0.0, 0.0, 0.0])
    path = tmp_path / "controller.npz"
    save_controller(path, controls=controls, variables=np.zeros((4, 3)), initial_state=s0,
                    metadata={"model": active_model.name, "model_hash": active_model.content_hash, "n": 50})
    arrays, meta = load_controller(path)
    assert meta["n"] == 50 and np.array_equal(arrays["controls"], controls)
    states = replay(active_model, arrays["initial_state"], arrays["controls"], meta["n"])
    assert states.shape == (9, 6) and np.array_equal(states[0], s0)
    direct = active_model.simulate(s0[None], np.repeat(controls[None], 50, axis=1))[0, 49::50]
    np.testing.assert_array_equal(states[1:], direct)


def test_objective_residuals_are_the_objective(trained):
    emulator = trained[0]
    _, objective = _task(emulator, [0.4, -0.2, 0.1])
    assert objective.least_squares
    states = jnp.asarray(np.random.default_rng(4).normal(size=(11, 6)), jnp.float32)
    controls = jnp.asarray(np.random.default_rng(5).uniform(-1, 1, (10, 3)), jnp.float32)
    r = objective.residuals(states, controls)
    assert float(0.5 * jnp.sum(r**2)) == pytest.approx(float(objective(states, controls)), rel=1e-5)
    work = Objective.of(work=(1.0, actuator_work([3, 4, 5])))
    assert not work.least_squares
    with pytest.raises(NeuroAnimatorError, match="not sums of squares"):
        work.residuals(states, controls)


def test_reverse_mode_jacobian_is_the_forward_one(trained):
    """Levenberg-Marquardt's Jacobian taken in reverse mode (the terms that read the states)
    and without the emulator (`effort`, the controls alone) has the forward mode's rows,
    the state terms' first; `jacobian_mode` picks reverse mode for a final-state goal."""
    emulator = trained[0]
    controller, objective = _task(emulator, [0.4, -0.2, 0.1], steps=12, knots=12)
    assert not objective.terms[0].reads_states and objective.terms[1].reads_states
    v = jnp.asarray(np.random.default_rng(6).normal(0.0, 0.7, controller.shape), jnp.float32)
    s0 = jnp.asarray([0.1, -0.2, 0.05, 0.0, 0.3, 0.0], jnp.float32)
    out = {}
    for mode in ("forward", "reverse"):
        function, _ = synthesis_function(emulator, controller, objective, "levenberg-marquardt", jacobian=mode)
        out[mode] = jax.jit(function)(v, s0, jnp.int32(3), jnp.zeros(0, jnp.float32))
    (value, states), (r, jac) = out["forward"]
    (value_r, states_r), (r_r, jac_r) = out["reverse"]
    states_rows = 6  # the final state's angles and speeds; the effort's 12 x 3 follow
    order = np.r_[np.arange(36, 42), np.arange(36)]
    np.testing.assert_allclose(r_r, np.asarray(r)[order], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(jac_r, np.asarray(jac)[order], rtol=1e-3, atol=1e-4 * float(jnp.max(jnp.abs(jac))))
    assert float(value_r) == pytest.approx(float(value), rel=1e-5) and r_r.shape == (states_rows + 36,)
    # One animation, computed by two compiled programs: the same to float32 rounding (bitwise on
    # some processors, not on others).
    np.testing.assert_allclose(states_r, states, rtol=1e-5, atol=1e-6)
    assert jacobian_mode(emulator, controller, objective) == "reverse"  # 6 rows against 36 variables
    every_step = Objective.of(path=(1.0, Squares(lambda states, controls, end: states[1:, :3])))
    assert jacobian_mode(emulator, controller, every_step) == "forward"  # 36 rows against 36


def test_host_controls_are_the_controllers(trained):
    controller = Controller.create(trained[0].layout.control, 12, 4, "linear")
    v = np.random.default_rng(7).normal(0.0, 2.0, controller.shape)
    v[0, 0], v[1, 1] = -1e3, 1e3  # saturated, without an overflow warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        host = controller.host_controls(v)
    np.testing.assert_allclose(host, controller.controls(jnp.asarray(v, jnp.float32)), atol=1e-6)


def test_levenberg_marquardt_reaches_an_easy_goal_in_few_iterations(trained):
    emulator = trained[0]
    goal = np.array([0.3, 0.0, 0.0])
    controller, objective = _task(emulator, goal)

    met = _at_goal(goal)

    result = synthesise(emulator, controller, objective, np.zeros(6),
                        SynthesisSettings(method="levenberg-marquardt", iterations=30), success=met, progress=False)
    assert result.succeeded, result.message
    momentum = synthesise(emulator, controller, objective, np.zeros(6),
                          SynthesisSettings(method="momentum", learning_rate=0.3, iterations=300), success=met,
                          progress=False)
    assert result.iterations < momentum.iterations  # what the option is for


@pytest.mark.parametrize("goal, message", [
    ([0.3, 0.1], "has 3 values"),
    ([0.3, float("nan"), 0.0], "must be finite"),
    ([2.0, 0.0, 0.0], "outside the reachable range"),
    ("abc", "must be numbers"),
])
def test_task_goal_validation(goal, message):
    with pytest.raises(NeuroAnimatorError, match=message):
        get_task("pendulum-reach").check_goal(goal)


def test_tasks_are_well_formed(active_model):
    for task in TASKS.values():
        assert len(task.default_goal) == len(task.goal_names) == len(task.goal_low) == len(task.goal_high)
        task.check_goal(task.default_goal)
        rng = np.random.default_rng(0)
        for _ in range(20):
            task.check_goal(task.goal_sampler(rng))  # the benchmark's goals are valid goals
        # the paper's variables: pendulum 60, truck 40, lander 80 (20 s of N^50, 20 per actuator);
        # dolphin 60 (one per 2 emulator steps for each of 6 muscles: 10 s)
        controls = {"pendulum-reach": 3, "truck-park": 2, "lander-land": 4, "dolphin-swim": 6}[task.name]
        assert task.knots * controls == {"pendulum-reach": 60, "truck-park": 40, "lander-land": 80,
                                         "dolphin-swim": 60}[task.name]
        assert (task.steps, task.knots) == ((20, 10) if task.name == "dolphin-swim" else (40, 20))


def test_random_goals_cover_the_whole_accepted_range():
    """truck-park and lander-land draw goals from everything they accept: beside and behind
    the start, any heading."""
    for name in ("truck-park", "lander-land"):
        task = get_task(name)
        rng = np.random.default_rng(0)
        goals = np.array([task.goal_sampler(rng) for _ in range(400)])
        low, high = np.array(task.goal_low), np.array(task.goal_high)
        assert np.all(goals >= low) and np.all(goals <= high)
        assert np.all(goals.min(0) < low + 0.1 * (high - low)) and np.all(goals.max(0) > high - 0.1 * (high - low))


def test_task_settings_are_the_shipped_values():
    """Each task's synthesis and emulator settings, as the benchmark's figures were made with."""
    default = SynthesisSettings("levenberg-marquardt", 1.0, 0.5, 30, 0.5, None)
    assert task_names() == ("pendulum-reach", "truck-park", "lander-land", "dolphin-swim")
    assert get_task("pendulum-reach").synthesis == dataclasses.replace(default, replan="on-miss")
    assert get_task("truck-park").synthesis == dataclasses.replace(default, restarts=8, restart_scale=2.0)
    assert get_task("lander-land").synthesis == dataclasses.replace(default, restarts=8, restart_scale=2.0,
                                                                    replan_iterations=20)
    for name in ("pendulum-reach", "truck-park", "lander-land"):
        assert not get_task(name).emulator.regularise
    assert get_task("pendulum-reach").emulator.refine == get_task("truck-park").emulator.refine == RefineSettings()
    assert get_task("lander-land").emulator.refine is None
    assert get_task("lander-land").emulator.calibrate == CalibrateSettings(library=500)
    assert get_task("truck-park").emulator.calibrate == CalibrateSettings(goals=0, library=1000)
    assert all(get_task(n).emulator.calibrate is None for n in ("pendulum-reach", "dolphin-swim"))
    assert get_task("truck-park").hard_goal == (-6.0, 3.0, 3.1) and get_task("lander-land").hard_goal == (-7.0, 6.0, -2.8)
    dolphin = get_task("dolphin-swim")
    assert dolphin.synthesis == SynthesisSettings("momentum", 10.0, 0.3, 20, 0.5, 0.01)
    assert dolphin.emulator.regularise and dolphin.emulator.training == {}
    assert get_task("lander-land").emulator.training == {
        "examples": 200_000, "hidden": 96, "rest_fraction": 0.3, "control_amplitude": (0.05, 1.0),
        "starts": "landing", "normalisation": "robust", "loss": "huber", "ceiling": 10.0}
    assert [get_task(n).paper_iterations for n in task_names()] == [20, 15, 15, 20]
    with pytest.raises(NeuroAnimatorError, match="unknown synthesis method 'annealing'"):
        SynthesisSettings(method="annealing")


@pytest.fixture
def own_task():
    """A copy of pendulum-reach registered under a name of its own (unregistered afterwards)."""
    from neuroanimator.control import _task  # the registry itself, to unregister

    task = dataclasses.replace(get_task("pendulum-reach"), name="pendulum-reach-copy",
                               synthesis=SynthesisSettings(iterations=7))
    yield register_task(task)
    _task._REGISTRY.pop(task.name, None)


def test_a_registered_task_is_found_by_name_and_by_the_command_line(own_task, tmp_path, capsys):
    assert get_task("pendulum-reach-copy") is own_task and TASKS["pendulum-reach-copy"] is own_task
    assert task_names()[-1] == "pendulum-reach-copy"
    with pytest.raises(TypeError):
        TASKS["other"] = own_task  # a read-only view of the registry
    with pytest.raises(NeuroAnimatorError, match="already registered"):
        register_task(own_task)
    assert register_task(own_task, replace=True) is own_task
    with pytest.raises(NeuroAnimatorError) as unknown:
        get_task("no-such-task")
    assert str(unknown.value).startswith("unknown task 'no-such-task': use one of pendulum-reach, ")
    assert "pendulum-reach-copy" in str(unknown.value) and "\n" not in str(unknown.value)
    with pytest.raises(NeuroAnimatorError, match="task name"):
        dataclasses.replace(own_task, name="two,tasks")
    # The command line takes it (its goal is checked before any emulator is needed) and names it
    # among the known tasks.
    out = tmp_path / "c"
    assert main(["control", "pendulum-reach-copy", "--goal", "3,0,0", "--out", str(out)]) == 2
    assert "pendulum-reach-copy: goal angle1 = 3 is outside" in capsys.readouterr().err
    assert main(["control", "no-such-task", "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "unknown task 'no-such-task'" in error and "pendulum-reach-copy" in error
    assert main(["bench", "control", "--tasks", "pendulum-reach,no-such-task", "--out", str(out)]) == 2
    assert "unknown task 'no-such-task'" in capsys.readouterr().err
    assert not out.exists()


def test_task_errors_measure_the_goal(active_model):
    task = get_task("pendulum-reach")
    goal = task.check_goal([0.4, 0.1, -0.1])
    at_goal = np.zeros((41, 6))
    at_goal[-1, :3] = goal
    errors = task.errors(active_model, goal, at_goal, at_goal)
    assert errors == {"angle": pytest.approx(0.0), "speed": 0.0} and task.met(errors)
    at_goal[-1, 0] += 0.15
    assert not task.met(task.errors(active_model, goal, at_goal, at_goal))


def test_closed_loop_replays_its_own_controls(trained, active_model):
    task = get_task("pendulum-reach")
    problem = TaskProblem(task, active_model, trained[0], [0.35, 0.0, 0.0], "levenberg-marquardt")
    result = solve(problem, iterations=5, replan_every=10, replan_iterations=2, replan="always", progress=False)
    closed = result.closed_loop
    assert closed.controls.shape == (40, 3) and np.all(np.abs(closed.controls) <= 1.0)
    # the first 10 super steps are the open-loop plan's, the rest re-planned
    np.testing.assert_allclose(closed.controls[:10], result.open_loop.controls[:10])
    states, fine = problem.physics(closed.controls)
    np.testing.assert_allclose(closed.states, states, atol=1e-9)
    assert closed.errors == task.errors(active_model, problem.goal, states, fine)
    assert result.synthesis.compile_seconds > 0 and closed.iterations == result.synthesis.iterations + 3 * 2
    # re-planned through a function of its own: the Jacobian of a final-state goal in reverse mode
    assert problem.replan_compile_seconds > 0 and problem._replan_function() is not problem.compiled


@pytest.mark.parametrize("tolerance", [1e6, 0.0])
def test_on_miss_closed_loop_keeps_a_plan_that_meets_and_re_plans_one_that_misses(trained, active_model, tolerance):
    """`replan="on-miss"`: where every remainder meets the goal on the emulator (tolerances
    that any animation meets), each re-plan stops at its first iteration and the controls stay
    the open-loop plan's; where none can (zero tolerances), each spends its budget, as
    "always" does."""
    task = get_task("pendulum-reach")
    assert task.synthesis.replan == "on-miss"  # the task's own rule
    # the task's own budget a re-plan (`replan_iterations`), 2 here
    task = dataclasses.replace(task, tolerances={k: tolerance for k in task.tolerances},
                               synthesis=dataclasses.replace(task.synthesis, replan_iterations=2))
    problem = TaskProblem(task, active_model, trained[0], [0.35, 0.0, 0.0], "levenberg-marquardt")
    result = solve(problem, iterations=5, replan_every=10, progress=False)
    closed, plain = result.closed_loop, result.open_loop
    if tolerance:
        np.testing.assert_array_equal(closed.controls, plain.controls)
        assert closed.iterations == result.synthesis.iterations + 3
    else:
        assert closed.iterations == result.synthesis.iterations + 3 * 2
        assert not np.allclose(closed.controls[10:], plain.controls[10:])
    with pytest.raises(NeuroAnimatorError, match="unknown re-planning rule 'sometimes'"):
        SynthesisSettings(replan="sometimes")


def test_calibration_is_the_mean_error_along_replays_of_goals_of_its_own(trained, active_model):
    """`calibrate`: the emulator's error at each super step along physical replays of plans for
    goals of its own stream; calibrated by one replay, the emulator reproduces that replay."""
    task = dataclasses.replace(get_task("pendulum-reach"), synthesis=SynthesisSettings(iterations=3))
    problem = TaskProblem(task, active_model, trained[0], task.default_goal)
    one, _ = calibrate(problem, CalibrateSettings(goals=1, seed=5), progress=False)
    two, record2 = calibrate(problem, CalibrateSettings(goals=2, seed=5), progress=False)
    rng = np.random.default_rng([5, CALIBRATE_STREAM])
    goals = [task.goal_sampler(rng) for _ in range(2)]
    assert [g["goal"] for g in record2["goals"]] == [g.tolist() for g in goals] and record2["replays"] == 2
    offsets = []
    for goal in goals:
        p = TaskProblem(task, active_model, trained[0], goal, like=problem)
        plan = p.synthesise(progress=False)
        replay = p.replay(plan.controls, 0.0, 0)
        offsets.append(p.replay_offsets(replay))
        if not offsets[1:]:  # the first: calibrated by its own replay, the emulator animates it as physics did
            calibrated = TaskProblem(task, active_model, trained[0], goal, calibration=one)
            f32 = lambda x: np.asarray(x, np.float32)
            states = np.asarray(calibrated.compiled(f32(plan.variables), f32(calibrated.initial_state), np.int32(0),
                                                    f32(goal), one)[0][1])
            np.testing.assert_allclose(states, replay.states, atol=1e-3)
            assert np.abs(plan.states - replay.states).max() > 1e-2  # which uncalibrated it did not
            # and its syntheses go through the calibration
            again = calibrated.synthesise(iterations=1, initial_variables=plan.variables, progress=False)
            np.testing.assert_allclose(again.states, states, atol=1e-5)
    np.testing.assert_allclose(two, np.mean(offsets, axis=0), atol=1e-6)
    assert one.shape == (task.steps, trained[0].layout.change_size)
    with pytest.raises(NeuroAnimatorError, match="uncalibrated"):
        calibrate(TaskProblem(task, active_model, trained[0], goals[0], calibration=one), progress=False)
    with pytest.raises(NeuroAnimatorError, match="calibration of shape"):
        TaskProblem(task, active_model, trained[0], goals[0], calibration=one[1:])


def test_calibration_library_plans_from_the_corrected_plan_of_the_nearest_goal(trained, active_model):
    """`CalibrateSettings.library`: plans for goals of the library's own stream, corrected with
    physical replays, each kept with its last replay's offsets and its variables. A problem
    given the library takes the entry nearest its goal: calibrated by that entry's offsets, its
    emulator animates the entry's controls as the physics did, and synthesis starts from them."""
    task = dataclasses.replace(get_task("pendulum-reach"), synthesis=SynthesisSettings(iterations=3),
                               tolerances={"angle": 10.0, "speed": 10.0})  # every goal met: every entry kept
    problem = TaskProblem(task, active_model, trained[0], task.default_goal)
    library, record = calibrate(problem, CalibrateSettings(goals=1, seed=5, library=3, replays=2), progress=False)
    mean, _ = calibrate(problem, CalibrateSettings(goals=1, seed=5), progress=False)
    assert isinstance(library, PlanLibrary)
    np.testing.assert_array_equal(library.mean, mean)  # the library's plans were made on the calibration
    rng = np.random.default_rng([5, LIBRARY_STREAM])
    np.testing.assert_array_equal(library.goals, [task.goal_sampler(rng) for _ in range(3)])
    assert record["library"]["met"] == 3 and record["replays"] == 1 + record["library"]["replays"]
    assert library.offsets.shape == (3, task.steps, trained[0].layout.change_size)
    f32 = lambda x: np.asarray(x, np.float32)
    for i, goal in enumerate(library.goals):
        p = TaskProblem(task, active_model, trained[0], goal + 1e-3, calibration=library)
        np.testing.assert_array_equal(p.calibration, library.offsets[i])
        np.testing.assert_array_equal(p.start_variables, library.variables[i])
        # the entry's replay, reproduced by the emulator its offsets correct
        physical = p.replay(p.controls(library.variables[i]), 0.0, 0)
        states = np.asarray(p.compiled(f32(library.variables[i]), f32(p.initial_state), np.int32(0), f32(goal),
                                       library.offsets[i])[0][1])
        np.testing.assert_allclose(states, physical.states, atol=1e-3)
        # a problem made like another takes its own goal's entry; synthesis starts from its variables
        like = TaskProblem(task, active_model, trained[0], goal, like=p if i else TaskProblem(
            task, active_model, trained[0], library.goals[1], calibration=library))
        np.testing.assert_array_equal(like.start_variables, library.variables[i])
        assert like.synthesise(progress=False).history[0] == pytest.approx(
            float(like.score(states, like.controls(library.variables[i]))), rel=1e-4)
    # the cache's arrays give the same library, and a plain calibration gives none
    again = PlanLibrary.from_arrays(library.arrays())
    for name in ("mean", "goals", "offsets", "variables"):
        np.testing.assert_array_equal(getattr(again, name), getattr(library, name))
    assert PlanLibrary.from_arrays({"offsets": mean}) is None
    # nearest by the task's goal distance: by default, each goal value in units of its range
    span = np.subtract(task.goal_high, task.goal_low)
    np.testing.assert_allclose(task.goal_distances([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]], [0.0, 0.0, 0.0]),
                               [0.1 / span[0], 0.2 / span[1]])
    with pytest.raises(NeuroAnimatorError, match="none of the calibration library's 2 goals"):
        calibrate(TaskProblem(dataclasses.replace(task, tolerances={"angle": 0.0, "speed": 0.0}), active_model,
                              trained[0], task.default_goal),
                  CalibrateSettings(goals=1, library=2, replays=1), progress=False)


def test_place_distance_counts_headings_wrapped():
    from neuroanimator.control.tasks._rigid import place_distance

    goals = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, np.pi - 0.1], [0.0, 0.0, 0.5]])
    # 2 m a radian; pi - 0.1 and -pi + 0.1 are 0.2 rad apart, not 2 pi - 0.2
    np.testing.assert_allclose(place_distance(goals, np.array([0.0, 0.0, -np.pi + 0.1])),
                               [np.hypot(5.0, 2 * (np.pi - 0.1)), 0.4, 2 * (np.pi - 0.4)])
    lander = get_task("lander-land")
    np.testing.assert_allclose(lander.goal_distances(goals, [0.0, 0.0, 0.5]),
                               place_distance(goals, np.array([0.0, 0.0, 0.5])))


def test_baselines_run_on_physics_and_stop_at_the_target(trained, active_model):
    task = get_task("pendulum-reach")
    problem = TaskProblem(task, active_model, trained[0], [0.35, 0.0, 0.0], "levenberg-marquardt")
    zero = problem.controls(np.zeros(problem.controller.shape))
    start = problem.score(problem.physics(zero)[0], zero)
    for name in BASELINES:
        easy = run_baseline(name, problem, start * 0.999, max_evaluations=400, max_seconds=30)
        assert easy.reached and easy.evaluations_to_target <= easy.evaluations <= 400 and easy.best <= start * 0.999
        hard = run_baseline(name, problem, -1.0, max_evaluations=30, max_seconds=30)  # J >= 0: unreachable
        assert not hard.reached and hard.seconds_to_target is None and hard.evaluations >= 30
    with pytest.raises(NeuroAnimatorError, match="unknown baseline"):
        run_baseline("hill-climbing", problem, 0.0)


def test_synthesis_compiles_once_per_task_and_takes_the_goal(trained, active_model):
    task = get_task("pendulum-reach")
    first = TaskProblem(task, active_model, trained[0], [0.35, 0.0, 0.0], "levenberg-marquardt")
    shared = TaskProblem(task, active_model, trained[0], [-0.3, 0.1, 0.0], "levenberg-marquardt", like=first)
    own = TaskProblem(task, active_model, trained[0], [-0.3, 0.1, 0.0], "levenberg-marquardt")
    assert first.compile_seconds > 0 and shared.compile_seconds == 0.0 and shared.compiled is first.compiled
    never = lambda states: False
    a, b = (p.synthesise(iterations=3, success=never) for p in (shared, own))
    np.testing.assert_allclose(a.history, b.history, rtol=1e-5)  # the goal is an argument, not a constant
    assert a.history[0] != first.synthesise(iterations=1, success=never).history[0]
    zero = shared.controls(np.zeros(shared.controller.shape))
    states = shared.physics(zero)[0]
    assert shared.score(states, zero) == pytest.approx(own.score(states, zero), rel=1e-6)
    with pytest.raises(ValueError, match="same task"):
        TaskProblem(task, active_model, trained[0], [0.3, 0, 0], "momentum", like=first)


def test_lander_objective_prices_a_touchdown_between_super_steps(lander):
    """A super step that starts 0.4 m up falling at 0.4 m/s with the engine cut hits the
    ground at ~1.2 m/s before the next state: the touchdown term prices it from that state
    and its thrust; hovering thrust (0.5 s of deceleration-free descent at 0.4 m/s) costs
    far less, standing still on the ground and flying high cost nothing."""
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


def test_lander_objective_wants_its_engines_off_once_landed(lander):
    """Standing on the goal for the last 2 s, the lander on hover thrust or with an attitude
    thruster on costs more than with its engines off; thrust earlier in the flight is priced
    only by the effort term, as before."""
    task = get_task("lander-land")
    goal = np.array([2.0, 1.0, 0.0], np.float32)
    objective = task.objective(lander, jnp.asarray(goal))
    states = np.zeros((41, 13), np.float32)
    states[:, 3] = 1.0
    states[:, 2] = np.linspace(8.0, _lander_rest_height(lander), 41)
    states[:, :2] = np.linspace(0, 1, 41)[:, None] * goal[:2]
    states[30:, :3] = [goal[0], goal[1], _lander_rest_height(lander)]
    states = jnp.asarray(states)

    def cost(controls):
        return float(objective(states, jnp.asarray(controls)))

    off = np.zeros((40, 4), np.float32)
    off[:30, 0] = 0.5
    hover, roll, early = off.copy(), off.copy(), off.copy()
    hover[36:, 0] = 0.5
    roll[38, 1] = 1.0
    early[10, 1] = 1.0
    assert cost(hover) > cost(off) + 1.0 and cost(roll) > cost(off) + 1.0
    assert cost(early) - cost(off) < 0.01


def test_lander_landings_on_an_emulator_count_against_its_own_ground(lander, lander_emulator):
    """Synthesis judges an emulated landing against where that emulator stands (its ground
    sits off the real one), the physical replay against the real standing height."""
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


def test_muscle_work_is_paid_only_for_moving_muscles(dolphin):
    work = _muscle_work(dolphin)
    still = np.tile(dolphin.rest_state(), (21, 1)).astype(np.float32)
    u = np.full((20, 6), 0.8, np.float32)
    s = dolphin.simulate(dolphin.rest_state()[None], np.repeat(travelling_wave(dolphin, 10.0)[0, ::50], 50, axis=0)[None])
    moving = every_super_step(s[0], 50, dolphin.rest_state()).astype(np.float32)
    assert float(work(moving, u, 20)) > 0.5
    # a body that does not deform costs (almost: the smoothing of |dl| at 0) nothing
    assert float(work(still, u, 20)) < 0.01 * float(work(moving, u, 20))
    assert float(work(moving, 0.5 * u, 20)) == pytest.approx(0.5 * float(work(moving, u, 20)), rel=1e-5)
    assert float(work(moving, u, 10)) < float(work(moving, u, 20))  # steps after `end` count for nothing


def test_dolphin_swim_synthesises_replays_and_compares_with_the_plan(dolphin, tiny_emulator, tmp_path):
    task = get_task("dolphin-swim")
    problem = TaskProblem(task, dolphin, tiny_emulator, [0.2], task.synthesis.method)
    assert problem.emulator.regulariser is not None  # the task runs with regularisation steps
    result = solve(problem, iterations=6, progress=False)
    s = result.synthesis
    assert 1 <= s.iterations <= 6 and min(s.history) < s.history[0]  # swims further than standing still
    assert s.controls.shape == (20, 6) and np.all((s.controls >= 0) & (s.controls <= 1))
    emulated = result.emulator_errors["distance"]
    open_loop = result.open_loop.errors
    assert open_loop["planned_distance"] == pytest.approx(emulated, rel=1e-6)
    if emulated > 0.1:
        assert open_loop["shortfall"] == pytest.approx(max(0.0, 1 - open_loop["distance"] / emulated), rel=1e-9)
    else:
        assert open_loop["shortfall"] == np.inf and not result.open_loop.met
    assert result.open_loop.met == (open_loop["shortfall"] <= 0.1)
    with pytest.raises(NeuroAnimatorError, match="outside"):
        task.check_goal([2.0])
    # the controller file round-trips and drives the dolphin simulator to the same animation
    path = tmp_path / "controller.npz"
    save_controller(path, controls=result.open_loop.controls, variables=s.variables,
                    initial_state=result.initial_state, metadata={"task": task.name, "n": task.n})
    arrays, meta = load_controller(path)
    states = replay(dolphin, arrays["initial_state"], arrays["controls"], meta["n"])
    np.testing.assert_allclose(states, result.open_loop.states, atol=1e-9)


def test_correction_without_a_goal_state_stops_once_its_replays_stop_improving(dolphin, tiny_emulator, monkeypatch):
    """A task with no goal state (`dolphin-swim`) spends its correction's replays while they
    improve: it stops after `REFUSALS` refused in a row, never before, and keeps the best."""
    from neuroanimator.control import _solve

    task = get_task("dolphin-swim")
    problem = TaskProblem(task, dolphin, tiny_emulator, [0.3], task.synthesis.method)
    scores, replay = [], TaskProblem.replay

    def recorded(self, *args, **kwargs):
        r = replay(self, *args, **kwargs)
        scores.append(_solve._rank(task, r))  # met first, then the objective on physics
        return r

    monkeypatch.setattr(TaskProblem, "replay", recorded)
    budget = 40
    result = solve(problem, iterations=6, correct=budget, correct_iterations=3, progress=False)
    # the plain open-loop replay is the correction's first; each later one is refused where it
    # does no better than the best before it
    assert result.corrected.replays == len(scores) and _solve._rank(task, result.corrected) == min(scores)
    refused = [s >= min(scores[:i]) for i, s in enumerate(scores) if i > 0]
    assert not all(refused) and any(refused[:-_solve.REFUSALS])  # a refusal, then a replay kept
    runs, longest = 0, 0
    for r in refused:
        runs = runs + 1 if r else 0
        longest = max(longest, runs)
    assert longest <= _solve.REFUSALS
    assert len(scores) < budget  # the tiny emulator's plans stop improving well within 40 replays
    # stopped early: the last REFUSALS were refused, and only they in a row
    assert len(refused) >= _solve.REFUSALS and all(refused[-_solve.REFUSALS:])


def test_refinement_adds_the_replays_transitions_and_never_the_benchmarks_goals(trained, small_dataset,
                                                                                active_model, monkeypatch):
    """Each round synthesises for its goals on the emulator, replays the controller and its
    perturbed copies on the physics and fine-tunes on the data plus those transitions: every
    added transition is the physics over a super step; the goals come from the refinement's
    own stream, never the benchmark's random goals or its example goal."""
    from neuroanimator.bench._control import GOAL_SEED_OFFSET
    from neuroanimator.control import RefineSettings, refine
    from neuroanimator.control import _refine as module
    from neuroanimator.physics import hold

    emulator, _, _ = trained
    task = get_task("pendulum-reach")
    fine_tuned, original_train = [], module.train

    def spy(data, *args, **kwargs):
        fine_tuned.append(data)
        return original_train(data, *args, **kwargs)

    monkeypatch.setattr(module, "train", spy)
    settings = RefineSettings(rounds=2, goals=2, perturbed=1, epochs=2, seed=0)
    refined, record = refine(task, active_model, emulator, small_dataset, settings, progress=False)
    per_goal = (1 + settings.perturbed) * task.steps
    assert [r["transitions_added"] for r in record["rounds"]] == [2 * per_goal, 2 * per_goal]
    assert record["transitions"] == 4 * per_goal and len(fine_tuned) == 2
    # the second round's data: the original training split first, then the aggregated
    # transitions (repeated to their share): each is the physics over one super step
    data, base = fine_tuned[1], small_dataset.split("train")
    train_split = data.split("train")
    n_base = len(base["states"])
    np.testing.assert_array_equal(train_split["states"][:n_base], base["states"])
    added = {k: v[n_base:] for k, v in train_split.items()}
    share = len(added["states"]) / len(train_split["states"])
    assert abs(share - settings.share) < 0.05
    pick = np.random.default_rng(0).choice(len(added["states"]), 20, replace=False)
    s0, u = added["states"][pick].astype(np.float64), added["controls"][pick][:, None]
    physics = active_model.simulate(s0, hold(u, task.n))[:, -1]
    np.testing.assert_allclose(physics, added["next_states"][pick], atol=1e-4)
    # fine-tuning changed the network and kept its normalisations
    assert any(np.any(np.asarray(a) != np.asarray(b)) for a, b in
               zip(jax.tree_util.tree_leaves(emulator.network), jax.tree_util.tree_leaves(refined.network)))
    for a, b in zip(jax.tree_util.tree_leaves(emulator.sigma_output), jax.tree_util.tree_leaves(refined.sigma_output)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # the goals: the refinement's own, none of the benchmark's
    used = [tuple(g) for r in record["rounds"] for g in r["goals"]]
    rng = np.random.default_rng(0 + GOAL_SEED_OFFSET)
    benchmark = {tuple(task.goal_sampler(rng).tolist()) for _ in range(20)} | {tuple(task.default_goal)}
    assert len(used) == 4 and not set(used) & benchmark


def test_refinement_through_rollouts_adds_the_replays_windows(trained, active_model, monkeypatch):
    """Each round cuts its replays (the plan and its perturbed copies, on the physics) into
    every window of the rollout's steps, adds them to the random windows at their share and
    fine-tunes through rollouts on the union; its goals come from a stream of their own."""
    from neuroanimator.control import RefineSettings, refine_through_rollouts
    from neuroanimator.control import _refine as module
    from neuroanimator.data import sample_windows
    from neuroanimator.physics import hold
    from neuroanimator.train import RolloutConfig

    emulator, _, _ = trained
    task = get_task("pendulum-reach")
    rollout = RolloutConfig(steps=3, input_noise=0.1, scale="group")
    random = sample_windows(active_model, task.n, 120, 4.0, rollout.steps, seed=0, progress=False)
    base = len(random["states"])  # 120 runs of 8 super steps: 720 windows
    windows = {"states": random["states"], "controls": random["controls"],
               "forces": np.zeros((base, rollout.steps, 0), np.float32)}
    validation = {k: v[:10] for k, v in windows.items()}
    seen, original = [], module.train_rollout

    def spy(em, train_w, val_w, **kwargs):
        seen.append((train_w, val_w, kwargs))
        return original(em, train_w, val_w, **kwargs)

    monkeypatch.setattr(module, "train_rollout", spy)
    settings = RefineSettings(rounds=2, goals=2, perturbed=1, epochs=2, seed=0)
    refined, record = refine_through_rollouts(task, active_model, emulator, windows, validation, settings, rollout,
                                              progress=False)
    per_goal = (1 + settings.perturbed) * (task.steps - rollout.steps + 1)
    assert [r["windows_added"] for r in record["rounds"]] == [2 * per_goal, 2 * per_goal]
    assert record["windows"] == 4 * per_goal and len(seen) == 2
    train_w, val_w, kwargs = seen[1]
    assert kwargs["max_epochs"] == 2 and kwargs["input_noise"] == 0.1 and kwargs["scale"] == "group"
    assert kwargs["keep"] == "last"
    np.testing.assert_array_equal(train_w["states"][:base], windows["states"])
    # fewer than ten goals: none held out, the validation windows are the random ones
    np.testing.assert_array_equal(val_w["states"], validation["states"])
    added_states, added_controls = train_w["states"][base:], train_w["controls"][base:]
    assert abs(len(added_states) / len(train_w["states"]) - settings.share) < 0.1
    # every added window is the physics, step by step, from its first state
    pick = np.random.default_rng(0).choice(len(added_states), 10, replace=False)
    for i in pick:
        s = added_states[i, :1].astype(np.float64)
        for k in range(rollout.steps):
            s = active_model.simulate(s, hold(added_controls[i, k][None, None], task.n))[:, -1]
            np.testing.assert_allclose(s[0], added_states[i, k + 1], atol=1e-4)
    assert any(np.any(np.asarray(a) != np.asarray(b)) for a, b in
               zip(jax.tree_util.tree_leaves(emulator.network), jax.tree_util.tree_leaves(refined.network)))
    # the goals: a stream of their own, not one-step refinement's
    used = {tuple(g) for r in record["rounds"] for g in r["goals"]}
    rng = np.random.default_rng([0, module.REFINE_STREAM])
    assert len(used) == 4 and not used & {tuple(task.goal_sampler(rng).tolist()) for _ in range(8)}


def test_restarts_try_fixed_random_starts_when_the_first_run_fails(trained, active_model):
    """A run from zeros that misses the goal is followed by `restarts` runs from fixed random
    starts (the same for every goal); iterations and seconds count all of them, the best run
    is kept, and a run that meets the goal stops the search."""
    emulator, _, _ = trained
    task = dataclasses.replace(get_task("pendulum-reach"), name="pendulum-reach-restarts",
                               synthesis=SynthesisSettings(iterations=2, restarts=3))
    problem = TaskProblem(task, active_model, emulator, (0.4, 0.0, 0.0))
    never = problem.synthesise(success=lambda states: False)
    assert never.iterations == 8 and not never.succeeded and len(never.history) == 2
    single = problem.synthesise(success=lambda states: False, iterations=2, initial_variables=np.zeros((20, 3)))
    assert single.iterations == 2  # a warm start is a single run
    calls = []

    def second_start(states):
        calls.append(1)
        return len(calls) > 2  # met in the first iteration of the first restart
    met = problem.synthesise(success=second_start)
    assert met.succeeded and met.iterations == 3
    again = problem.synthesise(success=lambda states: False)
    assert again.history == never.history  # the same starts every time
    # A library's nearest plan is a first start, not a given one: where it misses, the
    # restarts follow, on the library's shared calibration (zeros here), not the nearest
    # entry's offsets.
    shape, steps = problem.controller.shape, calibration_shape(task, emulator)
    library = PlanLibrary(np.zeros(steps, np.float32), np.array([[0.4, 0.0, 0.0]]),
                          np.full((1, *steps), 0.05, np.float32), np.full((1, *shape), 0.5, np.float32))
    planned = TaskProblem(task, active_model, emulator, (0.4, 0.0, 0.0), calibration=library)
    from_library = planned.synthesise(success=lambda states: False)
    first = planned.synthesise(success=lambda states: False, initial_variables=library.variables[0])
    assert from_library.iterations == 8 and first.iterations == 2
    rng = np.random.default_rng(RESTART_SEED)
    starts = [rng.normal(0.0, task.synthesis.restart_scale, shape).astype(np.float32) for _ in range(3)]
    restarts = [problem.synthesise(success=lambda states: False, initial_variables=x).history for x in starts]
    on_nearest = [planned.synthesise(success=lambda states: False, initial_variables=x).history for x in starts]
    assert restarts != on_nearest  # the entry's offsets change the runs
    best = min([first.history, *restarts], key=min)
    assert from_library.history == pytest.approx(best, rel=1e-5)


def test_starts_side_by_side_descend_each_as_alone_and_keep_the_best(trained, active_model, capsys, tmp_path):
    """`starts` runs side by side in one `vmap`ped synthesis: the first from zeros, the others
    from `STARTS_SEED`'s random variables; each descends as it would alone (element-wise
    update rules), the best iterate of any is kept, and Levenberg-Marquardt refuses."""
    emulator, _, _ = trained
    task = dataclasses.replace(get_task("pendulum-reach"), name="pendulum-reach-starts",
                               synthesis=SynthesisSettings(method="adam", learning_rate=0.05, iterations=6))
    problem = TaskProblem(task, active_model, emulator, (0.4, 0.0, 0.0))
    never = lambda states: False
    side = problem.synthesise(starts=3, success=never)
    assert side.starts == 3 and side.iterations == 6 and "best of 3 starts" in side.message
    rng = np.random.default_rng(STARTS_SEED)
    firsts = [np.zeros(problem.controller.shape, np.float32),
              *rng.normal(0.0, task.synthesis.restart_scale, (2, *problem.controller.shape)).astype(np.float32)]
    alone = [problem.synthesise(success=never, initial_variables=x) for x in firsts]
    # each iteration's value is the best start's, as the three runs alone give it
    np.testing.assert_allclose(side.history, np.min([a.history for a in alone], axis=0), rtol=1e-4, atol=1e-6)
    best = min(alone, key=lambda a: min(a.history))
    np.testing.assert_allclose(side.variables, best.variables, rtol=1e-3, atol=1e-5)
    assert problem.synthesise(starts=3, success=never).history == side.history  # the same starts every time
    with pytest.raises(NeuroAnimatorError, match="element-wise update rule"):
        SynthesisSettings(method="levenberg-marquardt", starts=2)
    # refused before any emulator is trained, nothing written
    assert main(["control", "pendulum-reach", "--starts", "2", "--out", str(tmp_path / "out"),
                 "--cache", str(tmp_path / "cache")]) != 0
    err = capsys.readouterr().err
    assert "element-wise update rule" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "cache").exists()


def test_correction_meets_with_physical_replays_what_the_emulator_alone_misses(trained, active_model, tmp_path):
    """`solve(correct=R)`: the open-loop controller corrected by replays on the physical model
    meets a goal that the small test emulator's plan misses open loop; its replays count the
    plain open-loop one, its controls replay to its errors, its variables give its controls,
    and it is the controller written."""
    task = get_task("pendulum-reach")
    problem = TaskProblem(task, active_model, trained[0], [0.35, 0.0, 0.0], "levenberg-marquardt")
    result = solve(problem, correct=8, correct_iterations=5, progress=False)
    plain, corrected = result.open_loop, result.corrected
    assert not plain.met and corrected.met
    assert 2 <= corrected.replays <= 8 and corrected.iterations > result.synthesis.iterations
    states, fine = problem.physics(corrected.controls)
    np.testing.assert_allclose(corrected.states, states, atol=1e-9)
    assert corrected.errors == task.errors(active_model, problem.goal, states, fine)
    np.testing.assert_allclose(problem.controls(corrected.variables), corrected.controls, atol=1e-6)
    assert problem.correction_compile_seconds > 0
    summary = write_outputs(result, problem, tmp_path, fps=10.0, video=False, progress=False, metadata={})
    arrays, meta = load_controller(tmp_path / "controller.npz")
    np.testing.assert_allclose(arrays["controls"], corrected.controls)
    assert meta["corrected_replays"] == corrected.replays == summary["corrected"]["replays"] and not meta["closed_loop"]
    assert solve(problem, iterations=2, progress=False).corrected is None
    with pytest.raises(NeuroAnimatorError, match="correct"):
        solve(problem, correct=-1, progress=False)


def test_correction_turns_to_the_other_emulators_while_the_goal_is_missed(trained, active_model, tmp_path):
    """`solve(members=)`: where the first emulator's corrected controller misses the goal (an
    untrained one), the next synthesises and corrects its own plan; the kept controller is
    the member's, its cost counts both, and the plan written beside it is the member's. A
    first emulator that meets the goal leaves the members untried."""
    from neuroanimator.emulator import Emulator

    task, goal = get_task("pendulum-reach"), [0.35, 0.0, 0.0]
    good = TaskProblem(task, active_model, trained[0], goal, "levenberg-marquardt")
    untrained = Emulator.create(active_model.layout, trained[0].n, active_model.dt, hidden=4, key=jax.random.PRNGKey(1))
    bad = TaskProblem(task, active_model, untrained, goal, "levenberg-marquardt")
    alone, member = (solve(p, correct=8, correct_iterations=5, progress=False).corrected for p in (bad, good))
    assert not alone.met and member.met and alone.members == 1
    both = solve(bad, correct=8, correct_iterations=5, members=[good], progress=False)
    kept = both.corrected
    assert kept.met and kept.member == 1 and kept.members == 2
    # the cost counts both: replays and iterations add up exactly; the seconds (measured in
    # this one run, not compared across runs) go beyond the first emulator's synthesis
    assert kept.replays == alone.replays + member.replays
    assert kept.iterations == alone.iterations + member.iterations
    assert kept.seconds > both.synthesis.seconds > 0
    np.testing.assert_allclose(kept.controls, member.controls)
    np.testing.assert_allclose(kept.states, bad.physics(kept.controls)[0], atol=1e-9)
    assert both.corrected_plan is not None and not np.allclose(both.corrected_plan, both.synthesis.states)
    write_outputs(both, bad, tmp_path, fps=10.0, video=False, progress=False, metadata={})
    _, meta = load_controller(tmp_path / "controller.npz")
    assert meta["emulator_member"] == 1 and meta["corrected_replays"] == kept.replays
    first = solve(good, correct=8, correct_iterations=5, members=[bad], progress=False)
    assert first.corrected.members == 1 and first.corrected_plan is None
    with pytest.raises(ValueError, match="same task and goal"):
        solve(good, correct=2, members=[TaskProblem(task, active_model, untrained, [0.3, 0.0, 0.0])], progress=False)


def test_a_plan_on_each_member_scores_every_animation_and_meets_on_all(trained, active_model):
    """On `Members` the objective is the mean of the members' objectives, each on its own
    emulated animation, in both Levenberg-Marquardt's residuals and the gradient methods'
    value; the goal test sees every member's animation and a plan stops only once all meet;
    closed loop and correction run on them as on one emulator."""
    import equinox as eqx

    from neuroanimator.control import compile_synthesis, solve
    from neuroanimator.emulator import Members

    emulator = trained[0]
    last = lambda e: e.network.layers[-1].bias
    other = eqx.tree_at(last, emulator, last(emulator) + 0.05)
    members = Members.of([emulator, other])
    task = get_task("pendulum-reach")
    goal = np.array([0.3, 0.0, 0.0], np.float32)
    alone = [TaskProblem(task, active_model, e, goal) for e in (emulator, other)]
    problem = TaskProblem(task, active_model, members, goal)
    v = np.random.default_rng(0).normal(0, 0.3, problem.controller.shape).astype(np.float32)
    s0, start = np.asarray(problem.initial_state, np.float32), np.int32(0)
    (value, states), (r, jac) = problem.compiled(v, s0, start, goal)
    values = [float(p.compiled(v, s0, start, goal)[0][0]) for p in alone]
    assert np.asarray(states).shape == (2, task.steps + 1, active_model.layout.state.size)
    assert float(value) == pytest.approx(np.mean(values), rel=1e-5) and values[0] != pytest.approx(values[1], rel=1e-3)
    assert float(0.5 * np.sum(np.asarray(r) ** 2)) == pytest.approx(float(value), rel=1e-5)
    assert np.asarray(jac).shape == (np.asarray(r).size, v.size)
    momentum, _ = compile_synthesis(members, problem.controller, problem.objective_of, "momentum", 3)
    assert float(momentum(v, s0, start, goal)[0][0]) == pytest.approx(np.mean(values), rel=1e-5)
    at_goal = np.zeros((task.steps + 1, active_model.layout.state.size))
    at_goal[-1, :3] = goal
    away = np.zeros_like(at_goal)
    assert problem.met_on_emulator(at_goal, 0.5) and problem.met_on_emulator(np.stack([at_goal] * 2), 0.5)
    assert not problem.met_on_emulator(np.stack([at_goal, away]), 0.5)  # the goal met on one member only
    seen = []
    result = problem.synthesise(success=lambda states: seen.append(np.asarray(states).shape) or False, iterations=3)
    assert seen[0] == (2, task.steps + 1, active_model.layout.state.size) and not result.succeeded
    assert result.states.shape == (task.steps + 1, active_model.layout.state.size)
    np.testing.assert_allclose(result.states, result.member_states[0])
    assert problem.replanner is emulator  # closed-loop re-plans, from the measured state, on the first
    plan = solve(problem, replan_every=5, correct=2, progress=False)
    assert plan.synthesis.member_states.shape[0] == 2
    assert not plan.synthesis.succeeded or all(
        task.met(problem.emulated_errors(problem.goal, s), 0.5) for s in plan.synthesis.member_states)
    assert plan.closed_loop.iterations > plan.synthesis.iterations and 1 <= plan.corrected.replays <= 2
    # calibrated, one calibration per member: zeros change nothing
    zero = TaskProblem(task, active_model, members, goal, calibration=np.zeros((2, task.steps, 6)))
    again = zero.synthesise(iterations=3)
    np.testing.assert_allclose(again.member_states, result.member_states, atol=1e-5)
    assert zero.replan_calibration.shape == (task.steps, 6)  # the re-plans run on the first
    with pytest.raises(NeuroAnimatorError, match="on each of 2 emulators kept apart"):
        TaskProblem(task, active_model, members, goal, calibration=np.zeros((task.steps, 6)))


def test_adams_compiled_step_is_optaxs_update():
    """`adam_step`: optax's Adam compiled once per shape, the same steps as optax run eagerly."""
    import optax

    from neuroanimator.control._synthesis import adam_step

    rng = np.random.default_rng(0)
    v = rng.normal(size=(3, 4)).astype(np.float32)
    step, state = adam_step(v.shape)
    eager, optimiser = v, optax.adam(0.1)
    eager_state = optimiser.init(eager)
    for _ in range(3):
        grad = rng.normal(size=v.shape).astype(np.float32)
        v, state = step(grad, state, v, np.float32(0.1))
        updates, eager_state = optimiser.update(grad, eager_state, eager)
        eager = optax.apply_updates(eager, updates)
        np.testing.assert_allclose(np.asarray(v), np.asarray(eager), rtol=1e-6, atol=1e-7)
    assert adam_step(v.shape)[0] is step  # compiled once for the shape
