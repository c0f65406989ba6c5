"""`bench compile`: what a plan costs before its first iteration.

For each control task, on untrained emulators of the shapes its task emulators have (members,
hidden units, mean of an ensemble, calibration offsets, regularisation steps: the function
synthesis compiles is the same whatever the weights), the seconds `control.compile_synthesis`
takes to trace, compile and first call the synthesis function, with XLA:CPU's elemental
emitters (the synthesis default, `control.SYNTHESIS_COMPILER_OPTIONS`) and with its fusion
emitters (XLA's default, which everything else uses), one iteration's time with each, and the
operations traced. The two settings are timed alternately, medians of the repeats, after the
task's first compilation (`TaskProblem`'s, with the elemental emitters), which is recorded too.
"""

from __future__ import annotations

import time

import jax
import numpy as np
from tqdm.auto import tqdm

from .._checks import Range
from .._errors import NeuroAnimatorError
from ..emulator import Emulator
from ..physics import load_model
from ._machine import machine_info
from ._options import BenchOptions, earlier_result, with_origin, write_result
from ._suite import default_spec

# `run_compile`'s counts, checked by it and used by `neuroanimator bench compile`.
COMPILE_RANGES = {"repeats": Range(1, 100, integer=True), "calls": Range(1, 10_000, integer=True)}
# The emitters timed: `compile_synthesis`'s `compiler_options` (None: the synthesis default).
EMITTERS: dict[str, dict[str, str | bool] | None] = {"elemental": None, "fusion": {}}
TARGET_SECONDS = 2.0  # cold compilation plus a synthesis, per task


def operations(jaxpr) -> int:
    """The equations of a jaxpr, those of the jaxprs inside it (loop bodies, branches) included."""
    count = 0
    for eqn in jaxpr.eqns:
        count += 1
        for value in eqn.params.values():
            for inner in value if isinstance(value, (tuple, list)) else (value,):
                inner = getattr(inner, "jaxpr", inner)  # a closed jaxpr holds its jaxpr
                if hasattr(inner, "eqns"):
                    count += operations(inner)
    return count


def task_skeleton(task, model, seed: int = 0):
    """The emulator `task` plans on, untrained, its calibration offsets (zeros, one set per
    member on `Members`; None where the task is not calibrated) and the members' hidden
    units: `control.planning_emulators` of `members` emulators of the task's training settings."""
    from ..control import calibration_shape, planning_emulators

    config = default_spec(task.model, task.n, seed=seed, **task.emulator.training).config
    members = [Emulator.create(model.layout, task.n, model.dt, hidden=config.hidden, depth=config.depth,
                               activation=config.activation, local_frame=config.local_frame,
                               ceiling=config.ceiling, key=jax.random.PRNGKey(seed + i))
               for i in range(task.emulator.members)]
    planner, _ = planning_emulators(task, members)
    calibration = None
    if task.emulator.calibrate is not None:
        calibration = np.zeros(calibration_shape(task, planner), np.float32)
    return planner, calibration, config.hidden


def time_task(task, *, repeats: int = 3, calls: int = 21, seed: int = 0) -> dict:
    """One task's row (see the module)."""
    from ..control import TaskProblem, compile_synthesis, synthesis_function

    model = load_model(task.model)
    planner, calibration, hidden = task_skeleton(task, model, seed)
    problem = TaskProblem(task, model, planner, task.default_goal, calibration=calibration)
    corrected = calibration is not None
    shape = (problem.emulator, problem.controller, problem.objective_of, problem.method, len(task.goal_names))
    function, _ = synthesis_function(*shape, corrected=corrected)
    args = (np.zeros(problem.controller.shape, np.float32), np.asarray(problem.initial_state, np.float32),
            np.int32(0), np.asarray(problem.goal, np.float32)) + ((calibration,) if corrected else ())
    traced = operations(jax.make_jaxpr(function)(*args).jaxpr)
    timings: dict[str, dict[str, list[float]]] = {k: {"compile_seconds": [], "iteration_seconds": []} for k in EMITTERS}
    for _ in range(repeats):
        for name, options in EMITTERS.items():
            compiled, seconds = compile_synthesis(*shape, corrected=corrected, compiler_options=options)
            timings[name]["compile_seconds"].append(seconds)
            calls_seconds = []
            for _ in range(calls):
                t = time.perf_counter()
                jax.block_until_ready(compiled(*args))
                calls_seconds.append(time.perf_counter() - t)
            timings[name]["iteration_seconds"].append(float(np.median(calls_seconds)))
    medians = {name: {k: float(np.median(v)) for k, v in t.items()} for name, t in timings.items()}
    budget = task.synthesis.iterations
    with_budget = medians["elemental"]["compile_seconds"] + budget * medians["elemental"]["iteration_seconds"]
    return {
        "task": task.name, "model": task.model, "n": task.n, "method": problem.method,
        "members": task.emulator.members, "ensemble": bool(task.emulator.ensemble and task.emulator.members > 1),
        "each": bool(task.emulator.each and task.emulator.members > 1),
        "hidden": hidden, "corrected": corrected, "variables": int(np.prod(problem.controller.shape)), "operations": traced,
        "emitters": medians, "timings": timings, "first_compile_seconds": problem.compile_seconds,
        "budget_iterations": budget,
        "with_budget_seconds": with_budget, "met": bool(with_budget <= TARGET_SECONDS),
    }


def run_compile(options: BenchOptions, *, tasks: tuple[str, ...], repeats: int = 3, calls: int = 21) -> dict:
    """Every task's row (see the module), written to `<out>/compile.json`."""
    from ..control import get_task

    COMPILE_RANGES["repeats"].check("repeats", repeats)
    COMPILE_RANGES["calls"].check("calls", calls)
    if not tasks:
        raise NeuroAnimatorError("bench compile needs at least one task")
    chosen = [get_task(t) for t in tasks]
    rows = [time_task(task, repeats=repeats, calls=calls, seed=options.seed)
            for task in tqdm(chosen, desc="bench compile", unit="task", disable=not options.progress)]
    # the other tasks' rows of the earlier result are kept, each with the run that made it
    earlier = earlier_result(options, "compile")
    kept = [with_origin(r, earlier) for r in earlier.get("rows", []) if r["task"] not in tasks]
    result = {"command": options.command, "machine": machine_info(), "repeats": repeats, "calls": calls,
              "target_seconds": TARGET_SECONDS, "rows": kept + [{"command": options.command, **r} for r in rows]}
    write_result(options, "compile", result)
    return result


def compile_summary(result: dict) -> str:
    """The table `bench compile` prints."""
    lines = [(f"{'task':<16}{'operations':>11}{'compile s':>11}{'fusion s':>10}{'iteration ms':>14}"
              f"{'fusion ms':>11}{'+ budget s':>12}")]
    for r in result["rows"]:
        e, f = r["emitters"]["elemental"], r["emitters"]["fusion"]
        lines.append(f"{r['task']:<16}{r['operations']:>11,}{e['compile_seconds']:>11.2f}{f['compile_seconds']:>10.2f}"
                     f"{e['iteration_seconds'] * 1e3:>14.2f}{f['iteration_seconds'] * 1e3:>11.2f}"
                     f"{r['with_budget_seconds']:>12.2f}")
    return "\n".join(lines)
