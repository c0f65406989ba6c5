"""`truck-park`: the truck, at rest at the origin facing +x, must end at a goal position and
heading, at rest."""

from __future__ import annotations

import numpy as np

from ...physics import TRUCK_REST_HEIGHT
from ...render import Marker
from ...rotations import yaw_numpy
from .._objective import Objective, effort, goal_distance
from .._refine_settings import CalibrateSettings, RefineSettings
from .._synthesis import SynthesisSettings
from .._task import EmulatorSettings, Task
from ._rigid import angle_error, at_rest_term, heading_term, place_distance

# The truck's multi-step training (`RolloutConfig` fields and the windows' runs): 8-step windows
# from 3,000 runs, 200 epochs, Adam at 3e-3 annealed over them, noise injection 0.1, errors
# counted per state group (per variable, the height and tilt's millimetre contact jitter
# outweighed the heading and speed). At 3e-4 and 100 epochs the task emulator's Fig. 12 error
# was 0.210 (seed 0) and 0.196 (seed 1); at 3e-3 and 200 epochs 0.117 and 0.155 (docs/design.md,
# "The rollout stage's rate").
TRUCK_ROLLOUT = {"steps": 8, "max_epochs": 200, "scale": "group", "input_noise": 0.1, "window_runs": 3000,
                 "learning_rate": 3e-3}
LIBRARY_GOALS = 1000  # the calibration library's goals (docs/design.md, "A calibration library")


def _start(model):
    s = np.zeros(model.layout.state.size)
    s[2], s[3] = TRUCK_REST_HEIGHT, 1.0
    return s


def _goal(rng):
    """Anywhere the task accepts: beside and behind the start too, any heading."""
    return np.array([rng.uniform(-12.0, 12.0), rng.uniform(-12.0, 12.0), rng.uniform(-np.pi, np.pi)])


def _objective(model, goal):
    layout = model.layout
    p, _, v, w = layout.frame.root
    return Objective.of(
        effort=(1e-3, effort(layout.control.low, layout.control.high)),
        position=(1.0, goal_distance([p, p + 1], goal[:2], 0.05)),
        heading=(1.0, heading_term(layout.frame.root, goal[2], 0.03)),
        rest=(1.0, at_rest_term([v, v + 1, w + 2], 0.03)),
    )


def _errors(model, goal, states, fine, planned=None):
    p, q, v, _ = model.layout.frame.root
    end = states[-1]
    return {"position": float(np.linalg.norm(end[p:p + 2] - goal[:2])),
            "heading": angle_error(yaw_numpy(end[q:q + 4]), goal[2]),
            "speed": float(np.linalg.norm(end[v:v + 3]))}


def _markers(model, goal):
    """The parking spot (its radius the position tolerance) and the goal heading."""
    spot = (float(goal[0]), float(goal[1]), 0.0)
    return (Marker("spot", spot, size=0.25), Marker("arrow", spot, yaw=float(goal[2]), size=2.4))


TRUCK_PARK = Task(
    name="truck-park", model="truck",
    description="drive the truck from rest at the origin to a goal position and heading, ending at rest",
    goal_names=("x", "y", "heading"), default_goal=(6.0, 2.0, 0.3),
    goal_low=(-12.0, -12.0, -np.pi), goal_high=(12.0, 12.0, np.pi),
    goal_sampler=_goal, initial_state=_start, objective=_objective, errors=_errors,
    tolerances={"position": 0.25, "heading": 0.1, "speed": 0.1}, paper_iterations=15,
    # Behind the start and turned round: the truck must reverse and turn.
    hard_goal=(-6.0, 3.0, 3.1),
    goal_markers=_markers, top_down=True,
    # A descent from the zero controller cannot find the manoeuvres that goals beside and
    # behind the start need; fixed random starts do (docs/design.md, Controller synthesis).
    synthesis=SynthesisSettings(restarts=8, restart_scale=2.0),
    # 128 units, refined on the task, then trained through rollouts (`TRUCK_ROLLOUT`): open
    # loop, the drift of a 20 s drive fell from 1.0-1.4 m to 0.4-0.5 m (docs/design.md, "Errors
    # counted in metres and radians"). Two of them: the goals one misses corrected, the other
    # mostly meets (docs/design.md, "Several emulators"). Then refined through rollouts on
    # windows of its own plans' replays (half the windows), 2 rounds: open loop, `bench
    # control`'s 20 random goals met 8 instead of 2 (docs/design.md, "Refinement through rollouts").
    # Plans are made on both at once, each emulating the drive on its own (`each`): on 40 goals
    # of a stream of their own, open loop met 21 against 12 planned on the first alone and 13 on
    # the mean of the two (docs/design.md, "Planning on each emulator").
    # A calibration library of corrected plans, no shared calibration (the truck's errors are
    # not shared by its goals): each plan starts from the corrected plan of the nearest goal, on
    # the emulators corrected by its replay (docs/design.md, "A calibration library").
    emulator=EmulatorSettings(training={"hidden": 128}, refine=RefineSettings(), rollout=TRUCK_ROLLOUT,
                              refine_rollout=RefineSettings(rounds=2, goals=16, share=0.5, epochs=60), members=2,
                              each=True, calibrate=CalibrateSettings(goals=0, library=LIBRARY_GOALS)),
    goal_distance=place_distance,
)
