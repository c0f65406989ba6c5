"""`bench dolphin` on tiny cases: what it trains, measures and writes, and the distance swum
its scores rest on (a file of its own: the heaviest of the benchmark tests, run beside the others)."""

import numpy as np
import pytest

from neuroanimator.bench import BenchOptions, DolphinSettings, dolphin_summary, run_dolphin
from neuroanimator.bench._dolphin import swim_score, swum, targets_score, validation_fidelity
from neuroanimator.data import sample_windows
from neuroanimator.physics import NODES, every_super_step, hold


def test_forward_distance_is_travel_along_the_body_axis(dolphin):
    """The bench's forward distance (`bench._dolphin.swum`) counts travel along the body's own
    forward axis, wherever it points: 1 m ahead, a quarter turn on the spot, 1 m ahead again
    is 2 m swum (and 1 m along the start heading); 1 m sideways is none."""
    centre = dolphin.centre_of_mass(dolphin.rest_state())

    def body(place, heading):
        turn = np.array([[np.cos(heading), -np.sin(heading), 0], [np.sin(heading), np.cos(heading), 0], [0, 0, 1]])
        return dolphin.rest_state(position=np.asarray(place) - turn @ centre, heading=heading)

    ahead = [body((0.1 * i, 0, 0), 0.0) for i in range(11)]
    turned = [body((1.0, 0.1 * i, 0), np.pi / 2) for i in range(11)]
    path = np.stack(ahead + turned)[None]
    assert swum(dolphin, path)[0] == pytest.approx(2.0, abs=1e-5)
    assert dolphin.centre_of_mass(path[0, -1]) @ np.array([1.0, 0, 0]) == pytest.approx(1.0, abs=1e-5)
    sideways = np.stack([body((0, 0.1 * i, 0), 0.0) for i in range(11)])[None]
    assert swum(dolphin, sideways)[0] == pytest.approx(0.0, abs=1e-5)


def test_swim_score_is_zero_for_the_physics_and_grows_with_a_slower_swimmer(dolphin):
    """`bench._dolphin.swim_score` compares distances swum over whole validation runs: the
    physical model itself scores 0; a swimmer whose every step covers 80% of the physical
    step scores 0.2. `targets_score` adds the shape error, each as a share of its target."""
    runs = sample_windows(dolphin, 50, 3, 5.0, 2, seed=0, progress=False)

    class Replay:
        def __init__(self, slowdown):
            self.slowdown = slowdown

        def simulate(self, s0, u):
            states = every_super_step(dolphin.simulate(s0.astype(np.float64), hold(u, 50)), 50)
            x = states[..., : 3 * NODES].reshape(*states.shape[:2], NODES, 3)
            start = s0[:, None, : 3 * NODES].reshape(len(s0), 1, NODES, 3)
            x = start + self.slowdown * (x - start)  # every node's path shrunk about its start
            return np.concatenate([x.reshape(*states.shape[:2], -1), states[..., 3 * NODES :]], axis=-1)

    score = swim_score(dolphin, runs)
    assert score(Replay(1.0)) == pytest.approx(0.0, abs=1e-4)
    assert score(Replay(0.8)) == pytest.approx(0.2, abs=0.02)
    # shrunk paths shrink the body too: `targets_score` takes the worse of the two targets
    ratio, shape = validation_fidelity(dolphin, runs)(Replay(0.8))
    assert ratio == pytest.approx(0.8, abs=0.02) and shape > 0.001
    assert targets_score(dolphin, runs)(Replay(0.8)) == pytest.approx(max(abs(ratio - 1) / 0.1, shape / 0.02))
    assert targets_score(dolphin, runs)(Replay(1.0)) == pytest.approx(0.0, abs=1e-3)


def test_bench_dolphin_tiny(tmp_path):
    options = BenchOptions(out=tmp_path, report=tmp_path / "B.md", command="test", progress=False)
    result = run_dolphin(options, DolphinSettings(
        examples=300, train_seconds=2.0, trial_count=2, seconds=5.0, repeats=1, monolithic_hidden=16, video=False,
        physical_steps=200, window_runs=4, window_seconds=4.0, validation_runs=3, tuned_seeds=2))
    names = {"monolithic", "monolithic, noise 0.03", "hierarchical", "hierarchical, noise 0.03",
             "monolithic, noise 0.03, 4-step", "hierarchical, noise 0.03, 4-step",
             "hierarchical, noise 0.03, 4-step (seed 1)"}
    assert set(result["fidelity"]) == names | {n + "+regularisation" for n in names}
    for name, f in result["fidelity"].items():
        assert len(f["curve"]) == 11 and f["curve"][0] == 0.0 and f["shape_curve"][0] == pytest.approx(0, abs=1e-5)
    for t in result["timing"].values():
        assert t["speedup"] == pytest.approx(t["physical_seconds"] / t["emulator_seconds"], rel=1e-12)
    assert result["training"]["hierarchical"]["train_seconds"] >= 2.0
    # the other training seed is measured for fidelity, not timed again
    assert "hierarchical, noise 0.03, 4-step (seed 1)+regularisation" not in result["timing"]
    for name in ("monolithic, noise 0.03, 4-step", "hierarchical, noise 0.03, 4-step"):
        # the epoch kept is the one that swims the validation runs nearest both targets
        r = result["training"][name]["rollout"]
        assert len(r["scores"]) == r["epochs"] + 1 and r["scores"][r["best_epoch"]] == min(r["scores"])
    f = result["fidelity"]["hierarchical+regularisation"]
    assert len(f["forward_emulated"]) == len(f["start_heading_emulated"]) == len(f["heading_error_degrees"]) == 2
    assert f["forward_ratio"] == pytest.approx(np.mean(f["forward_emulated"]) / np.mean(f["forward_physical"]))
    # Regularisation reduces the shape error of every trained emulator (measured 3-4x here).
    for name in names:
        assert result["fidelity"][name + "+regularisation"]["shape_error"] < result["fidelity"][name]["shape_error"]
    report = (tmp_path / "B.md").read_text()
    assert "## The dolphin" in report and "nearest both targets" in report
    lines = dolphin_summary(result).splitlines()  # what `bench dolphin` prints: every row, untimed ones too
    assert len(lines) == 1 + len(result["fidelity"]) and lines[-1].endswith(" -")
