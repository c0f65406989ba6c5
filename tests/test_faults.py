"""File-system faults and resource limits: a full disk leaves the earlier file intact, two
writers of one path end with one whole file, an interrupted benchmark leaves its cache usable,
a corrupt cache entry is made again with a warning, and requests larger than the machine are
refused before any work."""

import errno
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import interrupt_after

from neuroanimator import NeuroAnimatorError, _io
from neuroanimator._checks import InvalidValue
from neuroanimator.cli import main
from neuroanimator.data import Dataset, generate
from neuroanimator.emulator import load_checkpoint, save_checkpoint
from neuroanimator.physics import load_model
from neuroanimator.render._video import write_mp4
from neuroanimator.train import TrainConfig, train


def _disk_full(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith("neuroanimator: error:"), err
    assert sum(line.startswith("neuroanimator: error:") for line in err) == 1 and "Traceback" not in "\n".join(err)
    return err[-1]


def test_a_full_disk_leaves_the_earlier_dataset_checkpoint_and_video_intact(trained, tmp_path, monkeypatch, capsys):
    emulator, meta, checkpoint = trained
    data = tmp_path / "d.npz"
    assert main(["generate", "--model", "pendulum-passive", "--examples", "20", "--out", str(data)]) == 0
    before = {p: p.read_bytes() for p in (data,)}
    ckpt = tmp_path / "e.npz"
    ckpt.write_bytes(checkpoint.read_bytes())
    video = tmp_path / "v.mp4"
    write_mp4(video, [np.zeros((16, 16, 3), np.uint8)] * 3, fps=10)
    before.update({ckpt: ckpt.read_bytes(), video: video.read_bytes()})

    monkeypatch.setattr(_io.os, "fsync", _disk_full)  # the disk fills up as the new file is written
    assert main(["generate", "--model", "pendulum-passive", "--examples", "20", "--seed", "1", "--out", str(data),
                 "--overwrite"]) == 2
    assert "No space left on device" in _one_error_line(capsys)
    with pytest.raises(NeuroAnimatorError, match="No space left on device"):
        save_checkpoint(ckpt, emulator, {"model": meta["model"], "model_hash": meta["model_hash"]})
    monkeypatch.undo()

    import imageio.v2 as imageio

    real_writer = imageio.get_writer

    class FullDiskWriter:
        def __init__(self, *args, **kwargs):
            self.inner = real_writer(*args, **kwargs)

        def append_data(self, image):
            self.inner.append_data(image)
            raise OSError(errno.ENOSPC, "No space left on device")

        def close(self):
            self.inner.close()

    monkeypatch.setattr(imageio, "get_writer", FullDiskWriter)
    with pytest.raises(NeuroAnimatorError, match="No space left on device"):
        write_mp4(video, [np.ones((16, 16, 3), np.uint8)] * 3, fps=10)
    for path, content in before.items():
        assert path.read_bytes() == content, path
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]
    Dataset.load(data), load_checkpoint(ckpt)


def test_two_writers_of_one_output_end_with_one_whole_file(tmp_path):
    out = tmp_path / "d.npz"
    writers = [subprocess.Popen([sys.executable, "-m", "neuroanimator", "generate", "--model", "pendulum-passive",
                                 "--examples", "400", "--seed", str(seed), "--out", str(out), "--overwrite"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for seed in (1, 2)]
    results = [w.communicate(timeout=300) for w in writers]
    assert all(w.returncode == 0 for w in writers), results
    ds = Dataset.load(out)  # intact: its checksum matches
    assert ds.metadata["seed"] in (1, 2)
    alone = generate(load_model("pendulum-passive"), 50, 400, seed=ds.metadata["seed"], progress=False)
    np.testing.assert_array_equal(ds.arrays["states"], alone.arrays["states"])  # one writer's file, not a mix
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def test_an_interrupted_bench_leaves_its_cache_usable_and_a_corrupt_entry_is_made_again(tmp_path, capsys):
    out, cache = tmp_path / "b", tmp_path / "cache"
    args = ["bench", "fig12", "--models", "pendulum-passive", "--n", "50", "--examples", "300", "--hidden", "8",
            "--max-epochs", "3", "--trials", "2", "--seconds", "2", "--no-multistep", "--no-report",
            "--out", str(out), "--cache", str(cache)]
    with interrupt_after(2.0):
        code = main(args)
    assert code in (0, 130)
    assert not [p for p in cache.rglob("*") if ".tmp-" in p.name]
    for entry in cache.glob("*.npz"):  # what the interrupted run left is whole
        assert _io.load(entry, "dataset" if "-data-" in entry.name else "checkpoint")
    capsys.readouterr()
    assert main(args) == 0
    first = json.loads((out / "fig12.json").read_text())
    entries = sorted(p for p in cache.glob("*.npz") if "-data-" not in p.name)
    assert entries
    entries[0].write_bytes(entries[0].read_bytes()[:100])  # a truncated cache entry
    capsys.readouterr()
    assert main(args) == 0
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if line.startswith("neuroanimator: warning:")]
    assert len(warnings) == 1 and "training it again" in warnings[0] and str(entries[0]) in warnings[0], err
    load_checkpoint(entries[0])
    again = json.loads((out / "fig12.json").read_text())
    errors = [r["models"]["pendulum-passive"]["50"]["mean_abs_error"] for r in (first, again)]
    assert errors[1] == pytest.approx(errors[0], rel=1e-4)  # retrained from the cached data, same seed
    assert again["command"] == "neuroanimator " + " ".join(args)


@pytest.mark.parametrize("args, message", [
    (["generate", "--examples", "2000000000", "--out", "{out}/d.npz"], "would need about"),
    (["generate", "--examples", "20", "--windows", "3", "--window-runs", "2000000000", "--out", "{out}/d.npz"],
     "would need about"),
    (["train", "--data", "{data}", "--out", "{out}/e.npz", "--hidden", "2000000000"], "would need about"),
    (["emulate", "--checkpoint", "{ckpt}", "--seconds", "1e9", "--out", "{out}/em"], "would need about"),
    (["bench", "table2", "--batch", "2000000000", "--out", "{out}/b", "--no-report"], "would need about"),
])
def test_requests_larger_than_the_machine_are_refused_before_any_work(args, message, dataset_file, trained, tmp_path,
                                                                      capsys):
    args = [a.format(out=tmp_path, data=dataset_file, ckpt=trained[2]) for a in args]
    assert main(args) == 2
    line = _one_error_line(capsys)
    assert message in line and "GiB of memory; this machine has" in line
    assert not list(tmp_path.iterdir())  # nothing written, no progress started


def test_the_python_api_refuses_what_the_command_line_refuses(small_dataset):
    with pytest.raises(InvalidValue, match="hidden must be an integer >= 1, got 0"):
        TrainConfig(hidden=0)
    with pytest.raises(ValueError, match="max_seconds must be a number > 0, got nan"):
        TrainConfig(max_seconds=float("nan"))
    with pytest.raises(NeuroAnimatorError, match="n must be an integer >= 1, got 0"):
        generate(load_model("pendulum-passive"), 0, 100)
    with pytest.raises(NeuroAnimatorError, match="would need about"):
        train(small_dataset, None, TrainConfig(hidden=2_000_000_000))


def test_stale_temporaries_of_dead_writers_go_and_those_in_flight_stay(tmp_path):
    target = tmp_path / "e.npz"
    running = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    finished = subprocess.Popen([sys.executable, "-c", "pass"])
    finished.wait()
    try:
        in_flight = tmp_path / f"e.npz.tmp-{running.pid}-abc"
        dead = tmp_path / f"e.npz.tmp-{finished.pid}-def"
        unnamed = tmp_path / "e.npz.tmp-ghi"  # a writer that left no process id
        for p in (in_flight, dead, unnamed):
            p.write_bytes(b"partial")
        assert sorted(_io.remove_stale_temporaries(target)) == sorted([dead, unnamed])
        assert in_flight.exists()
        with _io.atomic_path(target) as tmp:  # this process's own writes carry its id
            assert tmp.name.startswith(f"e.npz.tmp-{os.getpid()}-")
            tmp.write_bytes(b"whole")
        assert target.read_bytes() == b"whole"
    finally:
        running.kill()
        running.wait()
    assert _io.remove_stale_temporaries(target) == [in_flight]
