"""Objectives `J(u) = mu_u J_u(u) + mu_s J_s(s)` (paper sec. 4), composed from terms.

Each term maps the emulated animation (`states (steps + 1, S)`, the first the initial state;
`controls (steps, U)`) and the index `end` of its last state to a scalar; an `Objective` is
their weighted sum. `end` lets a re-planned, shorter remainder of an animation run through
the same compiled function (steps after `end` count for nothing). Terms are written for one
animation and compiled with the rollout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import equinox as eqx
import jax.numpy as jnp

from .._errors import NeuroAnimatorError
from ..physics import Layout

Term = Callable[[jnp.ndarray, jnp.ndarray, jnp.ndarray], jnp.ndarray]


class Squares(eqx.Module):
    """A term that is half a sum of squares, `1/2 |r|^2`, of residuals `r(states, controls, end)`;
    least-squares optimisers (Levenberg-Marquardt) use the residuals themselves.
    `reads_states` False declares residuals of the controls alone (`effort`), whose Jacobian
    needs no pass through the emulated animation."""

    residuals: Callable = eqx.field(static=True)
    reads_states: bool = eqx.field(static=True, default=True)

    def __call__(self, states, controls, end):
        return 0.5 * jnp.sum(self.residuals(states, controls, end) ** 2)


def _active(controls, end):
    """1 for the steps before `end`, 0 after: `(steps, 1)`."""
    return (jnp.arange(controls.shape[0]) < end)[:, None]


class Objective(eqx.Module):
    """A weighted sum of named terms; `parts` gives each weighted term."""

    names: tuple[str, ...] = eqx.field(static=True)
    weights: tuple[float, ...] = eqx.field(static=True)
    terms: tuple[Term, ...] = eqx.field(static=True)

    @classmethod
    def of(cls, **weighted: tuple[float, Term]) -> Objective:
        names = tuple(weighted)
        return cls(names, tuple(float(w) for w, _ in weighted.values()), tuple(t for _, t in weighted.values()))

    def parts(self, states, controls, end=None) -> dict[str, jnp.ndarray]:
        end = controls.shape[0] if end is None else end
        return {n: w * t(states, controls, end) for n, w, t in zip(self.names, self.weights, self.terms)}

    def __call__(self, states, controls, end=None):
        return sum(self.parts(states, controls, end).values())

    @property
    def least_squares(self) -> bool:
        return all(isinstance(t, Squares) for t in self.terms)

    def residuals(self, states, controls, end=None, reads_states: bool | None = None):
        """All residuals, each term's scaled by `sqrt(weight)`: `J = 1/2 |residuals|^2`;
        with `reads_states` True or False, those of the terms that read the states or of
        those that read the controls alone (`states` may then be None)."""
        if not self.least_squares:
            others = [n for n, t in zip(self.names, self.terms) if not isinstance(t, Squares)]
            raise NeuroAnimatorError(f"terms {', '.join(others)} are not sums of squares")
        end = controls.shape[0] if end is None else end
        squares = cast(tuple[Squares, ...], self.terms)
        parts = [jnp.sqrt(w) * jnp.ravel(t.residuals(states, controls, end)) for w, t in zip(self.weights, squares)
                 if reads_states is None or t.reads_states == reads_states]
        return jnp.concatenate(parts) if parts else jnp.zeros(0, controls.dtype)


def effort(low, high) -> Term:
    """`1/2 sum |u|^2` over the animation, each control scaled by its half range."""
    scale = 0.5 * (jnp.asarray(high) - jnp.asarray(low))

    return Squares(lambda states, controls, end: _active(controls, end) * (controls / scale), reads_states=False)


def final_state(layout: Layout, indices, goal, scales) -> Term:
    """`1/2 sum ((s_i[end] - goal_i) / scale_i)^2` over `indices` of the final state; a hinge
    angle's difference counts as `2 sin(d / 2)` (periodic and smooth, `d` near 0)."""
    indices = tuple(int(i) for i in indices)
    angles = jnp.asarray([i in layout.angle_indices for i in indices])
    goal, scales = jnp.asarray(goal, jnp.float32), jnp.asarray(scales, jnp.float32)

    def residuals(states, controls, end):
        d = states[end, jnp.asarray(indices)] - goal
        return jnp.where(angles, 2 * jnp.sin(0.5 * d), d) / scales

    return Squares(residuals)


def goal_distance(indices, goal, scale: float = 1.0) -> Term:
    """`1/2 |p[end] - goal|^2 / scale^2` for a position (e.g. the root's x, y)."""
    indices, goal = jnp.asarray(indices), jnp.asarray(goal, jnp.float32)
    return Squares(lambda states, controls, end: (states[end, indices] - goal) / scale)


def speed_deviation(indices, desired: float) -> Term:
    """Mean squared deviation of the speed (norm of the velocity entries) from `desired`."""
    indices = jnp.asarray(indices)

    def residuals(states, controls, end):
        active = _active(controls, end)[:, 0]
        speed = jnp.sqrt(jnp.sum(states[1:, indices] ** 2, axis=-1) + 1e-12)  # smooth at rest
        return jnp.sqrt(2 * active / jnp.maximum(jnp.sum(active), 1)) * (speed - desired)

    return Squares(residuals)


def actuator_work(velocity_indices) -> Term:
    """Sum of |control x actuated velocity| over the animation (work-like; the controls map
    one to one onto the velocities given)."""
    indices = jnp.asarray(velocity_indices)
    return lambda states, controls, end: jnp.sum(_active(controls, end) * jnp.abs(controls * states[1:, indices]))


def forward_distance(index: int) -> Term:
    """Minus the distance travelled along a state entry (minimising it goes forward)."""
    return lambda states, controls, end: -(states[end, index] - states[0, index])
