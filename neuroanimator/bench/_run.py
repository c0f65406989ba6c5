"""`bench table2`, `bench fig12` and `bench train`: run a benchmark over models and super
timesteps, write `<out>/<name>.json`, and rebuild the report."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .._checks import COUNT, check, check_memory
from ..control import get_task, planning_emulators, task_names
from ..emulate import state_error
from ..emulator import AbstractEmulator
from ..physics import DolphinModel, LocalFrame, load_model
from ..render import pyplot, save_figure
from . import _fig12, _table2
from ._machine import activation_rate, machine_info, matmul_gflops
from ._options import BenchOptions, earlier_result, variants, with_origin, write_result
from ._suite import MODELS, task_emulator, task_emulators


def _bar(options: BenchOptions, total: int, desc: str):
    return tqdm(total=total, desc=desc, unit="emulator", disable=not options.progress, position=0)


def _merged_rows(options: BenchOptions, name: str, rows: list[dict], key: str = "rows") -> list[dict]:
    """This run's rows after the earlier result's rows of the models not run now (each row
    keeps the command that produced it)."""
    earlier = earlier_result(options, name)
    kept = [with_origin(r, earlier) for r in earlier.get(key, []) if r["model"] not in options.models]
    return kept + [{"command": options.command, **r} for r in rows]


# `run_table2`'s numeric arguments, checked by it and used by `neuroanimator bench table2`.
TABLE2_RANGES = {name: COUNT for name in ("physical_steps", "repeats", "batch", "batch_physical_steps", "batch_repeats")}


def run_table2(options: BenchOptions, *, physical_steps: int = _table2.PHYSICAL_STEPS, repeats: int = 21,
               batch: int = _table2.BATCH, batch_physical_steps: int = _table2.BATCH_PHYSICAL_STEPS,
               batch_repeats: int = 3, sweep: tuple[int, ...] = _table2.BATCH_SWEEP,
               hierarchy_seconds: float = _table2.HIERARCHY_TRAIN_SECONDS) -> dict:
    """Table 2 for every model and super timestep (the dolphin also with regularisation); a
    batched line of `batch` trajectories against multi-threaded MuJoCo for each rigid-body
    row; and, at the super timestep nearest 50, the emulator alone at each batch size of
    `sweep` (its speed-up against the batched line's MuJoCo rate). Rows of the models not run
    now are kept from the earlier result. The dolphin's rows include the hierarchy of paper
    Fig. 7 (`_table2.hierarchical_for_timing`, trained `hierarchy_seconds`)."""
    check(TABLE2_RANGES, physical_steps=physical_steps, repeats=repeats, batch=batch,
          batch_physical_steps=batch_physical_steps, batch_repeats=batch_repeats)
    for size in sweep:
        COUNT.check("sweep", size)
    for name in options.models:  # MuJoCo's states, controls and forces at every step, twice; the sweep's at every super step
        layout = load_model(name).layout
        row = layout.state.size + layout.control.size + layout.force.size
        sweep_steps = max(sweep, default=0) * batch_physical_steps // min(options.steps_for(name)) if name in MODELS else 0
        check_memory(max(8 * 2 * row * max(physical_steps, batch * batch_physical_steps), 8 * 2 * row * sweep_steps),
                     f"timing {physical_steps} steps and batches of {max((batch, *sweep))} x {batch_physical_steps} "
                     f"steps of {name}", "ask for fewer --steps, --batch, --sweep or --batch-steps")
    rows, batched, swept = [], [], []
    tasks = options.tasks()
    rigid = [(m, n) for m, n in tasks if m in MODELS]  # the dolphin: 1,024 x 2,000 of its steps would take minutes
    with _bar(options, len(tasks) + len(rigid) + len(options.models), "bench table2") as bar:
        for model_name, n in tasks:
            bar.set_postfix_str(f"{model_name} N^{n}")
            model = load_model(model_name)
            emulator, _ = options.emulator(model_name, n)
            timed = variants(model, emulator)
            if isinstance(model, DolphinModel):  # the paper's Fig. 7 hierarchy beside the monolithic network
                hierarchy = _table2.hierarchical_for_timing(model, options.emulator_dataset(model_name, n),
                                                            seconds=hierarchy_seconds, seed=options.seed,
                                                            progress=options.progress)
                timed.update({f"hierarchical{'+' + k if k else ''}": e
                              for k, e in variants(model, hierarchy).items()})
            for variant, e in timed.items():
                timing = _table2.time_model_and_emulator(model, e, physical_steps=physical_steps,
                                                         repeats=repeats, seed=options.seed)
                rows.append({"model": model_name, "n": n, **({"variant": variant} if variant else {}), **timing})
            bar.update(1)
        for model_name, n in rigid:
            bar.set_postfix_str(f"{model_name} N^{n} x{batch}")
            model = load_model(model_name)
            emulator, _ = options.emulator(model_name, n)
            timing = _table2.time_model_and_emulator(model, emulator, batch=batch, physical_steps=batch_physical_steps,
                                                     repeats=batch_repeats, seed=options.seed)
            single = next(r for r in rows if r["model"] == model_name and r["n"] == n and "variant" not in r)
            batched.append({"model": model_name, "n": n, **timing, "single_speedup": single["speedup"]})
            bar.update(1)
        for model_name in options.models:
            line = [b for b in batched if b["model"] == model_name]
            if not line:
                bar.update(1)
                continue
            head = min(line, key=lambda b: abs(b["n"] - 50))
            model = load_model(model_name)
            emulator, _ = options.emulator(model_name, head["n"])
            mujoco_rate = head["trajectories"] * head["physical_steps"] / head["physical_seconds"]
            for size in sweep:  # the matrix multiply and the activation right before each: the same machine
                bar.set_postfix_str(f"{model_name} N^{head['n']} x{size}")
                matmul = matmul_gflops()
                activations = activation_rate(emulator.network.activation)
                timing = _table2.time_emulator_batch(model, emulator, size, batch_physical_steps,
                                                     repeats=batch_repeats, seed=options.seed)
                bound = _table2.rate_bound(_table2.network_flops(emulator), _table2.network_units(emulator),
                                           matmul, activations)
                swept.append({"model": model_name, "n": head["n"], **timing, "matmul_gflops": matmul,
                              "activations_per_second": activations, "share_bound": bound,
                              "speedup": timing["steps_per_second"] / mujoco_rate})
            bar.update(1)
    # Each batched row keeps the matrix multiply's rate of its own run, beside rows kept from others.
    matmul = matmul_gflops()
    batched = [{**b, "matmul_gflops": matmul} for b in batched]
    result = {
        "command": options.command, "machine": machine_info(), "physical_steps": physical_steps,
        "dt": load_model(options.models[0]).dt, "repeats": repeats, "rows": _merged_rows(options, "table2", rows),
        "batched": _merged_rows(options, "table2", batched, "batched"),
        "sweep": _merged_rows(options, "table2", swept, "sweep"), "matmul_gflops": matmul,
    }
    write_result(options, "table2", result)
    return result


def plot_fig12(models: dict, path: Path) -> Path:
    columns = min(2, len(models))
    rows = -(-len(models) // columns)
    figure, axes = pyplot().subplots(rows, columns, figsize=(6.0 * columns, 3.6 * rows), squeeze=False)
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


def _near_and_far(model, emulator, s0, u, f, seed: int, *, map=None,
                  physical: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[dict, dict, np.ndarray]:
    """An emulator's Fig. 12 result near, and far with how far its far-away animation (and
    MuJoCo's), moved back, is from the near one (the largest entry of `state_error`), and
    the far physical run. `physical`: the near and far physical runs where already
    simulated (the near result's `physical` and this far one); `map`: where to simulate them."""
    near_physical, far_physical = physical or (None, None)
    near = _fig12.drift(model, emulator, s0, u, f, physical=near_physical, map=map)
    far_states, moves = _fig12.far_away(model.layout, s0, FAR_DISTANCE, seed)
    far = _fig12.drift(model, emulator, far_states, u, f, physical=far_physical, map=map)
    frame = model.layout.frame
    deviation = {
        f"{side}_far_vs_near": float(np.max(state_error(emulator.layout, near[side],
                                                         frame.into_frames(far[side], moves))))
        for side in ("emulated", "physical")
    }
    return near, {**_summary(far), "emulator_far_vs_near": deviation["emulated_far_vs_near"],
                  "physics_far_vs_near": deviation["physical_far_vs_near"]}, far["physical"]


# Control tasks whose emulators `bench fig12` measures beside the benchmark's own, on the
# task's model and super timestep.
FLIGHT_TASK = "lander-land"  # the lander in flight starts where this task starts
# The models with a multi-step variant (`BenchOptions.multistep`); the dolphin's multi-step
# emulators are `bench dolphin`'s.
MULTISTEP_MODELS = MODELS


def fidelity_emulators(options: BenchOptions, model_name: str, n: int) -> dict[str, tuple[AbstractEmulator, dict]]:
    """The emulator variants `bench fig12` measures side by side for a model and super
    timestep, by label: `(emulator, record)` as `BenchOptions.emulator` returns them.

    The first entry ("one-step", the benchmark emulator) fills `fig12.json`'s per-model
    entries (and alone gets the far-away and world-frame checks); every entry gets its own
    under `variants`. Beside it the "multi-step" emulator (`options.multistep`) and the emulators of
    the control tasks on this model and `n` ("task (NAME)", refined by data aggregation where
    the task asks for it), each unless it is the same file as one before it."""
    emulators = {"one-step": options.emulator(model_name, n)}
    multistep = options.multistep_settings(model_name)
    if model_name in MULTISTEP_MODELS and multistep is not None:
        emulators["multi-step"] = options.emulator(model_name, n, rollout=multistep)
    for name in task_names():
        task = get_task(name)
        if task.model != model_name or task.n != n:
            continue
        assert options.cache is not None  # BenchOptions.__post_init__ sets it
        emulator, record = task_emulator(task, options.cache, seed=options.seed, overrides=options.overrides,
                                         retrain=options.retrain, progress=options.progress, map=options.map)
        if any(record["path"] == r["path"] for _, r in emulators.values()):
            continue  # the task runs on the benchmark emulator itself
        if task.emulator.regularise:  # as the task runs it
            emulator = emulator.with_regulariser(load_model(model_name).regulariser())
        emulators[f"task ({name})"] = (emulator, record)
    return emulators


def ensemble_emulators(options: BenchOptions, model_name: str, n: int) -> dict[str, tuple[AbstractEmulator, dict]]:
    """The mean of each control task's emulators on this model and `n`, where the task plans on
    it (`EmulatorSettings.ensemble`), by label ("task (NAME), mean of K"), with the first
    member's record and every member's file (`members`)."""
    found: dict[str, tuple[AbstractEmulator, dict]] = {}
    for name in task_names():
        task = get_task(name)
        if task.model != model_name or task.n != n or not task.emulator.ensemble or task.emulator.members < 2:
            continue
        assert options.cache is not None  # BenchOptions.__post_init__ sets it
        emulators = task_emulators(task, options.cache, seed=options.seed, overrides=options.overrides,
                                   retrain=options.retrain, progress=options.progress, map=options.map)
        ensemble, _ = planning_emulators(task, [e for e, _ in emulators], ensemble=True, each=False)
        assert isinstance(ensemble, AbstractEmulator)  # the mean (`Ensemble`), not `Members`
        if task.emulator.regularise:  # as the task runs it: once after each mean step
            ensemble = ensemble.with_regulariser(load_model(model_name).regulariser())
        record = {**emulators[0][1], "members": [r["path"] for _, r in emulators]}
        found[f"task ({name}), mean of {len(emulators)}"] = (ensemble, record)
    return found


def _nearest_50(keys) -> str:
    return min(keys, key=lambda n: (abs(int(n) - 50), int(n)))


def plot_fig12_groups(models: dict, floors: dict, flight: dict | None, path: Path) -> Path:
    """Error over time per state group: a row per model (its super timestep nearest 50; the
    lander in flight a row of its own), an axis per group, a line per emulator variant, the
    physics' floor dashed and the valid horizon's threshold dotted."""
    rows = []
    for model, by_n in models.items():
        measured = [n for n, v in by_n.items() if v.get("variants")]
        if measured:
            n = _nearest_50(measured)
            v = by_n[n]
            rows.append((f"{model} N^{n}", v["times"], v["variants"], floors.get(model)))
    if flight:
        rows.append((f"lander in flight N^{flight['n']}", flight["times"], flight["variants"], flight["floor"]))
    if not rows:
        rows.append(("no per-group results yet", [], {}, None))
    columns = max(len(next(iter(measured.values()))["group_curves"]) if measured else 1
                  for _, _, measured, _ in rows)
    figure, axes = pyplot().subplots(len(rows), columns, figsize=(3.3 * columns, 2.7 * len(rows)), squeeze=False)
    for row, (title, times, measured, floor) in zip(axes, rows):
        groups = list(next(iter(measured.values()))["group_curves"]) if measured else []
        for ax, group in zip(row, groups):
            for label, r in measured.items():
                ax.plot(times[1:], r["group_curves"][group][1:], lw=1.2, label=label)
            if floor is not None and group in floor["group_curves"]:
                ax.plot(floor["times"][1:], floor["group_curves"][group][1:], "k--", lw=1.0,
                        label=f"physics, {floor['perturbation']:g} apart")
            limit = _fig12.threshold(group)
            if limit is not None:
                ax.axhline(limit, color="0.5", ls=":", lw=1.0, label="horizon threshold")
            ax.set_yscale("log")
            ax.set_title(f"{title}: {group}", fontsize=8)
            ax.set_xlabel("time (s)", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        if groups:
            row[0].set_ylabel("mean |error|", fontsize=8)
            row[0].legend(fontsize=6)
        for ax in row[len(groups):]:
            ax.set_visible(False)
    figure.suptitle("Fig. 12 per state group: mean |emulated - physical| over the trials and the group's variables "
                    "(log scale), each group in its own unit", fontsize=9)
    figure.tight_layout()
    return save_figure(figure, path)


def _first_variant(options: BenchOptions, model, model_name: str, n: int, emulator, s0, u, f, bar):
    """The first variant's `models[model][n]` entry (with the far-away and world-frame
    checks for a free body), its error and the physical super-step states."""
    if not isinstance(model.layout.frame, LocalFrame):
        drifts, physical = {}, None
        for k, e in variants(model, emulator).items():  # one physical run serves every variant
            drifts[k] = _fig12.drift(model, e, s0, u, f, physical=physical, map=options.map)
            physical = drifts[k]["physical"]
        arrays = {k: (r.pop("emulated"), r.pop("physical"), r.pop("error")) for k, r in drifts.items()}
        for k, r in drifts.items():
            r.update(model.extra_errors(*arrays[k][:2]))  # the dolphin: its shape error
        result = drifts.pop("")
        if drifts:
            result["regularised"] = drifts["regularisation"]
        return result, arrays[""][2], arrays[""][1]
    result, result["far"], far_physical = _near_and_far(model, emulator, s0, u, f, options.seed, map=options.map)
    bar.set_postfix_str(f"{model_name} N^{n} without T_0")
    world, _ = options.emulator(model_name, n, local_frame=False)
    world_near, world_far, _ = _near_and_far(model, world, s0, u, f, options.seed, map=options.map,
                                             physical=(result["physical"], far_physical))
    result["world_frame"] = {"near": _summary(world_near), "far": world_far}
    result.pop("emulated")
    return result, result.pop("error"), result.pop("physical")


def _variants_and_floor(options: BenchOptions, model, emulators: dict, n: int, s0, u, f,
                        floor_rng: np.random.Generator) -> tuple[dict, dict]:
    """Every variant's `fidelity` on trials `s0, u, f` by label, and the physics' floor on
    them (perturbed by `floor_rng`); one physical run serves every variant and the floor."""
    measured, reference = {}, None
    for label, (emulator, _) in emulators.items():
        measured[label], reference = _fig12.variant_fidelity(model, emulator, s0, u, f, physical=reference,
                                                             map=options.map)
    floor = _fig12.physics_floor(model, s0, u, f, n, floor_rng, reference=reference, map=options.map)
    return measured, floor


def _lander_flight(options: BenchOptions, emulators: dict, n: int, trials: int, seconds: float) -> dict:
    """Every lander variant and the physics' floor on the in-flight protocol."""
    model = load_model("lander")
    s0, u, f = _fig12.flight_trials(model, get_task(FLIGHT_TASK).initial_state(model), trials, seconds, options.seed)
    measured, floor = _variants_and_floor(options, model, emulators, n, s0, u, f,
                                          _fig12.floor_rng(options.seed, flight=True))
    return {"command": options.command, "protocol": _fig12.FLIGHT_PROTOCOL, "trials": trials, "seconds": seconds,
            "n": n, "times": floor["times"], "floor": floor, "variants": measured}


def _brief(fidelity: dict) -> dict:
    """A `fidelity` without its curves (the beyond-the-data entries keep their summaries)."""
    return {k: fidelity[k] for k in ("mean_abs_error", "standard_error", "groups", "valid_horizon")}


def _beyond_the_data(options: BenchOptions, model, emulators: dict, n: int, s0, u, f) -> dict:
    """Every variant, and the physics' floor, from the release trials' starts under each of
    the input families no data or trial uses (`_fig12.BEYOND_FAMILIES`, for a model with
    controls), and from starts beyond the data under the release trials' controls
    (`_fig12.BEYOND_STARTS`, where the model has them), by family or `BEYOND_STARTS`."""
    trials: list[tuple[str, str, np.ndarray, np.ndarray]] = []
    if model.layout.control.size:
        trials += [(family, "controls", s0, _fig12.family_controls(model, len(s0), f.shape[1], family, options.seed))
                   for family in _fig12.BEYOND_FAMILIES]
    other = _fig12.beyond_states(model, len(s0), options.seed)
    if other is not None:
        trials.append((_fig12.BEYOND_STARTS, "starts", other, u))
    out = {}
    for key, kind, starts, controls in trials:
        measured, floor = _variants_and_floor(options, model, emulators, n, starts, controls, f,
                                              _fig12.floor_rng(options.seed))
        out[key] = {"beyond": kind, "variants": {label: _brief(r) for label, r in measured.items()},
                    "floor": _brief(floor)}
    return out


def run_fig12(options: BenchOptions, *, trials: int = 30, seconds: float = 60.0,
              flight_seconds: float = _fig12.FLIGHT_SECONDS) -> dict:
    """Fig. 12 curves for every model and super timestep, and the plots.

    Every emulator variant (`fidelity_emulators`) is measured per state group (error over
    time, valid horizon), beside the physics' floor (the physical model against itself
    started 1e-6 away, per model, at the first super timestep's steps). A free body (lander,
    truck) is also emulated from the same trials moved 100 m away and turned about the
    vertical, and by an emulator trained without `T_0` (world frame), near and far. With the
    lander, its variants are also judged in flight (`trials` of `flight_seconds`). At the super
    timestep nearest 50 the variants are measured beyond the data too (`beyond`): under input
    families no data or trial uses, and from starts beyond the data where the model has them."""
    models: dict[str, dict[str, dict]] = {}
    floors: dict[str, dict] = {}
    flight = None
    with _bar(options, len(options.tasks()), "bench fig12") as bar:
        for model_name in options.models:
            model = load_model(model_name)
            s0, u, f = _fig12.release_trials(model, trials, seconds, options.seed)
            models[model_name] = {}
            steps = options.steps_for(model_name)
            for n in steps:
                bar.set_postfix_str(f"{model_name} N^{n}")
                emulators = {**fidelity_emulators(options, model_name, n), **ensemble_emulators(options, model_name, n)}
                first = next(iter(emulators))
                emulator, _ = emulators[first]
                result, error, physical = _first_variant(options, model, model_name, n, emulator, s0, u, f, bar)
                measured = {}
                for label, (e, _) in emulators.items():
                    if label == first:
                        measured[label] = _fig12.fidelity(model.layout, error, e.dt)
                    else:
                        bar.set_postfix_str(f"{model_name} N^{n} {label}")
                        measured[label], _ = _fig12.variant_fidelity(model, e, s0, u, f, physical=physical)
                result["variants"] = measured
                if n == steps[0]:
                    bar.set_postfix_str(f"{model_name} physics floor")
                    floors[model_name] = {"command": options.command,
                                          **_fig12.physics_floor(model, s0, u, f, n, _fig12.floor_rng(options.seed),
                                                                 reference=physical, map=options.map)}
                nearest = str(n) == _nearest_50([str(k) for k in steps])
                if nearest:
                    bar.set_postfix_str(f"{model_name} N^{n} beyond the data")
                    beyond = _beyond_the_data(options, model, emulators, n, s0, u, f)
                    if beyond:
                        result["beyond"] = beyond
                if model_name == "lander" and nearest:
                    bar.set_postfix_str("lander in flight")
                    flight = _lander_flight(options, emulators, n, trials, flight_seconds)
                models[model_name][str(n)] = result
                bar.update(1)
    earlier = earlier_result(options, "fig12")
    # The models not run now keep their earlier curves (each with the command that made it).
    kept = {m: {n: with_origin(v, earlier) for n, v in by_n.items()}
            for m, by_n in earlier.get("models", {}).items() if m not in models}
    models = {**kept, **{m: {n: {"command": options.command, **v} for n, v in by_n.items()} for m, by_n in models.items()}}
    floors = {**{m: with_origin(v, earlier) for m, v in earlier.get("floor", {}).items() if m not in floors}, **floors}
    if flight is None and "lander_flight" in earlier:
        flight = with_origin(earlier["lander_flight"], earlier)
    plot = plot_fig12(models, options.out / "fig12.png")
    groups_plot = plot_fig12_groups(models, floors, flight, options.out / "fig12_groups.png")
    result = {"command": options.command, "machine": machine_info(), "trials": trials, "seconds": seconds,
              "far_distance": FAR_DISTANCE, "models": models, "plot": str(plot),
              "valid_thresholds": _fig12.VALID_THRESHOLDS, "floor_perturbation": _fig12.FLOOR_PERTURBATION,
              "floor": floors, "groups_plot": str(groups_plot)}
    if flight is not None:
        result["lander_flight"] = flight
    write_result(options, "fig12", result)
    return result


def run_train(options: BenchOptions) -> dict:
    """The training wall time of every benchmark emulator and of its variants (multi-step,
    the control tasks' refined ones: `fidelity_emulators`), as measured when each was trained
    (each record names the machine and date); emulators not in the cache are trained now,
    and `--retrain` trains them all again. Rows of the models not run now are kept from the
    earlier result."""
    rows = []
    with _bar(options, len(options.tasks()), "bench train") as bar:
        for model_name, n in options.tasks():
            bar.set_postfix_str(f"{model_name} N^{n}")
            for variant, (_, record) in fidelity_emulators(options, model_name, n).items():
                spec = record["spec"]
                rows.append({
                    "model": model_name, "n": n, "variant": variant, "examples": spec["examples"],
                    "hidden": spec["training"]["hidden"], "method": spec["training"]["method"],
                    "epochs": record["epochs"], "data_seconds": record["data_seconds"],
                    "train_seconds": record["train_seconds"], "validation_loss": record["validation_loss"],
                    **{k: record[k] for k in ("one_step_seconds", "rollout_seconds", "rollout_epochs") if k in record},
                    **({"refinement": {k: record["refinement"][k] for k in ("settings", "transitions", "seconds")},
                        "refinement_rounds": [{k: r[k] for k in ("open_loop_met", "transitions_added", "seconds")}
                                              for r in record["refinement"]["rounds"]]}
                       if "refinement" in record else {}),
                    **({"rollout_refinement": {k: record["rollout_refinement"][k] for k in ("settings", "windows",
                                                                                         "seconds")},
                        "rollout_refinement_rounds": [{k: r[k] for k in ("open_loop_met", "windows_added", "seconds")}
                                                      for r in record["rollout_refinement"]["rounds"]]}
                       if "rollout_refinement" in record else {}),
                    "trained_on": record.get("trained_on"), "cached": record["cached"],
                })
            bar.update(1)
    result = {"command": options.command, "machine": machine_info(), "rows": _merged_rows(options, "train", rows)}
    write_result(options, "train", result)
    return result


def train_summary(result: dict) -> str:
    """`bench train`'s table on the terminal (`run_train`'s result)."""
    lines = [f"{'model':<18}{'N':>5}  {'emulator':<22}{'sampling s':>12}{'training s':>12}{'validation':>12}"]
    for r in result["rows"]:
        lines.append(f"{r['model']:<18}{r['n']:>5}  {r.get('variant', 'one-step'):<22}{r['data_seconds']:>12.1f}"
                     f"{r['train_seconds']:>12.1f}{r['validation_loss']:>12.2e}")
    return "\n".join(lines)
