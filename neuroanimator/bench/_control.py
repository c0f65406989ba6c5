"""`bench control`: the paper's controller-synthesis results (sec. 6, Fig. 14) for each task:
iterations and wall time of BPTT through the emulator, the controller replayed on the
physical model (open loop, and re-planned), the gradient-free baselines on physics to the
same objective value, success over random goals, and the Fig. 14 convergence plot."""

from __future__ import annotations

from typing import Any

import numpy as np
from tqdm.auto import tqdm

from ..control import (
    BASELINES,
    TaskProblem,
    get_task,
    planning_emulators,
    replay_summary,
    result_summary,
    run_baseline,
    solve,
    task_names,
    write_outputs,
)
from ..emulator import Ensemble, Members
from ..physics import load_model
from ..render import plot_convergence
from ._machine import machine_info
from ._options import earlier_result, write_result
from ._suite import task_calibration, task_emulators

GOAL_SEED_OFFSET = 7000  # random goals use seed + this: a stream no emulator's data uses
FIG14_TASK = "lander-land"


def _emulators(options, task, members: range | None):
    return task_emulators(task, options.cache, seed=options.seed, members=members, overrides=options.overrides,
                          retrain=options.retrain, progress=options.progress, map=options.map)


def _random_goals(options, task, problem_factory, count, progress, **loops):
    rng = np.random.default_rng(options.seed + GOAL_SEED_OFFSET)
    rows, emulators = [], 1
    for _ in tqdm(range(count), desc=f"{task.name} goals", unit="goal", disable=not progress):
        goal = task.goal_sampler(rng)
        problem, members = problem_factory(goal)
        emulators = 1 + len(members)
        r = solve(problem, progress=False, members=members, **loops)
        rows.append({"goal": goal.tolist(), "iterations": r.synthesis.iterations,
                     "succeeded_on_emulator": r.synthesis.succeeded, "seconds": r.synthesis.seconds,
                     "compile_seconds": problem.compile_seconds,
                     "open_loop": replay_summary(r.open_loop),
                     # open loop only (replan_every 0): the closed-loop columns repeat it
                     "closed_loop": replay_summary(r.closed_loop or r.open_loop),
                     "corrected": None if r.corrected is None else replay_summary(r.corrected)})
    corrected = [r["corrected"] for r in rows if r["corrected"] is not None]
    return {
        "count": count,
        "open_loop_met": sum(r["open_loop"]["met"] for r in rows),
        "closed_loop_met": sum(r["closed_loop"]["met"] for r in rows),
        "median_iterations": float(np.median([r["iterations"] for r in rows])),
        "max_iterations": int(max(r["iterations"] for r in rows)),
        "median_seconds": float(np.median([r["seconds"] for r in rows])),
        "median_compile_seconds": float(np.median([r["compile_seconds"] for r in rows])),
        "median_closed_loop_seconds": float(np.median([r["closed_loop"]["seconds"] for r in rows])),
        **({"corrected_met": sum(c["met"] for c in corrected),
            "median_replays": float(np.median([c["replays"] for c in corrected])),
            "max_replays": int(max(c["replays"] for c in corrected)),
            "emulators_tried": [sum(c["members"] == k for c in corrected) for k in range(1, emulators + 1)],
            "median_corrected_seconds": float(np.median([c["seconds"] for c in corrected]))} if corrected else {}),
        "goals": rows,
    }


def fig14(options, emulator, model, *, iterations: int = 60,
          rates=(1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 1e-4, 1e-3)) -> dict:
    """Paper Fig. 14 on the lander: plain gradient descent against momentum (alpha 0.5).

    The paper's rates (eta 1.0 plain, 1.5 with momentum) belong to its objective's scale, not
    ours: each rule runs at each of `rates`, and the plot shows the best plain run, momentum
    at 1.5x that rate (the paper's ratio), the best momentum run, and Levenberg-Marquardt."""
    task = get_task(FIG14_TASK)
    never = lambda states: False
    problems = {m: TaskProblem(task, model, emulator, task.default_goal, m)
                for m in ("gradient-descent", "momentum", "levenberg-marquardt")}
    # One run from the zero controller each, as the paper plots: a given start turns off the
    # task's restarts, which a run that never meets its goal would otherwise go on to.
    zero = np.zeros(problems["momentum"].controller.shape, np.float32)

    def run(method, eta=None):
        return problems[method].synthesise(learning_rate=eta, momentum=0.5, iterations=iterations,
                                           success=never, initial_variables=zero).history

    trials = {(m, eta): run(m, eta) for m in ("gradient-descent", "momentum") for eta in rates}
    lowest = lambda key: min(trials[key], default=np.inf)
    best_plain = min(rates, key=lambda e: lowest(("gradient-descent", e)))
    trials["momentum", 1.5 * best_plain] = run("momentum", 1.5 * best_plain)
    best_momentum = min((e for m, e in trials if m == "momentum"), key=lambda e: lowest(("momentum", e)))
    runs = {
        f"gradient descent, best eta {best_plain:g}": trials["gradient-descent", best_plain],
        f"momentum, eta {1.5 * best_plain:g} (1.5x), alpha 0.5": trials["momentum", 1.5 * best_plain],
        f"momentum, best eta {best_momentum:g}, alpha 0.5": trials["momentum", best_momentum],
        "Levenberg-Marquardt (ours)": run("levenberg-marquardt"),
    }
    path = plot_convergence(runs, options.out / "fig14.png",
                            title="Fig. 14: lander-land, objective on the emulator per iteration")
    return {"rates_tried": {f"{m} {e:g}": lowest((m, e)) for m, e in trials}, "best_rate": best_plain,
            "best_momentum_rate": best_momentum, "runs": runs, "plot": str(path)}


def run_control(options, *, tasks=None, goals: int = 20, replan_every: int = 1, replan_iterations: int | None = None,
                replan: str | None = None, correct: int = 10, correct_iterations: int = 5, baseline_evaluations: int = 20_000,
                baseline_seconds: float = 120.0, baselines=BASELINES, video: bool = True) -> dict:
    """`bench control` over `tasks` (default: every registered task): each goal open loop,
    closed loop (`replan_every`; 0: not; re-planned by the rule `replan` with `replan_iterations`
    a re-plan, None: each task's) and open loop corrected with up to `correct` physical
    replays (0: not)."""
    loops: dict[str, Any] = {"replan_every": replan_every, "replan_iterations": replan_iterations, "replan": replan,
             "correct": correct, "correct_iterations": correct_iterations}
    chosen = [get_task(name) for name in (task_names() if tasks is None else tasks)]  # all known, or stop now
    results = {}
    for task in chosen:
        name = task.name
        # the task's other emulators serve correction and its plans on several: without either, the first only
        several = task.emulator.ensemble or task.emulator.each
        emulators = _emulators(options, task, None if correct or several else range(1))
        record, model = emulators[0][1], load_model(task.model)
        emulator, others = planning_emulators(task, [e for e, _ in emulators])
        calibration, calibrated = task_calibration(task, model, emulator, [r["path"] for _, r in emulators],
                                                   options.cache, seed=options.seed, retrain=options.retrain,
                                                   progress=options.progress)
        # one problem per emulator, each compiled once; the others are the correction's members
        bases = [TaskProblem(task, model, e, task.default_goal, task.synthesis.method,
                             calibration=calibration if e is emulator else None)
                 for e in [emulator, *(others if correct else [])]]
        problem, member_bases = bases[0], bases[1:]

        def factory(goal, task=task, model=model, bases=bases):
            first, *others = (TaskProblem(task, model, b.base_emulator, goal, task.synthesis.method, like=b)
                              for b in bases)
            return first, others

        main = solve(problem, progress=options.progress, members=member_bases, **loops)
        entry = result_summary(main)
        entry["emulator"] = {k: record.get(k) for k in ("path", "validation_loss", "train_seconds", "spec",
                                                         "one_step_seconds", "refinement", "rollout_seconds",
                                                         "rollout_epochs", "rollout_refinement") if k in record}
        entry["emulator"]["members"] = [{k: r.get(k) for k in ("path", "validation_loss", "train_seconds")}
                                        for _, r in emulators]
        entry["emulator"]["ensemble"] = isinstance(emulator, Ensemble)
        entry["emulator"]["each"] = isinstance(emulator, Members)
        if calibrated is not None:
            entry["emulator"]["calibration"] = {k: calibrated[k] for k in ("path", "replays", "seconds", "rms")}
            entry["emulator"]["calibration"]["goals_met"] = sum(g["met"] for g in calibrated["goals"])
            if calibrated.get("library"):
                entry["emulator"]["calibration"]["library"] = calibrated["library"]
        closing = problem.replan_settings(replan, replan_iterations)  # the closed loop's
        entry["replan"], entry["replan_iterations"] = closing.replan, closing.iterations
        entry["replan_compile_seconds"] = problem.replan_compile_seconds  # once, before the first closed loop
        entry["paper_iterations"] = task.paper_iterations
        entry["wall_seconds_with_compile"] = main.synthesis.seconds + main.synthesis.compile_seconds
        if video:
            out = write_outputs(main, problem, options.out / "control" / task.name, fps=30.0, video=True,
                                progress=options.progress, metadata={"emulator": record["path"]})
            entry["files"] = out["files"]
        # The baselines chase the best that BPTT delivered on physics: the lowest objective of
        # its controllers (open loop, closed loop: its time counts the re-plans and physical
        # steps, corrected: its replays), timed on the way where they pass each of the others,
        # so that a ratio with no baseline there is a lower bound over their whole run.
        replays = {"open loop": main.open_loop, **({"closed loop": main.closed_loop} if main.closed_loop else {}),
                   **({"corrected": main.corrected} if main.corrected else {})}
        goal_loop = min(replays, key=lambda k: replays[k].objective)
        entry["baseline_targets"] = {k: {"objective": r.objective, "seconds": r.seconds} for k, r in replays.items()}
        entry["baselines"] = {}
        for b in baselines:
            res = run_baseline(b, problem, replays[goal_loop].objective, max_evaluations=baseline_evaluations,
                               max_seconds=baseline_seconds, seed=options.seed,
                               milestones={k: r.objective for k, r in replays.items()}, map=options.map)
            entry["baselines"][b] = res.to_json()
        entry["speedups"] = {}
        for loop, target in entry["baseline_targets"].items():
            hits = [(r["milestones"][loop]["seconds"], name) for name, r in entry["baselines"].items()
                    if r["milestones"][loop]["seconds"] is not None]
            # Against the fastest baseline to the same value; with none there, against the
            # shortest budget spent (a lower bound on the ratio).
            seconds, best = min(hits) if hits else (min(r["seconds"] for r in entry["baselines"].values()), None)
            entry["speedups"][loop] = {"best_baseline": best, "baseline_seconds": seconds,
                                       "speedup": seconds / max(target["seconds"], 1e-9), "lower_bound": best is None}
        if task.hard_goal is not None:
            hard_problem, hard_members = factory(np.asarray(task.hard_goal))
            hard = solve(hard_problem, progress=False, members=hard_members, **loops)
            entry["hard_goal"] = result_summary(hard)
        entry["random_goals"] = _random_goals(options, task, factory, goals, options.progress, **loops)
        results[name] = entry
        if name == FIG14_TASK:
            results["fig14"] = fig14(options, emulator, model)
    fig = results.pop("fig14", None)
    settings = {**loops, "baseline_budget": {"evaluations": baseline_evaluations, "seconds": baseline_seconds}}
    for entry in results.values():
        entry.update(command=options.command, machine=machine_info(), settings=settings)
    # A run over some tasks keeps the other tasks' last results (each records its own run).
    earlier = earlier_result(options, "control")
    kept = {**earlier.get("tasks", {}), **results}
    result = {"command": options.command, "machine": machine_info(), **settings,
              "tasks": {name: kept[name] for name in task_names() if name in kept},
              "fig14": fig if fig is not None else earlier.get("fig14")}
    write_result(options, "control", result)
    return result


def control_summary(result: dict) -> str:
    """`bench control`'s table on the terminal (`run_control`'s result)."""
    lines = [(f"{'task':<16}{'iterations':>11}{'s':>7}{'compile s':>10}{'open met':>9}{'closed met':>11}"
              f"{'goals open':>11}{'goals closed':>13}{'goals corrected':>16}  vs best baseline (open, closed loop, "
              "corrected)")]
    for name, t in result["tasks"].items():
        s, g = t["synthesis"], t["random_goals"]
        corrected = f"{g['corrected_met']:>13}/{g['count']:<2}" if "corrected_met" in g else f"{'-':>16}"
        lines.append(f"{name:<16}{s['iterations']:>11}{s['seconds']:>7.2f}{s['compile_seconds']:>10.2f}"
                     f"{t['open_loop']['met']!s:>9}{(t['closed_loop'] or {}).get('met')!s:>11}"
                     f"{g['open_loop_met']:>8}/{g['count']:<2}{g['closed_loop_met']:>10}/{g['count']:<2}{corrected}"
                     "  " + ", ".join(f"{'>' if v['lower_bound'] else ''}{v['speedup']:.0f}x"
                                      for v in t["speedups"].values()))
    return "\n".join(lines)
