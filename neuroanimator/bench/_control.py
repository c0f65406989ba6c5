"""`bench control`: the paper's controller-synthesis results (sec. 6, Fig. 14) for each task:
iterations and wall time of BPTT through the emulator, the controller replayed on the
physical model (open loop, and re-planned), the gradient-free baselines on physics to the
same objective value, success over random goals, and the Fig. 14 convergence plot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..cli._control import replay_summary, result_summary, write_outputs
from ..control import TASKS, get_task
from ..control._baselines import BASELINES, run_baseline
from ..control._solve import TaskProblem, solve
from ..render._plot import plot_convergence
from ._machine import machine_info
from ._suite import default_spec, trained_emulator

GOAL_SEED_OFFSET = 7000  # random goals use seed + this: a stream no emulator's data uses
FIG14_TASK = "lander-land"


def _emulator(options, task):
    spec = default_spec(task.model, task.n, seed=options.seed, **{**task.emulator, **options.overrides})
    return trained_emulator(spec, options.cache, retrain=options.retrain, progress=options.progress)


def _random_goals(options, task, problem_factory, count, replan_every, replan_iterations, progress):
    rng = np.random.default_rng(options.seed + GOAL_SEED_OFFSET)
    rows = []
    for _ in tqdm(range(count), desc=f"{task.name} goals", unit="goal", disable=not progress):
        goal = task.goal_sampler(rng)
        problem = problem_factory(goal)
        r = solve(task, problem.model, problem.emulator, goal, replan_every=replan_every,
                  replan_iterations=replan_iterations, progress=False, problem=problem)
        rows.append({"goal": goal.tolist(), "iterations": r.synthesis.iterations,
                     "succeeded_on_emulator": r.synthesis.succeeded, "seconds": r.synthesis.seconds,
                     "compile_seconds": problem.compile_seconds,
                     "open_loop": replay_summary(r.open_loop),
                     # open loop only (replan_every 0): the closed-loop columns repeat it
                     "closed_loop": replay_summary(r.closed_loop or r.open_loop)})
    return {
        "count": count,
        "open_loop_met": sum(r["open_loop"]["met"] for r in rows),
        "closed_loop_met": sum(r["closed_loop"]["met"] for r in rows),
        "median_iterations": float(np.median([r["iterations"] for r in rows])),
        "max_iterations": int(max(r["iterations"] for r in rows)),
        "median_seconds": float(np.median([r["seconds"] for r in rows])),
        "median_compile_seconds": float(np.median([r["compile_seconds"] for r in rows])),
        "median_closed_loop_seconds": float(np.median([r["closed_loop"]["seconds"] for r in rows])),
        "goals": rows,
    }


def fig14(options, emulator, model, *, iterations: int = 60, rates=(3e-5, 1e-4, 3e-4, 1e-3)) -> dict:
    """Paper Fig. 14 on the lander: plain gradient descent against momentum (alpha 0.5).

    The paper's rates (eta 1.0 plain, 1.5 with momentum) belong to its objective's scale, not
    ours, so the plain rate is the best of `rates` (lowest objective after `iterations`) and
    momentum runs at 1.5x it, the paper's ratio; Levenberg-Marquardt is drawn for reference."""
    task = get_task(FIG14_TASK)
    runs = {}
    plain = TaskProblem(task, model, emulator, task.default_goal, "gradient-descent")
    trials = {}
    for eta in rates:
        s = plain.synthesise(learning_rate=eta, iterations=iterations, success=lambda states: False)
        trials[eta] = s.history
    best_eta = min(rates, key=lambda e: min(trials[e]) if trials[e] else np.inf)
    runs[f"gradient descent, eta {best_eta:g}"] = trials[best_eta]
    momentum = TaskProblem(task, model, emulator, task.default_goal, "momentum")
    s = momentum.synthesise(learning_rate=1.5 * best_eta, momentum=0.5, iterations=iterations,
                            success=lambda states: False)
    runs[f"momentum, eta {1.5 * best_eta:g}, alpha 0.5"] = s.history
    lm = TaskProblem(task, model, emulator, task.default_goal, "levenberg-marquardt")
    runs["Levenberg-Marquardt (ours)"] = lm.synthesise(iterations=iterations, success=lambda states: False).history
    path = plot_convergence(runs, options.out / "fig14.png",
                            title="Fig. 14: lander-land, objective on the emulator per iteration")
    return {"rates_tried": {str(k): (min(v) if v else None) for k, v in trials.items()}, "best_rate": best_eta,
            "runs": runs, "plot": str(path)}


def run_control(options, *, tasks=tuple(TASKS), goals: int = 20, replan_every: int = 1, replan_iterations: int = 5,
                baseline_evaluations: int = 5000, baseline_seconds: float = 120.0, baselines=BASELINES,
                video: bool = True) -> dict:
    from ._run import _write

    results = {}
    for name in tasks:
        task = get_task(name)
        emulator, record = _emulator(options, task)
        from ..physics import load_model

        model = load_model(task.model)

        def factory(goal, task=task, model=model, emulator=emulator):
            return TaskProblem(task, model, emulator, goal, task.method)

        problem = factory(task.default_goal)
        main = solve(task, model, emulator, task.default_goal, replan_every=replan_every,
                     replan_iterations=replan_iterations, progress=options.progress, problem=problem)
        entry = result_summary(main)
        entry["emulator"] = {k: record.get(k) for k in ("path", "validation_loss", "train_seconds", "spec")}
        entry["paper_iterations"] = task.paper_iterations
        entry["wall_seconds_with_compile"] = main.synthesis.seconds + main.synthesis.compile_seconds
        if video:
            out = write_outputs(main, problem, options.out / "control" / task.name, fps=30.0, video=True,
                                progress=options.progress, metadata={"emulator": record["path"]})
            entry["files"] = out["files"]
        target = main.open_loop.objective
        entry["baselines"] = {}
        for b in baselines:
            res = run_baseline(b, problem, target, max_evaluations=baseline_evaluations, max_seconds=baseline_seconds,
                               seed=options.seed)
            entry["baselines"][b] = res.to_json()
        reached = [r for r in entry["baselines"].values() if r["reached"]]
        best = min(reached, key=lambda r: r["seconds_to_target"]) if reached else None
        entry["best_baseline"] = None if best is None else best["name"]
        # Against the fastest baseline to the same value; with none there, against the
        # shortest budget spent (a lower bound on the ratio).
        baseline_seconds_used = best["seconds_to_target"] if best else min(r["seconds"] for r in entry["baselines"].values())
        entry["speedup_over_baselines"] = baseline_seconds_used / max(main.synthesis.seconds, 1e-9)
        entry["speedup_is_lower_bound"] = best is None
        entry["random_goals"] = _random_goals(options, task, factory, goals, replan_every, replan_iterations,
                                              options.progress)
        results[name] = entry
        if name == FIG14_TASK:
            results["fig14"] = fig14(options, emulator, model)
    fig = results.pop("fig14", None)
    result = {"command": options.command, "machine": machine_info(), "replan_every": replan_every,
              "replan_iterations": replan_iterations, "baseline_budget": {"evaluations": baseline_evaluations,
                                                                           "seconds": baseline_seconds},
              "tasks": results, "fig14": fig}
    _write(options, "control", result)
    return result


def control_out(options) -> Path:
    return options.out / "control.json"
