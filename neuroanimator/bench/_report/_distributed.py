"""The distributed section: sampling on Ray against one process."""

from __future__ import annotations

from ._format import _prose, _run_header, _table


def _distributed_section(result: dict, relative) -> str:
    rows = []
    for r in result["rows"]:
        rows.append([f"{r['model']} N^{r['n']}", r["examples"],
                     "one process" if not r["ray"] else f"{r['workers']} Ray worker(s)", r["seconds"],
                     f"{r['cpu_seconds'] / r['seconds']:.2f} of {r['cores']}" if not r["ray"] else "",
                     r["start_seconds"] if r["ray"] else "",
                     f"{r['versus_one_process']:.2f}x" if r["ray"] else "",
                     f"{r['versus_one_worker']:.2f}x" if "versus_one_worker" in r else "",
                     f"{r['versus_one_worker_with_start']:.2f}x" if "versus_one_worker_with_start" in r else "",
                     "yes" if r["identical"] else "NO"])
    return "\n".join([
        "## Sampling on Ray",
        "",
        _run_header(result["command"], result.get("machine")),
        "",
        _prose("Each model's benchmark dataset sampled in one process (`neuroanimator generate`), with the cores "
               "that process kept busy (its CPU time over its wall time: `mujoco.rollout` is multi-threaded), and "
               "then on a local Ray cluster of 1 and more workers (`generate --workers N`), each worker one "
               "process taking one task at a time, a task a group of consecutive shards of 64 runs. Sampling "
               "seconds exclude the cluster's start, shown apart; the last speed-up includes it. Every Ray dataset "
               "is compared with the one-process dataset array by array.",
               "Where one process already keeps both cores busy (the rigid models: `mujoco.rollout` runs a thread "
               "per core), a second worker on the same machine has little to take; the dolphin, simulated in JAX, "
               "leaves most of a core idle in one process. Scaling to 16 workers needs a 16-core machine, which "
               "was not at hand: not measured."),
        "",
        _table(["model", "examples", "run on", "sampling s", "cores busy", "cluster start s", "vs one process",
                "vs one worker", "vs one worker, with start", "same arrays"], rows),
        "",
    ])
