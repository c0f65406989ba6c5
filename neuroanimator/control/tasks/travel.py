"""`travel`, for any MuJoCo model with actuators whose root moves over the ground: from rest in
its pose, move the root as far as it can along a goal heading (rad in the horizontal plane,
0 = world +x) in T seconds (default 5), paying for actuator work. It is `dolphin-swim`'s
objective for any body: minus the root's displacement along the heading, plus 0.1 times the
actuators' work in units of the body's weight times a metre, so that the price of a metre is
a tenth of the cost of transport.

The root is the model's frame's (`physics.LocalFrame`: a free joint's x and y;
`physics.PlanarFrame`: the unlimited slides along x and y of a body of the world). A root
that slides along one axis only takes headings within 60 degrees of it, either way.

There is no goal state to meet, so synthesis spends its budget (100 iterations, the best
kept), and the goal check is on the physical replay: the distance travelled at least 80% of
the distance the plan (its emulated animation) promised. The distance is linear, not a sum of
squares, so the task uses Adam, whose steps do not depend on the objective's scale, which
differs from body to body. Plans drive the body where random controls rarely take it
(running), so the emulator trained on first use is refined there by data aggregation, and then
through rollouts on windows of its own plans' replays."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..._errors import NeuroAnimatorError
from ...render import Marker
from .._objective import Objective
from .._refine_settings import RefineSettings, StartsChoice
from .._synthesis import SynthesisSettings
from .._task import EmulatorSettings, Task, TaskFactory
from ._generic import (
    KNOT_SECONDS,
    TRAINING,
    body_size,
    horizon,
    mujoco_model,
    require_actuators,
    root_axes,
    root_displacement,
    root_position,
    work_term,
)

SECONDS = 5.0
WORK_WEIGHT = 0.1  # per unit of work in weight-metres: a tenth of the cost of transport
SHORTFALL = 0.2  # the physical replay travels at least 80% of the plan's distance
_OFF_AXIS = np.pi / 3  # a root along one axis: headings at most this far off it
# Three rounds of two random headings each (docs/design.md, Tasks for any model).
REFINE = RefineSettings(rounds=3, goals=2)
# Then one epoch through 8-step windows of random runs (errors per state group), and two rounds
# of refinement through rollouts, half the windows cut from the replays of plans for four random
# headings (`EmulatorSettings.refine_rollout`, as for truck-park). Over four headings of
# gymnasium's models, open loop, the plans kept 91% of their promise on the swimmer (66% without),
# 90% on the hopper (60%) and 64% on half_cheetah (63%), and physics went 1.23 m, 1.42 m and
# 3.56 m (0.98, 1.65 and 4.06 m); the sampling and training take about 7 minutes instead of 1-1.5
# (docs/design.md, "Refinement through rollouts for travel").
ROLLOUT = {"steps": 8, "max_epochs": 1, "scale": "group", "input_noise": 0.05, "window_runs": 1000,
           "learning_rate": 1e-3}
REFINE_ROLLOUT = RefineSettings(rounds=2, goals=4, share=0.5, epochs=30)
# One start or six side by side, chosen per task emulator on six headings of its own replayed on
# physics: over six more headings, six starts took the hopper 2.70 m on average against 1.32 m
# and the swimmer 1.29 m against 0.91 m, and half_cheetah 3.26 m against 3.88 m; on an earlier
# emulator of the hopper, six fell backwards (docs/design.md, "Random starts for travel").
STARTS = StartsChoice(candidates=(1, 6), goals=6)


def _direction(heading, xp=np):
    return xp.stack([xp.cos(heading), xp.sin(heading)])


def build(model, *, seconds: float = SECONDS, n: int | None = None) -> Task:
    """`travel` for `model` over `seconds`, on an emulator of super timestep `n` simulator
    steps (default: the nearest to 0.05 s); a one-line error for a model without actuators
    or without a root that moves, or for a duration that holds no super step."""
    model = mujoco_model(model, "travel")
    require_actuators(model, "travel")
    indices, axes = root_axes(model, "travel")
    n, steps, seconds = horizon(model, "travel", seconds, n)
    work = work_term(model, n * model.dt)
    # Only a plan that goes somewhere (over a tenth of the body's size) can be kept on physics.
    size = body_size(model)
    somewhere = 0.1 * size
    # The heading a body facing +x travels by default: along +x where the root slides along x.
    facing = 0.0 if 0 in axes else 0.5 * np.pi
    name, start = model.name, model.rest_state()

    def objective(model, goal):
        direction = _direction(goal[0], jnp).astype(jnp.float32)

        def forward(states, controls, end):
            return -jnp.dot(root_displacement(indices, axes, states, end, jnp), direction)

        return Objective.of(forward=(1.0, forward), work=(WORK_WEIGHT, work))

    def distance(states, heading) -> float:
        moved = root_displacement(indices, axes, np.asarray(states, np.float64), -1)
        return float(moved @ _direction(heading))

    def errors(model, goal, states, fine, planned=None):
        travelled = distance(states, goal[0])
        promised = travelled if planned is None else distance(planned, goal[0])
        shortfall = max(0.0, 1.0 - travelled / promised) if promised > somewhere else float("inf")
        return {"distance": travelled, "planned_distance": promised, "shortfall": shortfall}

    def check_heading(goal):
        if len(axes) == 1:
            along = abs(np.cos(goal[0] - facing))
            if along < np.cos(_OFF_AXIS):
                raise NeuroAnimatorError(f"travel: the root of {name} slides along {'xy'[axes[0]]} only; "
                                         f"heading {goal[0]:g} rad is more than 60 degrees off it")

    def sampler(rng):
        return np.array([facing + rng.uniform(-0.4, 0.4)])

    def markers(model, goal):
        """The goal heading, an arrow from the root's start on the ground."""
        x, y, _ = root_position(model, start)
        return (Marker("arrow", (float(x), float(y), 0.0), yaw=float(goal[0]), size=max(size, 0.5)),)

    return Task(
        name="travel", model=model.name,
        description=f"move the root of {model.name} as far as it can in {seconds:g} s along a goal heading, "
                    "paying for actuator work",
        goal_names=("heading",), default_goal=(facing,), goal_low=(-np.pi,), goal_high=(np.pi,),
        goal_sampler=sampler, initial_state=lambda model: start.copy(), objective=objective, errors=errors,
        tolerances={"shortfall": SHORTFALL}, goal_check=check_heading, goal_markers=markers,
        knots=max(1, min(steps, round(seconds / KNOT_SECONDS))), seconds=seconds, n=n, dt=model.dt,
        synthesis=SynthesisSettings(method="adam", learning_rate=0.1, iterations=100, stop_at_goal=False),
        emulator=EmulatorSettings(training=dict(TRAINING), refine=REFINE, rollout=dict(ROLLOUT),
                                  refine_rollout=REFINE_ROLLOUT, choose_starts=STARTS),
    )


TRAVEL = TaskFactory(
    name="travel", build=build,
    description="move the root of any model with actuators as far as it can in --seconds (default 5) along a "
                "goal heading, paying for actuator work",
    goal="heading in rad, 0 = world +x",
)
