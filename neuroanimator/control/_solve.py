"""Solve a task: synthesise a controller on the emulator, replay it on the physical model open
loop, and optionally close the loop by re-planning from the physical state every few super
steps, warm-started from the plan so far (beyond the paper)."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._checks import Range, check
from .._errors import NeuroAnimatorError
from ..data import Map, super_step_runs
from ..emulator import AbstractEmulator, Ensemble, Members
from ..physics import AbstractModel, every_super_step, hold
from ._controller import Controller
from ._synthesis import (
    ITERATIONS,
    Planner,
    Synthesis,
    SynthesisSettings,
    compile_synthesis,
    jacobian_mode,
    synthesise,
)
from ._task import Task


@dataclasses.dataclass
class Replay:
    """A controller driving the physical model: states at the super steps `(steps + 1, S)`,
    at every simulator step `(steps * n, S)`, the objective and the goal errors."""

    controls: np.ndarray
    states: np.ndarray
    fine: np.ndarray
    objective: float
    errors: dict[str, float]
    met: bool
    seconds: float  # synthesis and simulation wall time (closed loop: all re-plans)
    iterations: int
    replays: int = 1  # physical replays the controller's synthesis used (`TaskProblem.corrected`)
    variables: np.ndarray | None = None  # the controller's variables where they are not the synthesis's
    member: int = 0  # which of the task's emulators synthesised it (`solve(members=)`; 0: the first)
    members: int = 1  # how many of them its synthesis tried


def calibration_shape(task: Task, emulator: Planner) -> tuple[int, ...]:
    """The shape of a calibration of `task`'s plans on `emulator`, as `AbstractEmulator.offsets`
    gives it: `(steps, D)`, or on `Members` one per member, `(M, steps, D)`."""
    shape = (task.steps, emulator.layout.change_size)
    return (len(emulator.members), *shape) if isinstance(emulator, Members) else shape


@dataclasses.dataclass(frozen=True)
class PlanLibrary:
    """A calibration library (`control.calibrate` with `CalibrateSettings.library`): the shared
    calibration `mean` its plans were made on (`calibration_shape`; zeros where the task shares
    none, `CalibrateSettings.goals` 0), and for each goal `goals[i]` whose corrected plan met it
    on the physical model, the offsets of that plan's last replay `offsets[i]` (of the mean's
    shape) and its control variables `variables[i]`. `TaskProblem` given a library plans from
    the entry nearest its goal (`Task.goal_distances`)."""

    mean: np.ndarray
    goals: np.ndarray
    offsets: np.ndarray
    variables: np.ndarray

    def __post_init__(self):
        count = len(self.goals)
        if not count or len(self.offsets) != count or len(self.variables) != count:
            raise NeuroAnimatorError(f"a calibration library needs one offsets and variables entry per goal, got "
                                     f"{count} goals, {len(self.offsets)} offsets, {len(self.variables)} variables")
        if self.offsets.shape[1:] != self.mean.shape:
            raise NeuroAnimatorError(f"a calibration library's offsets {self.offsets.shape[1:]} differ from its "
                                     f"calibration's {self.mean.shape}")

    def nearest(self, task: Task, goal) -> int:
        """The index of the entry whose goal is nearest `goal`."""
        return int(np.argmin(task.goal_distances(self.goals, goal)))

    def arrays(self) -> dict[str, np.ndarray]:
        return {"offsets": self.mean, "library_goals": self.goals, "library_offsets": self.offsets,
                "library_variables": self.variables}

    @classmethod
    def from_arrays(cls, arrays) -> PlanLibrary | None:
        """The library `arrays()` saved, or None where they hold a plain calibration."""
        if "library_goals" not in arrays:
            return None
        return cls(np.asarray(arrays["offsets"], np.float32), np.asarray(arrays["library_goals"], np.float64),
                   np.asarray(arrays["library_offsets"], np.float32), np.asarray(arrays["library_variables"], np.float32))


@dataclasses.dataclass
class TaskResult:
    task: Task
    goal: np.ndarray
    initial_state: np.ndarray
    synthesis: Synthesis
    emulator_errors: dict[str, float]
    open_loop: Replay
    closed_loop: Replay | None
    replan_every: int
    corrected: Replay | None = None  # open loop, synthesised with physical replays (`TaskProblem.corrected`)
    corrected_plan: np.ndarray | None = None  # the plain plan it started from, where another emulator's


RESTART_SEED = 4242  # the fixed random starts of `SynthesisSettings.restarts`
# A correction without a goal state stops after this many replays refused in a row: the
# corrected emulator's step, its half and its quarter all did worse on physics than the best.
REFUSALS = 3


def _has_goal_state(task: Task) -> bool:
    """Whether the task's synthesis stops at a goal (not `travel`, `dolphin-swim`)."""
    return task.synthesis.converged_below is None and task.synthesis.stop_at_goal


def _rank(task: Task, replay: Replay) -> tuple[bool, float]:
    """How replays compare on physics, lower better: goal met first (where the task has a
    goal state), then the objective."""
    return _has_goal_state(task) and not replay.met, replay.objective


def planning_emulators(task: Task, emulators: Sequence[AbstractEmulator], ensemble: bool | None = None,
                       each: bool | None = None) -> tuple[Planner, list[AbstractEmulator]]:
    """What a task plans on, and the emulators its correction turns to after it
    (`solve(members=)`), from the task's `emulators` (its own first), where there is more
    than one: with `each` (None: the task's `EmulatorSettings.each`) all of them kept apart
    (`Members`), with `ensemble` (None: the task's `EmulatorSettings.ensemble`) their mean
    (`Ensemble`), and then each of them; otherwise the first and then the others."""
    emulators = list(emulators)
    if len(emulators) > 1 and (task.emulator.each if each is None else each):
        return Members.of(emulators), emulators
    if (task.emulator.ensemble if ensemble is None else ensemble) and len(emulators) > 1:
        return Ensemble.of(emulators), emulators
    return emulators[0], emulators[1:]


class TaskProblem:
    """A task with its goal, on one physical model and emulator: the controller, the
    objective, the compiled synthesis function, and the objective on physical states.

    The synthesis function takes the goal as an argument, so it is compiled once per task,
    emulator and method (`method`: the update rule; default the task's): `like`, a problem of
    the same task, emulator and method, lends its compiled functions and calibration (this
    problem's `compile_seconds` is then 0).

    `calibration` `(steps, D)` (`calibrate`'s; on `Members` one per member, `(M, steps, D)`):
    each emulated super step of every synthesis, re-plan and correction is corrected by it
    (`AbstractEmulator.offsets`' units). A `PlanLibrary` instead: the offsets of the entry
    nearest the goal correct them, and synthesis starts from that entry's variables
    (`start_variables`)."""

    base_emulator: Planner  # as given; `emulator` adds the task's regularisation steps
    controller: Controller
    compiled: Callable
    _score: Callable
    emulated_errors: Callable[[np.ndarray, np.ndarray], dict[str, float]]  # `(goal, states) -> errors`
    _lazy: dict  # compiled on first use, shared with the problems made `like` this one
    calibration: np.ndarray | None
    library: PlanLibrary | None
    start_variables: np.ndarray | None  # where synthesis starts (the library's nearest plan); None: zeros

    def __init__(self, task: Task, model: AbstractModel, emulator: Planner, goal,
                 method: str | None = None, like: TaskProblem | None = None, calibration=None):
        method = task.synthesis.method if method is None else method
        self.task, self.model, self.emulator = task, model, emulator
        if abs(model.dt - task.dt) > 1e-12 or emulator.n != task.n:
            raise NeuroAnimatorError(f"{task.name} is written for dt {task.dt:g} and N^{task.n}; got a model with dt "
                                     f"{model.dt:g} and an emulator N^{emulator.n}")
        self.goal = task.check_goal(goal)
        self.method = method
        self.initial_state = np.asarray(task.initial_state(model), np.float64)
        self.objective_of = lambda goal: task.objective(model, goal)
        self.objective = self.objective_of(jnp.asarray(self.goal, jnp.float32))
        if like is not None:
            if (like.task, like.model, like.method) != (task, model, method) or like.base_emulator is not emulator:
                raise ValueError("`like` must be a problem of the same task, model, emulator and method")
            if calibration is not None:
                raise ValueError("a problem made `like` another has its calibration")
            self.calibration, self.library, self.start_variables = like.calibration, like.library, None
            self.base_emulator, self.emulator, self.controller = like.base_emulator, like.emulator, like.controller
            self.compiled, self._score, self.compile_seconds = like.compiled, like._score, 0.0
            self.emulated_errors, self._lazy = like.emulated_errors, like._lazy
            self._from_library()
            return
        self.base_emulator = emulator
        if task.emulator.regularise and emulator.regulariser is None:
            self.emulator = emulator.with_regulariser(model.regulariser())
        self.controller = Controller.create(task.control_group(model), task.steps, task.knots)
        self.calibration, self.library, self.start_variables = None, None, None
        if isinstance(calibration, PlanLibrary):
            self.library, calibration = calibration, calibration.mean
        if calibration is not None:
            self.calibration = np.asarray(calibration, np.float32)
            if self.calibration.shape != calibration_shape(task, emulator):
                raise NeuroAnimatorError(f"{task.name}: a calibration of shape {self.calibration.shape} for "
                                         f"{task.steps} steps of {emulator.layout.change_size} changes"
                                         + (f" on each of {len(emulator.members)} emulators kept apart"
                                            if isinstance(emulator, Members) else ""))
        self.compiled, self.compile_seconds = compile_synthesis(self.emulator, self.controller, self.objective_of,
                                                                method, len(task.goal_names),
                                                                corrected=calibration is not None)
        self._score = jax.jit(lambda states, controls, goal: self.objective_of(goal)(states, controls))
        # On `Members`, `met_on_emulator` asks it of every member's animation.
        self.emulated_errors = task.emulated_check(model, self.emulator.first if isinstance(self.emulator, Members)
                                                   else self.emulator)
        self._lazy = {}
        self._from_library()

    @property
    def shared_calibration(self) -> np.ndarray | None:
        """The calibration for plans away from the library's nearest plan's motion, along which
        its offsets were measured (closed-loop re-plans, restarts from random variables): the
        calibration, or with a library its shared `mean`."""
        return self.calibration if self.library is None else self.library.mean

    @property
    def replan_calibration(self) -> np.ndarray | None:
        """What corrects the closed loop's re-plans: the `shared_calibration` (a re-plan starts
        from the measured state); on `Members`, the part of it of the first, which the re-plans
        run on (`replanner`)."""
        calibration = self.shared_calibration
        if calibration is not None and self.replanner is not self.emulator:  # `Members`: the first's
            return calibration[0]
        return calibration

    def _from_library(self):
        """With a library: this goal's calibration and starting variables, its nearest entry's."""
        if self.library is None:
            return
        if self.library.variables.shape[1:] != self.controller.shape:
            raise NeuroAnimatorError(f"{self.task.name}: a calibration library of controllers {self.library.variables.shape[1:]} "
                                     f"for a controller of {self.controller.shape} variables")
        nearest = self.library.nearest(self.task, self.goal)
        self.calibration, self.start_variables = self.library.offsets[nearest], self.library.variables[nearest]

    def physics(self, controls, initial_state=None) -> tuple[np.ndarray, np.ndarray]:
        """The physical animation of per-super-step controls: super-step states (with the
        start) and every simulator step."""
        s0 = self.initial_state if initial_state is None else initial_state
        n = self.task.n
        fine = self.model.simulate(s0[None], hold(np.asarray(controls)[None], n))[0]
        return every_super_step(fine, n, s0), fine

    def physics_batch(self, controls, map: Map | None = None) -> np.ndarray:
        """Super-step states of a batch of controls `(batch, steps, U)`: here in one
        (multi-threaded) call, or in chunks through `map` (`data.super_step_runs`)."""
        s0 = np.repeat(self.initial_state[None], len(controls), axis=0)
        return super_step_runs(self.model, s0, controls, None, self.task.n, map=map)

    def score(self, states, controls) -> float:
        return float(self._score(np.asarray(states, np.float32), np.asarray(controls, np.float32),
                                 np.asarray(self.goal, np.float32)))

    def controls(self, variables) -> np.ndarray:
        return np.asarray(self.controller.controls(np.asarray(variables, np.float32)), np.float64)

    def replay(self, controls, seconds: float, iterations: int, planned=None) -> Replay:
        """The controls on the physical model; `planned` is the emulated animation they were
        synthesised on (for the tasks that measure physics against the plan)."""
        states, fine = self.physics(controls)
        errors = self.task.errors(self.model, self.goal, states, fine, planned)
        return Replay(np.asarray(controls), states, fine, self.score(states, controls), errors,
                      self.task.met(errors), seconds, iterations)

    def plan_and_replay(self, goal, **kwargs) -> tuple[Synthesis, Replay]:
        """The plan for `goal` on this problem's emulator (a problem `like` this one, so nothing
        compiles again; `kwargs` go to `synthesise`) and its open-loop replay on physics."""
        p = TaskProblem(self.task, self.model, self.base_emulator, goal, self.method, like=self)
        plan = p.synthesise(**kwargs)
        return plan, p.replay(plan.controls, plan.seconds, plan.iterations, plan.states)

    def met_on_emulator(self, states, margin: float) -> bool:
        """Whether an emulated animation `(steps + 1, S)` meets the goal within `margin` of
        the tolerances; on `Members`, every member's `(M, steps + 1, S)`."""
        states = np.asarray(states)
        return all(self.task.met(self.emulated_errors(self.goal, s), margin)
                   for s in (states if states.ndim == 3 else states[None]))

    def settings(self, **overrides) -> SynthesisSettings:
        """The task's synthesis settings with this problem's method, and `overrides`
        (`learning_rate=`, `momentum=`, `iterations=`, ...; `None` values keep the task's)."""
        return dataclasses.replace(self.task.synthesis, method=self.method,
                                   **{k: v for k, v in overrides.items() if v is not None})

    def synthesise(self, *, learning_rate=None, momentum=None, iterations=None, starts=None, progress=False,
                   **kwargs) -> Synthesis:
        """Synthesise from the initial state with the task's settings (or those given);
        `kwargs` go to `synthesise` (`success=` replaces the goal test). The first run starts
        from `initial_variables` where given (a single run), else from the library's nearest
        plan or zeros (with `starts` > 1, that many side by side, the others from random
        variables: `SynthesisSettings.starts`; None: the task's); where that run misses the
        goal, the task's `restarts` follow, from fixed random starts (with a library, on its
        shared calibration), and the best run is kept."""
        settings = self.settings(learning_rate=learning_rate, momentum=momentum, iterations=iterations, starts=starts)

        def goal_met(states):
            return self.met_on_emulator(states, settings.emulator_margin)

        # A task without a goal state stops when its objective settles (`converged_below`), or
        # spends its budget (`stop_at_goal` False).
        stops = settings.converged_below is None and settings.stop_at_goal
        success = kwargs.pop("success", goal_met if stops else None)
        # A given start is a single run (a warm start, a plotted run). The library's nearest
        # plan is not: where the nearest goal's motion does not carry over (truck-park: a goal
        # beside the start, the nearest one ahead), its run ends short of the goal and the
        # random starts find one that meets it, on the `shared_calibration` (docs/design.md,
        # "A calibration library").
        given = "initial_variables" in kwargs
        first = kwargs.pop("initial_variables", self.start_variables)
        single = dataclasses.replace(settings, starts=1)
        run = lambda start, offsets=self.calibration, settings=single, compiled=self.compiled: synthesise(
            self.emulator, self.controller, self.objective_of, self.initial_state, settings, success=success,
            goal=self.goal, compiled=compiled, offsets=offsets, progress=progress, initial_variables=start,
            **kwargs)
        result = run(first, settings=settings, compiled=self._side_by_side(settings.starts)) \
            if settings.starts > 1 else run(first)
        if result.succeeded or not settings.restarts or given:
            return result
        rng = np.random.default_rng(RESTART_SEED)
        best, spent, iterations = result, result.seconds, result.iterations
        for _ in range(settings.restarts):
            start = rng.normal(0.0, settings.restart_scale, self.controller.shape).astype(np.float32)
            attempt = run(start, self.shared_calibration)
            spent, iterations = spent + attempt.seconds, iterations + attempt.iterations
            if attempt.succeeded or min(attempt.history, default=np.inf) < min(best.history, default=np.inf):
                best = attempt
            if attempt.succeeded:
                break
        return dataclasses.replace(best, seconds=spent, iterations=iterations,
                                   message=best.message + f" ({iterations} iterations over the starts)")

    def _side_by_side(self, starts: int):
        """The synthesis function of `starts` starts side by side (`SynthesisSettings.starts`),
        compiled on first use; its compile time adds to `compile_seconds`."""
        key = ("starts", starts)
        if key not in self._lazy:
            self._lazy[key], seconds = compile_synthesis(self.emulator, self.controller, self.objective_of,
                                                         self.method, len(self.task.goal_names),
                                                         corrected=self.calibration is not None, starts=starts)
            self.compile_seconds += seconds
        return self._lazy[key]

    def replan_settings(self, replan: str | None = None, iterations: int | None = None) -> SynthesisSettings:
        """A closed-loop re-plan's settings: the task's, with the rule `replan` and a budget of
        `iterations` (None: the task's `replan` and `replan_iterations`), no convergence test,
        and one start (a re-plan warm-starts from the plan)."""
        task_settings = self.settings(replan=replan, replan_iterations=iterations)
        return dataclasses.replace(task_settings, iterations=task_settings.replan_iterations, converged_below=None,
                                   starts=1)

    def closed_loop(self, variables, every: int, iterations: int | None = None, planned=None,
                    replan: str | None = None) -> Replay:
        """Replay with re-planning: run `every` super steps on the physical model, then
        re-synthesise the rest from the physical state (warm-started, `iterations` at most;
        None: the task's `replan_iterations`), by the rule `replan` (`SynthesisSettings.replan`;
        None: the task's). `planned` is the first plan's emulated animation, for the errors
        measured against it."""
        steps = self.task.steps
        settings = self.replan_settings(replan, iterations)
        # "always": each re-plan spends its whole budget (no goal test, no convergence test);
        # "on-miss": a re-plan stops as soon as the remainder meets the goal on the emulator,
        # at once (its first iteration) where the plan it starts from does.
        on_miss = settings.replan == "on-miss" and _has_goal_state(self.task)
        success = (lambda states: self.met_on_emulator(states, settings.emulator_margin)) if on_miss else None
        controls = self.controls(variables)
        # One-time compilation is not timed: a simulator that compiles per shape (the
        # dolphin's) compiles its `every`-step rollout here, before the clock starts, and the
        # re-planning function compiles on first use.
        self.physics(controls[:every])
        compiled = self._replan_function()
        t = time.perf_counter()
        state, total = self.initial_state, 0
        for start in range(every, steps, every):
            _, fine = self.physics(controls[start - every : start], state)
            state = fine[-1]
            plan = synthesise(self.replanner, self.controller, self.objective_of, state, settings,
                              initial_variables=variables, start=start, goal=self.goal, compiled=compiled,
                              offsets=self.replan_calibration, success=success, progress=False)
            total += plan.iterations
            variables = plan.variables
            controls[start:] = self.controller.host_controls(variables)[start:]
        return self.replay(controls, time.perf_counter() - t, total, planned)

    def _replan_function(self):
        """The synthesis function that closed-loop re-plans call, compiled on first use (its
        compile time in `replan_compile_seconds`): for Levenberg-Marquardt, its Jacobian taken
        in the mode `jacobian_mode` picks. A first synthesis of a few iterations takes forward
        mode, which compiles in less time (truck-park: 0.9 s against 1.7 s); a closed loop calls
        the function a few hundred times, and reverse mode, where it applies, halves each call.
        Otherwise the first synthesis' function."""
        if "replan" not in self._lazy:
            compiled, seconds, goal_size = self.compiled, 0.0, len(self.task.goal_names)
            planner = self.replanner
            reverse = self.method == "levenberg-marquardt" and \
                jacobian_mode(planner, self.controller, self.objective_of, goal_size) == "reverse"
            if reverse or planner is not self.emulator:
                compiled, seconds = compile_synthesis(planner, self.controller, self.objective_of, self.method,
                                                      goal_size, corrected=self.calibration is not None,
                                                      jacobian="reverse" if reverse else "forward")
            self._lazy.update(replan=compiled, replan_seconds=seconds)
        return self._lazy["replan"]

    @property
    def replanner(self) -> Planner:
        """What closed-loop re-plans run on: the emulator planned on, or on `Members` the
        first of them. A re-plan starts from the measured physical state, which corrects the
        drift that planning on each member guards an open-loop plan against, and one member
        takes half the time of two (docs/design.md, "Planning on each emulator")."""
        return self.emulator.first if isinstance(self.emulator, Members) else self.emulator

    @property
    def replan_compile_seconds(self) -> float:
        return self._lazy.get("replan_seconds", 0.0)

    def _corrected_functions(self):
        """The synthesis function that takes per-step offsets, and the offsets of a physical
        animation, compiled on first use (the compile time in `correction_compile_seconds`)."""
        if "synthesis" not in self._lazy:
            compiled, seconds = (self.compiled, 0.0) if self.calibration is not None else compile_synthesis(
                self.emulator, self.controller, self.objective_of, self.method, len(self.task.goal_names),
                corrected=True)
            t = time.perf_counter()
            offsets = jax.jit(lambda states, controls: self.emulator.offsets(states, controls))
            steps = self.controller.matrix.shape[0]
            jax.block_until_ready(offsets(np.zeros((steps + 1, self.model.layout.state.size), np.float32),
                                          np.zeros((steps, self.model.layout.control.size), np.float32)))
            self._lazy.update(synthesis=compiled, seconds=seconds + time.perf_counter() - t, offsets=offsets)
        return self._lazy["synthesis"], self._lazy["offsets"]

    def replay_offsets(self, replay: Replay) -> np.ndarray:
        """`(steps, D)`: what took the emulator's prediction from each state of a physical
        replay to the next (`AbstractEmulator.offsets`), uncalibrated."""
        return np.asarray(self._corrected_functions()[1](np.asarray(replay.states, np.float32),
                                                         np.asarray(replay.controls, np.float32)))

    @property
    def correction_compile_seconds(self) -> float:
        return self._lazy.get("seconds", 0.0)

    def corrected(self, variables, replays: int, iterations: int, planned=None, first: Replay | None = None) -> Replay:
        """An open-loop controller synthesised with up to `replays` physical replays: the
        model-bias correction of Abbeel, Quigley and Ng (2006). Each round replays the
        controls on the physical model, corrects every emulated step by what took the
        emulator's prediction from that replay's state to its next one (so that the corrected
        emulator reproduces the replay exactly), and re-synthesises on the corrected emulator
        (`iterations`, warm-started): its gradients are the emulator's, taken along the real
        motion. A replay that does worse than the best so far (met first, then the objective
        on physics) is refused, and the step halved for the next. A task with a goal state
        stops once a replay meets it; one without (`travel`, `dolphin-swim`) spends its
        replays while they improve, stopping after `REFUSALS` refused in a row (the step
        and its halves do no better along the corrected emulator's direction: the halves
        only come back towards the best). Each replay's errors are measured against the
        corrected emulator's animation of its controls (the first: against `planned`). `first`: the replay of `variables`,
        where already made (it counts as one)."""
        synthesis, offsets_of = self._corrected_functions()
        goal_state = _has_goal_state(self.task)
        settings = dataclasses.replace(self.settings(iterations=iterations), converged_below=None, restarts=0,
                                       starts=1)
        t = time.perf_counter()
        variables = np.asarray(variables, np.float32)
        best = first if first is not None else self.replay(self.controls(variables), 0.0, 0, planned)
        used, total, step, refused = 1, 0, None, 0
        rank = lambda r: _rank(self.task, r)
        s0, start = np.asarray(self.initial_state, np.float32), np.int32(0)
        goal = np.asarray(self.goal, np.float32)
        while used < replays and not (best.met if goal_state else refused >= REFUSALS):
            if step is None:  # synthesise along the best replay so far
                offsets = np.asarray(offsets_of(np.asarray(best.states, np.float32),
                                                np.asarray(best.controls, np.float32)))
                plan = synthesise(self.emulator, self.controller, self.objective_of, self.initial_state, settings,
                                  initial_variables=variables, goal=self.goal, compiled=synthesis, offsets=offsets,
                                  progress=False)
                total += plan.iterations
                step, promised = plan.variables - variables, plan.states
            else:  # a halved step: the corrected emulator's animation of it
                promised = np.asarray(synthesis(variables + step, s0, start, goal, offsets)[0][1])
                promised = promised[0] if promised.ndim == 3 else promised  # on `Members`: the first's
            trial = self.replay(self.controls(variables + step), 0.0, 0, promised)
            used += 1
            if rank(trial) < rank(best):
                variables, best, step, refused = variables + step, trial, None, 0
            else:
                step, refused = 0.5 * step, refused + 1
        return dataclasses.replace(best, seconds=time.perf_counter() - t, iterations=total, replays=used,
                                   variables=variables)


# `solve`'s numeric arguments beside the synthesis settings, checked by it and used by
# `neuroanimator control`'s options.
SOLVE_RANGES = {"replan_every": Range(0, 10**6, integer=True), "replan_iterations": ITERATIONS,
                "correct": Range(0, 10**4, integer=True), "correct_iterations": ITERATIONS}


def _corrected_by_members(problem: TaskProblem, first: Replay, members: Sequence[TaskProblem], correct: int,
                          correct_iterations: int, **synthesis) -> tuple[Replay, np.ndarray | None]:
    """`first` (`problem`'s corrected controller) or, where it misses the goal, the best of it
    and each member's own synthesis corrected in turn (met first, then the objective on
    physics), until one meets the goal; with the seconds, iterations and replays of all tried,
    and the plain plan the kept one started from where it is a member's (else None)."""
    if not all(m.task is problem.task and np.array_equal(m.goal, problem.goal) for m in members):
        raise ValueError("members must be problems of the same task and goal on other emulators")
    goal_state, rank = _has_goal_state(problem.task), lambda r: _rank(problem.task, r)
    best, plan = first, None
    seconds, iterations_used, replays, tried = first.seconds, first.iterations, first.replays, 1
    for index, member in enumerate(members, start=1):
        if goal_state and best.met:
            break
        result = member.synthesise(**synthesis)
        plain = member.replay(result.controls, 0.0, 0, result.states)
        fixed = member.corrected(result.variables, correct, correct_iterations, result.states, first=plain)
        seconds += result.seconds + fixed.seconds
        iterations_used += result.iterations + fixed.iterations
        replays, tried = replays + fixed.replays, tried + 1
        if rank(fixed) < rank(best):
            best, plan = dataclasses.replace(fixed, member=index), result.states
    return dataclasses.replace(best, seconds=seconds, iterations=iterations_used, replays=replays,
                               members=tried), plan


def solve(problem: TaskProblem, *, learning_rate: float | None = None, momentum: float | None = None,
          iterations: int | None = None, starts: int | None = None, replan_every: int = 0,
          replan_iterations: int | None = None, replan: str | None = None,
          correct: int = 0, correct_iterations: int = 5, members: Sequence[TaskProblem] = (),
          progress: bool = True) -> TaskResult:
    """Synthesise on the emulator (from `starts` starts side by side, None: the task's;
    `SynthesisSettings.starts`), replay on physics open loop, (with `replan_every`) closed
    loop (re-planned by the rule `replan` with `replan_iterations` a re-plan, None: the task's),
    and (with `correct`) open loop again after correcting the synthesis with up to `correct`
    physical replays (`TaskProblem.corrected`, `correct_iterations` a round).
    `members`: the same task and goal on the task's other emulators (`EmulatorSettings.members`),
    which correction turns to in turn while the corrected controller misses the goal, each
    synthesising and correcting its own plan; the best is kept, its cost counting all tried."""
    check(SOLVE_RANGES, replan_every=replan_every, correct=correct, correct_iterations=correct_iterations,
          **({} if replan_iterations is None else {"replan_iterations": replan_iterations}))
    task = problem.task
    result = problem.synthesise(learning_rate=learning_rate, momentum=momentum, iterations=iterations,
                                starts=starts, progress=progress)
    result.compile_seconds = problem.compile_seconds
    emulator_errors = problem.emulated_errors(problem.goal, result.states)
    open_loop = problem.replay(result.controls, result.seconds, result.iterations, result.states)
    closed = None
    if replan_every:
        closed = problem.closed_loop(result.variables, replan_every, replan_iterations, result.states, replan)
        closed.seconds += result.seconds
        closed.iterations += result.iterations
    corrected, corrected_plan = None, None
    if correct:
        corrected = problem.corrected(result.variables, correct, correct_iterations, result.states, first=open_loop)
        corrected.seconds += result.seconds
        corrected.iterations += result.iterations
        if members:
            corrected, corrected_plan = _corrected_by_members(
                problem, corrected, members, correct, correct_iterations, learning_rate=learning_rate,
                momentum=momentum, iterations=iterations)
    return TaskResult(task, problem.goal, problem.initial_state, result, emulator_errors, open_loop, closed,
                      replan_every, corrected, corrected_plan)
