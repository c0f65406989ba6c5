"""What the tasks for any model (`travel`, `reach`) read from a MuJoCo model: the horizon in
super steps, the root's horizontal position, the hinge and slide joints, and each actuator's
force and mechanical power as functions of the state and the control."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np

from ..._checks import COUNT, SECONDS
from ..._errors import NeuroAnimatorError
from ...physics import AbstractModel, LocalFrame, MujocoModel, PlanarFrame
from .._objective import _active

# The super timestep these tasks' emulators take by default, in seconds (gymnasium's
# half_cheetah acts every 0.05 s). Shorter than `data.suggested_super_step`'s 0.2 s: sampling
# half_cheetah's examples took 14 s against 40 s, and its plans kept as much on physics (44%
# of the promised distance against 40%).
SUPER_STEP_SECONDS = 0.05
# The emulator such a task trains on first use (`EmulatorSettings.training`, over the
# benchmark's defaults), in one to two minutes on two cores. On gymnasium's half_cheetah, 60,000
# examples and 128 units with noise injection halved the one-step validation loss of 20,000
# and 64 (0.08 against 0.16); 256 units trained up to 300 epochs (all 100 were used before)
# kept 83% of `travel`'s plan on physics instead of 68%, and 93% on the swimmer instead of
# 12% (docs/design.md, Tasks for any model). `reach` shares these settings; it was not
# measured again with them.
TRAINING = {"examples": 60_000, "hidden": 256, "input_noise": 0.05, "max_epochs": 300, "patience": 40}
# The controller's knots: one every this many seconds per actuator, the fastest that the
# training data's random controls change (`physics.smooth_random_inputs`).
KNOT_SECONDS = 0.25


def mujoco_model(model: AbstractModel, task: str) -> MujocoModel:
    """`model` as the MuJoCo model the task reads, or a one-line error."""
    if not isinstance(model, MujocoModel):
        raise NeuroAnimatorError(f"{task} is built for MuJoCo models (an MJCF file); {model.name} is not one")
    return model


def require_actuators(model: MujocoModel, task: str) -> None:
    if model.layout.control.size == 0:
        raise NeuroAnimatorError(f"{task}: {model.name} has no actuators, so nothing can drive it")


def horizon(model: MujocoModel, task: str, seconds: float, n: int | None) -> tuple[int, int, float]:
    """`(n, steps, seconds)`: the super timestep in simulator steps (default: the nearest to
    `SUPER_STEP_SECONDS`), the super steps that `seconds` cover, and the seconds they last;
    a one-line error for a duration that is not positive or covers no super step."""
    if n is None:
        n = max(1, round(SUPER_STEP_SECONDS / model.dt))
    COUNT.check(f"{task}: the super timestep n", n)
    SECONDS.check(f"{task}: the duration in seconds", seconds)
    step = n * model.dt
    steps = round(seconds / step)
    if steps < 1:
        raise NeuroAnimatorError(f"{task}: {seconds:g} s holds no super step of {step:g} s (N^{n} of dt "
                                 f"{model.dt:g}); ask for at least {step:g} s")
    return n, steps, steps * step


def root_axes(model: MujocoModel, task: str) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The state indices of the root's horizontal position and the world axis of each (0: x,
    1: y), from the model's frame: a free root's x and y (`LocalFrame`), a planar root's
    slides (`PlanarFrame`); a one-line error for a model whose root does not move."""
    frame = model.layout.frame
    if isinstance(frame, LocalFrame):
        return (frame.position, frame.position + 1), (0, 1)
    if isinstance(frame, PlanarFrame):
        return tuple(frame.slides), tuple(frame.axes)
    raise NeuroAnimatorError(f"{task}: the root of {model.name} does not move over the ground (it needs a "
                             "free joint, or unlimited slides along x or y, on a body of the world)")


def root_displacement(indices, axes, states, end, xp=np):
    """The root's horizontal displacement `(dx, dy)` from the first state to `states[end]`
    (0 along an axis the root does not move along)."""
    moved = states[end, xp.asarray(indices)] - states[0, xp.asarray(indices)]
    return xp.asarray(np.eye(2)[list(axes)].T, dtype=moved.dtype) @ moved


def root_position(model: MujocoModel, state: np.ndarray) -> np.ndarray:
    """Where the root body is in the world at `state` (its frame's origin), by MuJoCo's
    forward kinematics."""
    m = model.mjmodel
    data = mujoco.MjData(m)
    data.qpos[:] = model.qpos(np.asarray(state, np.float64))
    mujoco.mj_kinematics(m, data)
    return np.array(data.xpos[m.jnt_bodyid[0]] if m.njnt else data.xpos[1 if m.nbody > 1 else 0])


def body_size(model: MujocoModel) -> float:
    """The size of the model's bodies at its rest state: the diagonal of the box around the
    bounding spheres of every geom that can move (a floor, a wall or an obstacle welded to the
    world is no part of the body; MuJoCo's `stat.extent` may count them, or a `<statistic>`
    the MJCF sets). The model's extent where no geom moves."""
    m = model.mjmodel
    moving = np.asarray(m.body_weldid)[np.asarray(m.geom_bodyid)] != 0
    if not moving.any():
        return float(m.stat.extent)
    data = mujoco.MjData(m)
    data.qpos[:] = model.qpos(np.asarray(model.rest_state(), np.float64))
    mujoco.mj_kinematics(m, data)
    centres, radii = data.geom_xpos[moving], np.asarray(m.geom_rbound)[moving][:, None]
    return float(np.linalg.norm((centres + radii).max(axis=0) - (centres - radii).min(axis=0)))


_HINGE_OR_SLIDE = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
_AFFINE = (int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE))


@dataclasses.dataclass(frozen=True)
class Joint:
    """A hinge or slide joint in the state: its name, kind, the state indices of its position
    and velocity (position -1: left out of the state), and its limits (None: unlimited)."""

    name: str
    kind: str  # "hinge" or "slide"
    position: int
    velocity: int
    limits: tuple[float, float] | None


def model_joints(model: MujocoModel) -> dict[str, Joint]:
    """The model's hinge and slide joints by name, in the model's order."""
    m, names = model.mjmodel, model.layout.state.names
    found = {}
    for j in range(m.njnt):
        kind = int(m.jnt_type[j])
        if kind not in _HINGE_OR_SLIDE:
            continue
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        position = names.index(name) if name in names else -1
        limits = (float(m.jnt_range[j, 0]), float(m.jnt_range[j, 1])) if m.jnt_limited[j] else None
        found[name] = Joint(name, "hinge" if kind == int(mujoco.mjtJoint.mjJNT_HINGE) else "slide", position,
                            names.index(f"{name}.vel"), limits)
    return found


@dataclasses.dataclass(frozen=True)
class Actuators:
    """The model's actuators split by what their work can be computed from.

    An actuator on a hinge or slide joint, without activation dynamics, with a fixed gain and
    an affine bias (motors, position and velocity servos, MuJoCo's `general` of that kind)
    exerts `gear * (gain * u + b0 + b1 q + b2 qdot)` on its joint: `powered` holds their
    control indices, and per actuator the gear, gain, bias, force limits and the joint's
    state indices. Every other actuator (tendons, muscles, activation filters) is `others`."""

    powered: np.ndarray  # control indices
    gear: np.ndarray
    gain: np.ndarray
    bias: np.ndarray  # (A, 3): b0, b1, b2
    force_low: np.ndarray
    force_high: np.ndarray
    position: np.ndarray  # state index of the joint's position (0 where unused: b1 = 0)
    velocity: np.ndarray  # state index of the joint's velocity
    others: np.ndarray  # control indices

    def power(self, states, controls, xp=np):
        """Each powered actuator's mechanical power (W) at `states` `(T, S)` under `controls`
        `(T, U)`: force times joint velocity."""
        q, qdot = states[:, self.position], states[:, self.velocity]
        bias = self.bias[:, 0] + self.bias[:, 1] * q + self.bias[:, 2] * qdot
        force = self.gain * controls[:, self.powered] + bias
        return self.gear * xp.clip(force, self.force_low, self.force_high) * qdot


def actuators(model: MujocoModel) -> Actuators:
    """The model's actuators, read from the MJCF (see `Actuators`)."""
    m, names = model.mjmodel, model.layout.state.names
    rows, others = [], []
    for a in range(m.nu):
        joint = int(m.actuator_trnid[a, 0])
        affine = (int(m.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
                  and int(m.jnt_type[joint]) in _HINGE_OR_SLIDE
                  and int(m.actuator_dyntype[a]) == int(mujoco.mjtDyn.mjDYN_NONE)
                  and int(m.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
                  and int(m.actuator_biastype[a]) in _AFFINE)
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, joint) if affine else None
        bias = np.asarray(m.actuator_biasprm[a, :3], np.float64)
        if int(m.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_NONE):
            bias = np.zeros(3)
        if not affine or (bias[1] != 0 and name not in names):  # a bias on a position left out of the state
            others.append(a)
            continue
        low, high = m.actuator_forcerange[a] if m.actuator_forcelimited[a] else (-np.inf, np.inf)
        rows.append((a, m.actuator_gear[a, 0], m.actuator_gainprm[a, 0], bias, low, high,
                     names.index(name) if name in names else 0, names.index(f"{name}.vel")))
    columns = list(zip(*rows)) if rows else [()] * 8
    as_float = lambda values: np.asarray(values, np.float32)
    index = lambda values: np.asarray(values, np.int64)
    return Actuators(powered=index(columns[0]), gear=as_float(columns[1]), gain=as_float(columns[2]),
                     bias=as_float(columns[3]).reshape(-1, 3), force_low=as_float(columns[4]),
                     force_high=as_float(columns[5]), position=index(columns[6]), velocity=index(columns[7]),
                     others=index(others))


def weight(model: MujocoModel) -> float:
    """The model's weight in newtons, `M |g|` (M g with g = 9.81 where the model has no
    gravity): the scale that makes work per distance a cost of transport."""
    m = model.mjmodel
    gravity = float(np.linalg.norm(m.opt.gravity)) or 9.81
    return float(np.sum(m.body_mass)) * gravity


def work_term(model: MujocoModel, step_seconds: float):
    """The actuators' work over the animation, in units of the model's weight times a metre
    (so that its ratio to a distance is a cost of transport): the powered actuators'
    `|power|` (`Actuators.power`) averaged over each super step's two ends (the control held
    between them), times the step's duration; the other actuators pay their squared
    controls, each in units of its half range, times the step's duration instead."""
    acts = actuators(model)
    scale = step_seconds / weight(model)
    control = model.layout.control
    half = 0.5 * (np.asarray(control.high) - np.asarray(control.low))[acts.others].astype(np.float32)

    def term(states, controls, end):
        active = _active(controls, end)
        total = jnp.zeros(())
        if acts.powered.size:
            before, after = acts.power(states[:-1], controls, jnp), acts.power(states[1:], controls, jnp)
            power = 0.5 * (jnp.abs(before) + jnp.abs(after))
            total = total + scale * jnp.sum(active * power)
        if acts.others.size:
            total = total + step_seconds * jnp.sum(active * (controls[:, acts.others] / half) ** 2)
        return total

    return term

