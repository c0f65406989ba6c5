"""`lander-land`: the lander, hovering 8 m up at the origin, must touch down softly at a goal
position and heading, upright, and stand there still, its engines off, for the last 2 s. Its
objective prices the touchdown speed the lander would reach inside a super step (the emulator
sees only the super steps, 0.5 s apart)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ...render import Marker
from ...rotations import yaw_numpy
from .._objective import Objective, Squares, _active, effort
from .._refine_settings import CalibrateSettings
from .._synthesis import SynthesisSettings
from .._task import EmulatorSettings, Task
from ._rigid import angle_error, heading_term, place_distance, tilt_angle, up_tilt

_START_HEIGHT = 8.0
_TOUCHDOWN_BAND = 0.05  # m above the resting height: "touching down"
_LANDED_STEPS = 4  # super steps (2 s) at the end that the lander must spend landed

LIBRARY_GOALS = 500  # the calibration library's goals (docs/design.md, "A calibration library")

_REST_HEIGHTS: dict[str, float] = {}


def _rest_height(model) -> float:
    """The root's height when the lander stands upright on flat ground (simulated once per
    model file)."""
    if model.content_hash not in _REST_HEIGHTS:
        s = np.zeros(model.layout.state.size)
        s[2], s[3] = 1.0, 1.0
        settled = model.simulate(s[None], np.zeros((1, 600, model.layout.control.size)))[0, -1]
        _REST_HEIGHTS[model.content_hash] = float(settled[2])
    return _REST_HEIGHTS[model.content_hash]


def _start(model):
    s = np.zeros(model.layout.state.size)
    s[2], s[3] = _START_HEIGHT, 1.0
    return s


def _markers(model, goal):
    """The landing spot (its radius the position tolerance) and the goal heading."""
    spot = (float(goal[0]), float(goal[1]), 0.0)
    return (Marker("spot", spot, size=0.5), Marker("arrow", spot, yaw=float(goal[2]), size=1.5))


def _goal(rng):
    """Anywhere the task accepts, any heading."""
    return np.array([rng.uniform(-8.0, 8.0), rng.uniform(-8.0, 8.0), rng.uniform(-np.pi, np.pi)])


def _thrust_physics(model) -> tuple[float, float]:
    """Gravity and the main engine's full-thrust acceleration, from the MJCF (m/s^2)."""
    m = model.mjmodel
    gravity = float(-m.opt.gravity[2])
    return gravity, float(m.actuator_gear[0, 2] / m.body_mass.sum())


def _soft_touchdown(model, rest_height, descent, sideways):
    """Near the ground (within 1.5 m of resting height), at every super step: the speed the
    lander would touch down at if it held that step's thrust (`v^2 = vz^2 + 2 a h`, `a` the
    net downward acceleration) costs beyond `descent`, and horizontal speed beyond
    `sideways` (feet that catch while sliding tip the lander). The emulator sees only the
    super steps, 0.5 s apart, so a touchdown inside one is invisible to a term on the
    states alone: plans then cut the engine just above the ground and hit it hard
    (docs/design.md, Controller synthesis)."""
    p, _, v, _ = model.layout.frame.root
    gravity, full_thrust = _thrust_physics(model)

    def residuals(states, controls, end):
        s = states[:-1]
        height = jnp.maximum(s[:, p + 2] - rest_height, 0.0)
        near = jnp.clip((rest_height + 1.5 - s[:, p + 2]) / 1.5, 0.0, 1.0)
        down = gravity - full_thrust * controls[:, 0]
        falling = (s[:, v + 2] < 0) | (down > 0)
        impact = jnp.sqrt(jnp.maximum(s[:, v + 2] ** 2 + 2 * down * height, 0.0) * falling + 1e-6)
        horizontal = jnp.sqrt(jnp.sum(s[:, v:v + 2] ** 2, -1) + 1e-6)
        active = _active(controls, end)[:, 0] * near
        return jnp.concatenate([active * jnp.maximum(impact - descent, 0.0) / 0.05,
                                active * jnp.maximum(horizontal - sideways, 0.0) / 0.05])

    return Squares(residuals)


def _steady_attitude(quaternion_index, angular_index, tilt, turning):
    """The whole way down: tilt and turning rates small (RMS over the steps, in units of
    `tilt` and `turning`), so that the lander flies upright instead of tumbling."""
    def residuals(states, controls, end):
        active = _active(controls, end) / jnp.sqrt(jnp.maximum(end, 1))
        s = states[1:]
        return jnp.concatenate([active * up_tilt(s[:, quaternion_index:quaternion_index + 4]) / tilt,
                                active * s[:, angular_index:angular_index + 3] / turning], axis=1)

    return Squares(residuals)


def _landed(residuals):
    """A final-state term held over the last `_LANDED_STEPS` super steps as well as the end
    (RMS over them): the lander must be down, upright and still by 2 s before the end, not
    arrive at the last moment (plans that did touched down still sliding sideways and
    tipped or bounced on their legs)."""
    back = jnp.arange(_LANDED_STEPS + 1)

    def term(states, controls, end):
        return residuals(states[end - back]) / jnp.sqrt(_LANDED_STEPS + 1.0)

    return Squares(term)


def _idle(low, high, scale):
    """Engines off once landed: every control over the last `_LANDED_STEPS` super steps
    small (RMS over them, in units of `scale` of its half range). A lander left standing on
    hover thrust is nearly weightless on its legs, and the emulator, which sees contacts only
    at the super steps, does not predict how attitude thrust then tips it: closed loop, re-plans
    from the landed state kept the main engine near hover and the attitude thrusters at full
    and tipped the lander over on a leg (docs/design.md, "Engines off once landed")."""
    half = 0.5 * (jnp.asarray(high) - jnp.asarray(low))
    back = jnp.arange(1, _LANDED_STEPS + 1)

    def residuals(states, controls, end):
        return controls[end - back] / (half * scale) / jnp.sqrt(float(_LANDED_STEPS))

    return Squares(residuals, reads_states=False)


def _objective(model, goal):
    layout = model.layout
    p, q, v, w = layout.frame.root
    rest = _rest_height(model)
    target = jnp.stack([goal[0], goal[1], jnp.asarray(rest, goal.dtype)])
    return Objective.of(
        effort=(1e-3, effort(layout.control.low, layout.control.high)),
        position=(1.0, _landed(lambda s: (s[:, p:p + 3] - target) / 0.1)),
        heading=(1.0, heading_term(layout.frame.root, goal[2], 0.05)),
        upright=(1.0, _landed(lambda s: up_tilt(s[:, q:q + 4]) / 0.05)),
        rest=(1.0, _landed(lambda s: s[:, v:v + 6] / 0.1)),
        touchdown=(1.0, _soft_touchdown(model, rest, 0.3, 0.2)),
        steady=(1.0, _steady_attitude(q, w, 0.1, 0.3)),
        idle=(1.0, _idle(layout.control.low, layout.control.high, 0.1)),
    )


def _errors(model, goal, states, fine, planned=None, *, rest=None):
    p, q, v, _ = model.layout.frame.root
    rest = _rest_height(model) if rest is None else rest
    near = fine[:, p + 2] <= rest + _TOUCHDOWN_BAND
    touchdown = float(np.max(-fine[near, v + 2])) if near.any() else float("inf")
    end = states[-1]
    return {"position": float(np.linalg.norm(end[p:p + 2] - goal[:2])),
            "touchdown_speed": max(touchdown, 0.0), "tilt": tilt_angle(end[q:q + 4]),
            "height": float(abs(end[p + 2] - rest)),
            "heading": angle_error(yaw_numpy(end[q:q + 4]), goal[2])}


def _emulated_errors(model, emulator):
    """The lander's errors on an emulator, against the emulator's own ground: where it comes
    to rest standing upright with the engine off (its ground sits a few centimetres off the
    real one, so on the physical standing height its touchdown band is never reached and
    its landings never count)."""
    s = _start(model)
    s[2] = _rest_height(model)
    standing = float(emulator.simulate(s[None], np.zeros((1, 10, model.layout.control.size)))[0, -1, 2])
    return lambda goal, states: _errors(model, goal, states, states, rest=standing)


LANDER_LAND = Task(
    name="lander-land", model="lander",
    description="land the lander from 8 m up softly on a goal spot with a goal heading, upright",
    goal_names=("x", "y", "heading"), default_goal=(3.0, -2.0, 0.4),
    goal_low=(-8.0, -8.0, -np.pi), goal_high=(8.0, 8.0, np.pi),
    goal_sampler=_goal, initial_state=_start, objective=_objective, errors=_errors,
    tolerances={"position": 0.5, "touchdown_speed": 0.5, "tilt": 0.2, "height": 0.1}, paper_iterations=15,
    emulated_errors=_emulated_errors,
    goal_markers=_markers, top_down=True, goal_distance=place_distance,
    # Half the runs start low (`landing` starts: gentle touchdowns, standing under thrust);
    # robust normalisation and the Huber loss keep the rare hard impacts from drowning the
    # flight's small attitude changes.
    # Its height seen as at most 10 m (`LocalFrame.ceiling`): flights that climb beyond the data's
    # heights stay within them; in flight the mean of three erred by 0.45 instead of 0.56
    # (docs/design.md, "A ceiling for the lander's height").
    emulator=EmulatorSettings(training={"examples": 200_000, "hidden": 96, "rest_fraction": 0.3,
                                        "control_amplitude": (0.05, 1.0), "starts": "landing",
                                        "normalisation": "robust", "loss": "huber", "ceiling": 10.0},
                              # three, from seeds 0-2, planned on as their mean: closed loop, each alone
                              # meets 7-12 of the 20 random goals and their mean 16; corrected, each alone
                              # 10-15 and the three in turn 19 (docs/design.md, "Several emulators")
                              members=3, ensemble=True,
                              # plans corrected step by step by the mean's errors along 10 replays of
                              # plans for goals of their own: the lift it lacks through a descent
                              # (docs/design.md, "Calibration")
                              # and a library of corrected plans: each plan starts from the one
                              # for the nearest goal, on the emulator corrected by its replay
                              # (docs/design.md, "A calibration library")
                              calibrate=CalibrateSettings(library=LIBRARY_GOALS)),
    # Not refined by data aggregation: three rounds on landings raised its in-flight error
    # from 0.61 to 0.99, and it met 2 of 20 random goals closed loop (docs/design.md).
    # Far off, turned round.
    hard_goal=(-7.0, 6.0, -2.8),
    # Closed loop, 20 iterations a re-plan: with the engines off once landed, 20 of 20 random
    # goals on each of two streams of goals of their own, as with 10, and the hard goal 0.39 m
    # off, met (10: 0.72 m; 15: 0.53 m; docs/design.md, "Engines off once landed"). Before that
    # term, 10 met 18 of 20 against 14 with 5 (docs/design.md, Calibration).
    synthesis=SynthesisSettings(restarts=8, restart_scale=2.0, replan_iterations=20),
)
