"""Spring networks with dampers: their forces (the dolphin's physics uses them) and the
regularisation of deformable emulators (paper sec. 5.3): after each emulation step, a few
cheap explicit Euler steps of the true spring forces, with softer springs and a larger
damping ratio than the simulator's (explicit Euler is unstable at its stiffness), remove the deformation
error an emulator accumulates over hundreds of steps.

`v <- v + h d(s) / m; x <- x + h (v - v_0)`: the positions move by the velocity the
regulariser adds, not by the velocity the emulator already integrated over its super
timestep (which would move the body on by `steps * h` seconds of its own motion). Spring
forces act in equal and opposite pairs, so the body's momentum is untouched.

By default only the positions are regularised and the emulator's velocities are kept
(`keep_velocities`), a departure from the paper's update of both: on the dolphin,
regularising the velocities too improved the shape but left the body swimming far short of
the physical model; regularising positions only kept the shape better and the swim much
nearer (docs/design.md, "Regularisation acts on positions, not velocities").
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


def spring_network_forces(incidence, rest, stiffness, damping, muscle, is_muscle, contraction, x, v, u):
    """Forces `(nodes, 3)` of springs with dampers between nodes; `incidence` `(springs,
    nodes)` is +1 at each spring's end and -1 at its start; a muscle spring's rest length
    shortens by `contraction * u[muscle]`. Each spring pulls its two ends alike, oppositely."""
    d = incidence @ x
    length = jnp.sqrt(jnp.sum(d**2, -1) + 1e-20)
    e = d / length[:, None]
    rest = rest * jnp.where(is_muscle, 1 - contraction * u[muscle], 1.0)
    tension = stiffness * (length - rest) + damping * jnp.sum((incidence @ v) * e, -1)
    return -incidence.T @ (tension[:, None] * e)


class SpringRegulariser(eqx.Module):
    """`steps` explicit Euler steps of `h` seconds of the spring network (point masses, state:
    positions then velocities), the muscles' rest lengths following the current controls."""

    incidence: jnp.ndarray  # (springs, nodes): +1 at a spring's end, -1 at its start
    rest: jnp.ndarray
    stiffness: jnp.ndarray
    damping: jnp.ndarray
    muscle: jnp.ndarray  # muscle index per spring (0 for passive ones, masked by is_muscle)
    is_muscle: jnp.ndarray
    inverse_mass: jnp.ndarray  # (nodes, 1)
    contraction: float = eqx.field(static=True)
    h: float = eqx.field(static=True)
    steps: int = eqx.field(static=True)
    keep_velocities: bool = eqx.field(static=True, default=True)

    @classmethod
    def for_structure(cls, structure, contraction: float, *, steps: int = 5, h: float = 0.01,
                      stiffness_scale: float = 0.05, damping_scale: float = 0.5,
                      keep_velocities: bool = True) -> SpringRegulariser:
        s = structure
        f32 = lambda a: jnp.asarray(a, jnp.float32)
        return cls(f32(s.incidence), f32(s.rest_lengths), f32(stiffness_scale * s.stiffness),
                   f32(damping_scale * s.damping), jnp.asarray(np.maximum(s.muscle, 0)), jnp.asarray(s.muscle >= 0),
                   f32(1.0 / s.masses[:, None]), float(contraction), float(h), int(steps), bool(keep_velocities))

    def _forces(self, x, v, u):
        return spring_network_forces(self.incidence, self.rest, self.stiffness, self.damping, self.muscle,
                                     self.is_muscle, self.contraction, x, v, u)

    def __call__(self, state, control):
        nodes = self.inverse_mass.shape[0]
        x0, v0 = state[: 3 * nodes].reshape(nodes, 3), state[3 * nodes :].reshape(nodes, 3)

        def body(carry, _):
            x, v = carry
            v = v + self.h * self._forces(x, v, control) * self.inverse_mass
            return (x + self.h * (v - v0), v), None

        (x, v), _ = jax.lax.scan(body, (x0, v0), None, length=self.steps)
        return jnp.concatenate([x.reshape(-1), (v0 if self.keep_velocities else v).reshape(-1)])
