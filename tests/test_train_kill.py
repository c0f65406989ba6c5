"""Kill-proof training: a run SIGKILLed at random moments and resumed each time loses nothing.

A training run on the command line is killed with SIGKILL (no handler, no clean-up) at several
seeded-random moments and restarted with `--resume` each time (without it when the kill came
before the first checkpoint). What must hold:

* no corrupt file: every version of the checkpoint seen while the run goes, and the one left
  after each kill, loads and passes its checksum;
* no lost completed epoch: the process prints its progress bar (tqdm, told through the
  environment to print on every epoch) after each completed epoch and before writing that
  epoch's checkpoint, so after a kill the checkpoint must hold at least every epoch the bar had
  shown, less the one whose write the kill may have interrupted, and never fewer epochs than a
  version of the file already seen before the kill (the epoch count in the file never goes
  back); a resumed process must start at the checkpoint's epoch;
* no stray files: once the run has finished, the checkpoint's directory holds the checkpoint
  and nothing else (a write killed between creating its temporary file and renaming it must
  not leave that file behind for good);
* the same result: the method is deterministic (seeded weights and mini-batch order, an epoch
  budget, no wall-clock budget), so the final checkpoint's arrays (emulator, current and best
  weights, optimiser state) and its loss history equal, exactly, those of an unkilled run.
"""

from __future__ import annotations

import itertools
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import equinox as eqx
import jax
import numpy as np
import pytest

from neuroanimator import _io
from neuroanimator.data import generate
from neuroanimator.emulator import load_checkpoint
from neuroanimator.physics import load_model

pytestmark = pytest.mark.slow

MAX_EPOCHS = 150
TRAIN_OPTIONS = ("--method", "sgd-momentum", "--hidden", "8", "--max-epochs", MAX_EPOCHS,
                 "--patience", 100000, "--train-seed", 3)
KILLS = 4
# The progress bar printed on every update, so that the log shows each epoch as it completes.
ENV = {**os.environ, "TQDM_MININTERVAL": "0", "TQDM_MINITERS": "1"}
_SHOWN = re.compile(rf"(\d+)/{MAX_EPOCHS} \[")


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    path = tmp_path_factory.mktemp("kill-data") / "data.npz"
    generate(load_model("pendulum-passive"), 50, 2000, seed=0, progress=False).save(path)
    return path


@pytest.fixture(scope="module")
def reference(data, tmp_path_factory):
    """The unkilled run: its checkpoint path and its log."""
    folder = tmp_path_factory.mktemp("kill-reference")
    ckpt, log = folder / "ckpt.npz", folder / "train.log"
    with log.open("wb") as err:
        result = subprocess.run(_command(data, ckpt), check=False, stdout=subprocess.DEVNULL, stderr=err, env=ENV,
                                timeout=300)
    assert result.returncode == 0, log.read_text()
    shown = {int(m) for m in _SHOWN.findall(log.read_text(errors="replace"))}
    assert shown == set(range(MAX_EPOCHS + 1)), "the progress bar did not show every epoch; cannot read progress"
    return ckpt, log


def _command(data, ckpt, *, resume=False):
    return [sys.executable, "-m", "neuroanimator", "train", "--data", str(data), "--out", str(ckpt),
            *map(str, TRAIN_OPTIONS), *(["--resume"] if resume else [])]


def _shown(log: Path) -> list[int]:
    """The epoch counts the progress bar printed, first and last ([] if none yet)."""
    counts = [int(m) for m in _SHOWN.findall(log.read_text(errors="replace"))]
    return [counts[0], counts[-1]] if counts else []


def _epoch_in(ckpt: Path) -> int | None:
    """The epoch count recorded in the checkpoint (None if there is none); raises if it is corrupt."""
    if not ckpt.exists():
        return None
    _, meta = _io.load(ckpt, "checkpoint")
    return meta["progress"]["epoch"]


def _strays(folder: Path, ckpt: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p != ckpt)


def _differences(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, float]:
    """Arrays that differ, with the largest absolute difference."""
    assert a.keys() == b.keys()
    return {k: float(np.max(np.abs(a[k].astype(np.float64) - b[k].astype(np.float64))))
            for k in sorted(a) if not np.array_equal(a[k], b[k])}


def test_killed_and_resumed_run_loses_nothing_and_ends_as_an_unkilled_one(data, reference, tmp_path):
    rng = random.Random(20250)
    folder = tmp_path / "run"
    folder.mkdir()
    ckpt = folder / "ckpt.npz"
    # Kill moments: one at a random time from the start (often before the first checkpoint, while
    # the process imports and compiles), or once the bar shows `bounds[0]` epochs where a fast
    # machine gets there first (it may finish all of them within that time), the others after a
    # random epoch in each of equal parts of the run, plus a random fraction of an epoch (so that
    # kills land in epochs and in writes).
    bounds = np.linspace(3, MAX_EPOCHS * 0.85, KILLS).astype(int)
    targets = [None, *(rng.randrange(lo, hi) for lo, hi in itertools.pairwise(bounds))]
    seen = 0  # the most epochs seen in any version of the checkpoint so far
    kills = []
    for i, target in enumerate(targets):
        resume = ckpt.exists()
        start_epoch = _epoch_in(ckpt) or 0
        log = tmp_path / f"train-{i}.log"
        with log.open("wb") as err:
            process = subprocess.Popen(_command(data, ckpt, resume=resume), stdout=subprocess.DEVNULL,
                                       stderr=err, env=ENV)
        started = polled = time.monotonic()
        kill_at = started + rng.uniform(0.5, 4.0) if target is None else None
        try:
            while process.poll() is None:
                assert time.monotonic() - started < 120, "the training run hangs"
                if time.monotonic() - polled >= 0.05:
                    polled = time.monotonic()
                    epoch = _epoch_in(ckpt)
                    if epoch is not None:
                        assert epoch >= seen, f"the checkpoint went back from {seen} to {epoch} epochs"
                        seen = epoch
                shown = _shown(log)
                if target is None:
                    if shown and shown[1] >= bounds[0]:
                        kill_at = min(kill_at, time.monotonic())
                elif kill_at is None and shown and shown[1] >= target:
                    kill_at = time.monotonic() + rng.uniform(0.0, 0.04)
                if kill_at is not None and time.monotonic() >= kill_at:
                    os.kill(process.pid, signal.SIGKILL)
                    break
                time.sleep(0.005)
        finally:
            if process.poll() is None:
                process.kill()
            process.wait()
        assert process.returncode == -signal.SIGKILL, (
            f"run {i} ended before its kill (code {process.returncode}): {log.read_text()[-2000:]}")
        shown = _shown(log)
        if shown and resume:
            assert shown[0] == start_epoch, f"run {i} resumed at epoch {shown[0]}, its checkpoint holds {start_epoch}"
        completed = shown[1] if shown else start_epoch
        if ckpt.exists():
            _, meta, _ = load_checkpoint(ckpt)  # loads: not corrupt
            after = meta["progress"]["epoch"]
            assert len(meta["progress"]["history"]) == after and not meta["progress"]["finished"]
        else:
            after = 0
        kills.append({"run": i, "shown": completed, "checkpoint": after, "seen_before": seen,
                      "strays": _strays(folder, ckpt)})
        assert after >= seen, f"kill {i}: the checkpoint holds {after} epochs, {seen} were seen in it before"
        assert after >= completed - 1, (
            f"kill {i}: {completed} epochs were completed but the checkpoint holds {after} "
            f"(lost {completed - 1 - after}); kills so far: {kills}")
        seen = after

    # The last resume runs to the end.
    log = tmp_path / "train-final.log"
    with log.open("wb") as err:
        result = subprocess.run(_command(data, ckpt, resume=True), check=False, stdout=subprocess.DEVNULL, stderr=err, env=ENV,
                                timeout=300)
    assert result.returncode == 0, log.read_text()[-2000:]
    assert _shown(log) == [seen, MAX_EPOCHS]

    emulator, meta, arrays = load_checkpoint(ckpt)
    ref_emulator, ref_meta, ref_arrays = load_checkpoint(reference[0])
    progress, ref_progress = meta["progress"], ref_meta["progress"]
    assert progress["finished"] and progress["epoch"] == MAX_EPOCHS and len(progress["history"]) == MAX_EPOCHS
    assert progress["history"] == ref_progress["history"], "the loss history differs from the unkilled run's"
    assert (progress["best_epoch"], progress["best_validation"]) == (ref_progress["best_epoch"],
                                                                     ref_progress["best_validation"])
    leaves = jax.tree_util.tree_leaves(eqx.filter(emulator, eqx.is_array))
    ref_leaves = jax.tree_util.tree_leaves(eqx.filter(ref_emulator, eqx.is_array))
    assert len(leaves) == len(ref_leaves)
    assert all(np.array_equal(a, b) for a, b in zip(leaves, ref_leaves)), "the emulator differs from the unkilled run's"
    assert not _differences(arrays, ref_arrays), f"arrays differ from the unkilled run's: {_differences(arrays, ref_arrays)}"

    assert not _strays(folder, ckpt), f"files left beside the checkpoint: {_strays(folder, ckpt)}; kills: {kills}"


_KILL_AT_SECOND_RENAME = """
import os, signal, sys
from neuroanimator.cli import main

rename, renames = os.replace, []

def replace(src, dst):
    if str(dst).endswith(sys.argv[1]):
        renames.append(dst)
        if len(renames) == 2:
            os.kill(os.getpid(), signal.SIGKILL)
    return rename(src, dst)

os.replace = replace
sys.exit(main(sys.argv[2:]))
"""


def test_a_checkpoint_write_killed_before_its_rename_leaves_no_file_behind(data, tmp_path):
    """The worst moment for a kill: the new checkpoint is written in full to its temporary file
    but not yet renamed over the old one. The old checkpoint must still load, the resumed run
    must finish, and nothing but the checkpoint may be left in its directory."""
    folder = tmp_path / "run"
    folder.mkdir()
    ckpt = folder / "ckpt.npz"
    args = ["train", "--data", str(data), "--out", str(ckpt), "--method", "sgd-momentum", "--hidden", "8",
            "--max-epochs", "20", "--train-seed", "3"]
    killed = subprocess.run([sys.executable, "-c", _KILL_AT_SECOND_RENAME, ckpt.name, *args],
                            check=False, capture_output=True, text=True, timeout=300)
    assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
    _, meta, _ = load_checkpoint(ckpt)
    assert not meta["progress"]["finished"]
    resumed = subprocess.run([sys.executable, "-m", "neuroanimator", *args, "--resume"], check=False,
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    _, meta, _ = load_checkpoint(ckpt)
    assert meta["progress"]["finished"] and meta["progress"]["epoch"] == 20
    assert sorted(p.name for p in folder.iterdir()) == ["ckpt.npz"]
