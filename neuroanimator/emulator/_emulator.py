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

from .._errors import NeuroAnimatorError
from ..physics import AbstractFrame, Layout, LocalFrame, SpringRegulariser, TZero
from ._base import AbstractEmulator
from ._transforms import AngleEmbedding, TDelta, TSigma

ACTIVATIONS = {
    "sigmoid": jax.nn.sigmoid,  # the paper's logistic hidden units
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
    "silu": jax.nn.silu,
}


# `for_one_trajectory` stores the first layer's weights input-major, `(in, hidden)`, and pads
# the hidden layer with zero units to a multiple of this many: XLA's CPU matrix-vector product of
# an `(out, in)` weight takes a dot product per output, short (9-26 inputs) and ending in a
# horizontal sum, where `x @ W^T` from the transposed weight adds whole 8-float columns. The
# padded units' weights, bias and outgoing weights are zero, so the function is the same to
# float32 rounding (the order of the first layer's sum). Measured on the Table 2 rollouts of the
# benchmark emulators (20,000 physical steps), against the input padded to whole vectors (the
# form before): the pendulums' rollouts took 25-32% less time, the lander's and the truck's 13%.
# Batched, the product is a matrix product that XLA lays out itself, so batches keep the plain
# network.
HIDDEN_ALIGNMENT = 8


class InputMajorLinear(eqx.Module):
    """A linear layer `x @ weight_t + bias` whose weight is stored transposed, `(in, out)`:
    for one sample, XLA's CPU product then adds whole columns (`HIDDEN_ALIGNMENT`)."""

    weight_t: jax.Array
    bias: jax.Array

    def __call__(self, x, *, key=None):
        return x @ self.weight_t + self.bias


def input_major(network: eqx.nn.MLP) -> eqx.nn.MLP:
    """`network` with its first layer input-major (`InputMajorLinear`) and its first hidden
    layer padded with zero units to a multiple of `HIDDEN_ALIGNMENT`: the same function. The
    arrays are computed here, once (the transposed weight must be a stored array: a transpose
    written inside the traced step is folded back into the product)."""
    if network.depth == 0:
        return network
    first, second = network.layers[0], network.layers[1]
    pad = -first.weight.shape[0] % HIDDEN_ALIGNMENT
    weight_t = jnp.asarray(np.ascontiguousarray(np.pad(np.asarray(first.weight), ((0, pad), (0, 0))).T))
    bias = jnp.zeros(first.weight.shape[0]) if first.bias is None else first.bias
    layer = InputMajorLinear(weight_t, jnp.pad(bias, (0, pad)))
    return eqx.tree_at(lambda m: (m.layers[0], m.layers[1].weight), network,
                       (layer, jnp.pad(second.weight, ((0, 0), (0, pad)))))


def _frame(layout: Layout, local_frame: bool, ceiling: float | None) -> AbstractFrame:
    """An emulator's `T_0`: the model's frame (with `ceiling`, a free body's), or the world."""
    if not local_frame:
        return TZero()
    if ceiling is None:
        return layout.frame
    if not isinstance(layout.frame, LocalFrame):
        raise NeuroAnimatorError(f"a ceiling is for a free body's frame, not a {layout.frame.kind} one")
    return dataclasses.replace(layout.frame, ceiling=float(ceiling))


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
        ceiling: float | None = None,
        key: jax.Array,
    ) -> Emulator:
        """An untrained emulator with identity normalisation (fit it with `fit_normalisation`).

        The default network is the paper's: one hidden layer of `hidden` logistic units,
        linear input and output. Weights start uniformly at random (Equinox's default).
        `T_0` is the model's local frame (`layout.frame`; `local_frame=False` keeps world
        coordinates, for comparison). `centred_rotations`: a quaternion enters as its rotation
        matrix minus the identity (`AngleEmbedding.centred`); False is the plain matrix of
        emulators saved before, which their checkpoints rebuild. `ceiling`: a free body's
        input height held at most this (`LocalFrame.ceiling`).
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
            frame=_frame(layout, local_frame, ceiling),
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
        if isinstance(self.frame, LocalFrame) and self.frame.ceiling is not None:
            recorded["ceiling"] = self.frame.ceiling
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
        x = self._normalised_input(embedded, control, force)
        return self.sigma_output.inverse(self.network(jax.lax.optimization_barrier(x)))

    def step(self, state, control, force):
        """`s[t+DT] = N(s[t], u[t], f[t])`: shapes `(state_size,)`, `(control_size,)`, `(force_size,)`."""
        change = self.frame.change_to_world(state, self.local_change(self._embedded_state(state), control, force))
        return self.regularised(self.delta.inverse(state, change), control)

    def frame_parts(self) -> tuple:
        return self.frame, self.embed, self.delta

    def for_one_trajectory(self) -> Emulator:
        return eqx.tree_at(lambda e: e.network, self, input_major(self.network))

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
