"""Calibration of a task's plans on the physical model: the emulator's error at each super step
of the task's horizon, averaged over physical replays of its own plans for goals of a seed
stream of their own, corrects that step of every plan after it (`TaskProblem(calibration=)`).

Correction (`TaskProblem.corrected`) fits the offsets of one goal's replays to that goal; the
calibration is the part of them that every goal shares (a lander's emulator that lifts it too
little through each step of a descent, whatever the spot), learned once per task and emulator
and paid for by its replays, so that a plan for a new goal needs none."""

from __future__ import annotations

import time

import numpy as np
from tqdm.auto import tqdm

from .._errors import NeuroAnimatorError
from ._refine_settings import CALIBRATE_STREAM, CalibrateSettings
from ._solve import TaskProblem


def calibrate(problem: TaskProblem, settings: CalibrateSettings | None = None, *,
              progress: bool = True) -> tuple[np.ndarray, dict]:
    """The calibration `(steps, D)` of `problem`'s task and emulator (the problem uncalibrated;
    its goal is not used; `settings` default `CalibrateSettings()`), and its record: the goals,
    each replay's errors and whether it met the goal, the seconds, and the calibration's root
    mean square per change."""
    if problem.calibration is not None:
        raise NeuroAnimatorError("calibrate an uncalibrated problem: its calibration is the replays' errors")
    settings = CalibrateSettings() if settings is None else settings
    task = problem.task
    rng = np.random.default_rng([settings.seed, CALIBRATE_STREAM])
    offsets, rows = [], []
    started = time.perf_counter()
    for _ in tqdm(range(settings.goals), desc=f"{task.name} calibration", unit="goal", disable=not progress):
        goal = task.goal_sampler(rng)
        p = TaskProblem(task, problem.model, problem.base_emulator, goal, problem.method, like=problem)
        plan = p.synthesise(progress=False)
        replay = p.replay(plan.controls, plan.seconds, plan.iterations, plan.states)
        offsets.append(p.replay_offsets(replay))
        rows.append({"goal": goal.tolist(), "met": bool(replay.met), "errors": replay.errors})
    calibration = np.mean(offsets, axis=0).astype(np.float32)
    return calibration, {"settings": settings.to_json(), "goals": rows, "replays": settings.goals,
                         "seconds": time.perf_counter() - started,
                         "rms": np.sqrt(np.mean(calibration**2, axis=0)).tolist()}
