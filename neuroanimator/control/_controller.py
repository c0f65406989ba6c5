"""Controller parametrisation (paper sec. 4): `K` control variables per actuator over the
animation, mapped to every emulator step, within the actuator limits.

The variables are unconstrained; a smooth squash maps each to its actuator range,
`low + (high - low) * sigmoid(v)`, so gradient descent never leaves the limits and needs no
projection. Between knots the controls are held (`constant`) or interpolated (`linear`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics import Group


def _knot_matrix(steps: int, knots: int, interpolation: str) -> np.ndarray:
    """`(steps, knots)` weights mapping knot values to each super step."""
    if interpolation == "constant":
        index = np.minimum((np.arange(steps) * knots) // steps, knots - 1)
        return np.eye(knots)[index]
    if interpolation == "linear":
        position = np.arange(steps) * (knots - 1) / max(steps - 1, 1)
        left = np.minimum(np.floor(position).astype(int), knots - 2) if knots > 1 else np.zeros(steps, int)
        frac = position - left
        matrix = np.zeros((steps, knots))
        matrix[np.arange(steps), left] = 1 - frac
        if knots > 1:
            matrix[np.arange(steps), left + 1] += frac
        return matrix
    raise ValueError(f"interpolation must be 'constant' or 'linear', got {interpolation!r}")


class Controller(eqx.Module):
    """Maps variables `(knots, control_size)` to controls `(steps, control_size)`."""

    matrix: jnp.ndarray  # (steps, knots)
    low: jnp.ndarray
    high: jnp.ndarray
    interpolation: str = eqx.field(static=True)

    @classmethod
    def create(cls, group: Group, steps: int, knots: int, interpolation: str = "constant") -> Controller:
        if not 1 <= knots <= steps:
            raise ValueError(f"need 1 <= knots <= steps, got {knots} knots for {steps} steps")
        return cls(jnp.asarray(_knot_matrix(steps, knots, interpolation), jnp.float32),
                   jnp.asarray(group.low, jnp.float32), jnp.asarray(group.high, jnp.float32), interpolation)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.matrix.shape[1], self.low.shape[0])

    def controls(self, variables):
        """Controls `(steps, control_size)` from variables `(knots, control_size)`."""
        return self.matrix @ (self.low + (self.high - self.low) * jax.nn.sigmoid(variables))

    def host_controls(self, variables) -> np.ndarray:
        """`controls` in numpy (float64), within float32 rounding of it, for loops on the host
        that would otherwise dispatch a few eager operations a call (closed-loop re-planning)."""
        v = np.asarray(variables, np.float64)
        low, high = np.asarray(self.low, np.float64), np.asarray(self.high, np.float64)
        with np.errstate(over="ignore"):  # exp(-v) of a very negative v is inf: its sigmoid is 0
            return np.asarray(self.matrix, np.float64) @ (low + (high - low) / (1.0 + np.exp(-v)))

    def variables_for(self, values) -> jnp.ndarray:
        """The variables whose knots take the given control values (inside the limits)."""
        frac = (jnp.asarray(values) - self.low) / (self.high - self.low)
        frac = jnp.clip(frac, 1e-4, 1 - 1e-4)
        return jnp.log(frac) - jnp.log1p(-frac)
