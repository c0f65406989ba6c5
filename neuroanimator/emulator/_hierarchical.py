"""A hierarchical NeuroAnimator for a body of point masses (paper sec. 3.3, Fig. 7, Table 1):
one global network over the rigid frames of the body's segments, and one local network per
segment that moves the segment's nodes in its own centre-of-mass frame, taking part of its
input (the segment's frame change) from the global network.

Segment `k`'s frame (`physics.Segments`): origin, axes, linear velocity and angular velocity
measured from its nodes. That is 13 numbers per segment as position,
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
local networks on the true frame change (teacher forcing, `train.train_hierarchical`);
`train.train_rollout` then fine-tunes all of them together through the composed step
(beyond the paper).
"""

from __future__ import annotations

from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

from .._errors import NeuroAnimatorError
from ..physics import Layout, NodeFrame, Segments, SpringRegulariser
from ..rotations import matrix_exp, matrix_log
from ._base import AbstractEmulator
from ._transforms import TSigma


def _mlp(n_in, n_out, hidden, key):
    return eqx.nn.MLP(n_in, n_out, width_size=hidden, depth=1, activation=jax.nn.sigmoid, key=key)


class HierarchicalEmulator(AbstractEmulator):
    """`N^n` for a point-mass body: a global network and one local network per segment."""

    kind: ClassVar[str] = "hierarchical"
    frame: NodeFrame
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
    # Keyword-only: a field with a default among `AbstractEmulator`'s, which type checkers
    # order first; its place among the pytree's leaves is unchanged.
    regulariser: SpringRegulariser | None = eqx.field(default=None, kw_only=True)

    @classmethod
    def create(cls, layout: Layout, segments: Segments, n: int, simulator_dt: float, *, global_hidden: int = 50,
               local_hidden: int = 40, key) -> HierarchicalEmulator:
        if not isinstance(layout.frame, NodeFrame):
            raise NeuroAnimatorError(f"a hierarchical emulator needs a point-mass body's layout (a NodeFrame), "
                                     f"not one with a {type(layout.frame).__name__}")
        keys = jax.random.split(key, segments.count + 1)
        u = layout.control.size
        g_in, g_out = 15 * segments.count, 12 * segments.count
        sizes = [6 * len(nodes) for nodes in segments.nodes]
        return cls(
            frame=layout.frame, segments=segments,
            global_net=_mlp(g_in + u, g_out, global_hidden, keys[0]),
            local_nets=tuple(_mlp(s + 12 + u, s, local_hidden, k) for s, k in zip(sizes, keys[1:])),
            sigma_global_in=TSigma.identity(g_in), sigma_global_out=TSigma.identity(g_out),
            sigma_local_in=tuple(TSigma.identity(s + 12) for s in sizes),
            sigma_local_out=tuple(TSigma.identity(s) for s in sizes),
            sigma_control=TSigma.identity(u), layout=layout, n=int(n), simulator_dt=float(simulator_dt),
        )

    @classmethod
    def skeleton(cls, layout: Layout, n: int, simulator_dt: float, **hyperparameters: Any) -> HierarchicalEmulator:
        """`hyperparameters` as `hyperparameters()` records them: `segments`, `global_hidden`, `local_hidden`."""
        segments = hyperparameters.pop("segments")
        parts = Segments(tuple(tuple(g) for g in segments["nodes"]), tuple(tuple(t) for t in segments["triads"]),
                         len(segments["nodes"]))
        return cls.create(layout, parts, n, simulator_dt, key=jax.random.PRNGKey(0), **hyperparameters)

    def hyperparameters(self) -> dict:
        return {"segments": {"nodes": [list(g) for g in self.segments.nodes],
                             "triads": [list(t) for t in self.segments.triads]},
                "global_hidden": self.global_net.width_size, "local_hidden": self.local_nets[0].width_size}

    def trainable(self):
        return self.global_net, self.local_nets

    # -- the pieces, one state at a time ---------------------------------------------------
    def frames(self, state):
        x, v = self.frame.split(state)
        return [self.segments.frame(x, v, k) for k in range(self.segments.count)]

    def global_input(self, state, frames):
        """Every segment's frame in the body frame: origin, orientation (the up and forward
        axes: 6 numbers), velocity, spin (in the segment's frame): 15 per segment."""
        x, _ = self.frame.split(state)
        rb, cb = self.frame.axes(state), jnp.mean(x, 0)
        parts = []
        for c, r, vc, w in frames:
            local = rb.T @ r
            parts += [(c - cb) @ rb, local[:, 0], local[:, 2], vc @ rb, r.T @ w]
        return jnp.concatenate(parts)

    def frame_targets(self, state, frames, next_frames):
        """The 12-per-segment frame changes the global network predicts."""
        rb = self.frame.axes(state)
        parts = []
        for (c, r, vc, w), (c1, r1, vc1, w1) in zip(frames, next_frames):
            parts += [(c1 - c) @ rb, matrix_log(r.T @ r1), (vc1 - vc) @ rb, r1.T @ w1 - r.T @ w]
        return jnp.concatenate(parts)

    def apply_frame_change(self, state, frames, change):
        rb = self.frame.axes(state)
        out = []
        for k, (c, r, vc, w) in enumerate(frames):
            d = change[12 * k : 12 * (k + 1)]
            r1 = r @ matrix_exp(d[3:6])
            out.append((c + rb @ d[0:3], r1, vc + rb @ d[6:9], r1 @ (r.T @ w + d[9:12])))
        return out

    def local_inputs(self, state, frames):
        x, v = self.frame.split(state)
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
        return self.regularised(self.compose(locals_, next_frames), control)

    # -- training data through the operators (teacher forcing) -----------------------------
    def training_pairs(self, state, control, next_state):
        frames, next_frames = self.frames(state), self.frames(next_state)
        g_in = self.global_input(state, frames)
        g_out = self.frame_targets(state, frames, next_frames)
        loc, loc1 = self.local_inputs(state, frames), self.local_inputs(next_state, next_frames)
        l_in = [jnp.concatenate([a, g_out[12 * k : 12 * (k + 1)]]) for k, a in enumerate(loc)]
        l_out = [b - a for a, b in zip(loc, loc1)]
        return g_in, g_out, l_in, l_out
