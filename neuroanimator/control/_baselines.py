"""Gradient-free baselines on the physical model (paper sec. 6: simulated annealing and the
simplex method; CMA-ES beyond the paper): the same objective and controller
parametrisation, every evaluation a whole physical animation.

Each runs until it reaches a target objective value (the one BPTT's controller reached on
physics), or its evaluation or time budget runs out; the result says which. Further,
easier `milestones` (e.g. the open-loop controller's value) are timed on the way.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .._errors import NeuroAnimatorError
from ..data import Map

BASELINES = ("simulated-annealing", "nelder-mead", "cma-es")
# Simulated annealing searches a box of variables; +-4 maps to 2%-98% of each actuator's range.
_BOX = 4.0


class _Reached(Exception):
    pass


@dataclasses.dataclass
class BaselineResult:
    name: str
    evaluations: int  # physical animations simulated
    iterations: int  # the method's own iterations (CMA-ES generations; else evaluations)
    seconds: float
    best: float
    reached: bool  # reached the target objective within the budget
    evaluations_to_target: int | None
    seconds_to_target: float | None
    history: list[tuple[int, float]]  # (evaluations, best so far), at each improvement
    milestones: dict  # name -> {"objective", "evaluations", "seconds"} (None where not reached)
    variables: np.ndarray | None = None  # the best controller's variables (None: no evaluation)

    def to_json(self) -> dict:
        """Everything but the variables (an array: `variables` holds them)."""
        fields = dataclasses.asdict(dataclasses.replace(self, variables=None))
        return {k: v for k, v in fields.items() if k != "variables"}


class _Tracker:
    def __init__(self, target, max_evaluations, max_seconds, milestones):
        self.target, self.max_evaluations, self.max_seconds = target, max_evaluations, max_seconds
        self.evaluations, self.best, self.history, self.variables = 0, np.inf, [], None
        self.started = time.perf_counter()
        self.hit = None
        self.milestones = {name: {"objective": float(v), "evaluations": None, "seconds": None}
                           for name, v in milestones.items()}

    def record(self, values, points):
        """Count evaluations: objective `values` at variables `points` (one or a batch)."""
        for value, point in zip(np.atleast_1d(values), np.reshape(points, (len(np.atleast_1d(values)), -1))):
            self.evaluations += 1
            value = float(value) if np.isfinite(value) else np.inf
            if value < self.best:
                self.best, self.variables = value, np.array(point)
                self.history.append((self.evaluations, value))
            for m in self.milestones.values():
                if m["evaluations"] is None and value <= m["objective"]:
                    m["evaluations"], m["seconds"] = self.evaluations, time.perf_counter() - self.started
            if self.hit is None and value <= self.target:
                self.hit = (self.evaluations, time.perf_counter() - self.started)
        if self.hit is not None:
            raise _Reached
        if self.evaluations >= self.max_evaluations or time.perf_counter() - self.started >= self.max_seconds:
            raise _Reached


def run_baseline(name: str, problem, target: float, *, max_evaluations: int = 5000, max_seconds: float = 120.0,
                 seed: int = 0, milestones: dict | None = None, map: Map | None = None) -> BaselineResult:
    """Minimise `problem`'s objective on physics from zero variables (the same start as
    BPTT) until `target` or the budget. `map`: an ordered map (`distributed.RayRunner.map`)
    that CMA-ES's populations, whose animations are independent, are simulated through, in
    chunks; the simplex method and simulated annealing evaluate one point after another."""
    if name not in BASELINES:
        raise NeuroAnimatorError(f"unknown baseline {name!r}: use one of {', '.join(BASELINES)}")
    shape = problem.controller.shape
    size = int(np.prod(shape))
    tracker = _Tracker(target, max_evaluations, max_seconds, milestones or {})

    def objective(flat):
        controls = problem.controls(np.asarray(flat).reshape(shape))
        states, _ = problem.physics(controls)
        value = problem.score(states, controls)
        tracker.record(value, flat)
        return value

    def batch(population):
        controls = np.stack([problem.controls(np.asarray(p).reshape(shape)) for p in population])
        states = problem.physics_batch(controls, map=map)
        values = [problem.score(s, u) for s, u in zip(states, controls)]
        tracker.record(values, np.asarray(population))
        return values

    import scipy.optimize  # imported here, not by every command's start (with cma, about 1 s)

    iterations = 0
    try:
        if name == "nelder-mead":
            # scipy's default first simplex is 5% of each coordinate: from zero, no size at all.
            # A unit step per variable (a quarter of each actuator's range) instead.
            simplex = np.vstack([np.zeros(size), np.eye(size)])
            scipy.optimize.minimize(objective, np.zeros(size), method="Nelder-Mead",
                                    options={"maxfev": max_evaluations, "xatol": 1e-6, "fatol": 1e-9,
                                             "adaptive": True, "initial_simplex": simplex})
        elif name == "simulated-annealing":
            scipy.optimize.dual_annealing(objective, [(-_BOX, _BOX)] * size, maxfun=max_evaluations, seed=seed,
                                          no_local_search=True, x0=np.zeros(size))
        else:
            import cma

            es = cma.CMAEvolutionStrategy(np.zeros(size), 1.0, {"seed": seed + 1, "verbose": -9,
                                                                "maxfevals": max_evaluations})
            while not es.stop():
                population = es.ask()
                iterations += 1
                es.tell(population, batch(population))
    except _Reached:
        pass
    seconds = time.perf_counter() - tracker.started
    hit = tracker.hit
    variables = None if tracker.variables is None else tracker.variables.reshape(shape)
    return BaselineResult(name, tracker.evaluations, iterations or tracker.evaluations, seconds, tracker.best,
                          hit is not None, hit[0] if hit else None, hit[1] if hit else None, tracker.history,
                          tracker.milestones, variables)


def baselines_in_budget(problem, names, budget_seconds: float, target: float, *, seed: int = 0,
                        report=None) -> dict:
    """Each baseline in `names` on physics for `budget_seconds` (no target to stop at: each
    spends its budget), timed where it first matches `target` (the objective BPTT's
    controller reached on physics); the best controller each found is replayed on physics.
    `report(name, found, entry)`, where given, is called after each. Returns per baseline its
    objective, evaluations, iterations, seconds, `seconds_to_bptt`, `evaluations_to_bptt`
    and the replay's `errors` and `met`."""
    record: dict = {}
    for name in names:
        found = run_baseline(name, problem, float("-inf"), max_evaluations=10**9, max_seconds=budget_seconds,
                             seed=seed, milestones={"bptt": target})
        bptt = found.milestones["bptt"]
        entry = {"objective": found.best, "evaluations": found.evaluations, "iterations": found.iterations,
                 "seconds": found.seconds, "seconds_to_bptt": bptt["seconds"],
                 "evaluations_to_bptt": bptt["evaluations"]}
        if found.variables is not None:
            replayed = problem.replay(problem.controls(found.variables), found.seconds, found.evaluations)
            entry.update(errors=replayed.errors, met=replayed.met)
        record[name] = entry
        if report is not None:
            report(name, found, entry)
    return record
