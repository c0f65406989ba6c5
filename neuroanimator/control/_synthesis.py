"""Controller synthesis by backpropagation through time through the emulator (paper sec. 4).

The whole animation is emulated forward (a `lax.scan` over super steps) and
`jax.value_and_grad` of the objective with respect to the control variables (the weights
fixed) gives the gradient; the function is compiled once. Update rules:

- `gradient-descent` (eq. 13): `v <- v - eta dJ/dv`;
- `momentum` (eq. 14-15): `dv <- -eta dJ/dv + alpha dv; v <- v + dv`;
- any optax optimiser by name (`adam`, ...), as an option.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from tqdm.auto import tqdm

from .._errors import NeuroAnimatorError
from ..emulator import Emulator
from ._controller import Controller
from ._objective import Objective

METHODS = ("gradient-descent", "momentum", "adam")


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


def animation_function(emulator: Emulator, controller: Controller, objective: Objective, initial_state=None):
    """`(variables, initial_state, start) -> (J, states)`: emulate the animation of the
    controls from super step `start` on (from `initial_state` there) and score it.

    The remainder is shifted to the front and run through the full-length rollout, its end
    at `steps - start`, so re-planning from any step uses one compiled function. With
    `initial_state` given, returns `variables -> (J, states)` for the whole animation.
    """
    steps = controller.matrix.shape[0]
    forces = jnp.zeros((steps, emulator.layout.force.size), jnp.float32)

    def animate(variables, s0, start):
        controls = jnp.roll(controller.controls(variables), -start, axis=0)
        s0 = jnp.asarray(s0, jnp.float32)
        states = jnp.concatenate([s0[None], emulator.rollout(s0, controls, forces)])
        return objective(states, controls, steps - start), states

    if initial_state is None:
        return animate
    return lambda variables: animate(variables, jnp.asarray(initial_state, jnp.float32), 0)


def compile_synthesis(emulator: Emulator, controller: Controller, objective: Objective):
    """The compiled `(variables, initial_state, start) -> ((J, states), dJ/dvariables)` and
    its compile time; one function serves every start state and re-planning step."""
    animate = animation_function(emulator, controller, objective)
    v = jnp.zeros(controller.shape, jnp.float32)
    s0 = jnp.zeros(emulator.layout.state.size, jnp.float32)
    t = time.perf_counter()
    compiled = jax.jit(jax.value_and_grad(animate, has_aux=True)).lower(v, s0, jnp.int32(0)).compile()
    return compiled, time.perf_counter() - t


def synthesise(emulator: Emulator, controller: Controller, objective: Objective, initial_state, *,
               method: str = "momentum", learning_rate: float = 1.0, momentum: float = 0.5,
               iterations: int = 100, initial_variables=None, success=None, start: int = 0,
               compiled=None, progress: bool = True) -> Synthesis:
    """Find control variables minimising `objective` over the emulated animation.

    `success(states) -> bool` stops the run as soon as the emulated animation meets the goal.
    A NaN or infinite objective stops the run with a message and keeps the best so far.
    `start` re-plans the remainder from super step `start` (`initial_state` is the state
    there); `compiled` reuses a `compile_synthesis` result.
    """
    if method not in METHODS:
        raise NeuroAnimatorError(f"unknown synthesis method {method!r}: use one of {', '.join(METHODS)}")
    if compiled is None:
        value_and_grad, compile_seconds = compile_synthesis(emulator, controller, objective)
    else:
        value_and_grad, compile_seconds = compiled, 0.0
    v = jnp.zeros(controller.shape, jnp.float32) if initial_variables is None else jnp.asarray(initial_variables)
    s0, start_index = jnp.asarray(initial_state, jnp.float32), jnp.int32(start)
    end = controller.matrix.shape[0] - start  # the remainder's last state
    optimizer = optax.adam(learning_rate) if method == "adam" else None
    opt_state = optimizer.init(v) if optimizer else None
    step = jnp.zeros_like(v)
    history, best = [], (np.inf, v, None)
    message, succeeded = f"stopped after {iterations} iterations", False
    started = time.perf_counter()
    bar = tqdm(total=iterations, desc="synthesis", unit="it", disable=not progress)
    for i in range(iterations):
        (value, states), grad = value_and_grad(v, s0, start_index)
        value, states = float(value), np.asarray(states)[: end + 1]
        if not np.isfinite(value) or not bool(jnp.all(jnp.isfinite(grad))):
            message = f"the objective diverged (NaN) at iteration {i}; kept the best controller found"
            break
        history.append(value)
        if value < best[0]:
            best = (value, v, states)
        bar.update(1)
        bar.set_postfix(objective=f"{value:.4g}")
        if success is not None and success(states):
            succeeded, message = True, f"goal met after {i} iterations"
            best = (value, v, states)
            break
        if method == "gradient-descent":
            v = v - learning_rate * grad  # eq. 13
        elif method == "momentum":
            step = -learning_rate * grad + momentum * step  # eq. 14
            v = v + step  # eq. 15
        else:
            updates, opt_state = optimizer.update(grad, opt_state, v)
            v = optax.apply_updates(v, updates)
    bar.close()
    seconds = time.perf_counter() - started
    _, variables, states = best
    if states is None:
        raise NeuroAnimatorError(message)
    return Synthesis(
        variables=np.asarray(variables), controls=np.asarray(controller.controls(variables)),
        states=np.asarray(states), history=history, iterations=len(history), seconds=seconds,
        compile_seconds=compile_seconds, succeeded=succeeded, message=message,
    )
