"""`neuroanimator sweep`: every grid point trained and judged, the table written, bad grids
refused in one line."""

from __future__ import annotations

import json

import pytest

from neuroanimator.cli import main
from neuroanimator.data import generate
from neuroanimator.physics import load_model

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def small_data(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "data.npz"
    generate(load_model("pendulum-passive"), 50, 800, seed=1, progress=False).save(path)
    return path


def test_sweep_trains_every_point(small_data, tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", "--data", str(small_data), "--grid", "hidden=4,12", "--grid", "examples=200,600",
            "--max-epochs", "30", "--trials", "3", "--seconds", "3", "--out", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    result = json.loads((out / "sweep.json").read_text())
    rows = result["rows"]
    assert [r["settings"] for r in rows] == [{"hidden": h, "examples": e} for h in (4, 12) for e in (200, 600)]
    assert [r["examples"] for r in rows] == [200, 600, 200, 600]
    for r in rows:
        assert (out / f"point-{r['index']}.npz").is_file()
        assert r["validation_loss"] > 0 and r["fig12_error"] > 0 and r["train_seconds"] > 0
    # more capacity and more data fit the validation split better
    assert rows[3]["validation_loss"] < rows[0]["validation_loss"]
    assert "(best)" in (out / "sweep.md").read_text() and "(best)" in printed
    assert main(args) == 2  # an earlier sweep is kept without --overwrite
    assert "--overwrite" in capsys.readouterr().err


@pytest.mark.parametrize("grid, message", [
    ("hiden=4,8", "not a training setting"),
    ("hidden=0,8", "--grid hidden: must be an integer >= 1"),
    ("hidden", "NAME=V1,V2"),
    ("examples=5", "integer >= 10"),
    ("examples=100000", "training examples"),
    ("learning_rate=fast", "must be a number"),
    ("learning-rate=0", "must be a number > 0"),
])
def test_bad_grids_are_one_line_errors(small_data, tmp_path, capsys, grid, message):
    out = tmp_path / "sweep"
    assert main(["sweep", "--data", str(small_data), "--grid", grid, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (out / "sweep.json").exists()
