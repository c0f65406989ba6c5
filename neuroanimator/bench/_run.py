"""`bench table2`, `bench fig12` and `bench train`: run a benchmark over models and super
timesteps, write `<out>/<name>.json`, and rebuild the report."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from tqdm.auto import tqdm

from ..emulate import state_error
from ..physics import LocalFrame, load_model
from ..render import save_figure
from . import _fig12, _table2
from ._machine import machine_info, matmul_gflops
from ._options import BenchOptions, earlier_result, variants, write_result
from ._suite import MODELS


def _bar(options: BenchOptions, total: int, desc: str):
    return tqdm(total=total, desc=desc, unit="emulator", disable=not options.progress, position=0)


def _with_origin(row: dict, earlier: dict) -> dict:
    """A row kept from an earlier result, with the command and machine that produced it
    (the earlier result's, unless the row names its own command)."""
    if "command" not in row:
        row = {"command": earlier.get("command"), **row}
    if "machine" not in row and row["command"] == earlier.get("command"):
        row = {"machine": earlier.get("machine"), **row}
    return row


def _merged_rows(options: BenchOptions, name: str, rows: list[dict], key: str = "rows") -> list[dict]:
    """This run's rows after the earlier result's rows of the models not run now (each row
    keeps the command that produced it)."""
    earlier = earlier_result(options, name)
    kept = [_with_origin(r, earlier) for r in earlier.get(key, []) if r["model"] not in options.models]
    return kept + [{"command": options.command, **r} for r in rows]


def run_table2(options: BenchOptions, *, physical_steps: int = _table2.PHYSICAL_STEPS, repeats: int = 21,
               batch: int = _table2.BATCH, batch_physical_steps: int = _table2.BATCH_PHYSICAL_STEPS,
               batch_repeats: int = 3) -> dict:
    """Table 2 for every model and super timestep (the dolphin also with regularisation),
    plus a batched line per rigid-body model at the super timestep nearest 50. Rows of the
    models not run now are kept from the earlier result."""
    rows, batched = [], []
    tasks = options.tasks()
    with _bar(options, len(tasks) + len(options.models), "bench table2") as bar:
        for model_name, n in tasks:
            bar.set_postfix_str(f"{model_name} N^{n}")
            model = load_model(model_name)
            emulator, _ = options.emulator(model_name, n)
            for variant, e in variants(model, emulator).items():
                timing = _table2.time_model_and_emulator(model, e, physical_steps=physical_steps,
                                                         repeats=repeats, seed=options.seed)
                rows.append({"model": model_name, "n": n, **({"variant": variant} if variant else {}), **timing})
            bar.update(1)
        for model_name in options.models:
            if model_name not in MODELS:  # the dolphin: 1,024 x 2,000 of its steps would take minutes
                bar.update(1)
                continue
            n = min(options.steps_for(model_name), key=lambda k: abs(k - 50))
            bar.set_postfix_str(f"{model_name} N^{n} x{batch}")
            model = load_model(model_name)
            emulator, _ = options.emulator(model_name, n)
            timing = _table2.time_model_and_emulator(model, emulator, batch=batch, physical_steps=batch_physical_steps,
                                                     repeats=batch_repeats, seed=options.seed)
            single = next(r for r in rows if r["model"] == model_name and r["n"] == n)
            batched.append({"model": model_name, "n": n, **timing, "single_speedup": single["speedup"]})
            bar.update(1)
    result = {
        "command": options.command, "machine": machine_info(), "physical_steps": physical_steps,
        "dt": load_model(options.models[0]).dt, "repeats": repeats, "rows": _merged_rows(options, "table2", rows),
        "batched": _merged_rows(options, "table2", batched, "batched"), "matmul_gflops": matmul_gflops(),
    }
    write_result(options, "table2", result)
    return result


def plot_fig12(models: dict, path: Path) -> Path:
    columns = min(2, len(models))
    rows = -(-len(models) // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(6.0 * columns, 3.6 * rows), squeeze=False)
    for ax, (model, by_n) in zip(axes.flat, models.items()):
        for n, v in sorted(by_n.items(), key=lambda kv: int(kv[0])):
            ax.plot(v["times"], v["curve"], lw=1.4, label=f"N^{n}: mean {v['mean_abs_error']:.3f}")
            if "regularised" in v:
                r = v["regularised"]
                ax.plot(r["times"], r["curve"], lw=1.4, label=f"N^{n} + regularisation: mean {r['mean_abs_error']:.3f}")
        ax.set_title(model)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("mean |emulated - physical|")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(models):]:
        ax.set_visible(False)
    figure.suptitle("Fig. 12: emulation error over 60 s, 30 trials (pendulums released from up to horizontal; "
                    "units: rad, rad/s, m, m/s mixed)", fontsize=10)
    figure.tight_layout()
    return save_figure(figure, path)


FAR_DISTANCE = 100.0  # metres: the far-away trials of a free body


def _summary(d: dict) -> dict:
    return {k: d[k] for k in ("mean_abs_error", "groups")}


def _near_and_far(model, emulator, s0, u, f, seed: int) -> tuple[dict, dict]:
    """An emulator's Fig. 12 result near, and far with how far its far-away animation (and
    MuJoCo's), moved back, is from the near one (the largest entry of `state_error`)."""
    near = _fig12.drift(model, emulator, s0, u, f)
    far_states, moves = _fig12.far_away(model.layout, s0, FAR_DISTANCE, seed)
    far = _fig12.drift(model, emulator, far_states, u, f)
    frame = model.layout.frame
    deviation = {
        f"{side}_far_vs_near": float(np.max(state_error(emulator, near[side], frame.into_frames(far[side], moves))))
        for side in ("emulated", "physical")
    }
    return near, {**_summary(far), "emulator_far_vs_near": deviation["emulated_far_vs_near"],
                  "physics_far_vs_near": deviation["physical_far_vs_near"]}


def run_fig12(options: BenchOptions, *, trials: int = 30, seconds: float = 60.0) -> dict:
    """Fig. 12 curves for every model and super timestep, and the plot.

    A free body (lander, truck) is also emulated from the same trials moved 100 m away and
    turned about the vertical, and by an emulator trained without `T_0` (world frame), near
    and far."""
    models: dict[str, dict[str, dict]] = {}
    with _bar(options, len(options.tasks()), "bench fig12") as bar:
        for model_name in options.models:
            model = load_model(model_name)
            s0, u, f = _fig12.release_trials(model, trials, seconds, options.seed)
            models[model_name] = {}
            for n in options.steps_for(model_name):
                bar.set_postfix_str(f"{model_name} N^{n}")
                emulator, _ = options.emulator(model_name, n)
                if not isinstance(model.layout.frame, LocalFrame):
                    drifts = {k: _fig12.drift(model, e, s0, u, f) for k, e in variants(model, emulator).items()}
                    for r in drifts.values():
                        emulated, physical = r.pop("emulated"), r.pop("physical")
                        r.update(model.extra_errors(emulated, physical))  # the dolphin: its shape error
                    result = drifts.pop("")
                    if drifts:
                        result["regularised"] = drifts["regularisation"]
                else:
                    result, result["far"] = _near_and_far(model, emulator, s0, u, f, options.seed)
                    bar.set_postfix_str(f"{model_name} N^{n} without T_0")
                    world, _ = options.emulator(model_name, n, local_frame=False)
                    world_near, world_far = _near_and_far(model, world, s0, u, f, options.seed)
                    result["world_frame"] = {"near": _summary(world_near), "far": world_far}
                    result.pop("emulated"), result.pop("physical")
                models[model_name][str(n)] = result
                bar.update(1)
    earlier = earlier_result(options, "fig12")
    # The models not run now keep their earlier curves (each with the command that made it).
    kept = {m: {n: _with_origin(v, earlier) for n, v in by_n.items()}
            for m, by_n in earlier.get("models", {}).items() if m not in models}
    models = {**kept, **{m: {n: {"command": options.command, **v} for n, v in by_n.items()} for m, by_n in models.items()}}
    plot = plot_fig12(models, options.out / "fig12.png")
    result = {"command": options.command, "machine": machine_info(), "trials": trials, "seconds": seconds,
              "far_distance": FAR_DISTANCE, "models": models, "plot": str(plot)}
    write_result(options, "fig12", result)
    return result


def run_train(options: BenchOptions) -> dict:
    """The training wall time of every benchmark emulator, as measured when it was trained
    (each record names the machine and date); emulators not in the cache are trained now,
    and `--retrain` trains them all again."""
    rows = []
    with _bar(options, len(options.tasks()), "bench train") as bar:
        for model_name, n in options.tasks():
            bar.set_postfix_str(f"{model_name} N^{n}")
            _, record = options.emulator(model_name, n)
            spec = record["spec"]
            rows.append({
                "model": model_name, "n": n, "examples": spec["examples"], "hidden": spec["training"]["hidden"],
                "method": spec["training"]["method"], "epochs": record["epochs"],
                "data_seconds": record["data_seconds"], "train_seconds": record["train_seconds"],
                "validation_loss": record["validation_loss"],
                "trained_on": record.get("trained_on"), "cached": record["cached"],
            })
            bar.update(1)
    result = {"command": options.command, "machine": machine_info(), "rows": rows}
    write_result(options, "train", result)
    return result


def train_summary(result: dict) -> str:
    """`bench train`'s table on the terminal (`run_train`'s result)."""
    lines = [f"{'model':<18}{'N':>5}{'sampling s':>12}{'training s':>12}{'validation':>12}"]
    for r in result["rows"]:
        lines.append(f"{r['model']:<18}{r['n']:>5}{r['data_seconds']:>12.1f}{r['train_seconds']:>12.1f}"
                     f"{r['validation_loss']:>12.2e}")
    return "\n".join(lines)
