"""The paper's control tasks (sec. 6, Fig. 11, 13): each is a physical model, a start, a goal
given as a parameter, an objective built from the goal, and the goal errors measured on the
physical model's replay.

- `pendulum-reach`: the active 3-link pendulum, released hanging at rest, must end at goal
  joint angles with zero velocity after 20 s. Its motors give at most 1 N m against 22 N m of
  gravity torque on the first joint with the links horizontal: one push lifts the first link
  by under 0.1 rad, so a goal far from hanging is reached only by pumping, swinging back and
  forth in resonance.
- `truck-park`: the truck, at rest at the origin facing +x, must end at a goal position and
  heading, at rest.
- `lander-land`: the lander, hovering 8 m up at the origin, must touch down softly at a goal
  position and heading, upright, and stand there still for the last 2 s. Its objective
  prices the touchdown speed the lander would reach inside a super step (the emulator sees
  only the super steps, 0.5 s apart).
- `dolphin-swim`: the dolphin, at rest facing +x, must swim as far as it can in 10 s along a
  goal heading, paying for its actuator work; there is no goal state to meet, so synthesis
  runs until the objective stops improving, and the goal check is the issue's: the distance
  on the physical model at least 90% of the emulated one.

The first three objectives are sums of squares (`Squares`), so any of the update rules
applies, Levenberg-Marquardt included; the dolphin's forward distance is linear, so it uses
the paper's gradient descent with momentum.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax.numpy as jnp
import numpy as np

from .._errors import NeuroAnimatorError
from ..physics import TRUCK_REST_HEIGHT, AbstractModel, Group
from ..rotations import yaw_numpy
from ._objective import Objective, Squares, _active, effort, final_state, goal_distance


@dataclasses.dataclass(frozen=True)
class Task:
    """A control task. `goal_low`/`goal_high` bound the goals accepted; `goal_sampler` draws
    the random goals of the benchmark; `errors` measures a physical animation (states at the
    super steps, and at every simulator step) against the goal; `met` says whether those
    errors are within the task's tolerances."""

    name: str
    model: str
    description: str
    goal_names: tuple[str, ...]
    default_goal: tuple[float, ...]
    goal_low: tuple[float, ...]
    goal_high: tuple[float, ...]
    goal_sampler: Callable[[np.random.Generator], np.ndarray]
    initial_state: Callable[[AbstractModel], np.ndarray]
    # (model, goal) -> Objective; written with jnp so that the goal may be traced: synthesis
    # compiles once per task and emulator, the goal an argument.
    objective: Callable[[AbstractModel, jnp.ndarray], Objective]
    # (model, goal, states, fine, planned) -> errors; `planned` is the emulated animation the
    # controller was synthesised on (None on the emulator itself).
    errors: Callable[..., dict[str, float]]
    tolerances: dict[str, float]
    knots: int = 20
    seconds: float = 20.0
    n: int = 50
    dt: float = 0.01  # the model's simulator step (checked against it)
    paper_iterations: int = 15
    method: str = "levenberg-marquardt"
    learning_rate: float = 1.0
    momentum: float = 0.5  # alpha of the momentum rule (paper eq. 14)
    iterations: int = 30
    # Synthesis stops when the emulated animation is within this fraction of the tolerances,
    # leaving room for the emulator's own error on the physical model.
    emulator_margin: float = 0.5
    # The emulator's settings beyond the benchmark defaults (`bench._suite.default_spec`).
    emulator: dict = dataclasses.field(default_factory=dict)
    # Per actuator, the fraction of its range (about the middle) the controller may use:
    # the task's actuator limits, inside the model's (and the emulator's training range).
    control_fraction: tuple[float, ...] | None = None
    # Run the emulator with the model's regularisation steps (deformable models, sec. 5.3).
    regularise: bool = False
    # Synthesis stops when the emulated animation meets the goal (within `emulator_margin`);
    # a task without a goal state (`None`) stops when the objective improved by less than
    # this fraction over the last 3 iterations.
    converged_below: float | None = None
    # (model, emulator) -> (goal, emulated states) -> errors: how synthesis judges an emulated
    # animation, where the emulator's world differs from the model's in a way the errors
    # measure (the lander's emulated ground); None: `errors` on the super steps.
    emulated_errors: Callable | None = None

    def emulated_check(self, model, emulator) -> Callable[[np.ndarray, np.ndarray], dict[str, float]]:
        """`(goal, states) -> errors` for animations on `emulator`."""
        if self.emulated_errors is not None:
            return self.emulated_errors(model, emulator)
        return lambda goal, states: self.errors(model, goal, states, states)

    def control_group(self, model: AbstractModel) -> Group:
        group = model.layout.control
        if self.control_fraction is None:
            return group
        low, high = np.asarray(group.low), np.asarray(group.high)
        middle, half = 0.5 * (low + high), 0.5 * (high - low) * np.asarray(self.control_fraction)
        return dataclasses.replace(group, low=tuple((middle - half).tolist()), high=tuple((middle + half).tolist()))

    @property
    def steps(self) -> int:
        return int(round(self.seconds / self.dt / self.n))

    def check_goal(self, goal) -> np.ndarray:
        """The goal as an array, or a one-line error: wrong size, not finite, out of range."""
        try:
            goal = np.asarray(goal, np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise NeuroAnimatorError(f"{self.name}: the goal must be numbers ({', '.join(self.goal_names)})") from None
        if goal.size != len(self.goal_names):
            raise NeuroAnimatorError(f"{self.name}: the goal has {len(self.goal_names)} values "
                                     f"({', '.join(self.goal_names)}), got {goal.size}")
        if not np.all(np.isfinite(goal)):
            raise NeuroAnimatorError(f"{self.name}: the goal must be finite, got {goal.tolist()}")
        for name, value, low, high in zip(self.goal_names, goal, self.goal_low, self.goal_high):
            if not low <= value <= high:
                raise NeuroAnimatorError(f"{self.name}: goal {name} = {value:g} is outside the reachable "
                                         f"range [{low:g}, {high:g}]")
        return goal

    def met(self, errors: dict[str, float], margin: float = 1.0) -> bool:
        """Whether the errors are within the tolerances (scaled by `margin`)."""
        return all(errors[k] <= margin * v for k, v in self.tolerances.items())


# --- pendulum-reach -------------------------------------------------------------------------

def _pendulum_goal(rng):
    first = rng.choice([-1, 1]) * rng.uniform(0.3, 0.55)
    return np.array([first, *rng.uniform(-0.2, 0.2, 2)])


def _pendulum_objective(model, goal):
    layout = model.layout
    return Objective.of(
        effort=(1e-3, effort(layout.control.low, layout.control.high)),
        final=(1.0, final_state(layout, range(6), jnp.concatenate([goal, jnp.zeros(3)]), [0.05] * 3 + [0.1] * 3)),
    )


def _pendulum_errors(model, goal, states, fine, planned=None):
    d = states[-1, :3] - goal
    return {"angle": float(np.max(np.abs(np.arctan2(np.sin(d), np.cos(d))))),
            "speed": float(np.max(np.abs(states[-1, 3:6])))}


# --- rigid bodies: heading and tilt from the quaternion (w, x, y, z) --------------------------

def _heading_vector(q):
    """The body x axis projected on the ground, unit: `(cos yaw, sin yaw)`."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    v = jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)], -1)
    return v / jnp.sqrt(jnp.sum(v * v, -1, keepdims=True) + 1e-12)


def _up_tilt(q):
    """The body z axis's horizontal components (0, 0 when upright)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack([2 * (x * z + w * y), 2 * (y * z - w * x)], -1)


def _tilt(q) -> float:
    """Angle between the body's z axis and the vertical."""
    w, x, y, z = np.asarray(q)
    return float(np.arccos(np.clip(1 - 2 * (x * x + y * y), -1.0, 1.0)))


def _angle_error(a, b):
    return float(np.abs(np.arctan2(np.sin(a - b), np.cos(a - b))))


def _heading_term(root, heading, scale):
    target = jnp.stack([jnp.cos(heading), jnp.sin(heading)]).astype(jnp.float32)
    return Squares(lambda states, controls, end: (_heading_vector(states[end, root[1]:root[1] + 4]) - target) / scale)


def _at_rest_term(indices, scale):
    indices = jnp.asarray(indices)
    return Squares(lambda states, controls, end: states[end, indices] / scale)


# --- truck-park ---------------------------------------------------------------------------------

def _truck_start(model):
    s = np.zeros(model.layout.state.size)
    s[2], s[3] = TRUCK_REST_HEIGHT, 1.0
    return s


def _truck_goal(rng):
    return np.array([rng.uniform(4.0, 9.0), rng.uniform(-3.0, 3.0), rng.uniform(-0.6, 0.6)])


def _truck_objective(model, goal):
    layout = model.layout
    p, q, v, w = layout.frame.root
    return Objective.of(
        effort=(1e-3, effort(layout.control.low, layout.control.high)),
        position=(1.0, goal_distance([p, p + 1], goal[:2], 0.05)),
        heading=(1.0, _heading_term(layout.frame.root, goal[2], 0.03)),
        rest=(1.0, _at_rest_term([v, v + 1, w + 2], 0.03)),
    )


def _truck_errors(model, goal, states, fine, planned=None):
    p, q, v, w = model.layout.frame.root
    end = states[-1]
    return {"position": float(np.linalg.norm(end[p:p + 2] - goal[:2])),
            "heading": _angle_error(yaw_numpy(end[q:q + 4]), goal[2]),
            "speed": float(np.linalg.norm(end[v:v + 3]))}


# --- lander-land --------------------------------------------------------------------------------

_LANDER_START_HEIGHT = 8.0
_TOUCHDOWN_BAND = 0.05  # m above the resting height: "touching down"


_REST_HEIGHTS: dict[str, float] = {}


def _lander_rest_height(model) -> float:
    """The root's height when the lander stands upright on flat ground (simulated once per
    model file)."""
    if model.content_hash not in _REST_HEIGHTS:
        s = np.zeros(model.layout.state.size)
        s[2], s[3] = 1.0, 1.0
        settled = model.simulate(s[None], np.zeros((1, 600, model.layout.control.size)))[0, -1]
        _REST_HEIGHTS[model.content_hash] = float(settled[2])
    return _REST_HEIGHTS[model.content_hash]


def _lander_start(model):
    s = np.zeros(model.layout.state.size)
    s[2], s[3] = _LANDER_START_HEIGHT, 1.0
    return s


def _lander_goal(rng):
    radius, angle = rng.uniform(1.0, 5.0), rng.uniform(-np.pi, np.pi)
    return np.array([radius * np.cos(angle), radius * np.sin(angle), rng.uniform(-0.6, 0.6)])


def _lander_thrust_physics(model) -> tuple[float, float]:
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
    states alone: plans cut the engine 0.4 m up and hit the ground at 1.2 m/s."""
    p, _, v, _ = model.layout.frame.root
    gravity, full_thrust = _lander_thrust_physics(model)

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
        return jnp.concatenate([active * _up_tilt(s[:, quaternion_index:quaternion_index + 4]) / tilt,
                                active * s[:, angular_index:angular_index + 3] / turning], axis=1)

    return Squares(residuals)


_LANDED_STEPS = 4  # super steps (2 s) at the end that the lander must spend landed


def _landed(residuals):
    """A final-state term held over the last `_LANDED_STEPS` super steps as well as the end
    (RMS over them): the lander must be down, upright and still by 2 s before the end, not
    arrive at the last moment (plans that did touched down still sliding sideways, 0.3-0.9
    m/s, and tipped or bounced on their legs)."""
    back = jnp.arange(_LANDED_STEPS + 1)

    def term(states, controls, end):
        return residuals(states[end - back]) / jnp.sqrt(_LANDED_STEPS + 1.0)

    return Squares(term)


def _lander_objective(model, goal):
    layout = model.layout
    p, q, v, w = layout.frame.root
    rest = _lander_rest_height(model)
    target = jnp.stack([goal[0], goal[1], jnp.asarray(rest, goal.dtype)])
    return Objective.of(
        effort=(1e-3, effort(layout.control.low, layout.control.high)),
        position=(1.0, _landed(lambda s: (s[:, p:p + 3] - target) / 0.1)),
        heading=(1.0, _heading_term(layout.frame.root, goal[2], 0.05)),
        upright=(1.0, _landed(lambda s: _up_tilt(s[:, q:q + 4]) / 0.05)),
        rest=(1.0, _landed(lambda s: s[:, v:v + 6] / 0.1)),
        touchdown=(1.0, _soft_touchdown(model, rest, 0.3, 0.2)),
        steady=(1.0, _steady_attitude(q, w, 0.1, 0.3)),
    )


def _lander_errors(model, goal, states, fine, planned=None, *, rest=None):
    p, q, v, w = model.layout.frame.root
    rest = _lander_rest_height(model) if rest is None else rest
    near = fine[:, p + 2] <= rest + _TOUCHDOWN_BAND
    touchdown = float(np.max(-fine[near, v + 2])) if near.any() else float("inf")
    end = states[-1]
    tilt = _tilt(end[q:q + 4])
    return {"position": float(np.linalg.norm(end[p:p + 2] - goal[:2])),
            "touchdown_speed": max(touchdown, 0.0), "tilt": tilt,
            "height": float(abs(end[p + 2] - rest)),
            "heading": _angle_error(yaw_numpy(end[q:q + 4]), goal[2])}


def _lander_emulated_errors(model, emulator):
    """The lander's errors on an emulator, against the emulator's own ground: where it comes
    to rest standing upright with the engine off (its ground sits a few centimetres off the
    real one, so on the physical standing height its touchdown band is never reached and
    its landings never count)."""
    s = _lander_start(model)
    s[2] = _lander_rest_height(model)
    standing = float(emulator.simulate(s[None], np.zeros((1, 10, model.layout.control.size)))[0, -1, 2])
    return lambda goal, states: _lander_errors(model, goal, states, states, rest=standing)


# --- dolphin-swim -------------------------------------------------------------------------------

def _direction(heading, xp=np):
    return xp.stack([xp.cos(heading), xp.sin(heading), xp.zeros_like(heading)])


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


def _dolphin_objective(model, goal):
    return Objective.of(forward=(1.0, _forward_term(model, goal[0])), work=(0.02, _muscle_work(model)))


def _dolphin_errors(model, goal, states, fine, planned=None):
    centre, direction = model.centre_of_mass, _direction(goal[0])
    distance = lambda s: float(np.dot(centre(np.asarray(s[-1])) - centre(np.asarray(s[0])), direction))
    travelled = distance(states)
    promised = travelled if planned is None else distance(planned)
    # Only a plan that goes somewhere (over 0.1 m) can be kept on physics.
    shortfall = max(0.0, 1.0 - travelled / promised) if promised > 0.1 else float("inf")
    return {"distance": travelled, "planned_distance": promised, "shortfall": shortfall}


TASKS: dict[str, Task] = {
    "pendulum-reach": Task(
        name="pendulum-reach", model="pendulum-active",
        description="swing the active pendulum from hanging to goal joint angles, ending at rest",
        goal_names=("angle1", "angle2", "angle3"), default_goal=(0.5, -0.15, 0.15),
        goal_low=(-0.5 * np.pi,) * 3, goal_high=(0.5 * np.pi,) * 3,
        goal_sampler=_pendulum_goal, initial_state=lambda model: np.zeros(model.layout.state.size),
        objective=_pendulum_objective, errors=_pendulum_errors,
        tolerances={"angle": 0.1, "speed": 0.2}, paper_iterations=20,
    ),
    "truck-park": Task(
        name="truck-park", model="truck",
        description="drive the truck from rest at the origin to a goal position and heading, ending at rest",
        goal_names=("x", "y", "heading"), default_goal=(6.0, 2.0, 0.3),
        goal_low=(-12.0, -12.0, -np.pi), goal_high=(12.0, 12.0, np.pi),
        goal_sampler=_truck_goal, initial_state=_truck_start,
        objective=_truck_objective, errors=_truck_errors,
        tolerances={"position": 0.25, "heading": 0.1, "speed": 0.1}, paper_iterations=15,
    ),
    "lander-land": Task(
        name="lander-land", model="lander",
        description="land the lander from 8 m up softly on a goal spot with a goal heading, upright",
        goal_names=("x", "y", "heading"), default_goal=(3.0, -2.0, 0.4),
        goal_low=(-8.0, -8.0, -np.pi), goal_high=(8.0, 8.0, np.pi),
        goal_sampler=_lander_goal, initial_state=_lander_start,
        objective=_lander_objective, errors=_lander_errors,
        tolerances={"position": 0.5, "touchdown_speed": 0.5, "tilt": 0.2, "height": 0.1}, paper_iterations=15,
        emulated_errors=_lander_emulated_errors,
        # Half the runs start low (`landing` starts: gentle touchdowns, standing under thrust);
        # robust normalisation and the Huber loss keep the rare hard impacts from drowning
        # the flight's small attitude changes (see benchmarks/NOTES.md).
        emulator={"examples": 200_000, "hidden": 96, "rest_fraction": 0.3, "control_amplitude": (0.05, 1.0),
                  "starts": "landing", "normalisation": "robust", "loss": "huber"},
    ),
    "dolphin-swim": Task(
        name="dolphin-swim", model="dolphin",
        description="swim the dolphin as far as it can in 10 s along a goal heading, paying for actuator work",
        goal_names=("heading",), default_goal=(0.0,), goal_low=(-0.5 * np.pi,), goal_high=(0.5 * np.pi,),
        goal_sampler=lambda rng: np.array([rng.uniform(-0.4, 0.4)]),
        initial_state=lambda model: model.rest_state(),
        objective=_dolphin_objective, errors=_dolphin_errors, tolerances={"shortfall": 0.1},
        # 60 variables: one per 2 emulator steps (1 s) for each of the 6 muscles (paper sec. 6)
        # Momentum's eta and alpha: the best 20-iteration swim over eta 1.5-40, alpha 0-0.9 on the
        # default goal (see benchmarks/NOTES.md); the paper's 20 iterations are the budget.
        knots=10, seconds=10.0, paper_iterations=20, method="momentum", learning_rate=10.0, momentum=0.3,
        iterations=20, regularise=True, converged_below=0.01,
    ),
}


def get_task(name: str) -> Task:
    if name not in TASKS:
        raise NeuroAnimatorError(f"unknown task {name!r}: use one of {', '.join(TASKS)}")
    return TASKS[name]
