"""`pendulum-reach`: the active 3-link pendulum, released hanging at rest, must end at goal
joint angles with zero velocity after 20 s. Its motors give at most 1 N m against 22 N m of
gravity torque on the first joint with the links horizontal: one push lifts the first link by
under 0.1 rad, so a goal far from hanging is reached only by pumping, swinging back and forth
in resonance."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ...render import Marker
from .._objective import Objective, effort, final_state
from .._refine_settings import RefineSettings
from .._synthesis import SynthesisSettings
from .._task import EmulatorSettings, Task


def _start(model):
    return np.zeros(model.layout.state.size)


def _goal(rng):
    first = rng.choice([-1, 1]) * rng.uniform(0.3, 0.55)
    return np.array([first, *rng.uniform(-0.2, 0.2, 2)])


def _objective(model, goal):
    layout = model.layout
    return Objective.of(
        effort=(1e-3, effort(layout.control.low, layout.control.high)),
        final=(1.0, final_state(layout, range(6), jnp.concatenate([goal, jnp.zeros(3)]), [0.05] * 3 + [0.1] * 3)),
    )


def _errors(model, goal, states, fine, planned=None):
    d = states[-1, :3] - goal
    return {"angle": float(np.max(np.abs(np.arctan2(np.sin(d), np.cos(d))))),
            "speed": float(np.max(np.abs(states[-1, 3:6])))}


def _markers(model, goal):
    """The goal pose, at rest, as a ghost."""
    return (Marker("pose", state=np.concatenate([goal, np.zeros(3)])),)


PENDULUM_REACH = Task(
    name="pendulum-reach", model="pendulum-active",
    description="swing the active pendulum from hanging to goal joint angles, ending at rest",
    goal_names=("angle1", "angle2", "angle3"), default_goal=(0.5, -0.15, 0.15),
    goal_low=(-0.5 * np.pi,) * 3, goal_high=(0.5 * np.pi,) * 3,
    goal_sampler=_goal, initial_state=_start, objective=_objective, errors=_errors,
    tolerances={"angle": 0.1, "speed": 0.2}, paper_iterations=20, goal_markers=_markers,
    emulator=EmulatorSettings(refine=RefineSettings()),
    # Closed loop, a plan that still meets the goal from the measured state is kept: re-plans
    # that spend their whole budget descend past the goal to where the emulator is less right
    # (16 of the 20 random goals met, against 20 open loop).
    synthesis=SynthesisSettings(replan="on-miss"),
)
