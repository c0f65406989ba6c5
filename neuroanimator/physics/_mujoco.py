"""A physical model backed by MuJoCo, generic over any MJCF file.

- State: every `qpos` entry followed by every `qvel` entry (names from the joints).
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

from .._errors import NeuroAnimatorError
from ._base import Group, Layout, check_inputs

FORCE_PREFIX = "neuroanimator:force:"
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
        adr, size = m.text_adr[i], m.text_size[i]
        data = bytes(m.text_data[adr : adr + size]).split(b"\0")[0].decode()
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


def _state_names(m: mujoco.MjModel) -> tuple[list[str], list[str], list[int]]:
    """Names of the qpos and qvel entries, and the qpos indices that are hinge angles."""
    qpos_names, qvel_names = [""] * m.nq, [""] * m.nv
    angles = []
    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        kind = int(m.jnt_type[j])
        qa, va = m.jnt_qposadr[j], m.jnt_dofadr[j]
        if kind == int(mujoco.mjtJoint.mjJNT_FREE):
            pos = [f"{name}.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
            vel = [f"{name}.{c}" for c in ("vx", "vy", "vz", "wx", "wy", "wz")]
        elif kind == int(mujoco.mjtJoint.mjJNT_BALL):
            pos = [f"{name}.{c}" for c in ("qw", "qx", "qy", "qz")]
            vel = [f"{name}.{c}" for c in ("wx", "wy", "wz")]
        else:
            pos, vel = [name], [f"{name}.vel"]
            if kind == int(mujoco.mjtJoint.mjJNT_HINGE):
                angles.append(int(qa))
        qpos_names[qa : qa + len(pos)] = pos
        qvel_names[va : va + len(vel)] = vel
    return qpos_names, qvel_names, angles


class MujocoModel:
    """A physical model from an MJCF file or string.

    `initial_angle_range` and `initial_velocity_range` describe where the long runs of the
    training data start (uniform per hinge angle / per velocity); the registry pins them for
    the shipped models.
    """

    def __init__(
        self,
        xml: str,
        *,
        name: str,
        initial_angle_range: tuple[float, float] = (-np.pi, np.pi),
        initial_velocity_range: tuple[float, float] = (-1.0, 1.0),
        nthread: int | None = None,
    ):
        try:
            self.mjmodel = mujoco.MjModel.from_xml_string(xml)
        except ValueError as e:
            raise NeuroAnimatorError(f"cannot load MJCF for {name}: {' '.join(str(e).split())}") from e
        self.name = name
        self.xml = xml
        self.content_hash = hashlib.sha256(xml.encode()).hexdigest()
        self.initial_angle_range = tuple(initial_angle_range)
        self.initial_velocity_range = tuple(initial_velocity_range)
        m = self.mjmodel
        self.forces = _parse_forces(m)
        qpos_names, qvel_names, angles = _state_names(m)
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
            state=Group("state", tuple(qpos_names + qvel_names), (-inf,) * (m.nq + m.nv), (inf,) * (m.nq + m.nv)),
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
            angle_indices=tuple(angles),
        )
        self._data = mujoco.MjData(m)
        self._full_template = np.zeros(mujoco.mj_stateSize(m, _FULL))
        mujoco.mj_getState(m, self._data, self._full_template, _FULL)
        self._qpos_at = _offset(m, _FULL, _QPOS)
        self._qvel_at = _offset(m, _FULL, _QVEL)
        self._control_spec = _CTRL | (_XFRC if self.forces else 0)
        self._xfrc_at = _offset(m, self._control_spec, _XFRC)
        self._nthread = nthread or os.cpu_count() or 1
        self._pool = None
        self._thread_data = None

    # -- the Stepper interface -------------------------------------------------------------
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
        full[:, self._qpos_at : self._qpos_at + m.nq] = s0[:, : m.nq]
        full[:, self._qvel_at : self._qvel_at + m.nv] = s0[:, m.nq :]
        control = np.zeros((batch, steps, mujoco.mj_stateSize(m, self._control_spec)))
        control[..., : m.nu] = u
        for i, force in enumerate(self.forces):
            at = self._xfrc_at + 6 * force.body
            control[..., at : at + 3] += f[..., i : i + 1] * np.asarray(force.direction)
        out = self._rollout(full, control, steps)
        return np.concatenate(
            [out[..., self._qpos_at : self._qpos_at + m.nq], out[..., self._qvel_at : self._qvel_at + m.nv]],
            axis=-1,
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
    ) -> np.ndarray:
        """Initial states, `(count, state_size)`: hinge and slide positions and all velocities
        uniform in their ranges (the model's training ranges unless given)."""
        m = self.mjmodel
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
        return np.concatenate([qpos, qvel], axis=1)

    def qpos(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(state)[..., : self.mjmodel.nq]
