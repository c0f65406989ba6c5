"""The `bench` commands: run a benchmark over models and super timesteps, write
`<out>/<name>.json`, and rebuild the report."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from tqdm.auto import tqdm

from .._errors import NeuroAnimatorError
from .._io import atomic_write_bytes
from ..emulate._rollout import state_error
from ..emulator import LocalFrame
from ..physics import load_model, model_names
from ..render._plot import save_figure
from . import _fig12, _table2
from ._dolphin import shape_error
from ._machine import machine_info, matmul_gflops
from ._report import write_report
from ._suite import MODELS, PAPER_SUPER_STEPS, SUPER_STEPS, default_spec, trained_emulator


@dataclasses.dataclass
class BenchOptions:
    """What every `bench` command shares: which emulators, where results and the cache go."""

    models: tuple[str, ...] = MODELS
    super_steps: tuple[int, ...] | None = None  # default: the paper's for each model
    out: Path = Path("benchmarks")
    report: Path | None = Path("BENCHMARKS.md")
    cache: Path | None = None  # default: <out>/cache
    retrain: bool = False
    seed: int = 0
    overrides: dict = dataclasses.field(default_factory=dict)  # examples, hidden, max_epochs, ...
    command: str = "neuroanimator bench"
    progress: bool = True

    def __post_init__(self):
        self.out = Path(self.out)
        self.cache = Path(self.cache) if self.cache else self.out / "cache"
        known = set(model_names())
        for m in self.models:
            if m not in known:
                raise NeuroAnimatorError(f"unknown model {m!r} for bench: use one of {', '.join(sorted(known))}")
        for n in self.super_steps or ():
            if n < 1:
                raise NeuroAnimatorError(f"super timesteps must be positive, got {n}")

    def steps_for(self, model: str) -> tuple[int, ...]:
        return tuple(self.super_steps or PAPER_SUPER_STEPS.get(model, SUPER_STEPS))

    def tasks(self):
        return [(m, n) for m in self.models for n in self.steps_for(m)]

    def emulator(self, model: str, n: int, *, retrain: bool | None = None, **settings):
        spec = default_spec(model, n, seed=self.seed, **{**self.overrides, **settings})
        return trained_emulator(spec, self.cache, retrain=self.retrain if retrain is None else retrain,
                                progress=self.progress)


def _write(options: BenchOptions, name: str, result: dict) -> Path:
    path = options.out / f"{name}.json"
    atomic_write_bytes(path, json.dumps(result, indent=1).encode())
    if options.report is not None:
        write_report(options.out, options.report)
    return path


def _bar(options: BenchOptions, total: int, desc: str):
    return tqdm(total=total, desc=desc, unit="emulator", disable=not options.progress, position=0)


def _variants(model, emulator) -> dict[str, object]:
    """The emulator, and for a deformable model the same with its regularisation steps
    (paper sec. 5.3; Table 2 has both for the dolphin)."""
    if not hasattr(model, "regulariser"):
        return {"": emulator}
    return {"": emulator, "regularisation": emulator.with_regulariser(model.regulariser())}


def earlier_result(options: BenchOptions, name: str) -> dict:
    """The result an earlier run wrote to `<out>/<name>.json` ({} if none), for a run over
    some models or tasks that keeps the others'."""
    path = options.out / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else {}


def _merged_rows(options: BenchOptions, name: str, rows: list[dict], key: str = "rows") -> list[dict]:
    """This run's rows after the earlier result's rows of the models not run now (each row
    keeps the command that produced it)."""
    earlier = earlier_result(options, name)
    kept = [{"command": earlier.get("command"), **r} if "command" not in r else r
            for r in earlier.get(key, []) if r["model"] not in options.models]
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
            for variant, e in _variants(model, emulator).items():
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
    _write(options, "table2", result)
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
    frame = LocalFrame.from_layout(model.layout)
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
    models = {}
    with _bar(options, len(options.tasks()), "bench fig12") as bar:
        for model_name in options.models:
            model = load_model(model_name)
            s0, u, f = _fig12.release_trials(model, trials, seconds, options.seed)
            models[model_name] = {}
            for n in options.steps_for(model_name):
                bar.set_postfix_str(f"{model_name} N^{n}")
                emulator, _ = options.emulator(model_name, n)
                if model.layout.root is None:
                    variants = {k: _fig12.drift(model, e, s0, u, f) for k, e in _variants(model, emulator).items()}
                    for r in variants.values():
                        emulated, physical = r.pop("emulated"), r.pop("physical")
                        if hasattr(model, "structure"):  # the dolphin: how well it keeps its shape
                            r["shape_error"] = shape_error(model, emulated, physical)
                    result = variants.pop("")
                    if variants:
                        result["regularised"] = variants["regularisation"]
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
    kept = {m: {n: {"command": earlier.get("command"), **v} if "command" not in v else v for n, v in by_n.items()}
            for m, by_n in earlier.get("models", {}).items() if m not in models}
    models = {**kept, **{m: {n: {"command": options.command, **v} for n, v in by_n.items()} for m, by_n in models.items()}}
    plot = plot_fig12(models, options.out / "fig12.png")
    result = {"command": options.command, "machine": machine_info(), "trials": trials, "seconds": seconds,
              "far_distance": FAR_DISTANCE, "models": models, "plot": str(plot)}
    _write(options, "fig12", result)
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
    _write(options, "train", result)
    return result
