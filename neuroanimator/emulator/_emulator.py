"""The NeuroAnimator emulator: a network wrapped in the paper's operators (Fig. 6c, Fig. 9).

Emulation step (Fig. 6c), for one sample:

    s ──T_0──> local s ──embed──> T^sigma_x ─┐
    f ───────────────────────────> T^sigma_x ─┼─> network ─> (T^sigma_y)^-1 ─> T_0^-1 ─> T_Delta^-1 ─> s[t+DT]
    u ───────────────────────────> T^sigma_x ─┘

Training (Fig. 9) passes the data through the input operators and the inverses of the output
operators (`training_pair`), so only the network is trained.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics import Layout, check_inputs
from ._regularise import SpringRegulariser
from ._transforms import AngleEmbedding, LocalFrame, NodeFrame, TDelta, TSigma, TZero

ACTIVATIONS = {
    "sigmoid": jax.nn.sigmoid,  # the paper's logistic hidden units
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
    "silu": jax.nn.silu,
}


class Emulator(eqx.Module):
    """A trained NeuroAnimator `N^n`: one call advances the state by `n` simulator steps.

    Also a stepper (`physics.Stepper`): `simulate` takes and returns the same shapes as the
    physical model's, one step being a super timestep `DT = n * dt`.
    """

    network: eqx.nn.MLP
    frame: TZero | LocalFrame | NodeFrame
    embed: AngleEmbedding
    sigma_state: TSigma
    sigma_force: TSigma
    sigma_control: TSigma
    sigma_output: TSigma
    delta: TDelta
    layout: Layout = eqx.field(static=True)
    n: int = eqx.field(static=True)
    simulator_dt: float = eqx.field(static=True)
    # Applied after every step where set (deformable models, paper sec. 5.3); not saved in
    # checkpoints: an emulation option (`with_regulariser`).
    regulariser: SpringRegulariser | None = None

    @classmethod
    def create(
        cls,
        layout: Layout,
        n: int,
        simulator_dt: float,
        *,
        hidden: int = 20,
        depth: int = 1,
        activation: str = "sigmoid",
        local_frame: bool = True,
        key: jax.Array,
    ) -> Emulator:
        """An untrained emulator with identity normalisation (fit it with `fit_normalisation`).

        The default network is the paper's: one hidden layer of `hidden` logistic units,
        linear input and output. Weights start uniformly at random (Equinox's default).
        `T_0` is the model's local frame where it has a free root (`local_frame=False` keeps
        world coordinates, for comparison), the identity otherwise.
        """
        embed = AngleEmbedding(layout.state.size, layout.angle_indices, layout.quaternion_indices)
        delta = TDelta(tuple(layout.quaternion_indices))
        change_size = layout.state.size - len(layout.quaternion_indices)
        in_size = embed.size + layout.force.size + layout.control.size
        network = eqx.nn.MLP(
            in_size, change_size, width_size=hidden, depth=depth, activation=ACTIVATIONS[activation], key=key
        )
        return cls(
            network=network,
            frame=(LocalFrame.from_layout(layout) if (layout.root is not None and local_frame)
                   else NodeFrame.from_layout(layout) if (layout.body_frame is not None and local_frame) else TZero()),
            embed=embed,
            sigma_state=TSigma.identity(embed.size),
            sigma_force=TSigma.identity(layout.force.size),
            sigma_control=TSigma.identity(layout.control.size),
            sigma_output=TSigma.identity(change_size),
            delta=delta,
            layout=layout,
            n=int(n),
            simulator_dt=float(simulator_dt),
        )

    @property
    def dt(self) -> float:
        """The super timestep `DT = n * dt`."""
        return self.n * self.simulator_dt

    # -- Fig. 6c and Fig. 9, one sample each ----------------------------------------------
    def _embedded_state(self, state):
        return self.embed(self.frame(state))

    def network_input(self, state, control, force):
        """Normalised network input, `(in_size,)`."""
        return jnp.concatenate(
            [self.sigma_state(self._embedded_state(state)), self.sigma_force(force), self.sigma_control(control)]
        )

    def step(self, state, control, force):
        """`s[t+DT] = N(s[t], u[t], f[t])`: shapes `(state_size,)`, `(control_size,)`, `(force_size,)`."""
        y = self.network(self.network_input(state, control, force))
        change = self.frame.change_to_world(state, self.sigma_output.inverse(y))
        next_state = self.delta.inverse(state, change)
        return next_state if self.regulariser is None else self.regulariser(next_state, control)

    def with_regulariser(self, regulariser: SpringRegulariser | None) -> Emulator:
        """This emulator with regularisation steps after each step (None: without)."""
        return eqx.tree_at(lambda e: e.regulariser, self, regulariser, is_leaf=lambda x: x is None)

    def training_target(self, state, next_state):
        """The network's target for one transition: the normalised local state change."""
        return self.sigma_output(self.frame.change_to_local(state, self.delta(state, next_state)))

    def fit_normalisation(self, states, controls, forces, next_states, *, pooled: bool = False,
                          robust_output: bool = False) -> Emulator:
        """Fit the `T^sigma` operators once from training data (arrays with an example axis);
        `robust_output` fits the output's by median and median absolute deviation."""
        embedded = np.asarray(jax.vmap(self._embedded_state)(jnp.asarray(states)))
        changes = np.asarray(
            jax.vmap(lambda s, s1: self.frame.change_to_local(s, self.delta(s, s1)))(
                jnp.asarray(states), jnp.asarray(next_states)
            )
        )
        return eqx.tree_at(
            lambda e: (e.sigma_state, e.sigma_force, e.sigma_control, e.sigma_output),
            self,
            (
                TSigma.fit(embedded, pooled=pooled),
                TSigma.fit(forces, pooled=pooled),
                TSigma.fit(controls, pooled=pooled),
                TSigma.fit(changes, pooled=pooled, robust=robust_output),
            ),
        )

    # -- emulation ------------------------------------------------------------------------
    def rollout(self, state, controls, forces):
        """Emulate `steps` super timesteps from one state with `jax.lax.scan`.

        - `state`: `(state_size,)`; `controls`: `(steps, control_size)`;
          `forces`: `(steps, force_size)`. Returns `(steps, state_size)`.
        """

        def body(s, inputs):
            u, f = inputs
            s_next = self.step(s, u, f)
            return s_next, s_next

        _, states = jax.lax.scan(body, state, (controls, forces))
        return states

    def simulate(self, initial_states, controls=None, forces=None, *, steps: int | None = None) -> np.ndarray:
        """The stepper interface, batched with `vmap`: `(batch, state_size)` and
        `(batch, steps, size)` inputs in, `(batch, steps, state_size)` states out (numpy)."""
        s0, u, f = check_inputs(self.layout, initial_states, controls, forces, steps)
        frames = None
        if isinstance(self.frame, LocalFrame):
            s0, frames = self.frame.to_start_frame(s0)  # see there: the same numbers anywhere
        out = batched_rollout(self, jnp.asarray(s0, jnp.float32), jnp.asarray(u, jnp.float32), jnp.asarray(f, jnp.float32))
        out = np.asarray(out, dtype=np.float64)
        return out if frames is None else self.frame.from_start_frame(out, frames)


@eqx.filter_jit
def batched_rollout(emulator: Emulator, initial_states, controls, forces):
    """`Emulator.rollout` over a batch, compiled once per shape."""
    return jax.vmap(emulator.rollout)(initial_states, controls, forces)
