"""`BENCHMARKS.md`, regenerated from the result files in the benchmark folder.

Each `bench` command writes its own `<name>.json` (results, the command, the machine, the
date); the report is rebuilt from all of them, so running one benchmark keeps the others'
last results. A run over some models or tasks keeps the other rows of the earlier run, each
row naming the command that produced it: the report puts the rows of each run in tables of
their own, headed by the run's command and machine, so that no table mixes runs.
"""

from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path

import numpy as np

from .._io import atomic_write_bytes
from . import _paper

RESULT_NAMES = ("table2", "fig12", "train", "dolphin", "control", "kill_training")

# Where the reasoning behind the benchmarks lives, linked from the report.
DESIGN_DOC = Path(__file__).resolve().parents[2] / "docs" / "design.md"
FIG14_TASK = "lander-land"  # the task `bench control` draws Fig. 14 on


def _fmt(x, digits=3):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    if isinstance(x, float):
        if x == 0:
            return "0"
        if abs(x) >= 100:
            return f"{x:,.0f}"
        return f"{x:.{digits}g}"
    return str(x)


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _prose(*sentences: str) -> str:
    """One paragraph, wrapped so that the report reads as plain text too."""
    return textwrap.fill(" ".join(sentences), width=100, break_long_words=False, break_on_hyphens=False)


def _machine_line(machine: dict) -> str:
    libs = ", ".join(f"{k} {v}" for k, v in machine["libraries"].items() if v)
    return (f"{machine['cores']} cores, {machine['cpu']}, {machine['platform']}, Python {machine['python']}, "
            f"JAX device {machine['jax_device']}; {libs}; run {machine['date']}.")


def _runs(result: dict, items: list[dict]) -> list[tuple[str, dict | None, list[dict]]]:
    """`items` (rows of one result file) grouped by the run that produced them, in order of
    first appearance: `(command, machine, items)`. A row names its command where rows of
    several runs were merged, and its machine where it was recorded; rows of the file's own
    command without one ran on the file's machine, those of another command on one that was
    not recorded (None)."""
    groups: dict[tuple, tuple[str, dict | None, list[dict]]] = {}
    for item in items:
        command = item.get("command") or result["command"]
        machine = item.get("machine") or (result["machine"] if command == result["command"] else None)
        key = (command, None if machine is None else machine["date"])
        groups.setdefault(key, (command, machine, []))[2].append(item)
    return list(groups.values())


def _run_header(command: str, machine: dict | None) -> str:
    where = (_machine_line(machine) if machine is not None else
             "not recorded with these rows, which an earlier run wrote.")
    return f"Command: `{command}`  \nMachine: {where}"


def _source(result: dict) -> str:
    return _run_header(result["command"], result["machine"])


def _table2_section(result: dict, relative) -> str:
    text = [
        "## Table 2: speed",
        "",
        _prose(
            "One trajectory of 20,000 physical timesteps on the physical model and on the emulator, ours in "
            "milliseconds, the paper's (1998 hardware) in seconds; medians of repeats, the two sides timed "
            "in alternating blocks of back-to-back calls (each warm). Target: a speed-up of "
            f"{_paper.TARGET_FACTOR:g}x the paper's. The batched table runs many trajectories at once: MuJoCo "
            "multi-threaded (one thread per core) against the `vmap`ped emulator; its target is a batched "
            "speed-up of at least 5x the one-trajectory one. Its GFLOP/s count the network's multiply-adds; "
            "the float32 2048x2048 matrix multiply in JAX shows what this machine can do."),
        "",
        _prose(
            "MuJoCo runs as a user who wants speed would run it: its Euler integrator (implicit in the joint "
            "damping), contacts only where bodies can touch, no sensors or rendering, one `mujoco.rollout` "
            "call for the whole motion. The emulator is one `jax.jit`-compiled `lax.scan` over the super "
            "timesteps, compile time reported separately. The dolphin's physical model is our JAX simulator, "
            "timed the same way, with no batched line (1,024 trajectories would take minutes)."),
        "",
    ]
    for command, machine, rows in _runs(result, result["rows"] + result.get("batched", [])):
        single = [r for r in rows if r.get("trajectories", 1) == 1 and "single_speedup" not in r]
        batched = [r for r in rows if "single_speedup" in r]
        text += [_run_header(command, machine), ""]
        if single:
            steps = single[0].get("physical_steps", result["physical_steps"])
            repeats = single[0].get("repeats", result["repeats"])
            caption = f"{steps:,} physical timesteps ({steps * result['dt']:g} s of motion), medians of {repeats} repeats."
            text += [caption, "", _table(
                         ["model", "emulator", "physical ms", "emulator ms", "compile s", "speed-up",
                          "paper physical s", "paper emulator s", "paper speed-up", "target", "met"],
                         [_table2_row(r) for r in single]), ""]
        is_latest = command == result["command"] and machine is result["machine"]
        if batched:
            first, cores = batched[0], (machine or result["machine"])["cores"]
            caption = (f"Batched: {first['trajectories']:,} trajectories of {first['physical_steps']:,} physical "
                       f"steps, MuJoCo on {cores} threads.")
            text += [caption, "", _table(
                         ["model", "emulator", "MuJoCo ms", "emulator ms", "compile s", "speed-up",
                          "one-trajectory speed-up", "ratio", "emulator GFLOP/s", "matmul GFLOP/s",
                          "met (ratio >= 5)"],
                         [[b["model"], f"N^{b['n']}", b["physical_seconds"] * 1e3, b["emulator_seconds"] * 1e3,
                           b["compile_seconds"], b["speedup"], b["single_speedup"], b["speedup"] / b["single_speedup"],
                           b["gflops"], result.get("matmul_gflops") if is_latest else None,
                           b["speedup"] >= 5 * b["single_speedup"]] for b in batched]), ""]
        elif is_latest and result.get("matmul_gflops"):
            text += [f"Float32 2048x2048 matrix multiply in JAX, this run: {result['matmul_gflops']:.0f} GFLOP/s.", ""]
    return "\n".join(text)


def _table2_row(r: dict) -> list:
    column = r["n"] if "variant" not in r else f"{r['n']}+{r['variant']}"  # the paper's column
    paper = _paper.paper_speedup(r["model"], column)
    target = None if paper is None else _paper.TARGET_FACTOR * paper
    seconds = _paper.TABLE2_SECONDS.get(r["model"], {})
    return [r["model"], f"N^{r['n']}" + (f" + {r['variant']}" if "variant" in r else ""), r["physical_seconds"] * 1e3,
            r["emulator_seconds"] * 1e3, r["compile_seconds"], r["speedup"], seconds.get("physical"),
            seconds.get(column), paper, target, None if target is None else r["speedup"] >= target]


def _fig12_section(result: dict, relative) -> str:
    text = [
        "## Fig. 12: fidelity over 60 s",
        "",
        _prose(
            f"{result['trials']} trials. Pendulum joints start at rest, each angle uniform in [-pi/2, pi/2]; "
            "active models get fresh smooth random torques (never the training controls), held over each super "
            "timestep on both sides. The error is |emulated - physical| (hinge angles wrapped), averaged over "
            "the trials and all state variables. The paper's errors stay small and nearly flat across super "
            f"timesteps; the targets are a mean of at most {_paper.FIG12_MAX_MEAN_ERROR} and a largest/smallest "
            f"ratio across super timesteps of at most {_paper.FIG12_MAX_SPREAD}."),
        "",
        _prose(
            "The dolphin swims from rest with fresh typical strokes; its error is in world coordinates (m, m/s, "
            "so it grows as the bodies drift apart), its shape error the mean |spring length| deviation from the "
            f"physical model's (bound {_paper.DOLPHIN_SHAPE_BOUND:g} m). The lander and truck trials run again "
            f"{result.get('far_distance', 100):g} m away, turned by a random heading: with `T_0` the emulator's "
            "far animation, moved back, is its near one (`far vs near`: the largest difference of any entry), "
            "and an emulator of the same size trained in world coordinates (without `T_0`) is beside it. "
            "MuJoCo's own far motion differs from its near one where float64 rounding grows through contacts."),
        "",
        f"![Fig. 12]({relative(result['plot'])})",
        "",
    ]
    items = [{"model": m, "n": n, **v} for m, by_n in result["models"].items() for n, v in by_n.items()]
    for command, machine, group in _runs(result, items):
        rows, shape_rows, frame_rows, group_rows = [], [], [], []
        by_model: dict[str, list[dict]] = {}
        for v in group:
            by_model.setdefault(v["model"], []).append(v)
        for model, vs in by_model.items():
            vs = sorted(vs, key=lambda v: int(v["n"]))
            errors = [v["mean_abs_error"] for v in vs]
            spread = max(errors) / min(errors) if len(errors) > 1 else None
            targeted = model in _paper.FIG12_TARGET_MODELS
            for v in vs:
                rows.append([model, f"N^{v['n']}", v["mean_abs_error"], v["curve"][-1],
                             v["mean_abs_error"] <= _paper.FIG12_MAX_MEAN_ERROR if targeted else None, spread,
                             None if (spread is None or not targeted) else spread <= _paper.FIG12_MAX_SPREAD])
                if "shape_error" in v:
                    for label, r in ((f"N^{v['n']}", v), (f"N^{v['n']} + regularisation", v.get("regularised"))):
                        if r is not None:
                            shape_rows.append([model, label, r["mean_abs_error"], r["curve"][-1], r["shape_error"],
                                               r["shape_error"] <= _paper.DOLPHIN_SHAPE_BOUND])
                if "far" in v:
                    world = v["world_frame"]
                    frame_rows.append([model, f"N^{v['n']}", v["mean_abs_error"], v["far"]["mean_abs_error"],
                                       v["far"]["emulator_far_vs_near"], v["far"].get("physics_far_vs_near"),
                                       world["near"]["mean_abs_error"], world["far"]["mean_abs_error"],
                                       world["far"]["emulator_far_vs_near"]])
                    group_rows += [[model, f"N^{v['n']}", g, e] for g, e in v.get("groups", {}).items()]
        seconds = group[0]["times"][-1] if group[0].get("times") else result["seconds"]
        text += [_run_header(command, machine), "", f"Trials of {seconds:g} s.", "",
                 _table(["model", "emulator", "mean abs error (0-60 s)", "error at 60 s",
                         f"<= {_paper.FIG12_MAX_MEAN_ERROR}", "largest / smallest", f"<= {_paper.FIG12_MAX_SPREAD}"],
                        rows), ""]
        if shape_rows:
            text += ["The dolphin's shape:", "",
                     _table(["model", "emulator", "mean abs error (0-60 s)", "error at 60 s", "shape error m",
                             f"<= {_paper.DOLPHIN_SHAPE_BOUND:g}"], shape_rows), ""]
        if frame_rows:
            text += ["### Free bodies: what the local frame `T_0` buys", "",
                     _table(["model", "emulator", "with T_0: error near", "error far", "emulator far vs near",
                             "MuJoCo far vs near", "without T_0: error near", "error far", "emulator far vs near"],
                            frame_rows), ""]
        if group_rows:
            text += [("Per state group, with `T_0`, near, in each group's unit (orientation: the angle between "
                      "emulated and physical):"), "",
                     _table(["model", "emulator", "group", "mean abs error"], group_rows), ""]
    return "\n".join(text)


def _train_section(result: dict, relative) -> str:
    rows = [[r["model"], f"N^{r['n']}", r["examples"], r["hidden"], r["method"], r["epochs"], r["data_seconds"],
             r["train_seconds"], r["validation_loss"],
             r["train_seconds"] <= _paper.TRAIN_MAX_SECONDS if r["model"].startswith("pendulum") else None,
             (r.get("trained_on") or {}).get("date")]
            for r in result["rows"]]
    return "\n".join([
        "## Training time",
        "",
        _prose(
            "Wall time to sample the data and to train each benchmark emulator, compilation included, as "
            "measured when it was trained (the `trained` column; `--retrain` measures again). Validation loss: "
            "the mean squared error of the normalised state change. Target: each pendulum emulator within "
            f"{_paper.TRAIN_MAX_SECONDS:g} s on 2 cores."),
        "",
        _source(result),
        "",
        _table(["model", "emulator", "examples", "hidden", "method", "epochs", "sampling s", "training s",
                "validation loss", f"<= {_paper.TRAIN_MAX_SECONDS:g} s", "trained"], rows),
        "",
    ])


def _control_section(result: dict, relative) -> str:
    p = _paper
    tasks = [{"name": name, **t} for name, t in result["tasks"].items()]
    text = [
        "## Controller synthesis (paper sec. 6)",
        "",
        _prose(
            "Each task's example goal: synthesis by backpropagation through the emulator (Levenberg-Marquardt "
            "on the sum-of-squares objectives; `dolphin-swim`, which is not one, by the paper's gradient descent "
            "with momentum), replayed on the physical model open loop (the paper's protocol) and closed loop "
            "(re-planned from the physical state, warm-started). Seconds exclude compilation, given beside them; "
            "the compiled function takes the goal as an argument, so later goals compile nothing. Targets: "
            f"iterations within the paper's, wall time with compilation <= {p.CONTROL_MAX_SECONDS:g} s, "
            f"random goals met on physics >= {p.CONTROL_MIN_SUCCESS:.0%} (closed loop counted)."),
        "",
        _prose(
            "The gradient-free baselines optimise the same objective and parametrisation on the physical model "
            "from the same start, each evaluation one whole physical animation, until they reach the value "
            "BPTT's closed-loop controller reached on physics or their budget ends; they are timed on the way "
            "to the open-loop value too. The speed-up is the fastest baseline's seconds to BPTT's value over "
            f"BPTT's seconds (closed loop: every re-plan and physical step), target >= {p.CONTROL_MIN_SPEEDUP:g}x."),
        "",
    ]
    fig = result.get("fig14")
    for command, machine, group in _runs(result, tasks):
        rows, goal_rows, base_rows = [], [], []
        for t in group:
            name, s = t["name"], t["synthesis"]
            wall = s["seconds"] + s["compile_seconds"]
            closed = t["closed_loop"] or {}
            rows.append([name, s["iterations"], p.CONTROL_PAPER_ITERATIONS.get(name),
                         s["iterations"] <= t["paper_iterations"], s["seconds"], s["compile_seconds"], wall,
                         wall <= p.CONTROL_MAX_SECONDS, s["objective"], t["open_loop"]["objective"],
                         t["open_loop"]["met"], closed.get("objective"), closed.get("met"), closed.get("seconds")])
            g = t["random_goals"]
            goal_rows.append([name, g["count"], g["open_loop_met"], g["closed_loop_met"],
                              g["closed_loop_met"] >= p.CONTROL_MIN_SUCCESS * g["count"], g["median_iterations"],
                              g["max_iterations"], g["median_seconds"], g["median_compile_seconds"],
                              g["median_closed_loop_seconds"],
                              ", ".join(f"{k} {v:g}" for k, v in t["tolerances"].items())])
            for loop, target in t["baseline_targets"].items():
                sp = t["speedups"][loop]
                base_rows.append([name, f"BPTT, {loop}", target["objective"], target["seconds"], None, None, None,
                                  None, None, (">" if sp["lower_bound"] else "") + f"{sp['speedup']:,.0f}x "
                                  + ("(met)" if sp["speedup"] >= p.CONTROL_MIN_SPEEDUP else "(**missed**)")
                                  + (f" vs {sp['best_baseline']}" if sp["best_baseline"] else "")])
            for b, r in t["baselines"].items():
                cells = []
                for loop in t["baseline_targets"]:
                    m = r["milestones"][loop]
                    cells += [m["evaluations"], m["seconds"]]
                cells += [None] * (4 - len(cells))
                base_rows.append([name, b, r["best"], r["seconds"], r["evaluations"], *cells, None])
        settings = group[0].get("settings") or {k: result[k] for k in ("replan_every", "replan_iterations",
                                                                        "baseline_budget")}
        budget = settings["baseline_budget"]
        text += [
            _run_header(command, machine),
            "",
            (f"Closed loop: re-planned every {settings['replan_every']} super step(s), "
             f"{settings['replan_iterations']} iterations each. Baseline budget: {budget['evaluations']:,} "
             f"evaluations or {budget['seconds']:g} s."),
            "",
            _table(["task", "iterations", "paper", "met", "seconds", "compile s", "with compile s",
                    f"<= {p.CONTROL_MAX_SECONDS:g} s", "J emulator", "J physics (open)", "goal met (open)",
                    "J physics (closed)", "goal met (closed)", "closed-loop s"], rows),
            "",
            "Random goals (seeded; goal ranges in `neuroanimator/control/tasks/`):",
            "",
            _table(["task", "goals", "met open loop", "met closed loop", "met", "median iterations",
                    "max iterations", "median s", "median compile s", "median closed-loop s", "tolerances"],
                   goal_rows),
            "",
            "Gradient-free baselines on physics:",
            "",
            _table(["task", "method", "J on physics (best)", "seconds", "evaluations", "evaluations to open-loop J",
                    "seconds to open-loop J", "evaluations to closed-loop J", "seconds to closed-loop J",
                    "BPTT speed-up"], base_rows),
            "",
        ]
        if fig and any(t["name"] == FIG14_TASK for t in group):
            text += _fig14(fig, relative)
    for name, t in result["tasks"].items():
        if t.get("files", {}).get("video"):
            text.append(f"- `{name}`: [video]({relative(t['files']['video'])}) (physical replay left, emulated "
                        f"plan right), [convergence]({relative(t['files']['convergence'])})")
    text.append("")
    return "\n".join(text)


def _fig14(fig: dict, relative) -> list[str]:
    return [
        f"### Fig. 14: gradient descent with and without momentum ({FIG14_TASK})",
        "",
        _prose(
            "The paper's rates (eta 1.0 plain, 1.5 with momentum alpha 0.5) fit its objective's scale, not ours, "
            "so each rule ran at a range of rates; shown are the best plain run, momentum at 1.5x its rate (the "
            "paper's ratio), the best momentum run, and Levenberg-Marquardt. Lowest objective per rate: "
            + ", ".join(f"{k}: {_fmt(v)}" for k, v in fig["rates_tried"].items()) + "."),
        "",
        f"![Fig. 14]({relative(fig['plot'])})",
        "",
        _table(["run", "J at start", "J after 10", "J after 20", "lowest J"],
               [[k, v[0], v[min(10, len(v) - 1)], v[min(20, len(v) - 1)], min(v)] for k, v in fig["runs"].items()]),
        "",
    ]


def _selection(windows: dict) -> str:
    select = windows.get("select")
    if select == "swim":
        return ("keeps the epoch (0: before rollout training) whose distance swum over the free validation runs is "
                "nearest the physical one")
    if select == "targets":
        return ("keeps the epoch (0: before rollout training) whose distance swum and shape over the free "
                "validation runs are nearest both targets: the score is the worse as a fraction of its allowance, "
                f"max(|emulated / physical - 1| / {_paper.DOLPHIN_FORWARD_TOLERANCE:g}, shape error / "
                f"{_paper.DOLPHIN_SHAPE_BOUND:g} m), below 1 where both are met")
    return "keeps the epoch of its lowest validation loss on the windows"


def _seeds_sentence(result: dict) -> str:
    seeded = [k for k in result["fidelity"] if "-step" in k and k.startswith("hierarchical")
              and k.endswith("+regularisation")]
    if len(seeded) < 2:
        return ""
    f = [result["fidelity"][k] for k in seeded]
    return _prose(
        f"The rollout-trained hierarchy with regularisation, trained with {len(seeded)} seeds: forward ratio "
        + ", ".join(_fmt(x["forward_ratio"]) for x in f) + "; shape error "
        + ", ".join(_fmt(x["shape_error"]) for x in f) + " m; state error "
        + ", ".join(_fmt(x["mean_abs_error"]) for x in f) + ".")


def _dolphin_section(result: dict, relative) -> str:
    p = _paper
    plain, regularised = p.paper_speedup("dolphin", 50), p.paper_speedup("dolphin", "50+regularisation")
    time_rows, fid_rows, train_rows = [], [], []
    for name, t in result["timing"].items():
        paper = regularised if name.endswith("+regularisation") else plain
        assert paper is not None  # the paper has both dolphin rows
        target = p.TARGET_FACTOR * paper
        time_rows.append([name, t["physical_seconds"] * 1e3, t["emulator_seconds"] * 1e3, t["compile_seconds"],
                          t["speedup"], paper, target, t["speedup"] >= target])
    for name, f in result["fidelity"].items():
        fid_rows.append([name, f["mean_abs_error"], f["shape_error"], f["shape_error"] <= result["shape_bound"],
                         float(np.mean(f["forward_physical"])), float(np.mean(f["forward_emulated"])),
                         f["forward_ratio"], abs(f["forward_ratio"] - 1) <= p.DOLPHIN_FORWARD_TOLERANCE,
                         *([f["start_heading_ratio"], float(np.median(f["heading_error_degrees"]))]
                           if "start_heading_ratio" in f else [None, None])])
    for name, t in result["training"].items():
        r = t.get("rollout")
        train_rows.append([name, "earlier run" if t.get("cached") else "this run", t["train_seconds"], t["epochs"],
                           t["validation_loss"],
                           *([r["epochs"], r["initial_validation_loss"], r["validation_loss"], r["best_epoch"],
                              r["scores"][r["best_epoch"]] if r.get("scores") else None,
                              f"{_fmt(min(r['scores']))}-{_fmt(max(r['scores']))}" if r.get("scores") else None]
                             if r else [None] * 6)])
    windows = result["data"]["windows"]
    tuned = [t["rollout"] for t in result["training"].values() if "rollout" in t]
    seeds = _seeds_sentence(result)
    video = result.get("files", {}).get("video")
    rollout = [] if not tuned else [_prose(
        f"The {tuned[0]['rollout_steps']}-step emulators spent {1 - result['rollout_share']:.0%} of their time on "
        f"one-step training with noise injection, then {result['rollout_share']:.0%} on rollout training through "
        f"their regularisation steps, on {windows['count']:,} windows of {windows['runs']} swimming runs of "
        f"{windows['seconds']:g} s. Each {_selection(windows)}; {windows.get('validation_runs', '-')} validation "
        f"runs of {windows.get('validation_seconds', 0):g} s, a stream of their own, not the trials."), ""]
    return "\n".join([
        "## The dolphin (paper sec. 3.3, 5.3)",
        "",
        _source(result),
        "",
        _prose(
            f"Physical model: our JAX mass-spring dolphin, {result['physical_us_per_step']:.0f} us a step. The "
            f"emulators are all `N^{result['n']}`, trained on the same {result['examples']:,} examples for "
            f"{result['train_seconds']:g} s of wall time each; a hierarchical one's validation loss is the mean "
            "over its 7 networks. Emulators trained in an earlier run of this command come from its cache, "
            "with the training figures of that run. `+regularisation`: with the regularisation steps after every "
            "emulation step."),
        "",
        _table(["emulator", "trained in", "training s", "epochs (all)", "one-step validation loss", "rollout epochs",
                "rollout loss before", "rollout loss kept", "epoch kept", "score kept", "scores"], train_rows),
        "",
        *rollout,
        _prose("Table 2 (20,000 physical steps, one trajectory; paper: 63.00 s physical, 0.95 s `N^50`, 2.48 s "
               f"with regularisation). Target: {p.TARGET_FACTOR:g}x the paper's speed-up."),
        "",
        _table(["emulator", "physical ms", "emulator ms", "compile s", "speed-up", "paper speed-up", "target",
                "met"], time_rows),
        "",
        _prose(
            f"Fidelity over {result['seconds']:g} s of swimming with typical strokes from rest ({result['trials']} "
            "trials): state error (m, m/s, world frame), shape error (bound "
            f"{result['shape_bound']:g} m), and the forward distance, the centre of mass's travel along the body's "
            f"own forward axis summed over the super steps (target: within "
            f"{p.DOLPHIN_FORWARD_TOLERANCE:.0%} of the physical model's). The trials turn, so two measures of "
            "turning are beside it: the ratio of the displacements along the start heading, and the median "
            "angle between the emulated and physical forward axes at the end."),
        "",
        _table(["emulator", "state error", "shape error m", f"<= {result['shape_bound']:g}", "forward physical m",
                "forward emulated m", "ratio", f"within {p.DOLPHIN_FORWARD_TOLERANCE:.0%}", "start-heading ratio",
                "heading error deg"], fid_rows),
        "",
        *([seeds, ""] if seeds else []),
        *([(f"Video: [physical left, {result['files'].get('video_emulator', 'an emulator')} right]"
            f"({relative(video)})"), ""] if video else []),
    ])


def _kill_training_section(result: dict, relative) -> str:
    s, ref, killed = result["settings"], result["reference"], result["killed_run"]
    rows = [
        ["kills (before the first checkpoint)", f"{result['kills']} ({result['kills_before_first_checkpoint']})"],
        ["checkpoint versions loaded while running", result["checkpoint_versions_loaded"]],
        ["corrupt files", result["corrupt_files"]],
        ["completed epochs lost", result["lost_epochs"]],
        ["epochs redone (cut off by a kill before their checkpoint)", result["redone_epochs"]],
        ["temporary files left at the end", len(result["temp_files_at_end"])],
        ["final arrays equal to the unkilled run's", (f"{result['arrays_equal']} (largest difference "
                                                      f"{_fmt(result['max_abs_difference'])})")],
        ["loss history equal", result["history_equal"]],
        ["wall time, unkilled / killed (s)", (f"{_fmt(ref['wall_s'])} / {_fmt(killed['wall_s'])} "
                                              f"in {killed['processes']} processes")],
    ]
    return "\n".join([
        "## Kill-proof training",
        "",
        _run_header(result["command"], result.get("machine")),
        "",
        _prose(f"A {s['model']} N^{s['n']} emulator ({s['examples']:,} examples, {s['hidden']} hidden units, "
               f"{s['method']}, {ref['epochs']} epochs) trained with `neuroanimator train`, killed with SIGKILL "
               "at random moments (inside epochs and inside checkpoint writes) and resumed with `--resume` each "
               "time, against an unkilled run of the same seed. The checkpoint is written atomically after "
               "every epoch."),
        "",
        _table(["measure", "value"], rows),
        "",
    ])


_SECTIONS = {"table2": _table2_section, "fig12": _fig12_section, "train": _train_section,
             "control": _control_section, "dolphin": _dolphin_section, "kill_training": _kill_training_section}


def load_results(folder: str | Path) -> dict[str, dict]:
    results = {}
    for name in RESULT_NAMES:
        path = Path(folder) / f"{name}.json"
        if path.exists():
            results[name] = json.loads(path.read_text())
    return results


def write_report(folder: str | Path, report_path: str | Path) -> Path:
    """Rebuild the report at `report_path` from the results in `folder`."""
    report_path = Path(report_path)
    base = report_path.resolve().parent

    def relative(path):
        return os.path.relpath(Path(path).resolve(), base)

    results = load_results(folder)
    parts = [
        "# Benchmarks",
        "",
        _prose(
            f"Generated by `neuroanimator bench` from the result files in `{relative(folder)}/`; rerun a command "
            "to refresh its section. Every table comes from one run on one machine, named above it: a run over "
            "some models or tasks keeps the other rows of an earlier run, in tables of their own. The paper's "
            "figures (NeuroAnimator, SIGGRAPH 1998) are beside ours."
            + (f" What the results mean, and the choices they led to: [docs/design.md]({relative(DESIGN_DOC)})."
               if DESIGN_DOC.exists() else "")),
        "",
    ]
    if not results:
        parts.append("No results yet: run `neuroanimator bench table2` and `neuroanimator bench fig12`.\n")
    for name in RESULT_NAMES:
        if name in results:
            parts.append(_SECTIONS[name](results[name], relative))
    atomic_write_bytes(report_path, "\n".join(parts).encode())
    return report_path
