"""The documents a user reads: the README's quickstart runs, the README stays short, the docs
name no working notes, and the benchmark report never mixes runs in one table."""

import importlib
import json
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
# What belongs in git history or in working notes, not in the documents (`[/]`, so that this
# line does not match the pattern itself).
WORKING_NOTES = re.compile(r"[Ss]ession [0-9]|issue [0-9]|/tmp[/]|\.\./shared")


def quickstart() -> str:
    """The fenced python block under the README's quickstart heading."""
    text = README.read_text()
    heading = re.search(r"^## .*[Qq]uickstart.*$", text, re.MULTILINE)
    assert heading, "README.md has no quickstart heading"
    block = re.search(r"^```python\n(.*?)^```", text[heading.end():], re.MULTILINE | re.DOTALL)
    assert block, "no ```python block under the quickstart heading"
    return block.group(1)


@pytest.mark.slow
def test_readme_quickstart_runs(tmp_path, monkeypatch, capsys):
    code = quickstart()
    assert len(code.splitlines()) <= 15
    monkeypatch.chdir(tmp_path)  # whatever it writes stays out of the working tree
    namespace = {"__name__": "__quickstart__"}
    exec(compile(code, "README.md quickstart", "exec"), namespace)  # noqa: S102 (the README's own code)
    assert "mean |emulated - physical|" in capsys.readouterr().out
    assert np.all(np.isfinite(namespace["run"].error))


def test_readme_is_short():
    assert README.stat().st_size < 8500


def test_readme_names_resolve():
    """Every `neuroanimator.module[.name]` the README names exists."""
    for dotted in sorted(set(re.findall(r"`(neuroanimator(?:\.\w+)+)`", README.read_text()))):
        parts = dotted.split(".")
        for split in range(len(parts), 0, -1):
            try:
                obj = importlib.import_module(".".join(parts[:split]))
            except ImportError:
                continue
            for name in parts[split:]:
                obj = getattr(obj, name, None)
                assert obj is not None, f"README.md names {dotted}, which does not exist"
            break
        else:
            pytest.fail(f"README.md names {dotted}, which does not import")


def test_documents_name_no_working_notes():
    documents = [ROOT / "README.md", ROOT / "BENCHMARKS.md", *sorted((ROOT / "docs").glob("*.md"))]
    found = [f"{path.relative_to(ROOT)}:{i}: {line.strip()}"
             for path in documents if path.exists()
             for i, line in enumerate(path.read_text().splitlines(), 1) if WORKING_NOTES.search(line)]
    assert not found, "\n".join(found)


MACHINE = {"cores": 2, "cpu": "test cpu", "platform": "test", "python": "3.11", "jax_device": "cpu",
           "libraries": {"jax": "0"}, "date": "2000-01-02 00:00 UTC"}


def _timing(model, n, command, **extra):
    return {"command": command, "model": model, "n": n, "physical_seconds": 0.03, "emulator_seconds": 0.0001,
            "speedup": 300.0, "compile_seconds": 0.1, "repeats": 3, "physical_steps": 20000, "trajectories": 1,
            **extra}


def test_report_puts_each_run_in_its_own_table(tmp_path):
    """Rows that an earlier run left (`bench table2`) and this run's (`--models dolphin`) go
    into separate tables, each headed by its command; the report appends no notes."""
    from neuroanimator.bench._report import write_report

    earlier, latest = "neuroanimator bench table2", "neuroanimator bench table2 --models dolphin"
    result = {
        "command": latest, "machine": MACHINE, "physical_steps": 20000, "dt": 0.01, "repeats": 3,
        "matmul_gflops": 200.0,
        "rows": [_timing("pendulum-passive", 50, earlier), _timing("dolphin", 50, latest),
                 _timing("dolphin", 50, latest, variant="regularisation")],
        "batched": [_timing("pendulum-passive", 50, earlier, trajectories=1024, gflops=10.0, single_speedup=300.0,
                            matmul_gflops=150.0)],
    }
    (tmp_path / "table2.json").write_text(json.dumps(result))
    (tmp_path / "NOTES.md").write_text("hand-written notes\n")
    report = write_report(tmp_path, tmp_path / "BENCHMARKS.md").read_text()
    assert "hand-written notes" not in report

    # Each table belongs to the last "Command:" line above it.
    tables: dict[str, list[str]] = {}
    command = None
    for line in report.splitlines():
        if line.startswith("Command: `"):
            command = line.split("`")[1]
        elif line.startswith("| ") and not line.startswith("| model"):
            tables.setdefault(command, []).append(line)
    assert set(tables) == {earlier, latest}
    assert all("dolphin" not in row for row in tables[earlier]) and len(tables[earlier]) == 2  # one-trajectory, batched
    assert "| 150 |" in tables[earlier][1] and "| 200 |" not in tables[earlier][1]  # its own run's matrix multiply
    assert all(row.startswith("| dolphin |") for row in tables[latest]) and len(tables[latest]) == 2
    assert report.index(f"Command: `{earlier}`") < report.index(f"Command: `{latest}`")
    assert not WORKING_NOTES.search(report)
