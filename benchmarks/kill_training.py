"""Kill-proof training on a benchmark-sized emulator: SIGKILL a training run many times, resume it
each time, and compare the result with an unkilled run of the same seed.

    python benchmarks/kill_training.py --kills 20

Generates a dataset with `neuroanimator generate`, trains an unkilled reference with
`neuroanimator train`, then trains the same settings again, killing the process with SIGKILL
(no handler, no clean-up) at seeded-random moments and restarting it with `--resume` (without it
when a kill came before the first checkpoint). The first kill comes at a random time from the
process start (often before any checkpoint); each later one after a random epoch in its own
equal part of the run plus a random fraction of an epoch, so kills land inside epochs and inside
checkpoint writes. Between kills the checkpoint is loaded (checksum included) as often as it
changes.

Counted: corrupt files (a version of the checkpoint that does not load); lost epochs (epochs
the progress bar had shown as completed that the checkpoint left by the kill does not hold,
less the one whose write the kill may have cut short, or fewer epochs than a version of the
file seen before the kill); temporary files left beside the checkpoint; and whether the final
checkpoint's arrays and loss history equal the unkilled run's (the largest absolute difference
otherwise). The result goes atomically to `--out` (JSON) and a short table is printed.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from neuroanimator import _io
from neuroanimator.bench._machine import machine_info
from neuroanimator.emulator import load_checkpoint

# Children print their progress bar on every epoch, so their logs show each epoch as it completes.
CHILD_ENV = {**os.environ, "TQDM_MININTERVAL": "0", "TQDM_MINITERS": "1"}


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kills", type=int, default=20, help="how many times to kill the run (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the kill moments, the dataset and the weights")
    p.add_argument("--model", default="pendulum-active", help="model to emulate (default pendulum-active)")
    p.add_argument("--n", type=int, default=50, help="super timestep (default 50)")
    p.add_argument("--examples", type=int, default=50000, help="training examples (default 50000)")
    p.add_argument("--hidden", type=int, default=64, help="hidden units (default 64)")
    p.add_argument("--method", default="adam", choices=["adam", "sgd-momentum", "lbfgs"],
                   help="training method (default adam, cosine-decayed over the epoch budget)")
    p.add_argument("--max-epochs", type=int, default=300, help="epoch budget (default 300)")
    p.add_argument("--patience", type=int, default=30, help="early-stopping patience in epochs (default 30)")
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "kill_training.json",
                   help="result file (default benchmarks/kill_training.json)")
    p.add_argument("--work", type=Path, default=None,
                   help="folder for the dataset, checkpoints and logs (default: a temporary one, removed after)")
    p.add_argument("--timeout", type=float, default=1800, help="seconds any one process may run (default 1800)")
    args = p.parse_args(argv)
    if args.kills < 1:
        p.error("--kills must be at least 1")
    return args


def neuroanimator(*args) -> list[str]:
    return [sys.executable, "-m", "neuroanimator", *map(str, args)]


def shown_epochs(log: Path, total: int) -> list[int]:
    """Every epoch count the progress bar of a `train` run printed, in order."""
    return [int(m) for m in re.findall(rf"(\d+)/{total} \[", log.read_text(errors="replace"))]


def strays(ckpt: Path) -> list[str]:
    return sorted(p.name for p in ckpt.parent.iterdir() if p != ckpt)


class Watcher:
    """Loads each new version of the checkpoint; counts the ones that do not load."""

    def __init__(self, ckpt: Path):
        self.ckpt, self.seen, self.versions, self.corrupt, self.backwards = ckpt, 0, 0, [], []
        self._stamp = None

    def poll(self) -> int | None:
        try:
            st = self.ckpt.stat()
        except FileNotFoundError:
            return None
        stamp = (st.st_ino, st.st_mtime_ns, st.st_size)
        if stamp == self._stamp:
            return self.seen
        self._stamp = stamp
        try:
            _, meta = _io.load(self.ckpt, "checkpoint")
        except Exception as e:  # noqa: BLE001 - any failure to load is what is counted
            self.corrupt.append(f"{type(e).__name__}: {e}")
            return self.seen
        self.versions += 1
        epoch = meta["progress"]["epoch"]
        if epoch < self.seen:
            self.backwards.append((self.seen, epoch))
        self.seen = max(self.seen, epoch)
        return epoch


def run_segment(command, log: Path, watcher: Watcher, total: int, *, kill_after_s=None, kill_at_epoch=None,
                kill_delay_s=0.0, timeout=1800.0) -> dict:
    """Run one `train` process, killing it `kill_after_s` after its start, or `kill_delay_s` after its
    bar shows `kill_at_epoch` epochs; returns what happened."""
    with log.open("wb") as err:
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=err, env=CHILD_ENV)
    started = time.monotonic()
    kill_time = started + kill_after_s if kill_after_s is not None else None
    first_epoch_s = None
    initial = None
    try:
        while process.poll() is None:
            now = time.monotonic()
            if now - started > timeout:
                raise RuntimeError(f"{' '.join(command)} ran past {timeout} s")
            watcher.poll()
            shown = shown_epochs(log, total)
            if shown and initial is None:
                initial = shown[0]
            if first_epoch_s is None and shown and shown[-1] > shown[0]:
                first_epoch_s = now - started
            if kill_time is None and kill_at_epoch is not None and shown and shown[-1] >= kill_at_epoch:
                kill_time = now + kill_delay_s
            if kill_time is not None and now >= kill_time:
                os.kill(process.pid, signal.SIGKILL)
                break
            time.sleep(0.005 if kill_time is not None else 0.02)
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()
    shown = shown_epochs(log, total)
    return {"returncode": process.returncode, "killed": process.returncode == -signal.SIGKILL,
            "wall_s": time.monotonic() - started, "first_epoch_s": first_epoch_s,
            "started_at": shown[0] if shown else None, "completed": shown[-1] if shown else None}


def compare(ckpt: Path, reference: Path) -> dict:
    _, meta, arrays = load_checkpoint(ckpt)
    _, ref_meta, ref_arrays = load_checkpoint(reference)
    same_keys = arrays.keys() == ref_arrays.keys()
    diffs = {k: float(np.max(np.abs(arrays[k].astype(np.float64) - ref_arrays[k].astype(np.float64)), initial=0.0))
             for k in ref_arrays if k in arrays and arrays[k].shape == ref_arrays[k].shape}
    equal = same_keys and all(np.array_equal(arrays[k], ref_arrays[k]) for k in ref_arrays)
    emulator_keys = [k for k in ref_arrays if k.startswith("emulator/")]
    return {
        "arrays_equal": bool(equal),
        "emulator_equal": bool(same_keys and all(np.array_equal(arrays[k], ref_arrays[k]) for k in emulator_keys)),
        "max_abs_difference": max(diffs.values(), default=float("nan")),
        "arrays_differing": sorted(k for k in ref_arrays if not (k in arrays and np.array_equal(arrays[k], ref_arrays[k]))),
        "history_equal": meta["progress"]["history"] == ref_meta["progress"]["history"],
        "epochs": meta["progress"]["epoch"],
        "finished": meta["progress"]["finished"],
        "validation_loss": meta["validation_loss"],
        "reference_validation_loss": ref_meta["validation_loss"],
    }


def main(argv=None) -> int:
    args = parse_args(argv)
    rng = random.Random(args.seed)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="kill-training-"))
    try:
        return _run(args, rng, work)
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)


def _run(args, rng: random.Random, work: Path) -> int:
    work.mkdir(parents=True, exist_ok=True)
    data = work / "data.npz"
    total = args.max_epochs
    train_options = ["--method", args.method, "--hidden", args.hidden, "--max-epochs", total,
                     "--patience", args.patience, "--train-seed", args.seed]
    clock = time.monotonic()

    if not data.exists():
        print(f"generating {args.examples} examples of {args.model} N^{args.n} ...", flush=True)
        subprocess.run(neuroanimator("generate", "--model", args.model, "--n", args.n, "--examples", args.examples,
                                     "--seed", args.seed, "--out", data), check=True, stderr=subprocess.DEVNULL,
                       timeout=args.timeout)
    generate_s = time.monotonic() - clock

    reference_dir, killed_dir = work / "reference", work / "killed"
    for folder in (reference_dir, killed_dir):
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
    reference, ckpt = reference_dir / "ckpt.npz", killed_dir / "ckpt.npz"

    def command(out, resume=False):
        return neuroanimator("train", "--data", data, "--out", out, *train_options, *(["--resume"] if resume else []))

    print("training the unkilled reference ...", flush=True)
    ref = run_segment(command(reference), work / "reference.log", Watcher(reference), total, timeout=args.timeout)
    if ref["returncode"] != 0:
        raise SystemExit(f"the reference run failed; see {work / 'reference.log'}")
    _, ref_meta, _ = load_checkpoint(reference)
    ref_epochs = ref_meta["progress"]["epoch"]
    epoch_s = ref_meta["progress"]["elapsed"] / max(ref_epochs, 1)
    startup_s = ref["first_epoch_s"] or 5.0

    # The kill moments: the first at a random time from the start, then one after a random epoch in
    # each of equal parts of (most of) the reference's run, plus a random part of an epoch.
    bounds = np.linspace(1, max(2, int(ref_epochs * 0.9)), args.kills).astype(int)
    plan = [{"after_s": rng.uniform(0.3 * startup_s, startup_s + 3 * epoch_s)}]
    plan += [{"epoch": rng.randrange(lo, max(lo + 1, hi)), "delay_s": rng.uniform(0, epoch_s)}
             for lo, hi in itertools.pairwise(bounds)]

    watcher = Watcher(ckpt)
    rows = []
    killed_started = time.monotonic()
    bar = tqdm(total=len(plan) + 1, desc="kill and resume", unit="run")
    for i, kill in enumerate(plan):
        resume = ckpt.exists()
        checkpoint_before = watcher.poll() if resume else 0
        seg = run_segment(command(ckpt, resume), work / f"killed-{i:02d}.log", watcher, total,
                          kill_after_s=kill.get("after_s"), kill_at_epoch=kill.get("epoch"),
                          kill_delay_s=kill.get("delay_s", 0.0), timeout=args.timeout)
        after = None
        if ckpt.exists():
            try:
                _, meta, _ = load_checkpoint(ckpt)
                after = meta["progress"]["epoch"]
            except Exception as e:  # noqa: BLE001 - counted, then the run cannot go on
                watcher.corrupt.append(f"after kill {i}: {type(e).__name__}: {e}")
        seen_in_file = watcher.seen
        completed = seg["completed"] if seg["completed"] is not None else checkpoint_before
        held = after or 0
        rows.append({
            "kill": i + 1,
            "moment": (f"{kill['after_s']:.2f} s after start" if "after_s" in kill
                       else f"{kill['delay_s']:.3f} s after epoch {kill['epoch']}"),
            "killed": seg["killed"],
            "resumed": resume,
            "resumed_at": seg["started_at"],
            "checkpoint_before": checkpoint_before,
            "completed_shown": completed,
            "checkpoint_after": after,
            "seen_in_file": seen_in_file,
            "lost_epochs": max(0, completed - 1 - held, seen_in_file - held),
            "redone_epochs": max(0, completed - held),
            "temp_files": strays(ckpt),
            "wall_s": round(seg["wall_s"], 3),
            "startup_s": None if seg["first_epoch_s"] is None else round(seg["first_epoch_s"], 3),
        })
        bar.update(1)
        bar.set_postfix(epoch=held, lost=sum(r["lost_epochs"] for r in rows))
        if not seg["killed"] and seg["returncode"] != 0:
            raise SystemExit(f"run {i} failed (code {seg['returncode']}); see {work / f'killed-{i:02d}.log'}")
        if not seg["killed"]:
            break  # it finished before its kill: nothing left to kill
        if after is None and ckpt.exists():
            raise SystemExit(f"the checkpoint left by kill {i + 1} does not load: {watcher.corrupt[-1]}")
    final = None
    if not (ckpt.exists() and load_checkpoint(ckpt)[1]["progress"]["finished"]):
        final = run_segment(command(ckpt, ckpt.exists()), work / "killed-final.log", watcher, total,
                            timeout=args.timeout)
        if final["returncode"] != 0:
            raise SystemExit(f"the final resume failed; see {work / 'killed-final.log'}")
    bar.update(1)
    bar.close()
    killed_s = time.monotonic() - killed_started

    comparison = compare(ckpt, reference)
    left = strays(ckpt)
    result = {
        "command": " ".join(["python", "benchmarks/kill_training.py", *(argv_of(args))]),
        "machine": machine_info(),
        "settings": {"model": args.model, "n": args.n, "examples": args.examples, "hidden": args.hidden,
                     "method": args.method, "max_epochs": total, "patience": args.patience, "seed": args.seed},
        "kills": sum(r["killed"] for r in rows),
        "kills_planned": len(plan),
        "kills_before_first_checkpoint": sum(1 for r in rows if r["killed"] and r["checkpoint_after"] is None),
        "corrupt_files": len(watcher.corrupt),
        "corrupt_messages": watcher.corrupt,
        "checkpoint_versions_loaded": watcher.versions,
        "epoch_went_back": watcher.backwards,
        "lost_epochs": sum(r["lost_epochs"] for r in rows),
        "redone_epochs": sum(r["redone_epochs"] for r in rows),
        "kills_leaving_temp_file": sum(1 for i, r in enumerate(rows)
                                       if len(r["temp_files"]) > len(rows[i - 1]["temp_files"] if i else [])),
        "temp_files_at_end": left,
        **comparison,
        "reference": {"epochs": ref_epochs, "wall_s": round(ref["wall_s"], 2), "training_s": round(
            ref_meta["progress"]["elapsed"], 2), "startup_s": round(startup_s, 2), "epoch_s": round(epoch_s, 4)},
        "killed_run": {"processes": len(rows) + (final is not None), "wall_s": round(killed_s, 2),
                       "training_s": round(load_checkpoint(ckpt)[1]["progress"]["elapsed"], 2)},
        "generate_s": round(generate_s, 2),
        "per_kill": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    _io.atomic_write_bytes(args.out, (json.dumps(result, indent=1) + "\n").encode())
    print_table(result)
    print(f"wrote {args.out}")
    ok = (result["corrupt_files"] == 0 and result["lost_epochs"] == 0 and not left and not watcher.backwards
          and comparison["arrays_equal"] and comparison["history_equal"])
    return 0 if ok else 1


def argv_of(args) -> list[str]:
    defaults = vars(parse_args([]))
    out = []
    for key, value in vars(args).items():
        if value != defaults[key] and key not in ("out", "work"):
            out += [f"--{key.replace('_', '-')}", str(value)]
    return out


def print_table(r: dict) -> None:
    print()
    print(f"{'kill':>4} {'moment':<28} {'resumed at':>10} {'shown':>6} {'ckpt':>5} {'lost':>5} {'temp':>5}")
    for row in r["per_kill"]:
        print(f"{row['kill']:>4} {row['moment']:<28} {row['resumed_at']!s:>10} {row['completed_shown']:>6} "
              f"{row['checkpoint_after']!s:>5} {row['lost_epochs']:>5} {len(row['temp_files']):>5}")
    s = r["settings"]
    print()
    print(f"{s['model']} N^{s['n']}, {s['examples']} examples, {s['hidden']} hidden, {s['method']}, "
          f"{r['reference']['epochs']} epochs")
    lines = [
        ("kills", f"{r['kills']} ({r['kills_before_first_checkpoint']} before the first checkpoint)"),
        ("checkpoint versions loaded", r["checkpoint_versions_loaded"]),
        ("corrupt files", r["corrupt_files"]),
        ("lost completed epochs", f"{r['lost_epochs']} (epochs redone: {r['redone_epochs']})"),
        ("temp files left by kills", r["kills_leaving_temp_file"]),
        ("temp files at the end", len(r["temp_files_at_end"])),
        ("final arrays equal", f"{r['arrays_equal']} (max abs difference {r['max_abs_difference']:.3g})"),
        ("loss history equal", r["history_equal"]),
        ("wall time unkilled", f"{r['reference']['wall_s']:.1f} s"),
        ("wall time killed", f"{r['killed_run']['wall_s']:.1f} s in {r['killed_run']['processes']} processes"),
    ]
    for name, value in lines:
        print(f"  {name:<28} {value}")


if __name__ == "__main__":
    sys.exit(main())
