"""`bench distributed`: sampling a benchmark emulator's data on Ray against one process. For
each model, its benchmark dataset's sampling (`default_spec`) is timed in this process (with
the CPU time it used, so what one process leaves idle shows), then through a local Ray
cluster of each number of workers: the cluster's start apart, and the arrays compared with
the single-process ones bit for bit."""

from __future__ import annotations

import os
import time

import numpy as np
from tqdm.auto import tqdm

from ..data import generate
from ..distributed import RayRunner
from ..physics import load_model
from ._machine import machine_info
from ._options import BenchOptions, write_result
from ._suite import default_spec

DISTRIBUTED_MODELS = ("pendulum-active", "dolphin")
# The benchmark datasets of the measurements: the active pendulum's largest, the dolphin's.
EXAMPLES = {"pendulum-active": 300_000, "dolphin": 40_000}


def _sample(model, spec, examples: int, map=None) -> tuple[dict[str, np.ndarray], float, float]:
    """The dataset's arrays, the wall seconds and this process's CPU seconds (its threads')."""
    before, start = os.times(), time.perf_counter()
    data = generate(model, spec.n, examples, seed=spec.data_seed, run_seconds=spec.run_seconds, **spec.sampling(),
                    progress=False, map=map)
    wall, after = time.perf_counter() - start, os.times()
    return data.arrays, wall, (after.user - before.user) + (after.system - before.system)


def run_distributed(options: BenchOptions, *, workers: tuple[int, ...] = (1, 2)) -> dict:
    """Per model: one process, then Ray with each number of `workers` (see the module)."""
    rows = []
    cores = os.cpu_count() or 1
    configs = [(name, w) for name in options.models for w in (None, *workers)]
    bar = tqdm(configs, desc="bench distributed", unit="run", disable=not options.progress)
    single: dict[str, tuple[dict, float]] = {}
    for name, w in bar:
        model = load_model(name)
        n = min(options.steps_for(name), key=lambda k: (abs(k - 50), k))
        spec = default_spec(name, n, seed=options.seed, **options.overrides)
        examples = int(options.overrides.get("examples") or EXAMPLES.get(name, spec.examples))
        bar.set_postfix_str(f"{name} {'one process' if w is None else f'{w} Ray worker(s)'}")
        if w is None:
            arrays, wall, cpu = _sample(model, spec, examples)
            single[name] = (arrays, wall)
            rows.append({"model": name, "n": n, "examples": examples, "workers": None, "ray": False,
                         "seconds": wall, "cpu_seconds": cpu, "busy_cores": cpu / wall, "cores": cores,
                         "start_seconds": 0.0, "identical": True})
            continue
        start = time.perf_counter()
        with RayRunner(w) as runner:
            started = time.perf_counter() - start
            arrays, wall, _ = _sample(model, spec, examples, map=runner.map)
        reference, alone = single[name]
        identical = arrays.keys() == reference.keys() and all(np.array_equal(arrays[k], reference[k]) for k in arrays)
        rows.append({"model": name, "n": n, "examples": examples, "workers": w, "ray": True, "seconds": wall,
                     "start_seconds": started, "cores": cores, "identical": bool(identical),
                     "versus_one_process": alone / wall})
    for r in rows:  # speed-up over one Ray worker, for each model's runs on Ray
        one = next((o for o in rows if o["model"] == r["model"] and o["workers"] == 1), None)
        if r["ray"] and one is not None:
            r["versus_one_worker"] = one["seconds"] / r["seconds"]
            r["versus_one_worker_with_start"] = ((one["seconds"] + one["start_seconds"])
                                                 / (r["seconds"] + r["start_seconds"]))
    result = {"command": options.command, "machine": machine_info(), "rows": rows}
    write_result(options, "distributed", result)
    return result


def distributed_summary(result: dict) -> str:
    """The table `bench distributed` prints."""
    header = (f"{'model':<22}{'examples':>10}{'run on':>16}{'seconds':>10}{'start':>8}{'vs 1 process':>14}"
              f"{'vs 1 worker':>13}{'same arrays':>13}")
    lines = [header]
    for r in result["rows"]:
        where = "one process" if not r["ray"] else f"{r['workers']} Ray worker(s)"
        vs_process = f"{r['versus_one_process']:.2f}x" if r["ray"] else f"{r['busy_cores']:.1f} cores"
        vs_worker = f"{r['versus_one_worker']:.2f}x" if "versus_one_worker" in r else ""
        lines.append(f"{r['model'] + ' N^' + str(r['n']):<22}{r['examples']:>10,}{where:>16}{r['seconds']:>10.1f}"
                     f"{r['start_seconds']:>8.1f}{vs_process:>14}{vs_worker:>13}{r['identical']!s:>13}")
    return "\n".join(lines)
