"""The benchmark harness on tiny cases: what it writes and how it computes, not the speeds."""

import dataclasses
import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from neuroanimator.bench import (
    BenchOptions,
    default_spec,
    run_control,
    run_fig12,
    run_table2,
    run_train,
    trained_emulator,
)
from neuroanimator.bench._fig12 import release_trials
from neuroanimator.cli import main
from neuroanimator.control import BASELINES, CalibrateSettings, get_task
from neuroanimator.physics import load_model

TINY = {"examples": 400, "hidden": 8, "max_epochs": 2}


@pytest.fixture(scope="module")
def options(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    return BenchOptions(models=("pendulum-passive",), super_steps=(25, 50), out=out, report=out / "BENCHMARKS.md",
                        overrides=TINY, command="test", progress=False,
                        multistep={"steps": 2, "max_epochs": 1, "window_runs": 4, "window_seconds": 2.0})


def test_table2_fields_and_ratio(options):
    result = run_table2(options, physical_steps=500, repeats=3, batch=4, batch_physical_steps=100, batch_repeats=1,
                        sweep=(2, 8))
    saved = json.loads((options.out / "table2.json").read_text())
    assert saved["rows"] == result["rows"]
    assert [(r["model"], r["n"]) for r in saved["rows"]] == [("pendulum-passive", 25), ("pendulum-passive", 50)]
    for r in saved["rows"] + saved["batched"]:
        assert r["physical_seconds"] > 0 and r["emulator_seconds"] > 0 and r["compile_seconds"] > 0
        # the ratio is the two times of the same run, not anything else
        assert r["speedup"] == pytest.approx(r["physical_seconds"] / r["emulator_seconds"], rel=1e-12)
    assert saved["rows"][0]["physical_steps"] == 500 and saved["rows"][0]["super_steps"] == 20
    assert [(b["n"], b["trajectories"]) for b in saved["batched"]] == [(25, 4), (50, 4)]  # a batched line per row
    batched = saved["batched"][1]
    assert batched["single_speedup"] == saved["rows"][1]["speedup"]
    assert saved["matmul_gflops"] > 0 and batched["gflops"] > 0
    assert all(b["matmul_gflops"] == saved["matmul_gflops"] for b in saved["batched"])  # kept beside later runs' rows
    # the sweep: the emulator alone at N^50 for each batch size, its speed-up against the batched line's MuJoCo rate
    assert [(w["n"], w["trajectories"]) for w in saved["sweep"]] == [(50, 2), (50, 8)]
    mujoco_rate = batched["trajectories"] * batched["physical_steps"] / batched["physical_seconds"]
    for w in saved["sweep"]:
        assert w["physical_steps"] == 100 and w["steps_per_second"] == pytest.approx(
            w["trajectories"] * 100 / w["emulator_seconds"], rel=1e-12)
        assert w["speedup"] == pytest.approx(w["steps_per_second"] / mujoco_rate, rel=1e-12)
        # the bound: products at the multiply's rate, the 8 hidden units' sigmoids at their measured rate
        products = 2 * (9 * 8 + 8 * 6) / (w["matmul_gflops"] * 1e9)
        assert w["share_bound"] == pytest.approx(products / (products + 8 / w["activations_per_second"]), rel=1e-9)
        assert 0 < w["share_bound"] < 1 and w["gflops"] / w["matmul_gflops"] < 1
    assert saved["machine"]["cores"] >= 1 and "jax" in saved["machine"]["libraries"]
    report = (options.out / "BENCHMARKS.md").read_text()
    assert "## Table 2" in report and "| pendulum-passive | N^50 |" in report and "Command: `test`" in report
    assert "Sweep: the emulator alone" in report and "| pendulum-passive | N^50 | 8 |" in report
    assert "Bound: the largest share a step could reach" in report
    assert "## On a GPU" in report and "Pendulum `N^50` at 65,536 trajectories: not measured." in report

    # a GPU run's results (here this run's, moved) go to the report's GPU section, the rest "not measured"
    folder = options.out / "with-gpu"
    (folder / "gpu").mkdir(parents=True)
    (folder / "gpu" / "table2.json").write_text(json.dumps(saved))
    (folder / "table2.json").write_text(json.dumps(saved))
    assert main(["bench", "report", "--out", str(folder), "--report", str(folder / "R.md")]) == 0
    gpu = (folder / "R.md").read_text().split("## On a GPU")[1]
    assert "### Table 2: speed" in gpu and "Sweep: the emulator alone" in gpu
    fastest = max(saved["sweep"], key=lambda w: w["steps_per_second"])  # which size: the timing's, not the test's
    assert (f"simulated physical steps per second at {fastest['trajectories']} trajectories (pendulum-passive; "
            "target 1e+10: **not met**)") in gpu
    assert "### Training time of the benchmark emulators\n\nNot measured" in gpu
    assert main(["bench", "report", "--out", str(folder / "missing")]) != 0


def test_fig12_fields_curve_and_plot(options):
    result = run_fig12(options, trials=3, seconds=3.0)
    saved = json.loads((options.out / "fig12.json").read_text())
    assert saved == json.loads(json.dumps(result))
    for n, steps in (("25", 12), ("50", 6)):
        v = saved["models"]["pendulum-passive"][n]
        assert len(v["curve"]) == len(v["times"]) == steps + 1
        assert v["curve"][0] == 0.0  # both start from the same state
        assert v["mean_abs_error"] == pytest.approx(np.mean(v["curve"][1:]))
        assert set(v["per_variable"]) == set(load_model("pendulum-passive").layout.state.names)
    assert (options.out / "fig12.png").read_bytes()[:4] == b"\x89PNG"
    report = (options.out / "BENCHMARKS.md").read_text()
    assert "## Fig. 12" in report and "## Table 2" in report  # the earlier section is kept


def test_dolphin_rows_join_table2_and_fig12(options):
    """`--models dolphin` adds the dolphin's rows (N^50, and with regularisation) and keeps
    the earlier run's rows of the other models."""
    run_table2(options, physical_steps=500, repeats=3, batch=4, batch_physical_steps=100, batch_repeats=1)
    run_fig12(options, trials=3, seconds=3.0)
    dolphin = dataclasses.replace(options, models=("dolphin",), super_steps=None, command="test dolphin")
    result = run_table2(dolphin, physical_steps=200, repeats=1, hierarchy_seconds=1.0)
    rows = {(r["model"], r["n"], r.get("variant")): r for r in result["rows"]}
    assert set(rows) == {("pendulum-passive", 25, None), ("pendulum-passive", 50, None), ("dolphin", 50, None),
                         ("dolphin", 50, "regularisation"), ("dolphin", 50, "hierarchical"),
                         ("dolphin", 50, "hierarchical+regularisation")}
    assert rows["pendulum-passive", 50, None]["command"] == "test" and rows["dolphin", 50, None]["command"] == "test dolphin"
    assert {b["model"] for b in result["batched"] + result["sweep"]} == {"pendulum-passive"}  # none for the dolphin
    for r in rows.values():
        assert r["speedup"] == pytest.approx(r["physical_seconds"] / r["emulator_seconds"], rel=1e-12)
    fig = run_fig12(dolphin, trials=2, seconds=2.0)
    assert set(fig["models"]) == {"pendulum-passive", "dolphin"}
    v = fig["models"]["dolphin"]["50"]
    assert len(v["curve"]) == 5 and v["shape_error"] > 0 and v["regularised"]["shape_error"] > 0
    assert v["regularised"]["curve"] != v["curve"]
    report = (options.out / "BENCHMARKS.md").read_text()
    assert "| dolphin | N^50 + regularisation |" in report
    # the hierarchy is held to the paper's dolphin targets (2.5x its 66.3 and 25.4)
    assert "| dolphin | N^50 + hierarchical+regularisation |" in report
    line = next(x for x in report.splitlines() if x.startswith("| dolphin | N^50 + hierarchical |"))
    assert "| 66.3 | 166 |" in line
    assert "Command: `test`  \n" in report and "Command: `test dolphin`  \n" in report  # each run in its own tables


def test_fig12_trials_follow_the_protocol():
    model = load_model("pendulum-active")
    s0, u, _ = release_trials(model, 30, 60.0, seed=0)
    assert s0.shape == (30, 6) and u.shape == (30, 6000, 3)
    assert np.all(np.abs(s0[:, :3]) <= np.pi / 2) and np.all(s0[:, 3:] == 0)
    assert np.all(np.abs(u) <= 1.0)
    s0_again, u_again, _ = release_trials(model, 30, 60.0, seed=0)
    assert np.array_equal(s0, s0_again) and np.array_equal(u, u_again)


def test_cache_reuses_and_retrains(options):
    spec = default_spec("pendulum-passive", 50, **TINY)
    first, record = trained_emulator(spec, options.cache, progress=False)
    assert record["cached"]  # trained by the table2 test above, same key
    again, record_again = trained_emulator(spec, options.cache, progress=False)
    assert record_again["cached"] and record_again["path"] == record["path"]
    assert jnp.array_equal(first.network.layers[0].weight, again.network.layers[0].weight)
    other = default_spec("pendulum-passive", 50, **{**TINY, "examples": 500})
    assert other.cache_key("h") != spec.cache_key("h")
    _, record_new = trained_emulator(spec, options.cache, retrain=True, progress=False)
    assert not record_new["cached"] and record_new["train_seconds"] > 0


def test_train_bench_fields(options):
    result = run_train(dataclasses.replace(options, retrain=True))
    rows = json.loads((options.out / "train.json").read_text())["rows"]
    assert rows == result["rows"]
    assert [(r["n"], r["variant"]) for r in rows] == [(25, "one-step"), (25, "multi-step"), (50, "one-step"),
                                                      (50, "multi-step")]
    for r in rows[1::2]:  # the one-step emulator's time and the rollout stage's
        assert r["rollout_epochs"] == 1 and r["train_seconds"] == pytest.approx(r["one_step_seconds"] + r["rollout_seconds"])
    for r in rows:
        assert r["train_seconds"] > 0 and r["data_seconds"] > 0 and np.isfinite(r["validation_loss"])
        assert r["examples"] == 400 and r["hidden"] == 8 and not r["cached"]
        assert r["trained_on"]["cores"] >= 1
    assert "## Training time" in (options.out / "BENCHMARKS.md").read_text()


def test_spec_keys_record_new_settings_only_when_set():
    """Settings added later (`starts`, `loss`) appear in a spec only when set, so the cache
    keys of the emulators trained before them stay valid; set, they change the keys."""
    plain = default_spec("lander", 50)
    assert "starts" not in plain.to_json() and "loss" not in plain.to_json()["training"]
    landing = default_spec("lander", 50, starts="landing", loss="huber", normalisation="robust")
    assert landing.to_json()["starts"] == "landing" and landing.to_json()["training"]["loss"] == "huber"
    assert landing.data_key("h") != plain.data_key("h") and landing.cache_key("h") != plain.cache_key("h")
    assert default_spec("lander", 50, loss="huber").data_key("h") == plain.data_key("h")


def test_an_mjcf_file_keys_its_caches_by_its_resolved_path(tmp_path, monkeypatch):
    """The same MJCF file named relatively, absolutely or through `..` finds the same data and
    emulators; another folder's file of the same name and contents keeps its own (its assets
    may differ); a registered model is keyed by its name as before."""
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "body.xml").write_text("<mujoco/>")
    monkeypatch.chdir(tmp_path / "a")
    names = ["body.xml", "./body.xml", str(tmp_path / "a" / "body.xml"), "../a/body.xml"]
    keys = {(default_spec(n, 10).cache_key("h"), default_spec(n, 10).data_key("h")) for n in names}
    assert len(keys) == 1
    assert default_spec("../b/body.xml", 10).data_key("h") not in {k for _, k in keys}
    assert default_spec("lander", 50).keyed() == default_spec("lander", 50).to_json()


def test_a_calibration_library_is_cached_beside_its_emulators(trained, tmp_path):
    """`task_calibration` with `CalibrateSettings.library`: made once, then read back as the same
    library; a problem given it plans from its nearest entry."""
    from neuroanimator.bench import task_calibration
    from neuroanimator.control import PlanLibrary, SynthesisSettings, TaskProblem

    task = get_task("pendulum-reach")
    task = dataclasses.replace(task, synthesis=SynthesisSettings(iterations=2), tolerances={"angle": 10.0, "speed": 10.0},
                               emulator=dataclasses.replace(task.emulator, calibrate=CalibrateSettings(
                                   goals=1, library=2, replays=1)))
    model = load_model("pendulum-active")
    made, record = task_calibration(task, model, trained[0], [str(trained[2])], tmp_path, progress=False)
    cached, again = task_calibration(task, model, trained[0], [str(trained[2])], tmp_path, progress=False)
    assert isinstance(made, PlanLibrary) and isinstance(cached, PlanLibrary)
    assert not record["cached"] and again["cached"] and again["path"] == record["path"]
    assert again["library"] == record["library"]
    assert record["library"]["goals"] == record["library"]["met"] == 2
    for name in ("mean", "goals", "offsets", "variables"):
        np.testing.assert_array_equal(getattr(cached, name), getattr(made, name))
    problem = TaskProblem(task, model, trained[0], cached.goals[1], calibration=cached)
    np.testing.assert_array_equal(problem.start_variables, cached.variables[1])


def test_bench_control_tiny(tmp_path, monkeypatch):
    """`bench control` on a task with two emulators that it plans on as their mean
    (`EmulatorSettings.ensemble`), correction turning to each of them in turn."""
    from neuroanimator.control import _task

    task = get_task("pendulum-reach")
    monkeypatch.setitem(_task._REGISTRY, task.name, dataclasses.replace(
        task, emulator=dataclasses.replace(task.emulator, members=2, ensemble=True,
                                           calibrate=CalibrateSettings(goals=2))))
    options = BenchOptions(out=tmp_path, report=tmp_path / "B.md", command="test", progress=False,
                           overrides={"examples": 400, "hidden": 8, "max_epochs": 2})
    result = run_control(options, tasks=("pendulum-reach",), goals=2, replan_every=20, replan_iterations=1,
                         correct=3, correct_iterations=2, baseline_evaluations=20, baseline_seconds=20, video=False)
    saved = json.loads((tmp_path / "control.json").read_text())
    t = saved["tasks"]["pendulum-reach"]
    assert t == json.loads(json.dumps(result["tasks"]["pendulum-reach"]))
    assert t["emulator"]["ensemble"] and len({m["path"] for m in t["emulator"]["members"]}) == 2
    calibration = t["emulator"]["calibration"]  # of the mean, from 2 replays, in the cache
    assert calibration["replays"] == 2 and Path(calibration["path"]).is_file() and 0 <= calibration["goals_met"] <= 2
    assert len(t["random_goals"]["emulators_tried"]) == 3  # the mean, then each emulator
    assert set(t["baselines"]) == set(BASELINES) and t["random_goals"]["count"] == 2
    assert set(t["speedups"]) == {"open loop", "closed loop", "corrected"}
    assert all(v["speedup"] > 0 for v in t["speedups"].values())
    goals = t["random_goals"]["goals"]
    assert t["random_goals"]["corrected_met"] == sum(g["corrected"]["met"] for g in goals)
    assert all(1 <= g["corrected"]["replays"] <= 3 * g["corrected"]["members"] for g in goals)
    assert sum(t["random_goals"]["emulators_tried"]) == 2
    # the corrected controller meets the goal, or does no worse on physics than the plain one
    assert all(g["corrected"]["met"] or g["corrected"]["objective"] <= g["open_loop"]["objective"] for g in goals)
    assert t["synthesis"]["compile_seconds"] > 0 and t["synthesis"]["iterations"] >= 1
    for b in t["baselines"].values():
        assert b["evaluations"] >= 1 and (b["reached"] or b["evaluations"] >= 20 or b["seconds"] >= 20)
    report = (tmp_path / "B.md").read_text()
    assert "## Controller synthesis" in report and "| pendulum-reach |" in report


def test_task_emulator_ends_with_its_multistep_stages(tmp_path):
    """A task's `EmulatorSettings.rollout`: its emulator trained on through rollouts as the
    last stage, timed beside the one-step training, cached on its own; and with
    `refine_rollout`, refined through rollouts after it, cached on its own too."""
    from neuroanimator.bench import task_emulator
    from neuroanimator.control import EmulatorSettings, get_task

    rollout = {"steps": 2, "max_epochs": 1, "window_runs": 4, "window_seconds": 2.0, "scale": "group"}
    task = dataclasses.replace(get_task("pendulum-reach"), emulator=EmulatorSettings(training=TINY, rollout=rollout))
    tuned, record = task_emulator(task, tmp_path, progress=False)
    base, base_record = trained_emulator(default_spec(task.model, task.n, **TINY), tmp_path, progress=False)
    assert base_record["cached"] and "multistep" in record["path"] and record["path"] != base_record["path"]
    assert record["rollout_epochs"] == 1
    assert record["train_seconds"] == pytest.approx(base_record["train_seconds"] + record["rollout_seconds"])
    assert not jnp.array_equal(tuned.network.layers[0].weight, base.network.layers[0].weight)
    again, record_again = task_emulator(task, tmp_path, progress=False)
    assert record_again["cached"] and record_again["path"] == record["path"]
    assert jnp.array_equal(again.network.layers[0].weight, tuned.network.layers[0].weight)
    # refined through rollouts after that stage, from its cached emulator, cached on its own
    from neuroanimator.control import RefineSettings
    with pytest.raises(ValueError, match="give rollout too"):
        EmulatorSettings(training=TINY, refine_rollout=RefineSettings())
    refine = RefineSettings(rounds=1, goals=1, perturbed=0, epochs=1)
    task = dataclasses.replace(task, emulator=dataclasses.replace(task.emulator, refine_rollout=refine))
    refined, refined_record = task_emulator(task, tmp_path, progress=False)
    assert "refined-rollouts" in refined_record["path"] and not refined_record["cached"]
    assert not jnp.array_equal(refined.network.layers[0].weight, tuned.network.layers[0].weight)
    stage = refined_record["rollout_refinement"]
    assert len(stage["rounds"]) == 1 and stage["windows"] == task.steps - rollout["steps"] + 1
    assert refined_record["train_seconds"] == pytest.approx(record["train_seconds"] + stage["seconds"])
    assert task_emulator(task, tmp_path, progress=False)[1]["cached"]


def test_bench_compile_times_both_emitters_of_the_same_function(tmp_path):
    """`bench compile`: per task, on untrained emulators of its task emulators' shapes, the
    synthesis function's compile and iteration times with the elemental emitters (synthesis's)
    and the fusion emitters; the two compile the same function."""
    from neuroanimator.bench._compile import task_skeleton
    from neuroanimator.control import TaskProblem, compile_synthesis
    from neuroanimator.emulator import Ensemble

    assert main(["bench", "compile", "--tasks", "pendulum-reach", "--repeats", "1", "--calls", "2",
                 "--out", str(tmp_path), "--report", str(tmp_path / "B.md")]) == 0
    row, = json.loads((tmp_path / "compile.json").read_text())["rows"]
    assert row["task"] == "pendulum-reach" and row["method"] == "levenberg-marquardt" and row["operations"] > 50
    for emitter in ("elemental", "fusion"):
        assert row["emitters"][emitter]["compile_seconds"] > 0 and row["emitters"][emitter]["iteration_seconds"] > 0
    elemental = row["emitters"]["elemental"]
    assert row["with_budget_seconds"] == pytest.approx(
        elemental["compile_seconds"] + row["budget_iterations"] * elemental["iteration_seconds"])
    report = (tmp_path / "B.md").read_text()
    assert "## Compiling a plan" in report and "| pendulum-reach | 1 | 96 |" in report
    # a run for one task keeps the other tasks' rows, each under the command that made it
    saved = json.loads((tmp_path / "compile.json").read_text())
    other = {**row, "task": "dolphin-swim", "command": "neuroanimator bench compile --tasks dolphin-swim"}
    (tmp_path / "compile.json").write_text(json.dumps({**saved, "rows": [other]}))
    assert main(["bench", "compile", "--tasks", "pendulum-reach", "--repeats", "1", "--calls", "2",
                 "--out", str(tmp_path), "--report", str(tmp_path / "B.md")]) == 0
    rows = json.loads((tmp_path / "compile.json").read_text())["rows"]
    assert [r["task"] for r in rows] == ["dolphin-swim", "pendulum-reach"] and rows[0]["command"] == other["command"]
    report = (tmp_path / "B.md").read_text()
    assert report.index("`neuroanimator bench compile --tasks dolphin-swim`") < report.index("| dolphin-swim |") < \
        report.index("| pendulum-reach |")
    # the lander plans on the mean of three, one frame for all, with calibration offsets
    lander_task = get_task("lander-land")
    planner, calibration, hidden = task_skeleton(lander_task, load_model("lander"))
    assert isinstance(planner, Ensemble) and len(planner.members) == 3 and planner.shared_frame and hidden == 96
    assert calibration.shape == (lander_task.steps, planner.layout.change_size) and not calibration.any()
    # the truck plans on each of two, from a library: one set of offsets per member
    from neuroanimator.emulator import Members

    truck_task, truck = get_task("truck-park"), load_model("truck")
    each, zeros, _ = task_skeleton(truck_task, truck)
    assert isinstance(each, Members) and zeros.shape == (2, truck_task.steps, each.layout.change_size)
    assert TaskProblem(truck_task, truck, each, truck_task.default_goal, calibration=zeros).calibration is not None
    # either emitter, the same values and derivatives
    task = get_task("pendulum-reach")
    model = load_model(task.model)
    problem = TaskProblem(task, model, task_skeleton(task, model)[0], task.default_goal)
    args = (np.full(problem.controller.shape, 0.1, np.float32), np.asarray(problem.initial_state, np.float32),
            np.int32(0), np.asarray(problem.goal, np.float32))
    fusion, _ = compile_synthesis(problem.emulator, problem.controller, problem.objective_of, problem.method,
                                  len(task.goal_names), compiler_options={})
    (value, states), (_, jacobian) = problem.compiled(*args)
    (value_f, states_f), (_, jacobian_f) = fusion(*args)
    np.testing.assert_allclose(states, states_f, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(jacobian, jacobian_f, rtol=1e-4, atol=1e-5)
    assert float(value) == pytest.approx(float(value_f), rel=1e-5)


def test_multistep_windows_take_families_of_their_own(tmp_path):
    """`window_families` in a spec's rollout settings: the windows' controls come from those
    families (here bang-bang alone: every control at an end of its range), cached apart from
    the spec's own windows; an unknown family is a one-line error."""
    from neuroanimator import NeuroAnimatorError
    from neuroanimator.bench._suite import _cached_windows, _rollout_settings

    model = load_model("pendulum-active")
    spec = default_spec("pendulum-active", 25, **TINY)
    rollout, plain = _rollout_settings({"steps": 2, "window_runs": 4, "window_seconds": 2.0}, 0)
    assert plain == {"window_runs": 4, "window_seconds": 2.0}
    _, own = _rollout_settings({"steps": 2, "window_runs": 4, "window_seconds": 2.0, "window_families": ["bang-bang"]}, 0)
    assert own["control_families"] == ("bang-bang",)
    smooth, _ = _cached_windows(spec, model, tmp_path, rollout, plain, retrain=False, progress=False, map=None)
    bang, _ = _cached_windows(spec, model, tmp_path, rollout, own, retrain=False, progress=False, map=None)
    assert len(list(tmp_path.glob("*-windows-*.npz"))) == 2
    low, high = np.asarray(model.layout.control.low), np.asarray(model.layout.control.high)
    at_ends = lambda u: np.isclose(u, low) | np.isclose(u, high)
    assert at_ends(bang.arrays["window_controls"]).all() and not at_ends(smooth.arrays["window_controls"]).all()
    with pytest.raises(NeuroAnimatorError, match="window_families"):
        _rollout_settings({"steps": 2, "window_families": ["square"]}, 0)
