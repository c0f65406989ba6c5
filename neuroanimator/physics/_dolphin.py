"""The deformable dolphin (paper sec. 3.3, Fig. 7): 23 point masses joined by structural,
cross and muscle springs with dampers, driven by 6 muscles that shorten their springs' rest
lengths, pushed along by the water on its surface faces. Written in JAX: jitted, batched
with `vmap`, differentiable.

Parameters are data (`assets/dolphin.json`); the topology is built from them here:

- nodes: a nose, six triangular rings (top, bottom-left, bottom-right) and a four-node
  horizontal tail fluke;
- structural springs: ring edges, ring-to-ring longitudinals, nose to ring 1, ring 6 to the
  fluke root, fluke edges; cross springs: ring-to-ring diagonals, fluke diagonals and fluke
  tips to ring 6;
- muscles: the longitudinal springs along one side (dorsal, left, right) of the front or the
  rear half; control `u` in [0, 1] shortens them by `max_contraction * u`;
- water: every outward-facing surface triangle moving into the water feels a drag against
  its normal velocity, proportional to its area; the fluke is a two-sided plate. A wave of
  body bending travelling tailwards pushes water back, which is thrust.

Integration: linearised backward (semi-implicit) Euler (Baraff and Witkin 1998),
`(M - dt df/dv - dt^2 df/dx) dv = dt (f + dt df/dx v)`, `v += dv`, `x += dt v`, with the
Jacobians assembled from each spring's and face's 3x3 blocks and a Cholesky solve. Internal forces act in equal and opposite pairs, so the step
conserves linear momentum exactly when there is no water.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import NeuroAnimatorError
from ..rotations import about_z_matrix_numpy
from ._base import Group, Layout, check_inputs
from ._frames import NodeFrame
from ._model import AbstractModel
from ._segments import Segments
from ._springs import SpringRegulariser, spring_network_forces

NODES = 23
RINGS = 6
SEGMENTS = 6
# Node indices: 0 the nose; ring r (1..6) is 1 + 3 (r - 1) + (0 top, 1 bottom-left,
# 2 bottom-right); then the fluke's root-left, root-right, tip-left, tip-right.
NOSE = 0
FLUKE = (19, 20, 21, 22)


def ring(r: int) -> tuple[int, int, int]:
    base = 1 + 3 * (r - 1)
    return (base, base + 1, base + 2)


@dataclasses.dataclass(frozen=True)
class DolphinStructure:
    rest_positions: np.ndarray  # (23, 3)
    masses: np.ndarray  # (23,)
    springs: np.ndarray  # (S, 2) node pairs
    rest_lengths: np.ndarray  # (S,)
    stiffness: np.ndarray  # (S,)
    damping: np.ndarray  # (S,)
    muscle: np.ndarray  # (S,) muscle index, -1 for passive springs
    body_faces: np.ndarray  # (F, 3), counter-clockwise seen from outside
    fluke_faces: np.ndarray  # (2, 3)
    segments: tuple[tuple[int, ...], ...]  # the nodes of each body segment
    muscle_names: tuple[str, ...]

    @property
    def incidence(self) -> np.ndarray:
        """`(springs, nodes)`: +1 at each spring's end, -1 at its start (`d = B x`)."""
        b = np.zeros((len(self.springs), len(self.masses)))
        b[np.arange(len(self.springs)), self.springs[:, 1]] = 1.0
        b[np.arange(len(self.springs)), self.springs[:, 0]] = -1.0
        return b


def _build(p: dict) -> DolphinStructure:
    nodes = [[p["nose"]["x"], 0.0, 0.0]]
    masses = [p["nose"]["mass"]]
    for r in p["rings"]:
        h, w = r["half_height"], r["half_width"]
        nodes += [[r["x"], 0.0, h], [r["x"], w, -0.5 * h], [r["x"], -w, -0.5 * h]]
        masses += [r["mass"]] * 3
    f = p["fluke"]
    nodes += [[f["root_x"], f["root_half_span"], 0.0], [f["root_x"], -f["root_half_span"], 0.0],
              [f["tip_x"], f["tip_half_span"], 0.0], [f["tip_x"], -f["tip_half_span"], 0.0]]
    masses += [f["mass"]] * 4
    x = np.asarray(nodes, np.float64)
    assert len(x) == NODES
    structural, cross, muscle_of = [], [], {}
    for r in range(1, RINGS + 1):
        a = ring(r)
        structural += [(a[0], a[1]), (a[1], a[2]), (a[2], a[0])]
    structural += [(NOSE, i) for i in ring(1)]
    for r in range(1, RINGS):
        a, b = ring(r), ring(r + 1)
        structural += [(a[i], b[i]) for i in range(3)]
        cross += [(a[i], b[j]) for i in range(3) for j in range(3) if i != j]
    rl, rr, tl, tr = FLUKE
    structural += [(i, rl) for i in ring(RINGS)] + [(i, rr) for i in ring(RINGS)]
    structural += [(rl, rr), (rl, tl), (rr, tr)]
    cross += [(tl, rr), (tr, rl)] + [(i, tl) for i in ring(RINGS)] + [(i, tr) for i in ring(RINGS)]
    m = p["muscles"]
    for half, pairs in enumerate((m["front_ring_pairs"], m["rear_ring_pairs"])):
        for side in range(3):
            for r0, r1 in pairs:
                muscle_of[(ring(r0)[side], ring(r1)[side])] = 3 * half + side
    pairs = structural + cross
    s = p["springs"]
    stiffness, damping, muscle = [], [], []
    for k, pair in enumerate(pairs):
        index = muscle_of.get(pair, -1)
        kind = "muscle" if index >= 0 else ("structural" if k < len(structural) else "cross")
        stiffness.append(s[f"{kind}_stiffness"])
        damping.append(s[f"{kind}_damping"])
        muscle.append(index)
    springs = np.asarray(pairs, np.int64)
    lengths = np.linalg.norm(x[springs[:, 1]] - x[springs[:, 0]], axis=1)

    # Surface triangles, oriented so that their normals point out of the body.
    faces, references = [], []
    for i in range(3):
        faces.append((NOSE, ring(1)[i], ring(1)[(i + 1) % 3]))
        references.append(x[list(ring(1))].mean(0))
    for r in range(1, RINGS):
        a, b = ring(r), ring(r + 1)
        centre = 0.5 * (x[list(a)].mean(0) + x[list(b)].mean(0))
        for i in range(3):
            j = (i + 1) % 3
            faces += [(a[i], a[j], b[j]), (a[i], b[j], b[i])]
            references += [centre, centre]
    faces.append(ring(RINGS))
    references.append(x[list(ring(RINGS - 1))].mean(0))
    oriented = []
    for face, ref in zip(faces, references):
        p0, p1, p2 = x[list(face)]
        normal = np.cross(p1 - p0, p2 - p0)
        oriented.append(face if normal @ ((p0 + p1 + p2) / 3 - ref) > 0 else (face[0], face[2], face[1]))
    segments = tuple((NOSE, *ring(1)) if r == 1 else (*ring(r), *FLUKE) if r == RINGS else ring(r)
                     for r in range(1, RINGS + 1))
    return DolphinStructure(
        rest_positions=x, masses=np.asarray(masses, np.float64), springs=springs, rest_lengths=lengths,
        stiffness=np.asarray(stiffness), damping=np.asarray(damping), muscle=np.asarray(muscle, np.int64),
        body_faces=np.asarray(oriented, np.int64), fluke_faces=np.asarray([(rl, tl, rr), (rr, tl, tr)], np.int64),
        segments=segments, muscle_names=tuple(m["names"]),
    )


class DolphinPhysics:
    """The force model and the integrator, as pure functions of `(23, 3)` positions and
    velocities and the 6 muscle controls."""

    def __init__(self, structure: DolphinStructure, params: dict, dt: float):
        s = structure
        self.structure, self.dt = s, float(dt)
        f32 = jnp.float32
        self.i, self.j = jnp.asarray(s.springs[:, 0]), jnp.asarray(s.springs[:, 1])
        self.rest = jnp.asarray(s.rest_lengths, f32)
        self.k, self.c = jnp.asarray(s.stiffness, f32), jnp.asarray(s.damping, f32)
        self.muscle = jnp.asarray(np.maximum(s.muscle, 0))
        self.is_muscle = jnp.asarray(s.muscle >= 0)
        self.contraction = float(params["muscles"]["max_contraction"])
        self.mass = jnp.asarray(np.repeat(s.masses, 3), f32)
        self.body_faces, self.fluke_faces = jnp.asarray(s.body_faces), jnp.asarray(s.fluke_faces)
        # Gathers and scatters as small dense matrices: the Jacobians below batch them into
        # matrix products, far faster on a CPU than batched scatter-adds.
        self.incidence = jnp.asarray(s.incidence, f32)  # d = B x: each spring's end minus start
        i, j = s.springs[:, 0], s.springs[:, 1]
        self.spring_blocks = (jnp.asarray(np.concatenate([i, j, i, j])), jnp.asarray(np.concatenate([i, j, j, i])),
                              jnp.asarray(np.repeat([-1.0, -1.0, 1.0, 1.0], len(i)), f32))
        self.corners = [jnp.asarray(np.eye(NODES)[faces[:, k]], f32) for faces in (s.body_faces, s.fluke_faces)
                        for k in range(3)]  # (faces, nodes) selectors of each face's k-th corner
        w = params["water"]
        self.water = tuple(float(w[k]) for k in ("quadratic", "linear", "fluke_quadratic", "fluke_linear"))

    def spring_forces(self, x, v, u):
        return spring_network_forces(self.incidence, self.rest, self.k, self.c, self.muscle, self.is_muscle,
                                     self.contraction, x, v, u)

    def _faces(self, x, v, corners):
        p0, p1, p2 = (c @ x for c in corners)
        normal = jnp.cross(p1 - p0, p2 - p0)
        norm = jnp.sqrt(jnp.sum(normal**2, -1, keepdims=True) + 1e-20)
        n, area = normal / norm, 0.5 * norm[:, 0]
        w = jnp.sum(n * sum(c @ v for c in corners) / 3, -1)
        return n, area, w

    def water_forces(self, x, v):
        quadratic, linear, fluke_quadratic, fluke_linear = self.water
        body, fluke = self.corners[:3], self.corners[3:]
        n, area, w = self._faces(x, v, body)
        into = jnp.maximum(w, 0.0)
        push = -(area * (quadratic * into**2 + linear * into))[:, None] * n / 3
        force = sum(c.T @ push for c in body)
        n, area, w = self._faces(x, v, fluke)
        push = -(area * (fluke_quadratic * jnp.abs(w) + fluke_linear) * w)[:, None] * n / 3
        return force + sum(c.T @ push for c in fluke)

    def forces(self, x, v, u):
        return self.spring_forces(x, v, u) + self.water_forces(x, v)

    def jacobians(self, x, v, u):
        """`df/dx` and `df/dv`, `(69, 69)` each, assembled from 3x3 blocks: each spring's
        stiffness `k (e e^T + max(0, 1 - rest/L) (I - e e^T))` and damping `c e e^T`, and
        the water's drag against each face's normal velocity (its dependence on the face's
        turning left out: the water is treated semi-implicitly)."""
        d = self.incidence @ x
        length = jnp.sqrt(jnp.sum(d**2, -1) + 1e-20)
        e = d / length[:, None]
        rest = self.rest * jnp.where(self.is_muscle, 1 - self.contraction * u[self.muscle], 1.0)
        outer = e[:, :, None] * e[:, None, :]
        eye = jnp.eye(3)
        stiffness = self.k[:, None, None] * (outer + jnp.maximum(0.0, 1 - rest / length)[:, None, None] * (eye - outer))
        damping = self.c[:, None, None] * outer
        # each spring's block enters at (i, i) and (j, j) with -, at (i, j) and (j, i) with +
        rows, cols, signs = self.spring_blocks
        dfdx = _blocks(rows, cols, signs[:, None, None] * jnp.tile(stiffness, (4, 1, 1)))
        dfdv = _blocks(rows, cols, signs[:, None, None] * jnp.tile(damping, (4, 1, 1)))
        quadratic, linear, fluke_quadratic, fluke_linear = self.water
        for corners, faces, slope in (
                (self.corners[:3], self.body_faces, lambda w: jnp.where(w > 0, 2 * quadratic * w + linear, 0.0)),
                (self.corners[3:], self.fluke_faces, lambda w: 2 * fluke_quadratic * jnp.abs(w) + fluke_linear)):
            n, area, w = self._faces(x, v, corners)
            drag = (area * slope(w) / 9)[:, None, None] * (n[:, :, None] * n[:, None, :])
            # every corner's force depends on every corner's velocity (through the mean)
            r = jnp.repeat(faces, 3, axis=1).reshape(-1)
            c = jnp.tile(faces, (1, 3)).reshape(-1)
            dfdv = dfdv - _blocks(r, c, jnp.repeat(drag, 9, axis=0))
        return dfdx, dfdv

    def step(self, state, u):
        """One linearised backward Euler step of a `(138,)` state."""
        xf, vf = state[: 3 * NODES], state[3 * NODES :]
        x, v = xf.reshape(NODES, 3), vf.reshape(NODES, 3)
        f = self.forces(x, v, u).reshape(-1)
        dfdx, dfdv = self.jacobians(x, v, u)
        h = self.dt
        a = jnp.diag(self.mass) - h * dfdv - h * h * dfdx  # symmetric positive definite
        dv = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(a), h * (f + h * dfdx @ vf))
        v1 = vf + dv
        return jnp.concatenate([xf + h * v1, v1])


def _blocks(rows, cols, blocks):
    """A dense `(3N, 3N)` matrix summed from 3x3 `blocks` at node `(rows, cols)`."""
    dense = jnp.zeros((NODES, NODES, 3, 3), blocks.dtype).at[rows, cols].add(blocks)
    return dense.transpose(0, 2, 1, 3).reshape(3 * NODES, 3 * NODES)


_ASSET = "dolphin.json"


class DolphinModel(AbstractModel):
    """The dolphin as a stepper (`simulate`), like `MujocoModel`: state 138 (23 node
    positions, then their velocities, world frame), control 6 muscle activations in [0, 1],
    no external forces."""

    def __init__(self, params: dict | None = None, *, name: str = "dolphin"):
        if params is None:
            text = resources.files("neuroanimator.physics").joinpath("assets", _ASSET).read_text()
            params = json.loads(text)
        else:
            text = json.dumps(params, sort_keys=True)
        self.name, self.params = name, params
        self.content_hash = hashlib.sha256(text.encode()).hexdigest()
        try:
            self.structure = _build(params)
        except (KeyError, TypeError, ValueError, AssertionError) as e:
            raise NeuroAnimatorError(f"bad dolphin parameters: {e}") from e
        self.physics = DolphinPhysics(self.structure, params, params["dt"])
        names = [f"node{i}.{a}" for i in range(NODES) for a in "xyz"]
        names += [f"node{i}.v{a}" for i in range(NODES) for a in "xyz"]
        inf = float("inf")
        self.layout = Layout(
            state=Group("state", tuple(names), (-inf,) * len(names), (inf,) * len(names)),
            control=Group("control", self.structure.muscle_names, (0.0,) * 6, (1.0,) * 6),
            force=Group("force", (), (), ()),
            angle_indices=(), position_size=3 * NODES,
            # T_0: forward from ring 5 to ring 2, up from ring 3's bottom to its top node
            frame=NodeFrame(NODES, ring(2), ring(5), ring(3)[1:], ring(3)[:1]),
        )
        self._simulate = jax.jit(jax.vmap(self._rollout))

    @property
    def dt(self) -> float:
        return self.physics.dt

    def centre_of_mass(self, states):
        """The mass-weighted centre of the node positions, `(..., S) -> (..., 3)`, for numpy
        and JAX arrays alike (differentiable)."""
        weights = self.structure.masses / self.structure.masses.sum()
        x = states[..., : 3 * NODES].reshape(*states.shape[:-1], NODES, 3)
        return (weights.astype(x.dtype) @ x) if isinstance(x, np.ndarray) else (jnp.asarray(weights, x.dtype) @ x)

    def segments(self):
        """The hierarchy (paper Fig. 7): each body segment's nodes and the ring (top,
        bottom-left, bottom-right) that carries its axes."""
        return Segments(self.structure.segments, tuple(ring(r) for r in range(1, RINGS + 1)), SEGMENTS)

    def regulariser(self, **settings):
        """The paper's regularisation steps for emulators of this dolphin (sec. 5.3; see
        `emulator.SpringRegulariser`: 5 explicit Euler steps of 0.01 s with springs 20x softer
        and dampers 2x softer, a damping ratio 2.2x the simulator's; explicit Euler needs
        `h c / m` well under 2 at the light fluke nodes, unless `settings` say otherwise)."""
        return SpringRegulariser.for_structure(self.structure, self.physics.contraction, **settings)

    def _rollout(self, s0, u):
        def body(s, control):
            s = self.physics.step(s, control)
            return s, s

        return jax.lax.scan(body, s0, u)[1]

    def simulate(self, initial_states, controls=None, forces=None, *, steps: int | None = None) -> np.ndarray:
        s0, u, _ = check_inputs(self.layout, initial_states, controls, forces, steps)
        out = self._simulate(jnp.asarray(s0, jnp.float32), jnp.asarray(u, jnp.float32))
        return np.asarray(out, np.float64)

    # Bumped whenever `strokes` changes, so that cached training data and emulators made with
    # other strokes are not reused (2: waveforms from sine to square).
    strokes_version = 2
    initial_angle_range = (0.0, 0.0)  # no hinges; kept for the data pipeline's records
    initial_velocity_range = (0.0, 0.5)

    @property
    def cache_key(self) -> str:
        return f"{self.content_hash}-strokes{self.strokes_version}"

    def typical_controls(self, rng: np.random.Generator, batch: int, steps: int, dt: float, **_ignored) -> np.ndarray:
        """Swimming strokes (`strokes`) sampled every `dt` seconds, `(batch, steps, 6)`."""
        every = max(1, round(dt / self.dt))
        return self.strokes(rng, batch, steps * every)[:, ::every]

    def strokes(self, rng: np.random.Generator, batch: int, steps: int) -> np.ndarray:
        """Swimming strokes (paper sec. 3.4, "typical control inputs"): per run, a travelling
        wave of muscle contraction, dorsal against ventral, the rear half lagging the
        front, with its own frequency (0.2-1 Hz), amplitude (0.2-1), lag (0-2.5 rad),
        turning asymmetry (left against right, +-0.4), waveform (from a sine to a square
        wave: `tanh(k sin) / tanh(k)`, `k` log-uniform in 0.3-30) and pauses; each changes
        every 2-6 s. Returns `(batch, steps, 6)` in [0, 1]."""
        t = np.arange(steps) * self.dt
        out = np.zeros((batch, steps, 6))
        for b in range(batch):
            start = 0
            phase = rng.uniform(0, 2 * np.pi)
            while start < steps:
                length = int(rng.uniform(2.0, 6.0) / self.dt)
                span = slice(start, min(steps, start + length))
                frequency, amplitude = rng.uniform(0.2, 1.0), rng.uniform(0.2, 1.0) * (rng.uniform() > 0.1)
                lag, turn, bias = rng.uniform(0.0, 2.5), rng.uniform(-0.4, 0.4), rng.uniform(-0.2, 0.2)
                sharpness = np.exp(rng.uniform(np.log(0.3), np.log(30.0)))
                local = t[span] - t[span][0]
                for half, delay in ((0, 0.0), (1, lag)):
                    wave = np.tanh(sharpness * np.sin(phase + 2 * np.pi * frequency * local - delay)) / np.tanh(sharpness)
                    dorsal = 0.5 + bias + 0.5 * amplitude * wave
                    ventral = 0.5 - bias - 0.5 * amplitude * wave
                    out[b, span, 3 * half] = dorsal
                    out[b, span, 3 * half + 1] = ventral * (1 + turn)
                    out[b, span, 3 * half + 2] = ventral * (1 - turn)
                phase += 2 * np.pi * frequency * (local[-1] + self.dt)
                start += length
        return np.clip(out, 0.0, 1.0)

    def rest_state(self, position=(0.0, 0.0, 0.0), heading: float = 0.0) -> np.ndarray:
        """The undeformed dolphin at rest, its nose-to-tail axis turned by `heading` about z."""
        x = self.structure.rest_positions @ about_z_matrix_numpy(np.asarray(heading)).T + np.asarray(position)
        return np.concatenate([x.reshape(-1), np.zeros(3 * NODES)])

    def sample_initial_states(self, rng: np.random.Generator, count: int, **_ignored) -> np.ndarray:
        """Training runs start undeformed anywhere within 5 m, any heading, drifting forward
        at 0-0.5 m/s."""
        places = [((*rng.uniform(-5, 5, 2), rng.uniform(-1, 1)), rng.uniform(-np.pi, np.pi)) for _ in range(count)]
        states = np.stack([self.rest_state(position, heading) for position, heading in places])
        heading = np.array([h for _, h in places])
        speed = rng.uniform(0.0, 0.5, count)
        velocity = np.stack([speed * np.cos(heading), speed * np.sin(heading), np.zeros(count)], -1)
        states[:, 3 * NODES :] = np.tile(velocity, (1, NODES))
        return states

    def sample_release_states(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """Where animations start: undeformed and at rest at the origin, any heading."""
        return np.stack([self.rest_state(heading=rng.uniform(-np.pi, np.pi)) for _ in range(count)])

    def spring_lengths(self, states: np.ndarray) -> np.ndarray:
        """Every spring's length `(..., springs)` in states `(..., S)` (numpy)."""
        x = np.asarray(states)[..., : 3 * NODES].reshape(*np.shape(states)[:-1], NODES, 3)
        s = self.structure.springs
        return np.linalg.norm(x[..., s[:, 1], :] - x[..., s[:, 0], :], axis=-1)

    def extra_errors(self, emulated, physical) -> dict[str, float]:
        """`shape_error`: the mean |spring length| deviation of the emulated body from the
        physical one (m), over trajectories, springs and the super steps after the start."""
        deviation = np.abs(self.spring_lengths(emulated) - self.spring_lengths(physical))
        return {"shape_error": float(deviation[:, 1:].mean())}

    def render_animation(self, physical_frames, emulated_frames, path, *, fps: float, progress: bool = True,
                         controls=None, markers=(), top_down: bool = False) -> str:
        """A shaded surface of the body, the physical model left and the emulator right, with
        the heading of the goal's arrow markers (other markers and `top_down` not drawn)."""
        from ..render import render_dolphin  # matplotlib and imageio load only for a video

        nodes = lambda frames: np.asarray(frames)[:, : 3 * NODES].reshape(len(frames), NODES, 3)
        return str(render_dolphin(self.structure, nodes(physical_frames), nodes(emulated_frames), path, fps=fps,
                                  progress=progress, markers=[m for m in markers if m.kind == "arrow"]))
