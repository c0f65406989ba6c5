"""The controller-synthesis section, with Fig. 14 (gradient descent with and without momentum)."""

from __future__ import annotations

from .. import _paper
from ._format import _fmt, _prose, _run_header, _runs, _table

FIG14_TASK = "lander-land"  # the task `bench control` draws Fig. 14 on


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
            f"random goals met on physics >= {p.CONTROL_MIN_SUCCESS:.0%} (closed loop counted), and open loop "
            "at least " + ", ".join(f"{v} of 20 ({k})" for k, v in p.CONTROL_OPEN_LOOP_TARGETS.items()) + "."),
        "",
        _prose(
            "Corrected: the open-loop controller after up to R replays of it on the physical model (`control "
            "--correct R`, the model-bias correction of Abbeel, Quigley and Ng 2006). Each replay's differences "
            "from the emulator's steps, taken from the replay's own states, are added to the emulated steps, so "
            "that the corrected emulator reproduces the replay; synthesis goes on through it (its gradients the "
            "emulator's, along the real motion), and a replay that does worse than the best is refused and the "
            "step halved. It stops once a replay meets the goal. The controller is still open loop: the physical "
            "model is needed while synthesising, not while it runs. The first replay is the plain open-loop one; "
            "replays counts them all, and seconds include the first synthesis. A task with several emulators "
            "(the seeds after its own) turns to the next while the corrected controller misses the goal, and "
            "that one synthesises and corrects its own plan; the best is kept, its replays and seconds "
            "counting every emulator tried (`emulators tried`: how many goals needed 1, 2, ... of them). A task "
            "that plans on the mean of its emulators (`emulator.Ensemble`, each step the mean of their steps; "
            "`emulator` below) plans, re-plans and corrects on the mean first, then turns to each emulator; "
            "one that plans on each of its emulators (`emulator.Members`: the mean of their objectives, each "
            "on its own emulated animation, the goal met on every one) plans, re-plans and corrects on all of "
            "them at once first, each corrected by the same replays, then turns to each emulator."),
        "",
        _prose(
            "Calibrated: before any goal, the emulator's errors along physical replays of plans for goals of "
            "the task's own seed stream correct every emulated step (`control --calibrate`): their mean at each "
            "super step (`calibrated on R replays`), and where the task keeps a library (`from a library of K "
            "corrected plans`), the plans for many more such goals, each corrected with up to 10 replays until "
            "it met its goal. A plan for a benchmark goal then starts from the controls of the library's plan "
            "for the nearest goal, on the emulator corrected by that plan's last replay; closed-loop re-plans "
            "take the mean alone. No benchmark goal is replayed before its open-loop controller is fixed, and "
            "the library's replays are paid once per task and emulators, like training, outside the seconds."),
        "",
        _prose(
            "The gradient-free baselines optimise the same objective and parametrisation on the physical model "
            "from the same start, each evaluation one whole physical animation, until they reach the lowest "
            "value one of BPTT's controllers reached on physics or their budget ends; they are timed on the way "
            "to each of the others too. The speed-up is the fastest baseline's seconds to BPTT's value over "
            f"BPTT's seconds (closed loop: every re-plan and physical step), target >= {p.CONTROL_MIN_SPEEDUP:g}x."),
        "",
    ]
    fig = result.get("fig14")
    for command, machine, group in _runs(result, tasks):
        rows, goal_rows, base_rows, hard_rows = [], [], [], []
        for t in group:
            name, s = t["name"], t["synthesis"]
            wall = s["seconds"] + s["compile_seconds"]
            closed, corrected = t["closed_loop"] or {}, t.get("corrected") or {}
            rows.append([name, s["iterations"], p.CONTROL_PAPER_ITERATIONS.get(name),
                         s["iterations"] <= t["paper_iterations"], s["seconds"], s["compile_seconds"], wall,
                         wall <= p.CONTROL_MAX_SECONDS, s["objective"], t["open_loop"]["objective"],
                         t["open_loop"]["met"], closed.get("objective"), closed.get("met"), closed.get("seconds"),
                         corrected.get("met"), corrected.get("replays"), corrected.get("seconds")])
            if "hard_goal" in t:
                h = t["hard_goal"]
                hard_rows.append([name, ", ".join(f"{k} {v:g}" for k, v in h["goal"].items()),
                                  h["synthesis"]["iterations"], h["synthesis"]["succeeded_on_emulator"],
                                  ", ".join(f"{k} {v:.3g}" for k, v in h["open_loop"]["errors"].items()),
                                  h["open_loop"]["met"], (h["closed_loop"] or {}).get("met"),
                                  (h.get("corrected") or {}).get("met"), (h.get("corrected") or {}).get("replays")])
            g = t["random_goals"]
            open_target = p.CONTROL_OPEN_LOOP_TARGETS.get(name)
            open_best = max(g["open_loop_met"], g.get("corrected_met", 0))
            tried = g.get("emulators_tried")
            members = len(t.get("emulator", {}).get("members") or [None])
            planner = (f"mean of {members}" if t.get("emulator", {}).get("ensemble") else
                       f"each of {members}" if t.get("emulator", {}).get("each") else
                       "one" if members == 1 else f"one ({members - 1} more for correction)")
            calibration = t.get("emulator", {}).get("calibration")
            if calibration:
                library, shared = calibration.get("library"), _shared_replays(calibration)
                planner += ((f", calibrated on {shared} replays" if shared else "")
                            + (f", from a library of {library['met']} corrected plans" if library else ""))
            goal_rows.append([name, planner, g["count"], g["open_loop_met"], g.get("corrected_met"), g.get("median_replays"),
                              g.get("max_replays"),
                              None if tried is None else " / ".join(str(k) for k in tried), g["closed_loop_met"],
                              None if open_target is None else _open_target_met(g, open_best, open_target),
                              g["closed_loop_met"] >= p.CONTROL_MIN_SUCCESS * g["count"], g["median_iterations"],
                              g["max_iterations"], g["median_seconds"], g["median_compile_seconds"],
                              g["median_closed_loop_seconds"], g.get("median_corrected_seconds"),
                              ", ".join(f"{k} {v:g}" for k, v in t["tolerances"].items())])
            for loop, target in t["baseline_targets"].items():
                sp = t["speedups"][loop]
                base_rows.append([name, f"BPTT, {loop}", target["objective"], target["seconds"], *[None] * 7,
                                  (">" if sp["lower_bound"] else "") + f"{sp['speedup']:,.0f}x "
                                  + ("(met)" if sp["speedup"] >= p.CONTROL_MIN_SPEEDUP else "(**missed**)")
                                  + (f" vs {sp['best_baseline']}" if sp["best_baseline"] else "")])
            for b, r in t["baselines"].items():
                cells = []
                for loop in t["baseline_targets"]:
                    m = r["milestones"][loop]
                    cells += [m["evaluations"], m["seconds"]]
                cells += [None] * (6 - len(cells))
                base_rows.append([name, b, r["best"], r["seconds"], r["evaluations"], *cells, None])
        settings = group[0].get("settings") or {k: result[k] for k in ("replan_every", "replan_iterations",
                                                                        "baseline_budget")}
        budget = settings["baseline_budget"]
        on_miss = [t["name"] for t in group if t.get("replan") == "on-miss"]
        budgets: dict[int, str] = {}  # iterations a re-plan -> the tasks (each records its own)
        for t in group:
            k = t.get("replan_iterations", settings["replan_iterations"])
            budgets[k] = f"{budgets[k]}, {t['name']}" if k in budgets else t["name"]
        text += [
            _run_header(command, machine),
            "",
            (f"Closed loop: re-planned every {settings['replan_every']} super step(s), "
             + ", ".join(f"{k} iterations each" + (f" ({n})" if len(budgets) > 1 else "") for k, n in budgets.items())
             + (" (" + ", ".join(on_miss) + ": only where the plan's emulated rest from the measured state misses "
                "the goal, stopping once it meets it)" if on_miss else "") + "."
             + (f" Corrected: up to {settings['correct']} replays, {settings['correct_iterations']} iterations "
                "each." if settings.get("correct") else "")
             + "".join(f" {t['name']}'s re-planning function (its Jacobian in reverse mode) compiled once before "
                       f"its first closed loop, in {t['replan_compile_seconds']:.2f} s, not counted in the closed-loop "
                       "seconds." for t in group if t.get("replan_compile_seconds"))
             + f" Baseline budget: {budget['evaluations']:,} evaluations or {budget['seconds']:g} s."
             + "".join(f" {t['name']}'s calibration, made once for the task and its emulators before any goal "
                       + _calibration_text(c) + ", is not counted in the seconds, as training is not."
                       for t in group for c in [t.get("emulator", {}).get("calibration")] if c)),
            "",
            _table(["task", "iterations", "paper", "met", "seconds", "compile s", "with compile s",
                    f"<= {p.CONTROL_MAX_SECONDS:g} s", "J emulator", "J physics (open)", "goal met (open)",
                    "J physics (closed)", "goal met (closed)", "closed-loop s", "goal met (corrected)",
                    "replays", "corrected s"], rows),
            "",
            *(["Hard goals (the truck behind its start and turned round, the lander far off and turned round):", "",
               _table(["task", "goal", "iterations (all starts)", "met on emulator", "errors on physics (open)",
                       "met (open)", "met (closed)", "met (corrected)", "replays"], hard_rows), ""]
              if hard_rows else []),
            "Random goals (seeded; goal ranges in `neuroanimator/control/tasks/`):",
            "",
            _table(["task", "emulator", "goals", "met open loop", "met open loop, corrected", "median replays", "max replays",
                    "emulators tried", "met closed loop", "open-loop target met", "closed-loop target met", "median iterations",
                    "max iterations", "median s", "median compile s", "median closed-loop s", "median corrected s",
                    "tolerances"],
                   goal_rows),
            "",
            "Gradient-free baselines on physics:",
            "",
            _table(["task", "method", "J on physics (best)", "seconds", "evaluations", "evaluations to open-loop J",
                    "seconds to open-loop J", "evaluations to closed-loop J", "seconds to closed-loop J",
                    "evaluations to corrected J", "seconds to corrected J", "BPTT speed-up"], base_rows),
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


def _shared_replays(c: dict) -> int:
    """The replays of a calibration's shared part: all of them less its library's."""
    return c["replays"] - (c["library"]["replays"] if c.get("library") else 0)


def _calibration_text(c: dict) -> str:
    """What a task's calibration was made of, in parentheses: the shared part's replays, and
    the library's goals, replays and goals met."""
    library, shared = c.get("library"), _shared_replays(c)
    parts = []
    if shared:
        parts.append(f"{shared} replays of plans for goals of its own"
                     + (", none of them met" if c["goals_met"] == 0 else f", {c['goals_met']} met"))
    if library:
        parts.append(f"a library of plans for {library['goals']:,} more goals of its own, corrected with "
                     f"{library['replays']:,} replays, {library['met']:,} of them met and kept")
    return "(" + "; ".join(parts) + f"; {c['seconds']:.1f} s)"


def _open_target_met(goals: dict, best: int, target: int) -> str:
    """Whether the random goals met open loop reach the target (scaled to their count): "yes"
    where the plain plans do, "yes (corrected)" where only the corrected ones do."""
    needed = target * goals["count"] / 20
    if goals["open_loop_met"] >= needed:
        return "yes"
    return "yes (corrected)" if best >= needed else "**no**"
