"""A hierarchical NeuroAnimator for a body of point masses (paper sec. 3.3, Fig. 7, Table 1):
one global network over the rigid frames of the body's segments, and one local network per
segment that moves the segment's nodes in its own centre-of-mass frame, taking part of its
input (the segment's frame change) from the global network.

Segment `k`'s frame: origin `c` the mean of its nodes, axes `R` from its three "triad" nodes
(top, left, right of a ring: up from the left-right midpoint to the top, left from right to
left), linear velocity the mean of its nodes' velocities, angular velocity `w` the least
squares fit of `v_i - v_c = w x (x_i - c)`. That is 13 numbers per segment as position,
orientation, velocity, spin: 78 for the dolphin's 6 segments, the paper's global state.

- The global network sees every segment's frame in the body's frame (`NodeFrame`: no place
  or orientation is special in still water) and the controls, and predicts each frame's
  change: origin and velocity change in the body frame, orientation change as a rotation
  vector and spin change in the segment's frame (12 per segment).
- The local network of segment `k` sees its nodes' positions `p = R^T (x - c)` and
  deformation velocities `q = R^T (v - v_c - w x (x - c))`, the segment's predicted frame
  change and the controls, and predicts the change of `p` and `q` (in the new frame).
- The state is composed back: `x = c' + R' p'`, `v = v_c' + w' x (R' p') + R' q'`.

Every network is the paper's: one hidden layer of logistic units, its inputs and outputs
normalised (`TSigma`), predicting changes (`T_Delta`). Trained one step at a time, the
local networks on the true frame change (teacher forcing); `train.train_rollout` then
fine-tunes all of them together through the composed step (beyond the paper).
"""

from __future__ import annotations

import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..physics import Layout, check_inputs
from ..train._schedule import annealed_adam, budget_progress, set_progress
from ._regularise import SpringRegulariser
from ._transforms import NodeFrame, TSigma


def _exp(r):
    """Rotation matrix of a rotation vector (Rodrigues), smooth at 0."""
    theta2 = jnp.sum(r * r)
    theta = jnp.sqrt(theta2 + 1e-24)
    k = jnp.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    a = jnp.where(theta2 < 1e-8, 1 - theta2 / 6, jnp.sin(theta) / theta)
    b = jnp.where(theta2 < 1e-8, 0.5 - theta2 / 24, (1 - jnp.cos(theta)) / (theta2 + 1e-24))
    return jnp.eye(3) + a * k + b * (k @ k)


def _log(m):
    """Rotation vector of a rotation matrix (angles below pi)."""
    cos = jnp.clip((jnp.trace(m) - 1) / 2, -1.0, 1.0)
    theta = jnp.arccos(cos)
    axis = jnp.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]])
    scale = jnp.where(theta < 1e-4, 0.5 + theta**2 / 12, theta / (2 * jnp.sin(theta) + 1e-12))
    return scale * axis


def _solve3(a, b):
    """`a^-1 b` for a 3x3 `a` by Cramer's rule (no LAPACK call: batched 3x3 solves through
    XLA's CPU LAPACK path hung on 32k-example batches)."""
    c0, c1, c2 = a[:, 0], a[:, 1], a[:, 2]
    det = jnp.dot(c0, jnp.cross(c1, c2))
    return jnp.stack([jnp.dot(b, jnp.cross(c1, c2)), jnp.dot(c0, jnp.cross(b, c2)), jnp.dot(c0, jnp.cross(c1, b))]) / det


class Segments(eqx.Module):
    """Which nodes make each segment and which three carry its axes."""

    nodes: tuple[tuple[int, ...], ...] = eqx.field(static=True)
    triads: tuple[tuple[int, int, int], ...] = eqx.field(static=True)
    count: int = eqx.field(static=True)

    def frame(self, x, v, k):
        idx = jnp.asarray(self.nodes[k])
        top, left, right = self.triads[k]
        c, vc = jnp.mean(x[idx], 0), jnp.mean(v[idx], 0)
        up = x[top] - 0.5 * (x[left] + x[right])
        up = up / jnp.linalg.norm(up)
        side = x[left] - x[right]
        side = side - up * jnp.dot(side, up)
        side = side / jnp.linalg.norm(side)
        r = jnp.stack([jnp.cross(side, up), side, up], axis=1)
        arm = x[idx] - c
        a = jnp.sum(jnp.sum(arm * arm, -1))[None, None] * jnp.eye(3) - arm.T @ arm
        w = _solve3(a + 1e-9 * jnp.eye(3), jnp.sum(jnp.cross(arm, v[idx] - vc), 0))
        return c, r, vc, w

    def local(self, x, v, k, frame):
        c, r, vc, w = frame
        idx = jnp.asarray(self.nodes[k])
        arm = x[idx] - c
        return jnp.concatenate([(arm @ r).reshape(-1), ((v[idx] - vc - jnp.cross(w, arm)) @ r).reshape(-1)])


def _mlp(n_in, n_out, hidden, key):
    return eqx.nn.MLP(n_in, n_out, width_size=hidden, depth=1, activation=jax.nn.sigmoid, key=key)


class HierarchicalEmulator(eqx.Module):
    """`N^n` for a point-mass body: a global network and one local network per segment."""

    body: NodeFrame
    segments: Segments
    global_net: eqx.nn.MLP
    local_nets: tuple
    sigma_global_in: TSigma
    sigma_global_out: TSigma
    sigma_local_in: tuple
    sigma_local_out: tuple
    sigma_control: TSigma
    layout: Layout = eqx.field(static=True)
    n: int = eqx.field(static=True)
    simulator_dt: float = eqx.field(static=True)
    regulariser: SpringRegulariser | None = None

    @classmethod
    def create(cls, layout: Layout, segments: Segments, n: int, simulator_dt: float, *, global_hidden: int = 50,
               local_hidden: int = 40, key) -> HierarchicalEmulator:
        keys = jax.random.split(key, segments.count + 1)
        u = layout.control.size
        g_in, g_out = 15 * segments.count, 12 * segments.count
        sizes = [6 * len(nodes) for nodes in segments.nodes]
        return cls(
            body=NodeFrame.from_layout(layout), segments=segments,
            global_net=_mlp(g_in + u, g_out, global_hidden, keys[0]),
            local_nets=tuple(_mlp(s + 12 + u, s, local_hidden, k) for s, k in zip(sizes, keys[1:])),
            sigma_global_in=TSigma.identity(g_in), sigma_global_out=TSigma.identity(g_out),
            sigma_local_in=tuple(TSigma.identity(s + 12) for s in sizes),
            sigma_local_out=tuple(TSigma.identity(s) for s in sizes),
            sigma_control=TSigma.identity(u), layout=layout, n=int(n), simulator_dt=float(simulator_dt),
        )

    @property
    def dt(self) -> float:
        return self.n * self.simulator_dt

    def with_regulariser(self, regulariser) -> HierarchicalEmulator:
        return eqx.tree_at(lambda e: e.regulariser, self, regulariser, is_leaf=lambda x: x is None)

    # -- the pieces, one state at a time ---------------------------------------------------
    def frames(self, state):
        x, v = self.body._split(state)
        return [self.segments.frame(x, v, k) for k in range(self.segments.count)]

    def global_input(self, state, frames):
        """Every segment's frame in the body frame: origin, orientation (the up and forward
        axes: 6 numbers), velocity, spin (in the segment's frame): 15 per segment."""
        x, _ = self.body._split(state)
        rb, cb = self.body.axes(state), jnp.mean(x, 0)
        parts = []
        for c, r, vc, w in frames:
            local = rb.T @ r
            parts += [(c - cb) @ rb, local[:, 0], local[:, 2], vc @ rb, r.T @ w]
        return jnp.concatenate(parts)

    def frame_targets(self, state, frames, next_frames):
        """The 12-per-segment frame changes the global network predicts."""
        rb = self.body.axes(state)
        parts = []
        for (c, r, vc, w), (c1, r1, vc1, w1) in zip(frames, next_frames):
            parts += [(c1 - c) @ rb, _log(r.T @ r1), (vc1 - vc) @ rb, r1.T @ w1 - r.T @ w]
        return jnp.concatenate(parts)

    def apply_frame_change(self, state, frames, change):
        rb = self.body.axes(state)
        out = []
        for k, (c, r, vc, w) in enumerate(frames):
            d = change[12 * k : 12 * (k + 1)]
            r1 = r @ _exp(d[3:6])
            out.append((c + rb @ d[0:3], r1, vc + rb @ d[6:9], r1 @ (r.T @ w + d[9:12])))
        return out

    def local_inputs(self, state, frames):
        x, v = self.body._split(state)
        return [self.segments.local(x, v, k, f) for k, f in enumerate(frames)]

    def compose(self, locals_, frames):
        nodes = self.layout.state.size // 6
        x, v = jnp.zeros((nodes, 3)), jnp.zeros((nodes, 3))
        for k, (loc, (c, r, vc, w)) in enumerate(zip(locals_, frames)):
            idx = jnp.asarray(self.segments.nodes[k])
            m = len(self.segments.nodes[k])
            p, q = loc[: 3 * m].reshape(m, 3), loc[3 * m :].reshape(m, 3)
            arm = p @ r.T
            x = x.at[idx].set(c + arm)
            v = v.at[idx].set(vc + jnp.cross(w, arm) + q @ r.T)
        return jnp.concatenate([x.reshape(-1), v.reshape(-1)])

    def step(self, state, control, force=None):
        frames = self.frames(state)
        u = self.sigma_control(control)
        g = self.sigma_global_out.inverse(self.global_net(jnp.concatenate([self.sigma_global_in(
            self.global_input(state, frames)), u])))
        next_frames = self.apply_frame_change(state, frames, g)
        locals_ = []
        for k, loc in enumerate(self.local_inputs(state, frames)):
            z = self.sigma_local_in[k](jnp.concatenate([loc, g[12 * k : 12 * (k + 1)]]))
            locals_.append(loc + self.sigma_local_out[k].inverse(self.local_nets[k](jnp.concatenate([z, u]))))
        next_state = self.compose(locals_, next_frames)
        return next_state if self.regulariser is None else self.regulariser(next_state, control)

    def rollout(self, state, controls, forces=None):
        def body(s, u):
            s = self.step(s, u)
            return s, s

        return jax.lax.scan(body, state, controls)[1]

    def simulate(self, initial_states, controls=None, forces=None, *, steps: int | None = None) -> np.ndarray:
        s0, u, _ = check_inputs(self.layout, initial_states, controls, forces, steps)
        out = _batched(self, jnp.asarray(s0, jnp.float32), jnp.asarray(u, jnp.float32))
        return np.asarray(out, np.float64)

    # -- training data through the operators (teacher forcing) -----------------------------
    def training_pairs(self, state, control, next_state):
        frames, next_frames = self.frames(state), self.frames(next_state)
        g_in = self.global_input(state, frames)
        g_out = self.frame_targets(state, frames, next_frames)
        loc, loc1 = self.local_inputs(state, frames), self.local_inputs(next_state, next_frames)
        l_in = [jnp.concatenate([a, g_out[12 * k : 12 * (k + 1)]]) for k, a in enumerate(loc)]
        l_out = [b - a for a, b in zip(loc, loc1)]
        return g_in, g_out, l_in, l_out


@eqx.filter_jit
def _batched(emulator, s0, u):
    return jax.vmap(emulator.rollout)(s0, u)


def train_hierarchical(emulator: HierarchicalEmulator, split: dict, validation: dict, *, max_seconds: float,
                       max_epochs: int = 300, batch_size: int = 64, learning_rate: float = 3e-3, seed: int = 0,
                       input_noise: float = 0.0, progress=None) -> tuple[HierarchicalEmulator, dict]:
    """Fit the normalisation, then train the global and local networks together (one loss,
    the sum of their normalised mean squared errors) with Adam, its rate annealed along a
    cosine over `max_epochs` or `max_seconds`, whichever ends first.

    `input_noise` (beyond the paper, as for the monolithic emulator): each epoch the input
    states are moved by Gaussian noise of that many times the spread of each variable's
    one-step change, the global and local targets taken from the moved state's frames to the
    true next state's, so that every network learns to pull a drifting emulation back."""
    pairs = jax.jit(jax.vmap(emulator.training_pairs))
    g_in, g_out, l_in, l_out = pairs(*(jnp.asarray(split[k], jnp.float32) for k in ("states", "controls", "next_states")))
    fit = lambda a: TSigma.fit(np.asarray(a))
    emulator = eqx.tree_at(
        lambda e: (e.sigma_global_in, e.sigma_global_out, e.sigma_local_in, e.sigma_local_out, e.sigma_control),
        emulator, (fit(g_in), fit(g_out), tuple(fit(a) for a in l_in), tuple(fit(a) for a in l_out),
                   fit(split["controls"])))

    def normalised(e, data):
        gi, go, li, lo = pairs(*(jnp.asarray(data[k], jnp.float32) for k in ("states", "controls", "next_states")))
        u = jax.vmap(e.sigma_control)(jnp.asarray(data["controls"], jnp.float32))
        x = [jnp.concatenate([jax.vmap(e.sigma_global_in)(gi), u], 1)]
        y = [jax.vmap(e.sigma_global_out)(go)]
        for k in range(e.segments.count):
            x.append(jnp.concatenate([jax.vmap(e.sigma_local_in[k])(li[k]), u], 1))
            y.append(jax.vmap(e.sigma_local_out[k])(lo[k]))
        return x, y

    x, y = normalised(emulator, split)
    xv, yv = normalised(emulator, validation)
    states = jnp.asarray(split["states"], jnp.float32)
    scale = input_noise * jnp.std(jnp.asarray(split["next_states"], jnp.float32) - states, axis=0)
    nets = (emulator.global_net, emulator.local_nets)
    params, static = eqx.partition(nets, eqx.is_array)

    def loss(p, xs, ys):
        g, ls = eqx.combine(p, static)
        total = jnp.mean((jax.vmap(g)(xs[0]) - ys[0]) ** 2)
        for k, net in enumerate(ls):
            total = total + jnp.mean((jax.vmap(net)(xs[k + 1]) - ys[k + 1]) ** 2)
        return total / (1 + len(ls))

    count = x[0].shape[0]
    steps_per_epoch = max(1, count // batch_size)
    optimizer = annealed_adam(learning_rate)
    opt_state = optimizer.init(params)

    # The data are arguments, not closed over: closed-over arrays become constants in the
    # compiled program, and XLA takes minutes over 32k-example constants.
    @jax.jit
    def epoch(p, s, key, x, y):
        order = jax.random.permutation(key, count)[: steps_per_epoch * batch_size].reshape(steps_per_epoch, batch_size)

        def body(carry, idx):
            p, s = carry
            value, grads = jax.value_and_grad(loss)(p, [a[idx] for a in x], [b[idx] for b in y])
            updates, s = optimizer.update(grads, s, p)
            return (optax.apply_updates(p, updates), s), value

        (p, s), values = jax.lax.scan(body, (p, s), order)
        return p, s, values.mean()

    validate = jax.jit(loss)
    key = jax.random.PRNGKey(seed)
    best, history = (np.inf, params, 0), []
    started = time.perf_counter()
    for i in range(max_epochs):
        opt_state = set_progress(opt_state, learning_rate,
                                 budget_progress(i, max_epochs, time.perf_counter() - started, max_seconds))
        key, sub = jax.random.split(key)
        if input_noise > 0:
            noise = scale * jax.random.normal(jax.random.fold_in(sub, 1), states.shape)
            x, y = normalised(emulator, {**split, "states": states + noise})
        params, opt_state, train_loss = epoch(params, opt_state, sub, x, y)
        value = float(validate(params, xv, yv))
        history.append(value)
        if value < best[0]:
            best = (value, params, i + 1)
        if progress is not None:
            progress(i + 1, value)
        if time.perf_counter() - started >= max_seconds:
            break
    g, ls = eqx.combine(best[1], static)
    emulator = eqx.tree_at(lambda e: (e.global_net, e.local_nets), emulator, (g, ls))
    return emulator, {"validation_loss": best[0], "epochs": len(history), "best_epoch": best[2],
                      "seconds": time.perf_counter() - started, "history": history}
