"""The NeuroAnimator emulator: a network wrapped in the paper's operators (Fig. 6c, Fig. 9).

Emulation step (Fig. 6c), for one sample:

    s ──T_0──> local s ──embed──> T^sigma_x ─┐
    f ───────────────────────────> T^sigma_x ─┼─> network ─> (T^sigma_y)^-1 ─> T_0^-1 ─> T_Delta^-1 ─> s[t+DT]
    u ───────────────────────────> T^sigma_x ─┘

Training (Fig. 9) passes the data through the input operators and the inverses of the output
operators (`training_pair`), so only the network is trained.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics import AbstractFrame, Layout, SpringRegulariser, TZero
from ._base import AbstractEmulator
from ._transforms import AngleEmbedding, TDelta, TSigma

ACTIVATIONS = {
    "sigmoid": jax.nn.sigmoid,  # the paper's logistic hidden units
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
    "silu": jax.nn.silu,
}


# `for_one_trajectory` pads the network's input with zeros to a multiple of this many entries,
# and its first layer's weights with zero columns: the same function, but XLA's CPU
# matrix-vector product then runs whole 8-float vectors. A one-trajectory step took 35% less
# time with the active pendulum's 12 inputs (412 to 267 ns) and 19% with the lander's 22;
# value and gradient of a rollout 21% and 12%. Batched, the product is a matrix product whose
# cost grows with the padded width (12 to 16: 18% slower), so batches keep the plain input.
INPUT_ALIGNMENT = 8


def _aligned(network: eqx.nn.MLP, x):
    """`network` and its input `x` `(in_size,)`, padded to a multiple of `INPUT_ALIGNMENT`."""
    pad = -x.shape[-1] % INPUT_ALIGNMENT
    if pad == 0:
        return network, x
    weight = jnp.pad(network.layers[0].weight, ((0, 0), (0, pad)))
    return eqx.tree_at(lambda m: m.layers[0].weight, network, weight), jnp.pad(x, (0, pad))


class Emulator(AbstractEmulator):
    """A trained NeuroAnimator `N^n` (paper Fig. 6c): one network wrapped in the paper's
    operators, `T_0` (`frame`), the angle embedding, `T_sigma` and `T_Delta`."""

    kind: ClassVar[str] = "monolithic"
    network: eqx.nn.MLP
    frame: AbstractFrame
    embed: AngleEmbedding
    sigma_state: TSigma
    sigma_force: TSigma
    sigma_control: TSigma
    sigma_output: TSigma
    delta: TDelta
    layout: Layout = eqx.field(static=True)
    n: int = eqx.field(static=True)
    simulator_dt: float = eqx.field(static=True)
    # Keyword-only: a field with a default among `AbstractEmulator`'s, which type checkers
    # order first; its place among the pytree's leaves is unchanged.
    regulariser: SpringRegulariser | None = eqx.field(default=None, kw_only=True)
    # `for_one_trajectory`: the network's input padded to whole vectors (`INPUT_ALIGNMENT`).
    aligned_input: bool = eqx.field(default=False, static=True, kw_only=True)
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
        centred_rotations: bool = True,
        key: jax.Array,
    ) -> Emulator:
        """An untrained emulator with identity normalisation (fit it with `fit_normalisation`).

        The default network is the paper's: one hidden layer of `hidden` logistic units,
        linear input and output. Weights start uniformly at random (Equinox's default).
        `T_0` is the model's local frame (`layout.frame`; `local_frame=False` keeps world
        coordinates, for comparison). `centred_rotations`: a quaternion enters as its rotation
        matrix minus the identity (`AngleEmbedding.centred`); False is the plain matrix of
        emulators saved before, which their checkpoints rebuild.
        """
        embed = AngleEmbedding(layout.state.size, layout.angle_indices, layout.quaternion_indices,
                               centred=centred_rotations)
        delta = TDelta(tuple(layout.quaternion_indices))
        change_size = layout.change_size
        in_size = embed.size + layout.force.size + layout.control.size
        network = eqx.nn.MLP(
            in_size, change_size, width_size=hidden, depth=depth, activation=ACTIVATIONS[activation], key=key
        )
        return cls(
            network=network,
            frame=layout.frame if local_frame else TZero(),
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

    @classmethod
    def skeleton(cls, layout: Layout, n: int, simulator_dt: float, **hyperparameters) -> Emulator:
        hyperparameters.setdefault("centred_rotations", False)  # files from before record none
        return cls.create(layout, n, simulator_dt, key=jax.random.PRNGKey(0), **hyperparameters)

    def hyperparameters(self) -> dict:
        activation = next(k for k, f in ACTIVATIONS.items() if f is self.network.activation)
        recorded = {"hidden": self.network.width_size, "depth": self.network.depth, "activation": activation,
                    "local_frame": not isinstance(self.frame, TZero)}
        if self.layout.quaternion_indices:
            recorded["centred_rotations"] = self.embed.centred
        return recorded

    def trainable(self):
        return self.network

    # -- Fig. 6c and Fig. 9, one sample each ----------------------------------------------
    def _embedded_state(self, state):
        return self.embed(self.frame(state))

    def network_input(self, state, control, force):
        """Normalised network input, `(in_size,)`."""
        return self._normalised_input(self._embedded_state(state), control, force)

    def _normalised_input(self, embedded, control, force):
        return jnp.concatenate([self.sigma_state(embedded), self.sigma_force(force), self.sigma_control(control)])

    def local_change(self, embedded, control, force):
        """The network's state change (`T_Delta`) in the `T_0` frame, from the embedded state
        `embed(frame(state))`: the step before `T_0` turns it back and `T_Delta` applies it."""
        # One product for the whole first layer: XLA otherwise splits a product of a
        # concatenation into one per part, and a batch's thin control part (3 wide for the
        # active pendulum) then costs as much as the rest (half the batched rate, measured).
        network, x = self.network, self._normalised_input(embedded, control, force)
        if self.aligned_input:
            network, x = _aligned(network, x)
        return self.sigma_output.inverse(network(jax.lax.optimization_barrier(x)))

    def step(self, state, control, force):
        """`s[t+DT] = N(s[t], u[t], f[t])`: shapes `(state_size,)`, `(control_size,)`, `(force_size,)`."""
        change = self.frame.change_to_world(state, self.local_change(self._embedded_state(state), control, force))
        return self.regularised(self.delta.inverse(state, change), control)

    def frame_parts(self) -> tuple:
        return self.frame, self.embed, self.delta

    def for_one_trajectory(self) -> Emulator:
        return dataclasses.replace(self, aligned_input=True)

    def training_target(self, state, next_state):
        """The network's target for one transition: the normalised local state change."""
        return self.sigma_output(self.frame.change_to_local(state, self.delta(state, next_state)))

    def input_rounding(self, states, sample: int = 10_000, *, embedded: np.ndarray | None = None) -> np.ndarray:
        """Per embedded state entry, the largest float32 rounding error of `T_0` and the
        embedding over up to `sample` of `states`: the float32 result against the same
        computation in float64 on the same float32 states. `embedded`: the float32 result
        for those states where already computed."""
        states = jnp.asarray(np.asarray(states[:sample], np.float32))
        if embedded is None:
            embedded = np.asarray(jax.vmap(self._embedded_state)(states))
        narrow = np.asarray(embedded[:sample], np.float64)
        with jax.enable_x64(True):
            wide = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64) if eqx.is_inexact_array(a) else a, self)
            exact = np.asarray(jax.vmap(wide._embedded_state)(jnp.asarray(states, jnp.float64)))
        return np.abs(narrow - exact).max(axis=0)

    def rounding_prone(self) -> bool:
        """Whether this emulator was fitted before its rotation inputs were centred and one of
        its state inputs spans under 1e-4 of its size: an input that may vary by little more
        than its float32 rounding (the truck's second-order entries did), which training now
        measures and takes as constant instead."""
        if not self.layout.quaternion_indices or self.embed.centred:
            return False
        mean, std = np.asarray(self.sigma_state.mean, np.float64), np.asarray(self.sigma_state.std, np.float64)
        return bool(np.any((std != 1.0) & (std < 1e-4 * np.maximum(1.0, np.abs(mean)))))

    def fit_normalisation(self, states, controls, forces, next_states, *, pooled: bool = False,
                          robust_output: bool = False) -> Emulator:
        """Fit the `T^sigma` operators once from training data (arrays with an example axis);
        `robust_output` fits the output's by median and median absolute deviation. A state
        input that spans little more than its measured float32 rounding (`input_rounding`)
        is constant (per-variable normalisation; the paper's pooled one is left as it is)."""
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
                TSigma.fit(embedded, pooled=pooled,
                           rounding=None if pooled else self.input_rounding(states, embedded=embedded)),
                TSigma.fit(forces, pooled=pooled),
                TSigma.fit(controls, pooled=pooled),
                TSigma.fit(changes, pooled=pooled, robust=robust_output),
            ),
        )
