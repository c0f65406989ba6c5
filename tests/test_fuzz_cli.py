"""The command line fuzzed: argument lists drawn from each option's type and its edges, over
every command. Each run must end in exit 0, in one `neuroanimator: error: ...` line with a
non-zero exit, or (when it runs longer than its slot) interrupted as by Ctrl-C; and never
with a traceback, a half-written output, or an existing output changed without --overwrite.

Runs are in this process (`cli.main`), each in a fresh folder, bounded by a timer that
interrupts it as a user's Ctrl-C would. `FUZZ_EXAMPLES` argument lists per command (the
environment variable `NEUROANIMATOR_FUZZ_EXAMPLES`, 12 by default; `make fuzz` runs more),
from a fixed seed.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from helpers import interrupt_after
from hypothesis import HealthCheck, given, settings
from hypothesis import seed as fixed_seed
from hypothesis import strategies as st

from neuroanimator.cli import main
from neuroanimator.data import generate
from neuroanimator.physics import load_model
from neuroanimator.train import TrainConfig, train

FUZZ_EXAMPLES = int(os.environ.get("NEUROANIMATOR_FUZZ_EXAMPLES", "12"))
SLOT_SECONDS = float(os.environ.get("NEUROANIMATOR_FUZZ_SLOT", "3"))
TRIED: dict[str, int] = {}

NUMBERS = ["-5", "-1", "0", "1", "2", "3", "0.5", "-0.0", "1e12", str(10**30), "nan", "inf", "-inf", "", "abc",
           "1,2", " "]
GOALS = ["0.3,0,0", "0.3,0", "0.3,0,0,0", "nan,0,0", "inf,0,0", "1e9,0,0", "a,b,c", "", ",,", "-0.3,0.1,0"]
INPUTS = ["valid", "missing", "folder", "under-a-file", "empty", "text", "truncated", "foreign-npz", "lander",
          "n25", "dataset-for-checkpoint"]
OUTPUTS = ["new", "nested-new", "existing", "folder", "under-a-file", "unwritable"]


@pytest.fixture(scope="module")
def files(tmp_path_factory, trained, dataset_file):
    """The inputs a user might pass: ours, of another model or super timestep, and not ours."""
    root = tmp_path_factory.mktemp("fuzz-inputs")
    (root / "folder").mkdir()
    (root / "a-file").write_text("a file, not a folder")
    (root / "empty.npz").write_bytes(b"")
    (root / "text.npz").write_text("not an array file\n")
    data = dataset_file.read_bytes()
    (root / "truncated.npz").write_bytes(data[: len(data) // 2])
    np.savez(root / "foreign.npz", x=np.arange(3))
    lander = load_model("lander")
    small = generate(lander, 50, 200, seed=0, progress=False)
    train(small, root / "lander.npz", TrainConfig(hidden=4, max_epochs=1), progress=False)
    generate(load_model("pendulum-active"), 25, 100, seed=0, progress=False).save(root / "n25.npz")
    controls = root / "controls.csv"
    np.savetxt(controls, np.zeros((4, 3)), delimiter=",")
    return {"root": root, "dataset": dataset_file, "checkpoint": trained[2], "controls": controls}


def _input(files: dict, kind: str, valid: Path) -> str:
    root = files["root"]
    return str({
        "valid": valid, "missing": root / "missing.npz", "folder": root / "folder",
        "under-a-file": root / "a-file" / "x.npz", "empty": root / "empty.npz", "text": root / "text.npz",
        "truncated": root / "truncated.npz", "foreign-npz": root / "foreign.npz", "lander": root / "lander.npz",
        "n25": root / "n25.npz",
        "dataset-for-checkpoint": files["dataset"] if valid == files["checkpoint"] else files["checkpoint"],
    }[kind])


def _output(work: Path, kind: str, name: str, existing: dict[Path, bytes]) -> str:
    if kind == "new":
        return str(work / name)
    if kind == "nested-new":
        return str(work / "a" / "b" / name)
    if kind == "existing":
        path = work / name
        if path.suffix:  # a file output: an earlier file of ours stands there
            path.write_bytes(b"an earlier output")
            existing[path] = path.read_bytes()
        else:  # a folder output: an earlier result in it
            path.mkdir(exist_ok=True)
            (path / "summary.json").write_text("{}")
            existing[path / "summary.json"] = b"{}"
        return str(path)
    if kind == "folder":
        (work / "a-folder").mkdir(exist_ok=True)
        return str(work / "a-folder")
    if kind == "under-a-file":
        (work / "a-file").write_text("x")
        existing[work / "a-file"] = b"x"
        return str(work / "a-file" / name)
    return f"/proc/neuroanimator-cannot-write-here/{name}"


# Per command: the cheap valid argument list that fuzzing starts from, and each option's kind.
def _commands(files):
    ckpt, data = files["checkpoint"], files["dataset"]
    return {
        "models": ([], {}),
        "generate": (["--model", "pendulum-active", "--n", "50", "--examples", "20", "--run-seconds", "2",
                      "--out", "OUT:d.npz"],
                     {"--model": ["pendulum-active", "lander", "nonesuch", "FILE"], "--n": NUMBERS,
                      "--examples": NUMBERS, "--run-seconds": NUMBERS, "--seed": NUMBERS, "--windows": NUMBERS,
                      "--window-runs": NUMBERS, "--window-seconds": NUMBERS, "--out": OUTPUTS}),
        "train": (["--data", str(data), "--out", "OUT:e.npz", "--hidden", "4", "--max-epochs", "1"],
                  {"--data": INPUTS, "--out": OUTPUTS, "--model": ["pendulum-active", "lander", "nonesuch"],
                   "--n": NUMBERS, "--hidden": NUMBERS, "--depth": NUMBERS, "--activation": ["silu", "x"],
                   "--method": ["adam", "sgd-momentum", "lbfgs", "x"], "--lr": NUMBERS, "--momentum": NUMBERS,
                   "--batch-size": NUMBERS, "--max-epochs": NUMBERS, "--patience": NUMBERS,
                   "--max-seconds": NUMBERS, "--input-noise": NUMBERS, "--train-seed": NUMBERS,
                   "--rollout": NUMBERS, "--init": INPUTS, "--rollout-epochs": NUMBERS,
                   "--rollout-lr": NUMBERS, "--rollout-batch-size": NUMBERS, "--rollout-noise": NUMBERS,
                   "--rollout-scale": ["group", "variable", "x"], "--selection": ["group", "x"]}),
        "emulate": (["--checkpoint", str(ckpt), "--seconds", "2", "--no-video", "--out", "OUT:em"],
                    {"--checkpoint": INPUTS, "--model": ["pendulum-active", "lander", "nonesuch"], "--n": NUMBERS,
                     "--seconds": NUMBERS, "--fps": NUMBERS, "--seed": NUMBERS,
                     "--initial-state": GOALS + ["0,0,0,0,0,0"], "--controls": ["CONTROLS"] + INPUTS,
                     "--forces": INPUTS, "--out": OUTPUTS}),
        "control": (["pendulum-reach", "--checkpoint", str(ckpt), "--iterations", "2", "--no-video",
                     "--no-compilation-cache", "--cache", "OUT:cache", "--out", "OUT:ctl"],
                    {"TASK": ["pendulum-reach", "truck-park", "nonesuch", ""], "--goal": GOALS,
                     "--method": ["momentum", "adam", "x"], "--lr": NUMBERS, "--momentum": NUMBERS,
                     "--iterations": NUMBERS, "--replan-every": NUMBERS, "--replan-iterations": NUMBERS,
                     "--correct": NUMBERS, "--correct-iterations": NUMBERS, "--checkpoint": INPUTS, "--member": INPUTS,
                     "--refine": NUMBERS, "--refine-goals": NUMBERS,
                     "--refine-epochs": NUMBERS, "--data": INPUTS, "--seed": NUMBERS, "--fps": NUMBERS,
                     "--out": OUTPUTS}),
        "demo": (["--examples", "100", "--max-epochs", "1", "--hidden", "4", "--seconds", "1", "--out", "OUT:demo"],
                 {"--n": NUMBERS, "--examples": NUMBERS, "--seconds": NUMBERS, "--fps": NUMBERS,
                  "--seed": NUMBERS, "--hidden": NUMBERS, "--max-epochs": NUMBERS, "--out": OUTPUTS}),
        "bench": (["table2", "--models", "pendulum-active", "--n", "50", "--examples", "100", "--hidden", "4",
                   "--max-epochs", "1", "--steps", "200", "--repeats", "1", "--batch", "2", "--batch-steps", "100",
                   "--no-report", "--out", "OUT:bench"],
                  {"BENCHMARK": ["table2", "fig12", "train", "dolphin", "control", "nonesuch"],
                   "--models": ["pendulum-active", "nonesuch", "", ","], "--n": NUMBERS, "--seed": NUMBERS,
                   "--examples": NUMBERS, "--hidden": NUMBERS, "--max-epochs": NUMBERS,
                   "--input-noise": NUMBERS, "--steps": NUMBERS, "--repeats": NUMBERS, "--batch": NUMBERS,
                   "--batch-steps": NUMBERS, "--out": OUTPUTS, "--cache": OUTPUTS}),
    }


def _arguments(files, command, base, options, draws, overwrite, work, existing):
    """The argument list: the base with each drawn option set to its drawn value."""
    args = list(base)
    for option, value in draws:
        kinds = options[option]
        if value == "FILE":
            value = _input(files, "text", files["dataset"])
        elif value == "CONTROLS":
            value = str(files["controls"])
        elif kinds is INPUTS:
            value = _input(files, value, files["checkpoint"] if option in ("--checkpoint", "--init") else files["dataset"])
        elif kinds is OUTPUTS:
            name = {"--out": "out", "--cache": "cache"}[option]
            current = next((a for i, a in enumerate(args) if i and args[i - 1] == option), f"OUT:{name}")
            value = _output(work, value, current.removeprefix("OUT:"), existing)
        if option in ("TASK", "BENCHMARK"):
            args[0] = value
        elif option in args:
            args[args.index(option) + 1] = value
        else:
            args += [option, value]
    args = [str(work / a.removeprefix("OUT:")) if a.startswith("OUT:") else a for a in args]
    return [command, *args, *(["--overwrite"] if overwrite and command not in ("models", "train", "bench") else [])]


def _check_outputs(work: Path, existing: dict[Path, bytes], argv: list[str]) -> None:
    for path in work.rglob("*"):
        assert ".tmp-" not in path.name, f"{argv}: a temporary file was left: {path}"
        if path.is_file() and path.suffix == ".npz" and path not in existing:
            assert zipfile.is_zipfile(path), f"{argv}: {path} is half-written"
            with np.load(path, allow_pickle=False) as z:
                for k in z.files:
                    z[k]
    if "--overwrite" not in argv and "--resume" not in argv:
        for path, before in existing.items():
            assert path.read_bytes() == before, f"{argv}: {path} was changed without --overwrite"


def _fuzz(files, command, data):
    base, options = _commands(files)[command]
    draws = data.draw(st.lists(st.sampled_from(sorted(options)).flatmap(
        lambda o: st.tuples(st.just(o), st.sampled_from(options[o]))), max_size=3, unique_by=lambda d: d[0])
        if options else st.just([]))
    overwrite = data.draw(st.booleans())
    work = Path(tempfile.mkdtemp(prefix="fuzz-"))
    existing: dict[Path, bytes] = {}
    argv = _arguments(files, command, base, options, draws, overwrite, work, existing)
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), interrupt_after(SLOT_SECONDS):
            code = main(argv)
        TRIED[command] = TRIED.get(command, 0) + 1
        text = err.getvalue()
        assert "Traceback" not in text and "internal error" not in text, f"{argv}:\n{text}"
        assert code in (0, 2, 130), f"{argv}: exit {code}\n{text}"
        if code == 2:
            errors = [line for line in text.splitlines() if line.startswith("neuroanimator: error:")]
            assert len(errors) == 1 and text.rstrip().splitlines()[-1] == errors[0], f"{argv}:\n{text}"
        _check_outputs(work, existing, argv)
    finally:
        shutil.rmtree(work, ignore_errors=True)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["models", "generate", "train", "emulate", "control", "demo", "bench"])
def test_fuzzed_command_lines_end_cleanly(files, command):
    @fixed_seed(20261216)
    @settings(max_examples=FUZZ_EXAMPLES if command != "models" else 2, deadline=None, database=None,
              suppress_health_check=list(HealthCheck), derandomize=False)
    @given(st.data())
    def fuzz(data):
        _fuzz(files, command, data)

    fuzz()
    print(f"fuzzed {TRIED.get(command, 0)} argument lists of `neuroanimator {command}`")
