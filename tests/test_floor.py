"""`bench floor`: the physics against itself from starts a little apart, on each model's own
trials, beside the emulators' targets; no emulator is trained."""

import json

import numpy as np
import pytest
from helpers import WALKER

from neuroanimator.bench import _fig12
from neuroanimator.bench._floor import RELEASE, TrialSet, floor_row
from neuroanimator.cli import main
from neuroanimator.physics import load_model


def test_the_physics_drifts_further_from_starts_further_apart_and_meets_the_target_up_to_an_offset():
    model = load_model("pendulum-passive")
    s0, u, f = _fig12.release_trials(model, 3, 5.0, 0)
    entry = TrialSet(RELEASE, "pendulum-passive", model, 25, (s0, u, f), lambda: _fig12.floor_rng(0))
    row = floor_row(entry, (1e-6, 1e-3, 0.3))
    errors = [p["mean_abs_error"] for p in row["points"]]
    assert errors[0] < errors[1] < errors[2]
    # the smallest offset is Fig. 12's own floor, drawn from its generator
    floor = _fig12.physics_floor(model, s0, u, f, 25, _fig12.floor_rng(0))
    assert errors[0] == pytest.approx(floor["mean_abs_error"])
    assert row["target"] == {"mean_abs_error": 0.05}
    assert errors[1] <= 0.05 < errors[2] and row["largest_meeting"] == 1e-3
    assert set(row["points"][0]["group_horizons"]) == {"joint positions (rad)", "joint velocities (rad/s)"}


def test_bench_floor_writes_fig12_and_zoo_rows_and_a_report_section(tmp_path, capsys):
    path = tmp_path / "walker2link.xml"
    path.write_text(WALKER)
    out = tmp_path / "out"
    args = ["bench", "floor", "--models", f"truck,{path}", "--trials", "2", "--scales", "1e-6,0.05",
            "--out", str(out), "--report", str(tmp_path / "B.md")]
    assert main(args) == 0
    result = json.loads((out / "floor.json").read_text())
    rows = {(r["protocol"], r["model"]): r for r in result["rows"]}
    assert set(rows) == {("release", "truck"), ("zoo", "walker2link")}
    truck, hop = rows[("release", "truck")], rows[("zoo", "walker2link")]
    assert truck["target"] == {"mean_abs_error": 0.15} and truck["seconds"] == 60.0 and truck["trials"] == 2
    assert [p["scale"] for p in truck["points"]] == [1e-6, 0.05]
    assert hop["target"] == {"valid_horizon": 3.0} and hop["seconds"] == 10.0
    horizons = [p["valid_horizon"] for p in hop["points"]]
    assert 0 <= horizons[1] <= horizons[0] <= 10.0 and np.isfinite(horizons).all()
    report = (tmp_path / "B.md").read_text()
    assert "## How far the physics drifts from nearby starts" in report and "| walker2link | zoo trials, 10 s |" in report
    assert (out / "floor.png").stat().st_size > 0 and "![The physics from nearby starts](out/floor.png)" in report

    # a second run over one model keeps the other's rows
    assert main(["bench", "floor", "--models", "truck", "--trials", "2", "--scales", "1e-6", "--out", str(out),
                 "--no-report"]) == 0
    again = {(r["protocol"], r["model"]): r for r in json.loads((out / "floor.json").read_text())["rows"]}
    assert set(again) == set(rows) and again[("zoo", "walker2link")] == hop

    capsys.readouterr()
    for bad in (["--scales", "0"], ["--scales", "x"], ["--trials", "1"], ["--models", str(tmp_path / "none.xml")]):
        assert main(["bench", "floor", "--out", str(out), "--no-report", *bad]) != 0
        err = capsys.readouterr().err
        assert "Traceback" not in err and err.strip()
