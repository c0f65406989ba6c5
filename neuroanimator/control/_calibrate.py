"""Calibration of a task's plans on the physical model: the emulator's error at each super step
of the task's horizon, averaged over physical replays of its own plans for goals of a seed
stream of their own, corrects that step of every plan after it (`TaskProblem(calibration=)`).

Correction (`TaskProblem.corrected`) fits the offsets of one goal's replays to that goal; the
calibration is the part of them that every goal shares (a lander's emulator that lifts it too
little through each step of a descent, whatever the spot), learned once per task and emulator
and paid for by its replays, so that a plan for a new goal needs none.

A calibration library (`PlanLibrary`, `CalibrateSettings.library`) keeps what the shared part
misses: the corrected plans of many goals, each with the offsets of its last replay. A plan for
a new goal starts from the controls of the nearest goal's corrected plan, on the emulator
corrected by that plan's offsets, so that it starts on a motion the physics confirmed and is
corrected by errors measured along a motion near its own. Its own goal is never replayed: the
controller is still open loop, the library's replays paid for once per task and emulator."""

from __future__ import annotations

import time

import numpy as np
from tqdm.auto import tqdm

from .._errors import NeuroAnimatorError
from ._refine_settings import CALIBRATE_STREAM, LIBRARY_STREAM, CalibrateSettings
from ._solve import PlanLibrary, TaskProblem, calibration_shape, solve


def calibrate(problem: TaskProblem, settings: CalibrateSettings | None = None, *,
              progress: bool = True) -> tuple[np.ndarray | PlanLibrary, dict]:
    """The calibration `(steps, D)` of `problem`'s task and emulator (the problem uncalibrated;
    its goal is not used; `settings` default `CalibrateSettings()`; on `Members` one per member,
    `(M, steps, D)`), and its record: the goals, each replay's errors and whether it met the
    goal, the seconds, and the calibration's root mean square per change (over the steps and
    members; zeros without goals). With `settings.library`, the calibration is a `PlanLibrary`
    built on it, and the record's `library` says how many of its goals were met, and the
    replays and seconds it took."""
    if problem.calibration is not None:
        raise NeuroAnimatorError("calibrate an uncalibrated problem: its calibration is the replays' errors")
    settings = CalibrateSettings() if settings is None else settings
    task = problem.task
    rng = np.random.default_rng([settings.seed, CALIBRATE_STREAM])
    offsets, rows = [], []
    started = time.perf_counter()
    for _ in tqdm(range(settings.goals), desc=f"{task.name} calibration", unit="goal", disable=not progress):
        goal = task.goal_sampler(rng)
        _, replay = problem.plan_and_replay(goal, progress=False)
        offsets.append(problem.replay_offsets(replay))
        rows.append({"goal": goal.tolist(), "met": bool(replay.met), "errors": replay.errors})
    calibration = (np.mean(offsets, axis=0) if offsets else np.zeros(calibration_shape(task, problem.base_emulator))
                   ).astype(np.float32)
    record = {"settings": settings.to_json(), "goals": rows, "replays": settings.goals,
              "rms": np.sqrt(np.mean(calibration**2, axis=tuple(range(calibration.ndim - 1)))).tolist()}
    if not settings.library:
        return calibration, {**record, "seconds": time.perf_counter() - started}
    library, built = _library(problem, calibration, settings, progress)
    return library, {**record, "replays": settings.goals + built["replays"], "library": built,
                     "seconds": time.perf_counter() - started}


def _library(problem: TaskProblem, calibration: np.ndarray, settings: CalibrateSettings,
             progress: bool) -> tuple[PlanLibrary, dict]:
    """`settings.library` goals planned on `problem`'s emulator calibrated by `calibration`,
    each corrected with up to `settings.replays` replays; those that met their goal kept."""
    task = problem.task
    calibrated = TaskProblem(task, problem.model, problem.base_emulator, task.default_goal, problem.method,
                             calibration=calibration)
    rng = np.random.default_rng([settings.seed, LIBRARY_STREAM])
    goals, offsets, variables = [], [], []
    replays, started = 0, time.perf_counter()
    for _ in tqdm(range(settings.library), desc=f"{task.name} calibration library", unit="goal",
                  disable=not progress):
        goal = task.goal_sampler(rng)
        p = TaskProblem(task, problem.model, problem.base_emulator, goal, problem.method, like=calibrated)
        result = solve(p, correct=settings.replays, progress=False)
        corrected = result.corrected
        assert corrected is not None  # solve(correct=) corrects
        replays += corrected.replays
        if corrected.met:
            goals.append(goal)
            offsets.append(p.replay_offsets(corrected))
            variables.append(corrected.variables)
    if not goals:
        raise NeuroAnimatorError(f"{task.name}: none of the calibration library's {settings.library} goals was met "
                                 f"with {settings.replays} replays: no library to plan from")
    library = PlanLibrary(calibration, np.asarray(goals, np.float64), np.asarray(offsets, np.float32),
                          np.asarray(variables, np.float32))
    return library, {"goals": settings.library, "met": len(goals), "replays": replays,
                     "seconds": time.perf_counter() - started}
