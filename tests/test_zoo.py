"""`bench zoo`: an MJCF file no one registered, from an empty cache to a trained emulator and
its fidelity, valid horizon, speed and report section; the state groups tell slides (m)
from hinges (rad)."""

import json

import numpy as np
import pytest
from helpers import WALKER

from neuroanimator.bench import BenchOptions, run_zoo
from neuroanimator.bench._zoo import travel_row, valid_horizon
from neuroanimator.cli import main
from neuroanimator.control import REFUSALS, RefineSettings
from neuroanimator.control.tasks import travel
from neuroanimator.data import generate, suggested_super_step
from neuroanimator.physics import Layout, PlanarFrame, load_model, state_groups


@pytest.fixture(scope="module")
def walker_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("zoo") / "walker2link.xml"
    path.write_text(WALKER)
    return path


def test_state_groups_tell_slides_from_hinges(walker_path):
    model = load_model(str(walker_path))
    layout = model.layout
    assert isinstance(layout.frame, PlanarFrame)
    names = layout.change_names
    groups = {k: [names[i] for i in v] for k, v in state_groups(layout).items()}
    assert groups == {"joint positions (rad)": ["rooty", "hip"], "positions (m)": ["rootx", "rootz", "knee"],
                      "joint velocities (rad/s)": ["rooty.vel", "hip.vel"],
                      "velocities (m/s)": ["rootx.vel", "rootz.vel", "knee.vel"]}
    # the slides travel with the layout (checkpoints), and a layout without any reads as before
    again = Layout.from_json(json.loads(json.dumps(layout.to_json())))
    assert again.slide_indices == layout.slide_indices and len(layout.slide_indices) == 6
    assert "slide_indices" not in load_model("pendulum-active").layout.to_json()


def test_valid_horizon_watches_the_root_and_the_joint_angles(walker_path):
    layout = load_model(str(walker_path)).layout
    names = layout.change_names
    error = np.zeros((3, 11, len(names)))  # 3 trials, 10 super steps of 0.1 s
    error[0, 4:, names.index("rootx")] = 0.2  # the root 0.2 m off from 0.4 s
    error[1, 7:, names.index("hip")] = 0.3  # a joint 0.3 rad off from 0.7 s
    error[2, 2:, names.index("hip")] = 0.15  # within 0.2 rad: the whole second
    error[2, :, names.index("rootx.vel")] = 5.0  # velocities are not watched
    assert valid_horizon(layout, error, 0.1) == pytest.approx(0.7)
    error[2, 9:, names.index("knee")] = 0.5  # a slide joint counts as the root's position (m)
    assert valid_horizon(layout, error, 0.1) == pytest.approx(0.7)
    error[1, :, :] = 0.0
    assert valid_horizon(layout, error, 0.1) == pytest.approx(0.9)


FAST = {"physical_steps": 1000, "batch": 8, "batch_physical_steps": 100}


def test_zoo_tiny_end_to_end(walker_path, tmp_path, monkeypatch):
    # travel's emulator stages through rollouts, at a test's size
    monkeypatch.setattr(travel, "ROLLOUT", {"steps": 2, "max_epochs": 1, "window_runs": 4, "window_seconds": 2.0,
                                            "scale": "group"})
    monkeypatch.setattr(travel, "REFINE_ROLLOUT", RefineSettings(rounds=1, goals=1, perturbed=1, epochs=1))
    options = BenchOptions(models=(), out=tmp_path, report=tmp_path / "BENCHMARKS.md", command="test zoo",
                           progress=False, overrides={"examples": 400, "hidden": 8, "max_epochs": 2})
    model = load_model(str(walker_path))
    assert suggested_super_step(model) == 40  # 0.2 s of 0.005 s steps
    result = run_zoo(options, models=(str(walker_path),), trials=3, seconds=1.0, repeats=1, video=False,
                     travel_seconds=0.5, **FAST)
    (row,) = result["rows"]
    assert row["source"] == str(walker_path) and row["machine"]["cores"] >= 1
    assert row["model"] == "walker2link" and row["n"] == 40 and row["examples"] == 400 and not row["cached"]
    assert row["data_seconds"] > 0 and row["train_seconds"] > 0 and row["speedup"] > 0 and row["batched_speedup"] > 0
    assert 0 <= row["valid_horizon"] <= 1.0 and row["floor_valid_horizon"] == 1.0  # the physics keeps to itself
    assert set(row["groups"]) == {"joint positions (rad)", "positions (m)", "joint velocities (rad/s)",
                                  "velocities (m/s)"}
    assert all(v < 0.01 for v in row["floor_groups"].values())
    # the cache names the files by the model's stem, and a second run takes the emulator from there
    assert {p.name.split("-")[0] for p in (tmp_path / "cache").glob("*.npz")} == {"walker2link"}
    # travel: the task's own super step (0.05 s), its plan replayed on physics, every baseline
    (trip,) = result["travel"]
    assert trip["model"] == "walker2link" and trip["n"] == 10 and trip["seconds"] == pytest.approx(0.5)
    assert trip["emulator_seconds"] > 0 and trip["synthesis_seconds"] > 0 and not trip["cached"]
    # its task emulator was refined one step at a time, then through rollouts on its plans' replays
    assert len(list((tmp_path / "cache").glob("walker2link-N10-travel-refined-*.npz"))) == 2
    assert len(list((tmp_path / "cache").glob("walker2link-N10-travel-refined-rollouts-*.npz"))) == 1
    assert trip["baseline_seconds"] == pytest.approx(10 * trip["synthesis_seconds"])
    assert set(trip["baselines"]) == {"simulated-annealing", "nelder-mead", "cma-es"}
    reached = {b: r["errors"]["distance"] for b, r in trip["baselines"].items()}
    assert trip["best_baseline_distance"] == max(reached.values()) == reached[trip["best_baseline"]]
    assert trip["met"] == (trip["shortfall"] <= 0.2)  # the task's own test: 80% of a plan that went somewhere
    assert trip["shortfall"] == pytest.approx(max(0.0, 1 - trip["open_loop"] / trip["planned"])) or (
        trip["shortfall"] == float("inf"))
    # its plan from the starts chosen on replays of plans for headings of its own (cached)
    means = trip["starts_choice"]["mean_objective"]
    assert trip["starts"] == travel.STARTS.candidates[int(np.argmin(means))] and len(means) == 2
    assert len(list((tmp_path / "cache").glob("walker2link-N10-travel-starts-*.npz"))) == 1
    # beyond the default heading: more headings of the task's own stream, never the default, the
    # same for one start and for several side by side, each its own plan replayed on physics
    from neuroanimator.bench._zoo_settings import TRAVEL_HEADINGS, TRAVEL_MORE_STARTS
    one, more = trip["headings"]["1"], trip["headings"][str(TRAVEL_MORE_STARTS)]
    assert len(one) == len(more) == TRAVEL_HEADINGS and len(trip["headings"]) == 2
    assert [h["heading"] for h in one] == [h["heading"] for h in more]
    assert len({h["heading"] for h in one}) == TRAVEL_HEADINGS and 0.0 not in {h["heading"] for h in one}
    for h in one + more:
        assert h["met"] == (h["shortfall"] <= 0.2) and h["synthesis_seconds"] > 0
    # corrected with physical replays: travel has no goal state, so it spends up to ten while they
    # improve (at least the plain replay and the refused run that ends it), and its baselines get
    # ten times the corrected synthesis' time
    fixed = trip["corrected"]
    assert 1 + REFUSALS <= fixed["replays"] <= 10 and fixed["baseline_seconds"] == pytest.approx(10 * fixed["seconds"])
    assert set(fixed["baselines"]) == set(trip["baselines"]) and fixed["seconds"] > trip["synthesis_seconds"]
    again = run_zoo(options, models=(str(walker_path),), trials=3, seconds=1.0, repeats=1, video=False,
                    travel=False, **FAST)
    assert again["rows"][0]["cached"] and again["rows"][0]["validation_loss"] == row["validation_loss"]
    assert again["travel"] == result["travel"]  # kept from the earlier run
    report = (tmp_path / "BENCHMARKS.md").read_text()
    assert "## Any MuJoCo model: the zoo" in report and "| walker2link | 40 | 0.2 | 400 | 8 |" in report
    assert "### `travel` on the zoo's models" in report and "| walker2link | 10 |" in report
    assert "Corrected with physical replays" in report and "| walker2link | 10 | " in report
    assert f"| walker2link | {TRAVEL_MORE_STARTS} | " in report and "more headings" in report


def test_travel_kept_share_from_the_shortfall_or_an_older_row():
    from neuroanimator.bench._zoo import zoo_summary
    from neuroanimator.bench._zoo_settings import kept_share

    new = {"model": "m", "planned": 2.0, "open_loop": 1.5, "shortfall": 0.25, "closed_loop": 1.8,
           "best_baseline": None, "best_baseline_distance": None}
    nowhere = {**new, "shortfall": float("inf")}
    older = {k: v for k, v in new.items() if k != "shortfall"}  # written before the shortfall was kept
    assert kept_share(new) == pytest.approx(0.75) and kept_share(nowhere) is None
    assert kept_share(older) == pytest.approx(0.75) and kept_share({**older, "planned": 0.0}) is None
    text = zoo_summary({"rows": [], "travel": [new, nowhere, older]})
    assert text.count("75%") == 2


def test_zoo_skips_travel_for_a_model_without_actuators(tmp_path, capsys):
    path = tmp_path / "limp.xml"
    path.write_text(WALKER.split("<actuator>")[0] + "</mujoco>")
    options = BenchOptions(models=(), out=tmp_path, command="test zoo", progress=False)
    assert travel_row(load_model(str(path)), str(path), options, seconds=0.5, video=None) is None
    err = capsys.readouterr().err
    assert "no travel row for limp" in err and "no actuators" in err


def test_zoo_bad_models_are_one_line_errors(tmp_path, capsys):
    assert main(["bench", "zoo", "--models", "no_such_gym_model", "--out", str(tmp_path)]) != 0
    assert main(["bench", "zoo", "--models", str(tmp_path / "missing.xml"), "--out", str(tmp_path)]) != 0
    err = capsys.readouterr().err
    assert "no_such_gym_model" in err and "missing.xml" in err and "Traceback" not in err


def test_data_of_a_moving_root_start_near_its_pose(walker_path):
    """A planar root's training runs start near its pose (`PoseStarts`), not with its slides
    and its pitch anywhere in [-pi, pi]: such starts bury the body in the floor and the contact
    throws it metres high, and those examples would be most of the data."""
    model = load_model(str(walker_path))
    ds = generate(model, 10, 2000, seed=0, progress=False, run_seconds=2.0)
    rootz = ds.arrays["states"][:, model.layout.state.names.index("rootz")]
    assert rootz.min() > -0.6 and rootz.max() < 0.5
