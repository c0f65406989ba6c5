"""`dolphin-swim`: the dolphin, at rest facing +x, must swim as far as it can in 10 s along a
goal heading, paying for its actuator work. There is no goal state to meet, so synthesis runs
until the objective stops improving, and the goal check is the distance on the physical model:
at least 90% of the emulated one. The forward distance is linear, not a sum of squares, so the
task uses the paper's gradient descent with momentum."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ...render import Marker
from .._objective import Objective, _active
from .._synthesis import SynthesisSettings
from .._task import EmulatorSettings, Task


def _start(model):
    return model.rest_state()


def _goal(rng):
    return np.array([rng.uniform(-0.4, 0.4)])


def _direction(heading, xp=np):
    return xp.stack([xp.cos(heading), xp.sin(heading), xp.zeros_like(heading)])


def _markers(model, goal):
    """The goal heading, an arrow from the resting dolphin's centre."""
    centre = np.asarray(model.centre_of_mass(_start(model)), np.float64)
    return (Marker("arrow", tuple(centre.tolist()), yaw=float(goal[0]), size=2.0),)


def _forward_term(model, heading):
    """Minus the centre's displacement along the goal heading (minimising it swims forward)."""
    centre, direction = model.centre_of_mass, _direction(heading, jnp).astype(jnp.float32)
    return lambda states, controls, end: -jnp.dot(centre(states[end]) - centre(states[0]), direction)


def _muscle_work(model):
    """Actuator work, in activation-metres: each muscle's activation times how far its
    springs changed length over each super step, summed over the animation (a muscle that
    holds still costs nothing; one that works against the body's motion costs its travel)."""
    structure = model.structure
    active = structure.muscle >= 0
    pairs = structure.springs[active]
    belongs = jnp.asarray(np.eye(len(structure.muscle_names))[structure.muscle[active]], jnp.float32)
    nodes = len(structure.masses)

    def term(states, controls, end):
        x = states[:, : 3 * nodes].reshape(states.shape[0], nodes, 3)
        length = jnp.sqrt(jnp.sum((x[:, pairs[:, 1]] - x[:, pairs[:, 0]]) ** 2, -1) + 1e-12)
        travel = jnp.sqrt(jnp.diff(length, axis=0) ** 2 + 1e-10)  # |dl| per step, smooth at 0
        return jnp.sum(_active(controls, end) * controls * (travel @ belongs))

    return term


def _objective(model, goal):
    return Objective.of(forward=(1.0, _forward_term(model, goal[0])), work=(0.02, _muscle_work(model)))


def _errors(model, goal, states, fine, planned=None):
    centre, direction = model.centre_of_mass, _direction(goal[0])

    def distance(s):
        return float(np.dot(centre(np.asarray(s[-1])) - centre(np.asarray(s[0])), direction))

    travelled = distance(states)
    promised = travelled if planned is None else distance(planned)
    # Only a plan that goes somewhere (over 0.1 m) can be kept on physics.
    shortfall = max(0.0, 1.0 - travelled / promised) if promised > 0.1 else float("inf")
    return {"distance": travelled, "planned_distance": promised, "shortfall": shortfall}


DOLPHIN_SWIM = Task(
    name="dolphin-swim", model="dolphin",
    description="swim the dolphin as far as it can in 10 s along a goal heading, paying for actuator work",
    goal_names=("heading",), default_goal=(0.0,), goal_low=(-0.5 * np.pi,), goal_high=(0.5 * np.pi,),
    goal_sampler=_goal, initial_state=_start, objective=_objective, errors=_errors, tolerances={"shortfall": 0.1},
    goal_markers=_markers,
    # 60 variables: one per 2 emulator steps (1 s) for each of the 6 muscles (paper sec. 6)
    knots=10, seconds=10.0, paper_iterations=20,
    # Momentum's eta and alpha: the best 20-iteration swim over eta 1.5-40, alpha 0-0.9 on the
    # default goal; the paper's 20 iterations are the budget.
    synthesis=SynthesisSettings(method="momentum", learning_rate=10.0, momentum=0.3, iterations=20,
                                converged_below=0.01),
    # two, from seeds 0-1, planned on as their mean: open loop, the first alone promised 40% more
    # than it swam and met none of the 20 random goals, their mean all 20
    # (docs/design.md, "Several emulators")
    emulator=EmulatorSettings(regularise=True, members=2, ensemble=True),
)
