"""Controller synthesis by backpropagation through time through the emulator (paper sec. 4).

The whole animation is emulated forward (a `lax.scan` over super steps) and
`jax.value_and_grad` of the objective with respect to the control variables (the weights
fixed) gives the gradient; the function is compiled once. Update rules:

- `gradient-descent` (eq. 13): `v <- v - eta dJ/dv`;
- `momentum` (eq. 14-15): `dv <- -eta dJ/dv + alpha dv; v <- v + dv`;
- `adam` (optax), as an option;
- `levenberg-marquardt`, beyond the paper, for objectives that are sums of squares (every
  term a `Squares`): each iteration takes the residuals and their Jacobian with respect to
  the variables and solves `(J^T J + lambda diag(J^T J)) dv = -J^T r`; a step that does not
  lower the objective is refused and `lambda` raised. An iteration is one such evaluation,
  refused or not. The Jacobian is taken in forward mode (`jax.jacfwd`, one forward pass per
  variable, batched), or (`jacobian="reverse"`) the rows of the terms that read the states
  in reverse mode (one backward pass per row, batched) and those of the controls alone
  (`effort`) without the emulator: fewer passes where the goal is a few final values.

On several emulators kept apart (`emulator.Members`, beyond the paper) the objective is the mean
of the members' objectives, each on its own emulated animation (its residuals those of every
member, scaled by `1/sqrt(M)`), and a goal test asks the goal of every member's animation.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from .._checks import NON_NEGATIVE, POSITIVE, Range, check_fields
from .._errors import NeuroAnimatorError
from ..emulator import AbstractEmulator, Members
from ._controller import Controller
from ._objective import Objective

METHODS = ("gradient-descent", "momentum", "adam", "levenberg-marquardt")
REPLAN = ("always", "on-miss")  # closed loop: when a re-plan changes the plan (`SynthesisSettings.replan`)
JACOBIANS = ("forward", "reverse")  # how Levenberg-Marquardt's Jacobian is taken (`jacobian_mode`)


ITERATIONS = Range(1, 10**6, integer=True)  # an iteration budget
STARTS_SEED = 4243  # the fixed random variables of `SynthesisSettings.starts`

# XLA:CPU's options for the synthesis function. Its fusion emitters (the default) take each
# kernel through MLIR before LLVM; the elemental emitters before them compile the same kernels
# in 30-40% less time, iterations within about 10% either way (`bench compile`), and a synthesis
# is one function compiled for a few dozen calls. Batched rollouts run 3x slower with them, so
# nothing else uses them (docs/design.md, "Compiling a plan").
SYNTHESIS_COMPILER_OPTIONS: dict[str, str | bool] = {"xla_cpu_use_fusion_emitters": False}


@dataclasses.dataclass(frozen=True)
class SynthesisSettings:
    """How synthesis optimises the control variables.

    `method`: the update rule, one of `METHODS`; `learning_rate`: eta of gradient-descent,
    momentum and adam; `momentum`: alpha of the momentum rule (paper eq. 14); `iterations`:
    the budget. Stopping early: a task's synthesis stops when the emulated animation meets the
    goal within `emulator_margin` of the tolerances (leaving room for the emulator's own error
    on the physical model; `TaskProblem` builds that test, `synthesise`'s `success`); a task
    without a goal state sets `converged_below` instead, and stops once the best objective
    improved by less than that fraction of its magnitude over the last 3 iterations, or sets
    `stop_at_goal` False and spends the whole budget, keeping the best iterate (`travel`,
    whose objective may rise for a while before Adam finds its way down).

    `replan`, closed loop (`TaskProblem.closed_loop`), with `replan_iterations` a re-plan:
    "always" spends each re-plan's budget;
    "on-miss" keeps the plan while its emulated remainder from the measured state meets the
    goal within `emulator_margin`, and re-plans (stopping once it meets again) only where it
    misses. For an emulator without a bias that the re-plans must fight, descending further
    than the goal asks moves the plan where the emulator is less right (the pendulum).
    """

    method: str = "levenberg-marquardt"
    learning_rate: float = dataclasses.field(default=1.0, metadata=POSITIVE.field())
    momentum: float = dataclasses.field(default=0.5, metadata=Range(0, 1).field())
    iterations: int = dataclasses.field(default=30, metadata=ITERATIONS.field())
    emulator_margin: float = dataclasses.field(default=0.5, metadata=NON_NEGATIVE.field())
    converged_below: float | None = dataclasses.field(default=None, metadata=Range(0, optional=True).field())
    # Multiple starts, for goals a descent from the zero controller cannot reach (a truck that
    # must reverse and turn): when the run from zeros ends without meeting the goal, up to
    # `restarts` more runs start from fixed random variables (normal, standard deviation
    # `restart_scale`; the same starts for every goal), and the best is kept.
    restarts: int = dataclasses.field(default=0, metadata=Range(0, 1000, integer=True).field())
    restart_scale: float = dataclasses.field(default=1.5, metadata=POSITIVE.field())
    # Starts side by side: `starts` runs in one batched synthesis (the value and gradient
    # `vmap`ped over the variables), the first from the usual start (zeros, or the variables
    # given), the others from fixed random variables (normal, `restart_scale`; `STARTS_SEED`);
    # the best iterate of any is kept. The update rules of gradient-descent, momentum and adam
    # act on each variable alone, so each start descends as it would alone.
    starts: int = dataclasses.field(default=1, metadata=Range(1, 256, integer=True).field())
    stop_at_goal: bool = True
    replan: str = "always"
    replan_iterations: int = dataclasses.field(default=5, metadata=ITERATIONS.field())

    def __post_init__(self):
        check_fields(self)
        if self.method not in METHODS:
            raise NeuroAnimatorError(f"unknown synthesis method {self.method!r}: use one of {', '.join(METHODS)}")
        if self.replan not in REPLAN:
            raise NeuroAnimatorError(f"unknown re-planning rule {self.replan!r}: use one of {', '.join(REPLAN)}")
        if self.starts > 1 and self.method == "levenberg-marquardt":
            raise NeuroAnimatorError("starts side by side need an element-wise update rule (gradient-descent, "
                                     "momentum or adam), not levenberg-marquardt")


@dataclasses.dataclass
class Synthesis:
    """What a synthesis run found: the best variables and controls, the objective per
    iteration (the value before each update), and its cost."""

    variables: np.ndarray
    controls: np.ndarray
    states: np.ndarray  # the emulated animation of the best controls, (steps - start + 1, S)
    history: list[float]
    iterations: int
    seconds: float  # the iterations, compilation excluded
    compile_seconds: float
    succeeded: bool
    message: str
    # On `Members`: every member's animation `(M, steps - start + 1, S)`; `states` is the first's.
    member_states: np.ndarray | None = None
    starts: int = 1  # side by side (`SynthesisSettings.starts`)


def _objective_of(objective) -> Callable[[jnp.ndarray], Objective]:
    """`goal -> Objective`: a task's builder as it is, a fixed objective ignoring the goal."""
    return (lambda goal: objective) if isinstance(objective, Objective) else objective


def _shifted_controls(controller: Controller, variables, start):
    """The controls from super step `start` on, shifted to the front."""
    return jnp.roll(controller.controls(variables), -start, axis=0)


Planner = AbstractEmulator | Members  # what synthesis plans on


def _emulate(emulator: Planner, controller: Controller, variables, s0, start, offsets=None):
    """The controls from super step `start` on, shifted to the front, and the emulated
    animation from `s0` through the full-length rollout (each step corrected by `offsets`
    `(steps, D)`, shifted with the controls, where given): `(steps + 1, S)`, and on
    `Members` one per member, `(M, steps + 1, S)` (the offsets `(M, steps, D)`)."""
    steps = controller.matrix.shape[0]
    forces = jnp.zeros((steps, emulator.layout.force.size), jnp.float32)
    controls = _shifted_controls(controller, variables, start)
    if offsets is not None:
        offsets = jnp.roll(offsets, -start, axis=-2)
    s0 = jnp.asarray(s0, jnp.float32)
    states = emulator.rollout(s0, controls, forces, offsets)
    first = jnp.broadcast_to(s0, states.shape[:-2] + (1, s0.size))
    return controls, jnp.concatenate([first, states], axis=-2)


def _score(objective: Objective, states, controls, end):
    """The objective of one animation, or the mean of several `(M, steps + 1, S)`'."""
    if states.ndim == 3:
        return jnp.mean(jax.vmap(lambda s: objective(s, controls, end))(states))
    return objective(states, controls, end)


def _residuals(objective: Objective, states, controls, end, reads_states=None):
    """The residuals of one animation, or of several `(M, steps + 1, S)` (each member's,
    scaled by `1/sqrt(M)`: half their sum of squares is the mean objective)."""
    if states is not None and states.ndim == 3:
        r = jax.vmap(lambda s: objective.residuals(s, controls, end, reads_states))(states)
        return jnp.ravel(r) / jnp.sqrt(states.shape[0])
    return objective.residuals(states, controls, end, reads_states)


def animation_function(emulator: Planner, controller: Controller, objective, initial_state=None):
    """`(variables, initial_state, start, goal[, offsets]) -> (J, states)`: emulate the
    animation of the controls from super step `start` on (from `initial_state` there), each
    step corrected by `offsets` where given (`AbstractEmulator.offsets`), and score it.

    `objective` is an `Objective`, or `goal -> Objective` (a task's, written in jnp), so that
    one compiled function serves every goal. The remainder is shifted to the front and run
    through the full-length rollout, its end at `steps - start`, so re-planning from any step
    uses one compiled function too. With `initial_state` given (and a fixed objective),
    returns `variables -> (J, states)` for the whole animation.
    """
    steps = controller.matrix.shape[0]
    objective_of = _objective_of(objective)

    def animate(variables, s0, start, goal, offsets=None):
        controls, states = _emulate(emulator, controller, variables, s0, start, offsets)
        return _score(objective_of(goal), states, controls, steps - start), states

    if initial_state is None:
        return animate
    no_goal = jnp.zeros(0, jnp.float32)
    return lambda variables: animate(variables, jnp.asarray(initial_state, jnp.float32), 0, no_goal)


def _residual_function(emulator: Planner, controller: Controller, objective, jacobian: str = "forward"):
    """`(variables, initial_state, start, goal[, offsets]) -> ((J, states), (r, dr/dvariables))`,
    the Jacobian flattened to `(residuals, variables)`, taken as `jacobian` says (`JACOBIANS`;
    in reverse mode the rows of the terms that read the states come first)."""
    if jacobian not in JACOBIANS:
        raise ValueError(f"jacobian must be one of {JACOBIANS}, got {jacobian!r}")
    steps = controller.matrix.shape[0]
    objective_of = _objective_of(objective)

    def residuals(flat, s0, start, goal, offsets, reads_states=None):
        controls, states = _emulate(emulator, controller, flat.reshape(controller.shape), s0, start, offsets)
        r = _residuals(objective_of(goal), states, controls, steps - start, reads_states)
        return r, (r, states)

    def of_controls(flat, start, goal):
        controls = _shifted_controls(controller, flat.reshape(controller.shape), start)
        r = objective_of(goal).residuals(None, controls, steps - start, reads_states=False)
        return r, r

    def forward(flat, s0, start, goal, offsets):
        jac, (r, states) = jax.jacfwd(residuals, has_aux=True)(flat, s0, start, goal, offsets)
        return r, jac, states

    def reverse(flat, s0, start, goal, offsets):
        jac, (r, states) = jax.jacrev(residuals, has_aux=True)(flat, s0, start, goal, offsets, True)
        jac_c, r_c = jax.jacfwd(of_controls, has_aux=True)(flat, start, goal)
        return jnp.concatenate([r, r_c]), jnp.concatenate([jac, jac_c]), states

    jacobian_of = reverse if jacobian == "reverse" else forward

    def evaluate(variables, s0, start, goal, offsets=None):
        r, jac, states = jacobian_of(variables.reshape(-1), s0, start, goal, offsets)
        return (0.5 * jnp.sum(r**2), states), (r, jac)

    return evaluate


def jacobian_mode(emulator: Planner, controller: Controller, objective, goal_size: int = 0) -> str:
    """The cheaper mode of Levenberg-Marquardt's Jacobian (`JACOBIANS`) for this problem:
    "reverse" where the terms that read the states have fewer than half as many residuals as
    there are variables (the truck's and the pendulum's final-state goals: 7 and 6 rows against
    40 and 60 variables, half the time of forward mode), else "forward" (the lander's terms over
    every step: 417 rows against 80, where reverse mode took 8x as long)."""
    steps = controller.matrix.shape[0]

    def rows():
        controls, states = _emulate(emulator, controller, jnp.zeros(controller.shape, jnp.float32),
                                    jnp.zeros(emulator.layout.state.size, jnp.float32), 0)
        objective_now = _objective_of(objective)(jnp.zeros(goal_size, jnp.float32))
        return _residuals(objective_now, states, controls, steps, reads_states=True)

    variables = controller.shape[0] * controller.shape[1]
    return "reverse" if 2 * jax.eval_shape(rows).shape[0] < variables else "forward"


def synthesis_function(emulator: Planner, controller: Controller, objective, method: str = "momentum",
                       goal_size: int = 0, corrected: bool = False, jacobian: str = "forward",
                       starts: int = 1) -> tuple[Callable, tuple]:
    """The synthesis function that `compile_synthesis` compiles, uncompiled, and example
    arguments of its shapes (zeros); with `starts` > 1 `vmap`ped over `starts` variables."""
    probe = _objective_of(objective)(jnp.zeros(goal_size, jnp.float32))
    if method == "levenberg-marquardt":
        if not probe.least_squares:
            raise NeuroAnimatorError("levenberg-marquardt needs an objective made of sums of squares")
        function = _residual_function(emulator, controller, objective, jacobian)
    else:
        function = jax.value_and_grad(animation_function(emulator, controller, objective), has_aux=True)
    args: tuple = (jnp.zeros(controller.shape, jnp.float32), jnp.zeros(emulator.layout.state.size, jnp.float32),
                   jnp.int32(0), jnp.zeros(goal_size, jnp.float32))
    if corrected:
        members = (len(emulator.members),) if isinstance(emulator, Members) else ()
        args += (jnp.zeros(members + (controller.matrix.shape[0], emulator.layout.change_size), jnp.float32),)
    if starts > 1:
        function = jax.vmap(function, in_axes=(0,) + (None,) * (len(args) - 1))
        args = (jnp.zeros((starts,) + controller.shape, jnp.float32),) + args[1:]
    return function, args


def compile_synthesis(emulator: Planner, controller: Controller, objective, method: str = "momentum",
                      goal_size: int = 0, corrected: bool = False,
                      compiler_options: dict[str, str | bool] | None = None, jacobian: str = "forward",
                      starts: int = 1):
    """The compiled `(variables, initial_state, start, goal) -> ((J, states), dJ/dvariables)`
    (for `levenberg-marquardt`: `((J, states), (residuals, Jacobian))`) and its compile time
    (tracing, compilation and the first call's one-time set-up); one function serves every
    start state, re-planning step and goal (`goal_size` values; 0 for a fixed `Objective`).
    `corrected`: the function takes the steps' `offsets` `(steps, D)` as a fifth argument.
    `compiler_options`: XLA's (None: `SYNTHESIS_COMPILER_OPTIONS` on the CPU; `{}`: XLA's own).
    `jacobian`: how Levenberg-Marquardt's Jacobian is taken (`JACOBIANS`). `starts` > 1: the
    function of `SynthesisSettings.starts`, variables, values, states and gradients one per start.
    For `adam`, the compile time includes its update's (`adam_step`) for the variables' shape."""
    t = time.perf_counter()
    function, args = synthesis_function(emulator, controller, objective, method, goal_size, corrected, jacobian,
                                        starts)
    if compiler_options is None and jax.default_backend() == "cpu":
        compiler_options = SYNTHESIS_COMPILER_OPTIONS
    compiled = jax.jit(function).lower(*args).compile(compiler_options=compiler_options or None)
    jax.block_until_ready(compiled(*args))  # the first call's one-time set-up counts here too
    if method == "adam":  # its update rule too, compiled once per shape
        adam_step(tuple(args[0].shape))
    return compiled, time.perf_counter() - t


@functools.cache
def adam_step(shape: tuple[int, ...]):
    """Optax's Adam as one compiled function for variables of `shape` (float32):
    `(grad, state, variables, learning_rate) -> (variables, state)`, with its initial state.
    Run eagerly, its few dozen array operations each compile on first use (0.4-0.5 s in a
    fresh process, where the synthesis loop it steps takes 0.1 s) and each dispatch on every
    iteration; compiled once per shape, for the life of the process."""

    def step(grad, state, variables, learning_rate):
        updates, state = optax.adam(learning_rate).update(grad, state, variables)
        return optax.apply_updates(variables, updates), state

    v = jnp.zeros(shape, jnp.float32)
    state = jax.jit(optax.adam(1.0).init)(v)  # the state does not depend on the rate
    compiled = jax.jit(step).lower(v, state, v, jnp.float32(1.0)).compile()
    return compiled, jax.tree.map(np.asarray, state)


class _LevenbergMarquardt:
    """Damping control after Nielsen (1999): the gain ratio of actual to predicted decrease
    scales `lambda` down after a good step; a refused step raises it by a growing factor."""

    def __init__(self, damping: float = 1.0):
        self.damping, self.factor = damping, 2.0
        self.point = None  # (J, variables, residuals, Jacobian) of the last accepted point
        self.predicted = None

    def next(self, value, v, residual, jacobian):
        if self.point is None or value < self.point[0]:
            if self.point is not None:
                rho = (self.point[0] - value) / max(self.predicted, 1e-30)
                self.damping *= max(1 / 3, 1 - (2 * rho - 1) ** 3)
                self.factor = 2.0
            self.point = (value, v, np.asarray(residual, np.float64), np.asarray(jacobian, np.float64))
        else:  # refused: raise the damping (bounded, so that a long run of refusals stays finite)
            self.damping = min(self.damping * self.factor, 1e12)
            self.factor = min(2 * self.factor, 1e6)
        value, v, r, jac = self.point
        a, g = jac.T @ jac, jac.T @ r
        a[np.diag_indices_from(a)] += self.damping * np.diag(a) + 1e-9
        step = np.linalg.solve(a, -g)
        self.predicted = 0.5 * (r @ r - np.sum((r + jac @ step) ** 2))
        return v + step.reshape(v.shape).astype(v.dtype)


def synthesise(emulator: Planner, controller: Controller,
               objective: Objective | Callable[[jnp.ndarray], Objective], initial_state,
               settings: SynthesisSettings, *, success: Callable[[np.ndarray], bool] | None = None,
               initial_variables=None, start: int = 0, goal=None, compiled=None, offsets=None,
               progress: bool = True) -> Synthesis:
    """Find control variables minimising `objective` over the emulated animation from
    `initial_state`, by the update rule, rates and budget of `settings`.

    `success(states) -> bool` stops the run as soon as the emulated animation meets the goal
    (on `Members`, `states` holds every member's, `(M, steps + 1, S)`);
    `settings.converged_below` (for objectives without a goal state) stops it once the best
    objective improved by less than that fraction of its magnitude over the last 3
    iterations. A NaN or infinite objective stops the run with a message and keeps the best
    so far. `initial_variables` warm-starts the run (default: zeros); `start` re-plans the
    remainder from super step `start` (`initial_state` is the state there); `compiled` reuses
    a `compile_synthesis` result (with `settings.starts` > 1, one compiled for that many
    starts). `objective` is an `Objective`, or a task's
    `goal -> Objective` with `goal` given. `offsets` `(steps, D)` correct each emulated step
    (`AbstractEmulator.offsets`, on `Members` `(M, steps, D)`; a given `compiled` must be
    `corrected` then).
    """
    method, learning_rate, momentum = settings.method, settings.learning_rate, settings.momentum
    iterations, converged_below = settings.iterations, settings.converged_below
    goal = np.zeros(0, np.float32) if goal is None else np.asarray(goal, np.float32)
    starts = settings.starts
    if compiled is None:
        value_and_grad, compile_seconds = compile_synthesis(emulator, controller, objective, method, goal.size,
                                                            corrected=offsets is not None, starts=starts)
    else:
        value_and_grad, compile_seconds = compiled, 0.0
    # The loop works in numpy: eager JAX operations would each compile on first use.
    v = np.zeros(controller.shape, np.float32) if initial_variables is None else np.asarray(initial_variables, np.float32)
    if starts > 1:
        rng = np.random.default_rng(STARTS_SEED)
        v = np.concatenate([v[None], rng.normal(0.0, settings.restart_scale, (starts - 1,) + v.shape)]).astype(np.float32)
    s0, start_index = np.asarray(initial_state, np.float32), np.int32(start)
    extra = () if offsets is None else (np.asarray(offsets, np.float32),)
    end = controller.matrix.shape[0] - start  # the remainder's last state
    if method == "adam":
        t = time.perf_counter()
        adam, opt_state = adam_step(v.shape)
        compile_seconds += time.perf_counter() - t  # 0 once compiled for this shape
        rate = np.float32(learning_rate)
    step = np.zeros_like(v)
    marquardt = _LevenbergMarquardt()
    history: list[float] = []
    best: tuple[float, np.ndarray, np.ndarray | None] = (np.inf, v, None)
    message, succeeded = f"stopped after {iterations} iterations", False
    started = time.perf_counter()
    with tqdm(total=iterations, desc="synthesis", unit="it", disable=not progress) as bar:
        for i in range(iterations):
            (value, states), grad = value_and_grad(v, s0, start_index, goal, *extra)
            states = np.asarray(states)[..., : end + 1, :]
            grad = jax.tree.map(np.asarray, grad)
            if starts > 1:  # the best start's value and animation; a start that diverged gets no more gradient
                values = np.asarray(value, np.float64)
                finite = np.isfinite(values) & np.isfinite(grad.reshape(starts, -1)).all(axis=1)
                if not finite.any():
                    message = f"the objective diverged (NaN) at iteration {i} on every start; kept the best found"
                    break
                grad = np.where(finite.reshape((starts,) + (1,) * (grad.ndim - 1)), grad, 0.0).astype(np.float32)
                k = int(np.argmin(np.where(finite, values, np.inf)))
                value, states, current = float(values[k]), states[k], v[k]
            else:
                value, current = float(value), v
                if not np.isfinite(value) or not all(bool(np.all(np.isfinite(g))) for g in jax.tree.leaves(grad)):
                    message = f"the objective diverged (NaN) at iteration {i}; kept the best controller found"
                    break
            history.append(value)
            if value < best[0]:
                best = (value, current, states)
            bar.set_postfix(objective=f"{value:.4g}", refresh=False)  # drawn at the bar's own rate
            bar.update(1)
            if success is not None and success(states):
                succeeded, message = True, f"goal met at iteration {i + 1}"
                best = (value, current, states)
                break
            if converged_below is not None and len(history) > 3 and \
                    history[-4] - best[0] <= converged_below * abs(history[-4]):
                succeeded, message = True, f"converged at iteration {i + 1} (under {converged_below:.0%} in 3 iterations)"
                break
            if method == "levenberg-marquardt":
                v = marquardt.next(value, v, *grad)
            elif method == "gradient-descent":
                v = v - learning_rate * grad  # eq. 13
            elif method == "momentum":
                step = -learning_rate * grad + momentum * step  # eq. 14
                v = v + step  # eq. 15
            else:
                v, opt_state = adam(grad, opt_state, v, rate)
                v = np.asarray(v)
    seconds = time.perf_counter() - started
    if starts > 1:
        message += f" (the best of {starts} starts side by side)"
    _, variables, states = best
    if states is None:
        raise NeuroAnimatorError(message)
    states = np.asarray(states)
    return Synthesis(
        variables=np.asarray(variables), controls=np.asarray(controller.controls(variables)),
        states=states[0] if states.ndim == 3 else states, history=history, iterations=len(history), seconds=seconds,
        compile_seconds=compile_seconds, succeeded=succeeded, message=message,
        member_states=states if states.ndim == 3 else None, starts=starts,
    )
