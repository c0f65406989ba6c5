"""`BENCHMARKS.md`, regenerated from the result files in the benchmark folder.

Each `bench` command writes its own `<name>.json` (results, the command, the machine, the
date); the report is rebuilt from all of them, so running one benchmark keeps the others'
last results.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .._io import atomic_write_bytes
from . import _paper

RESULT_NAMES = ("table2", "fig12", "train", "dolphin", "control")

_PHYSICS_NOTE = """\
The physical model is timed as a user who wants speed would run it: MuJoCo's Euler
integrator (the cheapest that is stable at the pinned `dt` = 0.01 s; implicit in the joint
damping), contacts disabled on the pendulums (nothing can touch) and reduced to what must
touch on the lander (four foot pads and the hull) and the truck (one sphere per wheel
against the ground, chassis-wheel pairs excluded), no sensors, no rendering, called through
`mujoco.rollout` (one call for the whole motion; multi-threaded over a batch, one thread per
core). The emulator is one `jax.jit`-compiled `lax.scan` over the super timesteps (`vmap`
over a batch), weights compiled in as constants, inputs already in JAX arrays; compile time
is reported separately. Both are timed in the same run: medians of back-to-back repeats in alternating blocks (each side warm).
The dolphin's physical model is our own JAX simulator (linearised backward Euler, one jitted
`lax.scan`, see the dolphin section), timed the same way; there is no batched line for it
(1,024 trajectories of 2,000 of its steps would take minutes)."""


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


def _machine_line(machine: dict) -> str:
    libs = ", ".join(f"{k} {v}" for k, v in machine["libraries"].items() if v)
    return (f"{machine['cores']} cores, {machine['cpu']}, {machine['platform']}, Python {machine['python']}, "
            f"JAX device {machine['jax_device']}; {libs}; run {machine['date']}.")


def _source(result: dict) -> str:
    return f"Command: `{result['command']}`  \nMachine: {_machine_line(result['machine'])}"


def _other_commands(result: dict, rows) -> list[str]:
    """Lines naming the earlier commands that produced some of the rows (a run over some
    models keeps the other models' rows)."""
    others: dict[str, list[str]] = {}
    for r in rows:
        command = r.get("command") or result["command"]
        if command != result["command"] and r["model"] not in others.setdefault(command, []):
            others[command].append(r["model"])
    return [f"Rows for {', '.join(models)}: from `{command}` (an earlier run; see its git history for its machine)."
            for command, models in others.items()] + ([""] if others else [])


def _table2_section(result: dict, relative) -> str:
    rows = []
    for r in result["rows"]:
        column = r["n"] if "variant" not in r else f"{r['n']}+{r['variant']}"  # the paper's column
        paper = _paper.paper_speedup(r["model"], column)
        target = None if paper is None else _paper.TARGET_FACTOR * paper
        rows.append([
            r["model"], f"N^{r['n']}" + (f" + {r['variant']}" if "variant" in r else ""), r["physical_seconds"] * 1e3,
            r["emulator_seconds"] * 1e3, r["compile_seconds"], r["speedup"],
            _paper.TABLE2_SECONDS.get(r["model"], {}).get("physical"), _paper.TABLE2_SECONDS.get(r["model"], {}).get(column),
            paper, target, None if target is None else r["speedup"] >= target,
        ])
    text = [
        "## Table 2: speed",
        "",
        _source(result),
        "",
        f"One trajectory, {result['physical_steps']:,} physical timesteps ({result['physical_steps'] * result['dt']:g} s of motion); "
        f"ours in milliseconds, the paper's (1998 hardware) in seconds. Medians of {result['repeats']} repeats, in alternating blocks.",
        "",
        _table(["model", "emulator", "physical ms", "emulator ms", "compile s", "speed-up",
                "paper physical s", "paper emulator s", "paper speed-up", "target (2.5x paper)", "met"], rows),
        "",
        *_other_commands(result, result["rows"]),
    ]
    if result.get("batched"):
        b_rows = [[b["model"], f"N^{b['n']}", b["trajectories"], b["physical_steps"], b["physical_seconds"] * 1e3,
                   b["emulator_seconds"] * 1e3, b["compile_seconds"], b["speedup"], b["single_speedup"],
                   b["speedup"] / b["single_speedup"], b["gflops"], result["matmul_gflops"],
                   b["speedup"] >= 5 * b["single_speedup"]]
                  for b in result["batched"]]
        text += [
            f"Batched: {result['batched'][0]['trajectories']:,} trajectories at once, MuJoCo multi-threaded "
            f"({result['machine']['cores']} threads) against the `vmap`ped emulator. The target is a batched speed-up of "
            "at least 5x the one-trajectory speed-up. The emulator's rate counts the network's multiply-adds; "
            "beside it, this machine's float32 2048x2048 matrix-multiply rate with JAX, measured in the same run.",
            "",
            _table(["model", "emulator", "trajectories", "steps each", "MuJoCo ms", "emulator ms", "compile s",
                    "speed-up", "one-trajectory speed-up", "ratio", "emulator GFLOP/s", "matmul GFLOP/s",
                    "met (ratio >= 5)"], b_rows),
            "",
        ]
    text += [_PHYSICS_NOTE, ""]
    return "\n".join(text)


def _fig12_section(result: dict, relative) -> str:
    rows, shape_rows = [], []
    for model, by_n in result["models"].items():
        for n, v in by_n.items():
            if "shape_error" in v:
                for label, r in ((f"N^{n}", v), (f"N^{n} + regularisation", v.get("regularised"))):
                    if r is not None:
                        shape_rows.append([model, label, r["mean_abs_error"], r["curve"][-1], r["shape_error"],
                                           r["shape_error"] <= _paper.DOLPHIN_SHAPE_BOUND])
    for model, by_n in result["models"].items():
        errors = {int(n): v["mean_abs_error"] for n, v in by_n.items()}
        spread = max(errors.values()) / min(errors.values()) if len(errors) > 1 else None
        targeted = model in _paper.FIG12_TARGET_MODELS
        for n, v in sorted(by_n.items(), key=lambda kv: int(kv[0])):
            rows.append([model, f"N^{n}", v["mean_abs_error"], v["curve"][-1],
                         v["mean_abs_error"] <= _paper.FIG12_MAX_MEAN_ERROR if targeted else None, spread,
                         None if (spread is None or not targeted) else spread <= _paper.FIG12_MAX_SPREAD])
    frame_rows, group_rows = [], []
    for model, by_n in result["models"].items():
        for n, v in sorted(by_n.items(), key=lambda kv: int(kv[0])):
            if "far" in v:
                world = v["world_frame"]
                frame_rows.append([model, f"N^{n}", v["mean_abs_error"], v["far"]["mean_abs_error"],
                                   v["far"]["emulator_far_vs_near"], v["far"].get("physics_far_vs_near"),
                                   world["near"]["mean_abs_error"],
                                   world["far"]["mean_abs_error"], world["far"]["emulator_far_vs_near"]])
            if "groups" in v and "far" in v:
                group_rows += [[model, f"N^{n}", g, e] for g, e in v["groups"].items()]
    text = [
        "## Fig. 12: fidelity over 60 s",
        "",
        _source(result),
        "",
        f"{result['trials']} trials of {result['seconds']:g} s. Each joint angle starts uniform in [-pi/2, pi/2], "
        "velocities zero; active models get fresh smooth random torques within their limits (never the "
        "training controls), held over each super timestep on both sides. The error is |emulated - physical| "
        "(hinge angles wrapped to (-pi, pi]), averaged over trials and all state variables. The paper reports "
        "errors that stay small and nearly flat across N^25, N^50, N^100; the targets are a mean of at most "
        f"{_paper.FIG12_MAX_MEAN_ERROR} and a largest/smallest ratio across super timesteps of at most "
        f"{_paper.FIG12_MAX_SPREAD}.",
        "",
        f"![Fig. 12]({relative(result['plot'])})",
        "",
        _table(["model", "emulator", "mean abs error (0-60 s)", "error at 60 s", "<= 0.05",
                "largest / smallest", "<= 1.5"], rows),
        "",
        *_other_commands(result, [{"model": m, **v} for m, by_n in result["models"].items() for v in by_n.values()]),
    ]
    if shape_rows:
        text += [
            "The dolphin starts undeformed at rest at the origin, any heading, and swims with typical strokes "
            "(fresh ones; `typical_controls` from the trials' own seed stream). Its error is in world "
            "coordinates (m and m/s over all 138 node positions and velocities, so it grows as the bodies drift "
            "apart); the shape error is the mean |spring length| deviation from the physical model's (m; bound "
            f"{_paper.DOLPHIN_SHAPE_BOUND:g} m, see the dolphin section).",
            "",
            _table(["model", "emulator", "mean abs error (0-60 s)", "error at 60 s", "shape error m",
                    f"<= {_paper.DOLPHIN_SHAPE_BOUND:g}"], shape_rows),
            "",
        ]
    if frame_rows:
        text += [
            "### Free bodies: what the local frame `T_0` buys",
            "",
            "The lander and truck trials start where their training runs start (inside the training range), "
            f"and again from the same states moved {result.get('far_distance', 100):g} m away in a random horizontal "
            "direction and turned by a random heading (controls unchanged: they act in the body frame). "
            "With `T_0` the emulator sees the same local states either way: its far-away animation, moved back, "
            "is its near one to float precision (the `far vs near` columns: the largest difference of any entry "
            "at any time, in m, rad, m/s or rad/s). An emulator of the same size trained in world coordinates "
            "(no `T_0`) has never seen the far states. The errors against MuJoCo (mean abs over all state-change "
            "entries, positions and velocities along and across the physical body's heading, so that they do not "
            "depend on which way the world's axes point) can still differ near and far: MuJoCo's own float64 "
            "rounding at 100 m grows over 60 s of bouncing contacts, so the far physical motion is not exactly "
            "the near one moved.",
            "",
            _table(["model", "emulator", "with T_0: error near", "error far", "emulator far vs near",
                    "MuJoCo far vs near", "without T_0: error near", "error far", "emulator far vs near"],
                   frame_rows),
            "",
            "Per state group, with `T_0`, near, in each group's own unit (orientation: the angle of the rotation "
            "between emulated and physical; hinge angles wrapped):",
            "",
            _table(["model", "emulator", "group", "mean abs error"], group_rows),
            "",
        ]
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
        _source(result),
        "",
        "Wall time to sample the data and to train each benchmark emulator (the ones the tables above use), "
        "compilation included, measured when it was trained (on this machine, at the date given; "
        "`--retrain` measures again). Validation loss is the mean squared error of the normalised state change. "
        f"Target: each pendulum emulator trained within {_paper.TRAIN_MAX_SECONDS:g} s on 2 cores.",
        "",
        _table(["model", "emulator", "examples", "hidden", "method", "epochs", "sampling s", "training s",
                "validation loss", "<= 120 s", "trained"], rows),
        "",
    ])


def _control_section(result: dict, relative) -> str:
    p = _paper
    rows, goal_rows, base_rows = [], [], []
    for name, t in result["tasks"].items():
        s = t["synthesis"]
        wall = s["seconds"] + s["compile_seconds"]
        closed = t["closed_loop"] or {}
        rows.append([name, s["iterations"], p.CONTROL_PAPER_ITERATIONS.get(name), s["iterations"] <= t["paper_iterations"],
                     s["seconds"], s["compile_seconds"], wall, wall <= p.CONTROL_MAX_SECONDS,
                     s["objective"], t["open_loop"]["objective"], t["open_loop"]["met"], closed.get("objective"),
                     closed.get("met"), closed.get("seconds")])
        g = t["random_goals"]
        goal_rows.append([name, g["count"], g["open_loop_met"], g["closed_loop_met"],
                          g["closed_loop_met"] >= p.CONTROL_MIN_SUCCESS * g["count"], g["median_iterations"],
                          g["max_iterations"], g["median_seconds"], g["median_compile_seconds"],
                          g["median_closed_loop_seconds"],
                          ", ".join(f"{k} {v:g}" for k, v in t["tolerances"].items())])
        for loop, target in t["baseline_targets"].items():
            sp = t["speedups"][loop]
            base_rows.append([name, f"BPTT, {loop}", target["objective"], target["seconds"], None, None, None, None,
                              None, (">" if sp["lower_bound"] else "") + f"{sp['speedup']:,.0f}x "
                              + ("(met)" if sp["speedup"] >= p.CONTROL_MIN_SPEEDUP else "(**missed**)")
                              + (f" vs {sp['best_baseline']}" if sp["best_baseline"] else "")])
        for b, r in t["baselines"].items():
            cells = []
            for loop, target in t["baseline_targets"].items():
                m = r["milestones"][loop]
                cells += [m["evaluations"], m["seconds"]]
            cells += [None] * (4 - len(cells))
            base_rows.append([name, b, r["best"], r["seconds"], r["evaluations"], *cells, None])
    commands = sorted({t.get("command", result["command"]) for t in result["tasks"].values()})
    text = [
        "## Controller synthesis (paper sec. 6)",
        "",
        _source(result),
        "",
        *(["Tasks from other runs: " + "; ".join(f"`{c}`" for c in commands if c != result["command"]), ""]
          if len(commands) > 1 else []),
        "Each task's example goal (`neuroanimator control TASK`): synthesis by backpropagation through the "
        "emulator (Levenberg-Marquardt steps on the sum-of-squares objectives; `dolphin-swim`, whose forward "
        "distance is not a sum of squares, the paper's gradient descent with momentum), the controller "
        "replayed on the physical model open loop (the paper's protocol) and closed loop (re-planned from the "
        f"physical state every {result['replan_every']} super step(s), {result['replan_iterations']} iterations "
        "each, warm-started). Seconds exclude compilation, which is reported beside them (with the first "
        f"call's set-up). The compiled function takes the goal (and the start state and step) as arguments, "
        f"so it is compiled once per task and emulator: later goals compile nothing (0 s in the random-goal "
        f"table). Targets: iterations within the paper's, wall time with compilation <= "
        f"{p.CONTROL_MAX_SECONDS:g} s.",
        "",
        _table(["task", "iterations", "paper", "met", "seconds", "compile s", "with compile s", "<= 2 s",
                "J emulator", "J physics (open)", "goal met (open)", "J physics (closed)", "goal met (closed)",
                "closed-loop s"], rows),
        "",
        f"Random goals (seeded; each task's goal range in `neuroanimator/control/_tasks.py`): goals met on the "
        f"physical model, target >= {p.CONTROL_MIN_SUCCESS:.0%} (closed loop counted).",
        "",
        _table(["task", "goals", "met open loop", "met closed loop", "met", "median iterations", "max iterations",
                "median s", "median compile s (once per task)", "median closed-loop s", "tolerances"], goal_rows),
        "",
        f"Gradient-free baselines on the physical model from the same start (zero variables), same objective "
        f"and parametrisation, each evaluation one whole physical animation (CMA-ES evaluates its population "
        f"in one multi-threaded `mujoco.rollout`, the dolphin's in one `vmap`ped JAX simulation). They run until they reach the objective value BPTT's "
        f"closed-loop controller reached on physics, or the budget ({result['baseline_budget']['evaluations']:,} "
        f"evaluations or {result['baseline_budget']['seconds']:g} s), and are timed on the way to the open-loop "
        f"controller's value. BPTT's rows give its objective on physics and its seconds (synthesis; closed loop: "
        f"with every re-plan and physical step); the ratio is the fastest baseline's seconds to the same value over "
        f"BPTT's, compilation excluded from both; target >= {p.CONTROL_MIN_SPEEDUP:g}x.",
        "",
        _table(["task", "method", "J on physics (best)", "seconds", "evaluations", "evaluations to open-loop J",
                "seconds to open-loop J", "evaluations to closed-loop J", "seconds to closed-loop J",
                "BPTT speed-up"], base_rows),
        "",
    ]
    for name, t in result["tasks"].items():
        if t.get("files", {}).get("video"):
            text.append(f"- `{name}`: [video]({relative(t['files']['video'])}) (physical replay left, emulated "
                        f"plan right), [convergence]({relative(t['files']['convergence'])})")
    fig = result.get("fig14")
    if fig:
        text += ["", "### Fig. 14: gradient descent with and without momentum (lander-land)", "",
                 "The paper's rates (eta 1.0 plain, 1.5 with momentum alpha 0.5) fit its objective's scale, not "
                 "ours: each rule ran at each rate below; shown are the best plain run, momentum at 1.5x its rate "
                 "(the paper's ratio), the best momentum run, and Levenberg-Marquardt. Lowest objective per run: "
                 + ", ".join(f"{k}: {_fmt(v)}" for k, v in fig["rates_tried"].items()) + ".", "",
                 f"![Fig. 14]({relative(fig['plot'])})", ""]
        text.append(_table(["run", "J at start", "J after 10", "J after 20", "lowest J"],
                           [[k, v[0], v[min(10, len(v) - 1)], v[min(20, len(v) - 1)], min(v)] for k, v in fig["runs"].items()]))
        text.append("")
    return "\n".join(text)


def _short(name: str) -> str:
    """"hierarchical, noise 0.03, 4-step (seed 1)" -> "hierarchical (seed 1)"."""
    return name.split(",")[0] + (" " + name[name.index("("):] if "(" in name else "")


def _rollout_sentence(result: dict) -> str:
    tuned = {k: v["rollout"] for k, v in result["training"].items() if "rollout" in v}
    if not tuned:
        return ""
    w = result["data"]["windows"]
    share = result["rollout_share"]
    return (f" The {next(iter(tuned.values()))['rollout_steps']}-step ones spent {1 - share:.0%} of that time on "
            f"one-step training with noise injection and {share:.0%} on rollout training, through their "
            f"regularisation steps, on {w['count']:,} windows of {w['runs']} swimming runs of {w['seconds']:g} s "
            f"(sampled in {w['sampling_seconds']:.0f} s); their rollout validation loss, before rollout training -> "
            f"at the epoch kept: "
            + "; ".join(f"{_short(k)} {_fmt(v['initial_validation_loss'])} -> {_fmt(v['validation_loss'])} "
                        f"({v['epochs']} epochs)" for k, v in tuned.items()) + "." + _selection_sentence(w, tuned))


def _selection_sentence(windows: dict, tuned: dict) -> str:
    select = windows.get("select")
    if select not in ("swim", "targets"):
        return " Each kept the epoch of its lowest validation loss." if tuned else ""
    kept = "; ".join(
        f"{_short(k)} epoch {v['best_epoch']} of {v['epochs']} (score {_fmt(v['scores'][v['best_epoch']])}; "
        f"the epochs' scores {_fmt(min(v['scores']))}-{_fmt(max(v['scores']))})" for k, v in tuned.items())
    measure = ("is nearest the physical one, |emulated / physical - 1|" if select == "swim" else
               "and shape are nearest both targets, the worse as a fraction of its allowance, "
               f"max(|emulated / physical - 1| / {_paper.DOLPHIN_FORWARD_TOLERANCE:g}, shape error / "
               f"{_paper.DOLPHIN_SHAPE_BOUND:g} m): below 1, both met")
    return (f" Each kept the epoch (0: before rollout training) whose distance swum over {windows['validation_runs']} "
            f"free validation runs of {windows['validation_seconds']:g} s (a stream of their own, not the trials) "
            f"{measure}: {kept}.")


def _seeds_sentence(result: dict) -> str:
    seeded = [k for k in result["fidelity"] if "-step" in k and k.startswith("hierarchical")
              and k.endswith("+regularisation")]
    if len(seeded) < 2:
        return ""
    f = [result["fidelity"][k] for k in seeded]
    return (f"The rollout-trained hierarchy with regularisation, trained with {len(seeded)} seeds: forward ratio "
            + ", ".join(_fmt(x["forward_ratio"]) for x in f) + "; shape error "
            + ", ".join(_fmt(x["shape_error"]) for x in f) + " m; state error "
            + ", ".join(_fmt(x["mean_abs_error"]) for x in f) + ".")


def _dolphin_section(result: dict, relative) -> str:
    p = _paper
    plain, regularised = p.paper_speedup("dolphin", 50), p.paper_speedup("dolphin", "50+regularisation")
    paper_ratio = {name: regularised if name.endswith("+regularisation") else plain for name in result["timing"]}
    time_rows, fid_rows = [], []
    for name, t in result["timing"].items():
        target = p.TARGET_FACTOR * paper_ratio[name]
        time_rows.append([name, t["physical_seconds"] * 1e3, t["emulator_seconds"] * 1e3, t["compile_seconds"],
                          t["speedup"], paper_ratio[name], target, t["speedup"] >= target])
    for name, f in result["fidelity"].items():
        fid_rows.append([name, f["mean_abs_error"], f["shape_error"], f["shape_error"] <= result["shape_bound"],
                         float(np.mean(f["forward_physical"])), float(np.mean(f["forward_emulated"])),
                         f["forward_ratio"], abs(f["forward_ratio"] - 1) <= 0.1,
                         *([f["start_heading_ratio"], float(np.median(f["heading_error_degrees"]))]
                           if "start_heading_ratio" in f else ["-", "-"])])
    tr = result["training"]
    seeds = _seeds_sentence(result)
    video = result.get("files", {}).get("video")
    return "\n".join([
        "## The dolphin (paper sec. 3.3, 5.3)",
        "",
        _source(result),
        "",
        f"Physical model: our JAX mass-spring dolphin, {result['physical_us_per_step']:.0f} us per step "
        f"(one trajectory, `lax.scan` of linearised backward Euler steps). The emulators are all `N^{result['n']}`, "
        f"trained on the same {result['examples']:,} examples for {result['train_seconds']:g} s of wall time each "
        "(one-step validation loss: " + "; ".join(f"{k} {_fmt(v['validation_loss'])}" for k, v in tr.items())
        + "; the hierarchical one's is the mean over its 7 networks)." + _rollout_sentence(result),
        "",
        "Table 2 (20,000 physical steps, one trajectory; ours in ms, medians in alternating blocks; paper: "
        "63.00 s physical, 0.95 s `N^50`, 2.48 s with regularisation). Target: 2.5x the paper's ratio.",
        "",
        _table(["emulator", "physical ms", "emulator ms", "compile s", "speed-up", "paper speed-up", "target",
                "met"], time_rows),
        "",
        f"Fidelity over {result['seconds']:g} s of swimming with typical strokes from rest ({result['trials']} trials): "
        "mean |state error| (m, m/s, world frame), shape error (mean |spring length| deviation from the physical "
        f"model's, m; bound {result['shape_bound']:g} m: a fifth of a full muscle contraction), and the centre of "
        "mass's forward distance: its travel along the body's own forward axis, summed over the super steps "
        "(target: within 10% of the physical model's). The trials turn (their strokes pitch and roll the body), so "
        "beside it are two measures of turning: the ratio of the displacements along the start heading, and the "
        "median angle between the emulated and physical forward axes at the end.",
        "",
        _table(["emulator", "state error", "shape error m", f"<= {result['shape_bound']:g}", "forward physical m",
                "forward emulated m", "ratio", "within 10%", "start-heading ratio", "heading error deg"], fid_rows),
        "",
        *([seeds, ""] if seeds else []),
        *([f"Video: [physical left, {result['files'].get('video_emulator', 'hierarchical+regularisation')} right "
           "(the emulator with the smallest shape error)]" f"({relative(video)})", ""] if video else []),
    ])


_SECTIONS = {"table2": _table2_section, "fig12": _fig12_section, "train": _train_section,
             "control": _control_section, "dolphin": _dolphin_section}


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
        "Generated by `neuroanimator bench` from the result files in "
        f"`{relative(folder)}/`; rerun a command to refresh its section. The paper's figures "
        "(NeuroAnimator, SIGGRAPH 1998, Table 2 and Fig. 12) are beside ours.",
        "",
    ]
    if not results:
        parts.append("No results yet: run `neuroanimator bench table2` and `neuroanimator bench fig12`.\n")
    for name in RESULT_NAMES:
        if name in results:
            parts.append(_SECTIONS[name](results[name], relative))
    notes = Path(folder) / "NOTES.md"
    if notes.exists():
        parts.append(notes.read_text())
    atomic_write_bytes(report_path, "\n".join(parts).encode())
    return report_path
