"""A point-mass body's segments (paper Fig. 7): which nodes form each segment, and the three
nodes that carry its axes. The hierarchical emulator moves each segment's nodes in the
segment's own frame, which `Segments.frame` measures from the nodes.

Segment `k`'s frame: origin `c` the mean of its nodes, axes `R` from its three "triad" nodes
(top, left, right of a ring: up from the left-right midpoint to the top, left from right to
left), linear velocity the mean of its nodes' velocities, angular velocity `w` the least
squares fit of `v_i - v_c = w x (x_i - c)`.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp


def _solve3(a, b):
    """`a^-1 b` for a 3x3 `a` by Cramer's rule (no LAPACK call: batched 3x3 solves through
    XLA's CPU LAPACK path hung on training-sized batches; docs/design.md, "Two hangs")."""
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
