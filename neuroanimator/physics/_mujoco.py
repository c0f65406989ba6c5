"""A physical model backed by MuJoCo, generic over any MJCF file.

- State: the `qpos` entries followed by every `qvel` entry (names from the joints). Joint
  positions that do not change the future motion (the rotation angle of a round wheel) can
  be left out of the state with

      <custom><text name="neuroanimator:state" data="exclude=JOINT JOINT ..."/></custom>

  their velocities stay in; simulation starts them at their `qpos0` value.
- Structure the emulator uses (`Layout`): hinge angles without limits (sin/cos inputs),
  quaternions of free and ball joints, and a root under gravity along -z that `T_0` takes
  the horizontal position (and heading) off: a free root body (`LocalFrame`), or unlimited
  slides along the world's x and y and a vertical hinge after them (`PlanarFrame`).
- Where runs start: a model with a moving root and no sampler of its own starts near its
  first keyframe (else `qpos0`), its joints moved by a share of their ranges (`PoseStarts`),
  which the MJCF may set:

      <custom><text name="neuroanimator:starts" data="spread=0.1 velocity=0.1 key=NAME"/></custom>

- Where runs restart: a training run starts afresh where a state variable leaves a band (a
  body fallen below a height), as `generate --inside` or the MJCF says:

      <custom><text name="neuroanimator:runs" data="inside=rootz 0.8 2.0"/></custom>

  The same text may name the families of the runs' random controls (`INPUT_FAMILIES`:
  `controls=smooth bang-bang periodic`; `generate --control-families` says the same).

- Controls: the model's actuators (`ctrl`), within their `ctrlrange`.
- External forces: named inputs declared in the MJCF as custom text elements

      <custom>
        <text name="neuroanimator:force:push1" data="body=link1 direction=1 0 0 range=-2 2"/>
      </custom>

  each a force of the given magnitude along a world-frame direction at the body's centre of
  mass, applied through `xfrc_applied`.

Batched simulation is one call to `mujoco.rollout` (multi-threaded C, no Python loop over
steps).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from .. import rotations
from .._errors import NeuroAnimatorError
from ._base import Group, Layout, check_inputs
from ._frames import LocalFrame, PlanarFrame
from ._inputs import check_input_families
from ._model import AbstractModel

FORCE_PREFIX = "neuroanimator:force:"
STATE_TEXT = "neuroanimator:state"
STARTS_TEXT = "neuroanimator:starts"
RUNS_TEXT = "neuroanimator:runs"
RELEASE_ANGLE_RANGE = (-np.pi / 2, np.pi / 2)  # animations start anywhere up to horizontal
BEYOND = "beyond"  # the named sampler of starts beyond a model's data (`sample_beyond_states`)
_FULL = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
_QPOS = int(mujoco.mjtState.mjSTATE_QPOS)
_QVEL = int(mujoco.mjtState.mjSTATE_QVEL)
_CTRL = int(mujoco.mjtState.mjSTATE_CTRL)
_XFRC = int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)


def _offset(m: mujoco.MjModel, spec: int, element: int) -> int:
    """Where `element` starts inside a state vector of signature `spec`."""
    before = spec & (element - 1)
    return mujoco.mj_stateSize(m, before)


@dataclasses.dataclass(frozen=True)
class ExternalForce:
    name: str
    body: int
    direction: tuple[float, float, float]
    low: float
    high: float


def _parse_forces(m: mujoco.MjModel) -> list[ExternalForce]:
    forces = []
    for i in range(m.ntext):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TEXT, i) or ""
        if not name.startswith(FORCE_PREFIX):
            continue
        data = _text_data(m, i)
        try:
            fields = dict(_split_fields(data))
            body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, fields["body"][0])
            direction = tuple(float(v) for v in fields["direction"])
            low, high = (float(v) for v in fields["range"])
        except (KeyError, ValueError) as e:
            raise NeuroAnimatorError(
                f"custom text {name!r} must read 'body=NAME direction=X Y Z range=LOW HIGH', got {data!r}"
            ) from e
        if body < 0:
            raise NeuroAnimatorError(f"custom text {name!r} names an unknown body {fields['body'][0]!r}")
        if len(direction) != 3 or not low < high:
            raise NeuroAnimatorError(f"custom text {name!r}: direction needs 3 numbers and range LOW < HIGH")
        forces.append(ExternalForce(name[len(FORCE_PREFIX) :], body, direction, low, high))
    return forces


def _split_fields(data: str):
    key, values = None, []
    for token in data.split():
        if "=" in token:
            if key is not None:
                yield key, values
            key, first = token.split("=", 1)
            values = [first] if first else []
        else:
            values.append(token)
    if key is not None:
        yield key, values


@dataclasses.dataclass(frozen=True)
class PoseStarts:
    """Where the runs of a model with a moving root start when it has no sampler of its own:
    its keyframe `key` (the first where it has keyframes and `key` is None, else `qpos0`),
    each hinge and slide moved uniformly by up to `spread` of its range (of 1 rad or 1 m
    where it has none), a free or ball joint turned by a random rotation of `spread` rad
    (normal per axis), and each velocity normal with `velocity` of that width per second.
    The MJCF may set them: `<custom><text name="neuroanimator:starts" data="spread=0.05
    velocity=0.2 key=NAME"/></custom>`."""

    spread: float = 0.1
    velocity: float = 0.1
    key: str | None = None

    @classmethod
    def from_model(cls, m: mujoco.MjModel) -> PoseStarts:
        data = _custom_text(m, STARTS_TEXT)
        if data is None:
            return cls()
        fields = dict(_split_fields(data))
        unknown = set(fields) - {"spread", "velocity", "key"}
        try:
            if unknown:
                raise ValueError
            starts = cls(spread=float(fields["spread"][0]) if "spread" in fields else cls.spread,
                         velocity=float(fields["velocity"][0]) if "velocity" in fields else cls.velocity,
                         key=" ".join(fields["key"]) if "key" in fields else None)
        except (ValueError, IndexError):
            raise NeuroAnimatorError(f"custom text {STARTS_TEXT!r} must read 'spread=S velocity=V key=NAME' "
                                     f"(each optional, S and V >= 0), got {data!r}") from None
        if not (starts.spread >= 0 and starts.velocity >= 0 and np.isfinite([starts.spread, starts.velocity]).all()):
            raise NeuroAnimatorError(f"custom text {STARTS_TEXT!r}: spread and velocity must be finite and >= 0, "
                                     f"got {data!r}")
        if starts.key is not None and mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, starts.key) < 0:
            raise NeuroAnimatorError(f"custom text {STARTS_TEXT!r} names an unknown keyframe {starts.key!r}")
        return starts

    def sample(self, m: mujoco.MjModel, rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Full `qpos` `(count, nq)` and `qvel` `(count, nv)`."""
        key = 0 if self.key is None else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, self.key)
        base = m.key_qpos[key] if m.nkey else m.qpos0
        qpos = np.repeat(np.asarray(base, np.float64)[None], count, axis=0)
        qvel = np.zeros((count, m.nv))
        for j in range(m.njnt):
            kind, qa, va = int(m.jnt_type[j]), int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
            if kind in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                low, high = m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf)
                width = float(high - low) if m.jnt_limited[j] else 1.0
                qpos[:, qa] = np.clip(qpos[:, qa] + rng.uniform(-1, 1, count) * self.spread * width, low, high)
                qvel[:, va] = rng.normal(0.0, self.velocity * width, count)
            else:  # a free joint's quaternion after its position, a ball joint's alone
                q = qa + 3 if kind == int(mujoco.mjtJoint.mjJNT_FREE) else qa
                turn = rotations.from_rotation_vector_numpy(rng.normal(0.0, self.spread, (count, 3)))
                qpos[:, q : q + 4] = rotations.multiply_numpy(qpos[:, q : q + 4], turn)
                size = 6 if kind == int(mujoco.mjtJoint.mjJNT_FREE) else 3
                qvel[:, va : va + size] = rng.normal(0.0, self.velocity, (count, size))
        return qpos, qvel


def _run_settings(m: mujoco.MjModel, names: tuple[str, ...]) -> tuple[tuple[str, float, float] | None,
                                                                      tuple[str, ...] | None]:
    """`neuroanimator:runs` `inside=NAME LOW HIGH` (the band a training run must stay in)
    and `controls=FAMILY ...` (the families of its random controls), either or both."""
    data = _custom_text(m, RUNS_TEXT)
    if data is None:
        return None, None
    form = f"custom text {RUNS_TEXT!r} must read 'inside=NAME LOW HIGH' and/or 'controls=FAMILY ...', got {data!r}"
    fields = dict(_split_fields(data))
    if not fields or set(fields) - {"inside", "controls"}:
        raise NeuroAnimatorError(form)
    band = families = None
    if "inside" in fields:
        try:
            if len(fields["inside"]) != 3:
                raise ValueError
            band = check_run_band(names, (fields["inside"][0], float(fields["inside"][1]), float(fields["inside"][2])),
                                  f"custom text {RUNS_TEXT!r}")
        except ValueError:
            raise NeuroAnimatorError(form) from None
    if "controls" in fields:
        families = check_input_families(fields["controls"], f"custom text {RUNS_TEXT!r}")
    return band, families


def check_run_band(names: tuple[str, ...], band, what: str) -> tuple[str, float, float]:
    """`band` `(state variable, low, high)` checked against the state's `names`."""
    name, low, high = band
    if name not in names:
        raise NeuroAnimatorError(f"{what}: {name!r} is no state variable (they are {', '.join(names)})")
    if not (np.isfinite([low, high]).all() and low < high):
        raise NeuroAnimatorError(f"{what}: the band needs finite LOW < HIGH, got {low:g} {high:g}")
    return str(name), float(low), float(high)


def _text_data(m: mujoco.MjModel, i: int) -> str:
    """The `data` of custom text element `i`."""
    adr, size = m.text_adr[i], m.text_size[i]
    return bytes(m.text_data[adr : adr + size]).split(b"\0")[0].decode()


def _custom_text(m: mujoco.MjModel, name: str) -> str | None:
    i = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXT, name)
    return None if i < 0 else _text_data(m, i)


def _excluded_positions(m: mujoco.MjModel) -> set[int]:
    """qpos indices left out of the state (`neuroanimator:state` `exclude=JOINT ...`)."""
    data = _custom_text(m, STATE_TEXT)
    if data is None:
        return set()
    fields = dict(_split_fields(data))
    excluded = set()
    for joint in fields.get("exclude", []):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
        if j < 0:
            raise NeuroAnimatorError(f"custom text {STATE_TEXT!r} excludes an unknown joint {joint!r}")
        if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            raise NeuroAnimatorError(f"custom text {STATE_TEXT!r}: only hinge and slide positions can be excluded")
        excluded.add(int(m.jnt_qposadr[j]))
    return excluded


@dataclasses.dataclass
class _Structure:
    qpos_kept: list[int]  # qpos indices in the state, in order
    names: list[str]
    angles: list[int]  # state indices
    quaternions: list[int]
    root: tuple[int, int, int, int] | None
    # A planar root (`PlanarFrame`): slide positions, their world axes, slide velocities,
    # the vertical hinge's position and velocity (-1: none), as state indices.
    planar: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...], int, int] | None = None
    slides: tuple[int, ...] = ()  # state indices of slide joints' positions and velocities


def _structure(m: mujoco.MjModel) -> _Structure:
    """The state's entries and what the emulator needs to know about them."""
    qpos_names, qvel_names = [""] * m.nq, [""] * m.nv
    angles, quaternions, slides = [], [], []
    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        kind = int(m.jnt_type[j])
        qa, va = m.jnt_qposadr[j], m.jnt_dofadr[j]
        if kind == int(mujoco.mjtJoint.mjJNT_FREE):
            pos = [f"{name}.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
            vel = [f"{name}.{c}" for c in ("vx", "vy", "vz", "wx", "wy", "wz")]
            quaternions.append(int(qa) + 3)
        elif kind == int(mujoco.mjtJoint.mjJNT_BALL):
            pos = [f"{name}.{c}" for c in ("qw", "qx", "qy", "qz")]
            vel = [f"{name}.{c}" for c in ("wx", "wy", "wz")]
            quaternions.append(int(qa))
        else:
            pos, vel = [name], [f"{name}.vel"]
            # A hinge without limits can turn all the way round: theta and theta + 2 pi are one state.
            if kind == int(mujoco.mjtJoint.mjJNT_HINGE) and not m.jnt_limited[j]:
                angles.append(int(qa))
            elif kind == int(mujoco.mjtJoint.mjJNT_SLIDE):
                slides.append((int(qa), int(va)))
        qpos_names[qa : qa + len(pos)] = pos
        qvel_names[va : va + len(vel)] = vel
    excluded = _excluded_positions(m)
    kept = [i for i in range(m.nq) if i not in excluded]
    at = {q: k for k, q in enumerate(kept)}
    nstate_q = len(kept)
    root = None
    gravity = np.asarray(m.opt.gravity)
    if m.njnt and int(m.jnt_type[0]) == int(mujoco.mjtJoint.mjJNT_FREE) and m.body_parentid[m.jnt_bodyid[0]] == 0 \
            and np.allclose(gravity[:2], 0.0) and gravity[2] <= 0:
        qa, va = int(m.jnt_qposadr[0]), int(m.jnt_dofadr[0])
        root = (at[qa], at[qa + 3], nstate_q + va, nstate_q + va + 3)
    planar = None
    if root is None and np.allclose(gravity[:2], 0.0) and gravity[2] < 0:
        planar = _planar_root(m, at, nstate_q)
    return _Structure(
        qpos_kept=kept,
        names=[qpos_names[i] for i in kept] + qvel_names,
        angles=[at[i] for i in angles if i in at],
        quaternions=[at[i] for i in quaternions],
        root=root,
        planar=planar,
        slides=tuple(sorted([at[q] for q, _ in slides if q in at] + [nstate_q + v for _, v in slides])),
    )


def _planar_root(m: mujoco.MjModel, at: dict[int, int], nstate_q: int):
    """The planar root of `_Structure.planar`, or None: the first joints of a child of the
    world that is not turned, unlimited slides along +x or +y, and after slides along both a
    hinge about +z through the body's origin (the heading)."""
    if not m.njnt or m.body_parentid[m.jnt_bodyid[0]] != 0 or not np.allclose(m.body_quat[m.jnt_bodyid[0]], [1, 0, 0, 0]):
        return None
    body = m.jnt_bodyid[0]
    slides: dict[int, tuple[int, int]] = {}  # world axis -> (state index of position, of velocity)
    heading = heading_velocity = -1
    for j in range(m.njnt):
        if m.jnt_bodyid[j] != body:
            break
        axis, kind = np.asarray(m.jnt_axis[j]), int(m.jnt_type[j])
        qa, va = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
        free = not m.jnt_limited[j] and qa in at
        if kind == int(mujoco.mjtJoint.mjJNT_SLIDE) and free:
            for k in (0, 1):
                if np.allclose(axis, np.eye(3)[k]) and k not in slides:
                    slides[k] = (at[qa], nstate_q + va)
        elif kind == int(mujoco.mjtJoint.mjJNT_HINGE) and free and set(slides) == {0, 1} and heading < 0 \
                and np.allclose(axis, [0, 0, 1]) and np.allclose(m.jnt_pos[j][:2], 0.0):
            heading, heading_velocity = at[qa], nstate_q + va
    if not slides:
        return None
    axes = tuple(sorted(slides))
    return (tuple(slides[k][0] for k in axes), axes, tuple(slides[k][1] for k in axes), heading, heading_velocity)


class MujocoModel(AbstractModel):
    """A physical model from an MJCF file or string.

    `initial_angle_range` and `initial_velocity_range` describe where the long runs of the
    training data start (uniform per hinge angle / per velocity); the registry pins them for
    the shipped models. `initial_state_sampler(model, rng, count) -> states` replaces that
    rule where a model needs its own (a free body's height, heading and speed); `samplers`
    names other start distributions that a dataset may ask for instead (`starts`), such as
    the lander's `landing` starts near the ground.
    """

    def __init__(
        self,
        xml: str,
        *,
        name: str,
        initial_angle_range: tuple[float, float] = (-np.pi, np.pi),
        initial_velocity_range: tuple[float, float] = (-1.0, 1.0),
        initial_state_sampler=None,
        samplers: dict | None = None,
        nthread: int | None = None,
    ):
        try:
            self.mjmodel = mujoco.MjModel.from_xml_string(xml)
        except ValueError as e:
            raise NeuroAnimatorError(f"cannot load MJCF for {name}: {' '.join(str(e).split())}") from e
        self.name = name
        self.xml = xml
        self.content_hash = hashlib.sha256(xml.encode()).hexdigest()
        low, high = initial_angle_range
        self.initial_angle_range = (low, high)
        low, high = initial_velocity_range
        self.initial_velocity_range = (low, high)
        self._sampler = initial_state_sampler
        self.samplers = dict(samplers or {})
        m = self.mjmodel
        self.forces = _parse_forces(m)
        structure = _structure(m)
        self._qpos_kept = np.asarray(structure.qpos_kept, dtype=np.int64)
        nstate = len(structure.names)
        ctrl_low, ctrl_high = [], []
        for a in range(m.nu):
            if m.actuator_ctrllimited[a]:
                lo, hi = m.actuator_ctrlrange[a]
            else:
                lo, hi = -1.0, 1.0
            ctrl_low.append(float(lo))
            ctrl_high.append(float(hi))
        inf = float("inf")
        self.layout = Layout(
            state=Group("state", tuple(structure.names), (-inf,) * nstate, (inf,) * nstate),
            control=Group(
                "control",
                tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator{a}" for a in range(m.nu)),
                tuple(ctrl_low),
                tuple(ctrl_high),
            ),
            force=Group(
                "force",
                tuple(f.name for f in self.forces),
                tuple(f.low for f in self.forces),
                tuple(f.high for f in self.forces),
            ),
            angle_indices=tuple(structure.angles),
            quaternion_indices=tuple(structure.quaternions),
            position_size=len(structure.qpos_kept),
            slide_indices=structure.slides,
        )
        if structure.root is not None:
            self.layout = dataclasses.replace(self.layout, frame=self.layout.free_body_frame(*structure.root))
        elif structure.planar is not None:
            self.layout = dataclasses.replace(self.layout, frame=self.layout.planar_frame(*structure.planar))
        self._moving_root = isinstance(self.layout.frame, (LocalFrame, PlanarFrame))
        self._pose_starts = PoseStarts.from_model(m)
        self._run_band, self._control_families = _run_settings(m, self.layout.state.names)
        self._data = mujoco.MjData(m)
        self._full_template = np.zeros(mujoco.mj_stateSize(m, _FULL))
        mujoco.mj_getState(m, self._data, self._full_template, _FULL)
        self._qpos_at = _offset(m, _FULL, _QPOS)
        self._qvel_at = _offset(m, _FULL, _QVEL)
        self._control_spec = _CTRL | (_XFRC if self.forces else 0)
        self._xfrc_at = _offset(m, self._control_spec, _XFRC)
        self._nthread = nthread or os.cpu_count() or 1
        self._pool: mj_rollout.Rollout | None = None
        self._thread_data: list[mujoco.MjData] | None = None

    # -- the AbstractModel interface -------------------------------------------------------
    @property
    def dt(self) -> float:
        return float(self.mjmodel.opt.timestep)

    def simulate(self, initial_states, controls=None, forces=None, *, steps: int | None = None) -> np.ndarray:
        """Advance a batch of trajectories by `mujoco.rollout`.

        - `initial_states`: `(batch, state_size)`; `controls`: `(batch, steps, control_size)`;
          `forces`: `(batch, steps, force_size)`. Returns `(batch, steps, state_size)`.
        """
        s0, u, f = check_inputs(self.layout, initial_states, controls, forces, steps)
        m = self.mjmodel
        batch, steps = u.shape[0], u.shape[1]
        full = np.repeat(self._full_template[None], batch, axis=0)
        nq = len(self._qpos_kept)
        full[:, self._qpos_at + self._qpos_kept] = s0[:, :nq]
        full[:, self._qvel_at : self._qvel_at + m.nv] = s0[:, nq:]
        control = np.zeros((batch, steps, mujoco.mj_stateSize(m, self._control_spec)))
        control[..., : m.nu] = u
        for i, force in enumerate(self.forces):
            at = self._xfrc_at + 6 * force.body
            control[..., at : at + 3] += f[..., i : i + 1] * np.asarray(force.direction)
        out = self._rollout(full, control, steps)
        return np.concatenate(
            [out[..., self._qpos_at + self._qpos_kept], out[..., self._qvel_at : self._qvel_at + m.nv]], axis=-1
        )

    def _rollout(self, full: np.ndarray, control: np.ndarray, steps: int) -> np.ndarray:
        m = self.mjmodel
        if full.shape[0] == 1 or self._nthread == 1:
            state, _ = mj_rollout.rollout(
                m, self._data, full, control, control_spec=self._control_spec, nstep=steps
            )
            return state
        if self._pool is None:
            self._pool = mj_rollout.Rollout(nthread=self._nthread)
            self._thread_data = [mujoco.MjData(m) for _ in range(self._nthread)]
        state, _ = self._pool.rollout(
            m, self._thread_data, full, control, control_spec=self._control_spec, nstep=steps
        )
        return state

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    # -- sampling and rendering helpers ----------------------------------------------------
    def sample_initial_states(
        self,
        rng: np.random.Generator,
        count: int,
        *,
        angle_range: tuple[float, float] | None = None,
        velocity_range: tuple[float, float] | None = None,
        starts: str | None = None,
    ) -> np.ndarray:
        """Initial states, `(count, state_size)`: hinge and slide positions and all velocities
        uniform in their ranges (the model's training ranges unless given), or the model's
        own sampler where it has one, or its named sampler `starts`. A model whose root moves
        (a free or planar root, `T_0` not the world's) and that has no sampler starts near
        its keyframe or `qpos0` instead (`PoseStarts`), unless ranges are given: a legged
        body released anywhere would collapse at once."""
        if starts is not None:
            if starts not in self.samplers:
                known = ", ".join(self.samplers) or "none"
                raise NeuroAnimatorError(f"{self.name} has no {starts!r} starts (it has: {known})")
            return self.samplers[starts](self, rng, count)
        if self._sampler is not None:
            return self._sampler(self, rng, count)
        m = self.mjmodel
        if angle_range is None and velocity_range is None and self._moving_root:
            qpos, qvel = self._pose_starts.sample(m, rng, count)
            return np.concatenate([qpos[:, self._qpos_kept], qvel], axis=1)
        angle_range = angle_range or self.initial_angle_range
        velocity_range = velocity_range or self.initial_velocity_range
        qpos = np.repeat(m.qpos0[None].astype(np.float64), count, axis=0)
        for j in range(m.njnt):
            if int(m.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                lo, hi = angle_range
                if m.jnt_limited[j]:
                    lo, hi = max(lo, m.jnt_range[j, 0]), min(hi, m.jnt_range[j, 1])
                qpos[:, m.jnt_qposadr[j]] = rng.uniform(lo, hi, count)
        qvel = rng.uniform(*velocity_range, size=(count, m.nv))
        return np.concatenate([qpos[:, self._qpos_kept], qvel], axis=1)

    @property
    def run_band(self) -> tuple[str, float, float] | None:
        """The MJCF's `neuroanimator:runs` band (None: none)."""
        return self._run_band

    @property
    def control_families(self) -> tuple[str, ...] | None:
        """The MJCF's `neuroanimator:runs` `controls=` families (None: not set)."""
        return self._control_families

    def sample_release_states(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """Where animations and the Fig. 12 trials start: a hinge model released at rest
        with each joint anywhere up to horizontal; a moving root where its runs start."""
        if self._moving_root:
            return self.sample_initial_states(rng, count)
        return self.sample_initial_states(rng, count, angle_range=RELEASE_ANGLE_RANGE, velocity_range=(0.0, 0.0))

    def sample_beyond_states(self, rng: np.random.Generator, count: int) -> np.ndarray | None:
        """The model's named sampler `BEYOND` where it has one (the lander's, the truck's);
        else a hinge model released at rest with each joint anywhere within a whole turn (its
        range where limited), beyond the horizontal of its releases; else None (a moving root
        or a model with a sampler of its own and no `BEYOND` one)."""
        if BEYOND in self.samplers:
            return self.samplers[BEYOND](self, rng, count)
        if self._moving_root or self._sampler is not None:
            return None
        return self.sample_initial_states(rng, count, angle_range=(-np.pi, np.pi), velocity_range=(0.0, 0.0))

    def rest_state(self) -> np.ndarray:
        """The model at rest in its pose, `(state_size,)`: the keyframe its moving root's runs
        start near (`neuroanimator:starts` `key=`, else the first keyframe, else `qpos0`),
        every velocity zero."""
        m, key = self.mjmodel, self._pose_starts.key
        index = 0 if key is None else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, key)
        qpos = np.asarray(m.key_qpos[index] if m.nkey else m.qpos0, np.float64)
        return np.concatenate([qpos[self._qpos_kept], np.zeros(m.nv)])

    def qpos(self, state: np.ndarray) -> np.ndarray:
        """Full MuJoCo `qpos` of states `(..., state_size)`; left-out positions at `qpos0`."""
        state = np.asarray(state)
        full = np.broadcast_to(self.mjmodel.qpos0, state.shape[:-1] + (self.mjmodel.nq,)).copy()
        full[..., self._qpos_kept] = state[..., : len(self._qpos_kept)]
        return full

    def render_animation(self, physical_frames, emulated_frames, path, *, fps: float, progress: bool = True,
                         controls=None, markers=(), top_down: bool = False) -> str:
        """MuJoCo's renderer, the physical model left and the emulator right (`controls`,
        per frame, light the lander's flames), the goal `markers` in both, and with
        `top_down` a third view from above."""
        from ..render import render_side_by_side  # matplotlib and imageio load only for a video

        size = self.layout.state.size
        for m in markers:
            if m.kind == "pose" and len(m.state) != size:
                raise NeuroAnimatorError(f"a pose marker for {self.name} needs one of its states ({size} values), "
                                         f"got {len(m.state)} values")
        # the video draws a pose from its MuJoCo qpos
        markers = [dataclasses.replace(m, state=tuple(self.qpos(np.asarray(m.state)).tolist()))
                   if m.kind == "pose" else m for m in markers]
        return str(render_side_by_side(self.mjmodel, self.qpos(physical_frames), self.qpos(emulated_frames), path,
                                       fps=fps, progress=progress, controls=controls, markers=markers,
                                       top_down=top_down))
