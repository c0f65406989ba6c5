"""`bench fig12`'s fidelity measures: valid horizon, the physics' own floor, the lander's
in-flight controls, and a tiny run end to end."""

import json

import numpy as np
import pytest

from neuroanimator.bench import BenchOptions, fig12_summary, run_fig12
from neuroanimator.bench._fig12 import (
    BEYOND_FAMILIES,
    BEYOND_STARTS,
    FLIGHT_BANDS,
    VALID_THRESHOLDS,
    beyond_states,
    family_controls,
    flight_trials,
    near_hover_controls,
    physics_floor,
    release_trials,
    threshold,
    valid_horizon,
)
from neuroanimator.bench._report import write_report
from neuroanimator.control import get_task
from neuroanimator.physics import load_model


def test_thresholds_follow_the_unit_of_the_group_label():
    assert threshold("position (m)") == threshold("orientation (rad)") == threshold("joint positions (rad)") == 0.1
    assert threshold("velocity (m/s)") == 0.2
    assert threshold("angular velocity (rad/s)") == threshold("joint velocities (rad/s)") == 0.5
    assert threshold("no unit") is None
    assert set(VALID_THRESHOLDS) == {"m", "rad", "m/s", "rad/s"}


def test_valid_horizon_is_the_median_first_exceedance():
    # 4 trials, 6 super steps from t = 0 (0.5 s apart), 3 variables: a position group (0, 1)
    # and a velocity group (2). The group error is the largest of its variables.
    error = np.zeros((4, 6, 3))
    error[0, 2:, 0] = 0.2  # exceeds 0.1 m at step 2 (1.0 s)
    error[1, 4:, 1] = 0.11  # the other variable of the group: step 4 (2.0 s)
    error[2, :, 0] = 0.1  # equal to the threshold is not beyond it: never, the full 2.5 s
    error[3, 1, 0] = 0.5  # step 1 (0.5 s), back below afterwards: the first time counts
    error[:, 3:, 2] = 0.3  # within 0.5 rad/s in every trial: never exceeds
    error[1, 5, 2] = 0.6  # except trial 1 at the last step (2.5 s, the full duration too)
    groups = {"position (m)": [0, 1], "velocity (rad/s)": [2], "unitless": [0]}
    horizon = valid_horizon(error, groups, 0.5)
    assert horizon == {"position (m)": pytest.approx(np.median([1.0, 2.0, 2.5, 0.5])),
                       "velocity (rad/s)": pytest.approx(2.5)}
    assert horizon["position (m)"] == pytest.approx(1.5)


def test_physics_floor_is_zero_unperturbed_and_small_perturbed():
    model = load_model("pendulum-passive")
    s0, u, f = release_trials(model, 3, 2.0, seed=0)
    zero = physics_floor(model, s0, u, f, 50, np.random.default_rng(0), scale=0.0)
    assert zero["mean_abs_error"] == 0.0 and all(max(c) == 0.0 for c in zero["group_curves"].values())
    assert zero["valid_horizon"] == {g: 2.0 for g in zero["groups"]}
    small = physics_floor(model, s0, u, f, 50, np.random.default_rng(0))
    assert 0 < small["mean_abs_error"] < 1e-3
    assert len(small["times"]) == len(small["group_curves"]["joint positions (rad)"]) == 5
    assert small["n"] == 50 and small["perturbation"] == 1e-6


def test_near_hover_controls_stay_in_their_bands_and_are_piecewise_linear():
    layout = load_model("lander").layout
    dt, steps = 0.01, 2000
    u = near_hover_controls(layout, np.random.default_rng(0), 5, steps, dt)
    assert u.shape == (5, steps, 4)
    for i, name in enumerate(layout.control.names):
        low, high = FLIGHT_BANDS[name]
        assert np.all(u[..., i] >= low) and np.all(u[..., i] <= high)
        assert u[..., i].max() - u[..., i].min() > 0.5 * (high - low)  # they do move about the band
    # The slope changes only at the 2 s knots (every 200 steps).
    bend = np.abs(np.diff(u, 2, axis=1)).max(axis=(0, 2))  # at step k + 1
    knots = np.arange(199, steps - 2, 200)
    assert np.all(np.delete(bend, knots) < 1e-12) and bend[knots].max() > 1e-6
    assert np.allclose(u[:, ::200], np.random.default_rng(0).uniform(
        [0.35, -0.15, -0.15, -0.15], [0.65, 0.15, 0.15, 0.15], (5, 11, 4))[:, :10])


def test_flight_trials_start_at_the_landing_start():
    model = load_model("lander")
    start = get_task("lander-land").initial_state(model)
    s0, u, f = flight_trials(model, start, 3, 4.0, seed=0)
    assert s0.shape == (3, 13) and np.all(s0 == start) and s0[0, 2] == 8.0
    assert u.shape == (3, 400, 4) and f.shape == (3, 400, 0)


def _tiny_options(tmp_path, model: str, n: int) -> BenchOptions:
    return BenchOptions(models=(model,), super_steps=(n,), out=tmp_path / "out", cache=tmp_path / "cache",
                        report=tmp_path / "BENCHMARKS.md", overrides={"examples": 2000, "max_epochs": 3},
                        command="test fig12", progress=False,
                        multistep={"steps": 2, "max_epochs": 2, "window_runs": 6, "window_seconds": 3.0})


def test_fig12_tiny_end_to_end(tmp_path):
    options = _tiny_options(tmp_path, "pendulum-passive", 50)
    result = run_fig12(options, trials=3, seconds=5.0)
    saved = json.loads((options.out / "fig12.json").read_text())
    assert saved == json.loads(json.dumps(result))
    v = saved["models"]["pendulum-passive"]["50"]
    assert list(v["variants"]) == ["one-step", "multi-step"]  # pendulum-reach runs on the one-step emulator
    one = v["variants"]["one-step"]
    assert one["mean_abs_error"] == pytest.approx(v["mean_abs_error"]) and one["groups"] == pytest.approx(v["groups"])
    groups = ["joint positions (rad)", "joint velocities (rad/s)"]
    assert list(one["group_curves"]) == list(one["valid_horizon"]) == groups
    assert all(len(c) == len(v["times"]) == 11 for c in one["group_curves"].values())
    assert all(0 <= h <= 5.0 for h in one["valid_horizon"].values())
    floor = saved["floor"]["pendulum-passive"]
    assert 0 < floor["mean_abs_error"] < one["mean_abs_error"] and floor["n"] == 50
    assert set(floor["valid_horizon"]) == set(groups)
    assert "lander_flight" not in saved  # no lander in this run
    assert (options.out / "fig12_groups.png").read_bytes()[:4] == b"\x89PNG"
    report = (tmp_path / "BENCHMARKS.md").read_text()
    assert "fig12_groups.png" in report and "| one-step N^50 |" in report and "| physics, 1e-06 apart |" in report
    assert "floor" in fig12_summary(result)


def test_report_renders_without_the_new_keys(tmp_path):
    """An older fig12.json (no variants, floor or flight) still renders."""
    out = tmp_path / "old"
    out.mkdir()
    old = {"command": "old", "machine": None, "trials": 3, "seconds": 5.0, "far_distance": 100.0, "plot": "fig12.png",
           "models": {"pendulum-passive": {"50": {"command": "old", "groups": {}, "times": [0.0, 0.5],
                                                  "curve": [0.0, 0.1], "mean_abs_error": 0.1, "per_variable": {}}}}}
    (out / "fig12.json").write_text(json.dumps(old))
    report = write_report(out, tmp_path / "R.md").read_text()
    assert "## Fig. 12" in report and "valid horizon" not in report


def test_family_controls_are_the_family_within_the_range():
    model = load_model("pendulum-active")
    low, high = np.asarray(model.layout.control.low), np.asarray(model.layout.control.high)
    bang = family_controls(model, 4, 2000, "bang-bang", 0)
    assert bang.shape == (4, 2000, model.layout.control.size)
    assert np.all(np.isclose(bang, low) | np.isclose(bang, high))  # always at an end of the range
    switches = (np.diff(bang, axis=1) != 0).mean()
    assert 0 < switches < 0.01  # held between switches 0.25-2 s (25-200 steps) apart
    periodic = family_controls(model, 4, 2000, "periodic", 0)
    assert np.all((periodic >= low - 1e-9) & (periodic <= high + 1e-9)) and not np.allclose(periodic, bang)
    assert np.array_equal(family_controls(model, 4, 2000, "periodic", 0), periodic)  # seeded
    assert not np.array_equal(family_controls(model, 4, 2000, "periodic", 1), periodic)


def test_fig12_measures_every_variant_beyond_the_data(tmp_path):
    """A model with controls: each variant and the floor under each family no data uses."""
    options = _tiny_options(tmp_path, "pendulum-active", 25)
    result = run_fig12(options, trials=3, seconds=3.0)
    v = result["models"]["pendulum-active"]["25"]
    assert list(v["beyond"]) == [*BEYOND_FAMILIES, BEYOND_STARTS]
    assert [m["beyond"] for m in v["beyond"].values()] == ["controls"] * len(BEYOND_FAMILIES) + ["starts"]
    for measured in v["beyond"].values():
        assert list(measured["variants"]) == list(v["variants"]) == ["one-step", "multi-step"]
        for r in [*measured["variants"].values(), measured["floor"]]:
            assert np.isfinite(r["mean_abs_error"]) and r["standard_error"] >= 0
        one = measured["variants"]["one-step"]
        assert 0 < measured["floor"]["mean_abs_error"] < one["mean_abs_error"]
        assert one["mean_abs_error"] != v["mean_abs_error"]  # other inputs than the release trials'
    release = v["variants"]["one-step"]
    per_trial_spread = release["standard_error"]
    assert per_trial_spread is not None and per_trial_spread > 0
    report = (tmp_path / "BENCHMARKS.md").read_text()
    assert "### Beyond the data" in report and "| release trials (as above) | bang-bang | periodic |" in report
    assert "| standard error |" in report and f"| {BEYOND_STARTS} |" in report
    assert "pendulum-active N^25 under bang-bang controls: one-step" in fig12_summary(result)


def test_beyond_states_release_hinges_anywhere_and_go_past_the_free_bodies_data():
    model = load_model("pendulum-active")
    k = model.layout.state.size // 2
    starts = beyond_states(model, 200, 0)
    assert starts.shape == (200, model.layout.state.size) and np.all(starts[:, k:] == 0)  # at rest
    assert np.all(np.abs(starts[:, :k]) <= np.pi) and np.mean(np.abs(starts[:, :k]) > np.pi / 2) > 0.3
    release = release_trials(model, 200, 1.0, 0)[0]
    assert np.all(np.abs(release[:, :k]) <= np.pi / 2)  # the releases stop at horizontal
    assert np.array_equal(beyond_states(model, 200, 0), starts) and not np.array_equal(beyond_states(model, 200, 1), starts)
    truck = load_model("truck")
    fast = beyond_states(truck, 200, 0)
    speed = np.linalg.norm(fast[:, 8:10], axis=1)
    assert np.all((speed >= 5.0) & (speed <= 7.0))  # the data roll at -2 to 5 m/s
    assert np.abs(np.linalg.norm(truck.sample_initial_states(np.random.default_rng(0), 200)[:, 8:10], axis=1)).max() <= 5.0
    lander = load_model("lander")
    tilted = beyond_states(lander, 200, 0)
    q = tilted[:, 3:7]
    tilt = np.arccos(np.clip(1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1, 1))
    assert np.all(tilt > 0.24) and np.all(np.abs(tilted[:, 10:13]) >= 0.3)  # the data: up to 0.25 rad, 0.3 rad/s
    assert beyond_states(load_model("dolphin"), 3, 0) is None
