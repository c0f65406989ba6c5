"""Choosing a task's starts side by side (`SynthesisSettings.starts`) for its emulator, on
physical replays of its own plans (`StartsChoice`).

More starts find a lower objective on the emulator, and where the emulator ranks plans as
physics does, a better plan on physics; where its errors grow with the motion the plan reaches,
the best start on the emulator is where it errs most. Which holds depends on the emulator (and
moves with its training), so it is measured on each: plans for goals of the task's own, from
every candidate number of starts, replayed open loop, their objective on physics averaged."""

from __future__ import annotations

import time

import numpy as np
from tqdm.auto import tqdm

from .._errors import NeuroAnimatorError
from ._refine_settings import STARTS_STREAM, StartsChoice
from ._solve import TaskProblem


def choose_starts(problem: TaskProblem, settings: StartsChoice | None = None, *,
                  progress: bool = True) -> tuple[int, dict]:
    """The number of starts that `problem`'s task plans from on its emulator (the goal of
    `problem` is not used), and the record: the goals, each candidate's objective on physics per
    goal (`objective`, `(candidates, goals)`; a plan that diverged counts as infinite, None in
    the record), whether each replay met its goal (`met`), their means, and the seconds."""
    settings = StartsChoice() if settings is None else settings
    task = problem.task
    if problem.method == "levenberg-marquardt":
        raise NeuroAnimatorError(f"{task.name}: Levenberg-Marquardt synthesises from one start; "
                                 "starts are chosen for gradient-descent, momentum and adam")
    rng = np.random.default_rng([settings.seed, STARTS_STREAM])
    goals = [task.goal_sampler(rng) for _ in range(settings.goals)]
    objective = np.full((len(settings.candidates), len(goals)), np.inf)
    met = np.zeros(objective.shape, bool)
    started = time.perf_counter()
    with tqdm(total=objective.size, desc=f"{task.name}: choosing starts", unit="plan", disable=not progress) as bar:
        for i, starts in enumerate(settings.candidates):
            for j, goal in enumerate(goals):
                bar.update(1)
                try:
                    _, replay = problem.plan_and_replay(goal, starts=starts)
                except NeuroAnimatorError:  # diverged from its first iteration: no plan, no score
                    continue
                if np.isfinite(replay.objective):
                    objective[i, j] = replay.objective
                met[i, j] = replay.met
    means = objective.mean(axis=1)
    chosen = settings.candidates[int(np.argmin(means))]  # the first, fewest starts, of equals
    return chosen, {"settings": settings.to_json(), "goals": [np.asarray(g).tolist() for g in goals],
                    "objective": _finite_or_none(objective).tolist(), "met": met.tolist(),
                    "mean_objective": _finite_or_none(means).tolist(), "starts": chosen,
                    "seconds": time.perf_counter() - started}


def _finite_or_none(values: np.ndarray) -> np.ndarray:
    """`values` with every infinite entry None, for JSON (which has no infinity)."""
    found = np.asarray(values, object)
    found[~np.isfinite(values)] = None
    return found
