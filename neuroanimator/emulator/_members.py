"""`Members`: several emulators of one model, each emulating the whole animation on its own.

Where `Ensemble` averages the members' steps into one emulator, `Members` keeps their
animations apart: a rollout gives every member's own `(M, steps, S)`, and a plan made on them
(`control.synthesise`) scores each animation and must meet its goal on every one. Emulators
trained from other seeds err differently away from their data, so a plan that works on all of
them stays where they agree, and there the physics mostly agrees too (the model-based control
of PETS, Chua et al. 2018, whose particles each follow one member of an ensemble throughout).
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp

from .._errors import NeuroAnimatorError
from ..physics import Layout
from ._base import AbstractEmulator


def check_one_model(members: Sequence[AbstractEmulator]) -> None:
    """A one-line error unless `members` (at least one) emulate one model (layout, `N` and
    simulator timestep)."""
    if not members:
        raise NeuroAnimatorError("an ensemble needs at least one emulator")
    first = members[0]
    for m in members[1:]:
        if m.layout.to_json() != first.layout.to_json() or m.n != first.n or abs(m.simulator_dt - first.simulator_dt) > 1e-12:
            raise NeuroAnimatorError(
                f"an ensemble's emulators must emulate one model at one super timestep: got N^{first.n} "
                f"(dt {first.simulator_dt:g}) and N^{m.n} (dt {m.simulator_dt:g}), or other state layouts")


class Members(eqx.Module):
    """Emulators of one model whose animations are kept apart: `rollout` and `offsets` give
    one result per member, stacked on a leading axis of `len(members)`. Members that differ
    only in their arrays (emulators of one model trained the same way from other seeds) run
    as one `vmap` over their stacked arrays, so that a plan on them traces and compiles about
    what a plan on one does; others run one after another. Built from trained emulators
    (`Members.of`) and kept as their checkpoints."""

    members: tuple[AbstractEmulator, ...]

    @classmethod
    def of(cls, members: Sequence[AbstractEmulator]) -> Members:
        members = tuple(members)
        check_one_model(members)
        return cls(members=members)

    @property
    def first(self) -> AbstractEmulator:
        return self.members[0]

    @property
    def layout(self) -> Layout:
        return self.first.layout

    @property
    def n(self) -> int:
        return self.first.n

    @property
    def simulator_dt(self) -> float:
        return self.first.simulator_dt

    @property
    def regulariser(self):
        return self.first.regulariser

    def with_regulariser(self, regulariser) -> Members:
        return Members(tuple(m.with_regulariser(regulariser) for m in self.members))

    def _stacked(self):
        """The members' arrays stacked on a leading axis and the rest they share, or None
        where they differ in more than their arrays."""
        arrays = [eqx.filter(m, eqx.is_array) for m in self.members]
        rest = [eqx.filter(m, eqx.is_array, inverse=True) for m in self.members]
        structure = jax.tree.structure(arrays[0])
        if any(jax.tree.structure(a) != structure for a in arrays[1:]) or \
                any(eqx.tree_equal(rest[0], r) is not True for r in rest[1:]) or \
                any(a.shape != b.shape for other in arrays[1:]
                    for a, b in zip(jax.tree.leaves(arrays[0]), jax.tree.leaves(other))):
            return None
        return jax.tree.map(lambda *xs: jnp.stack(xs), *arrays), rest[0]

    def rollout(self, state, controls, forces=None, offsets=None):
        """Every member's `AbstractEmulator.rollout` from one `state`: `(M, steps, S)`;
        `offsets` `(M, steps, D)`, each member's own (`offsets`)."""
        stacked = self._stacked()
        if stacked is None:
            return jnp.stack([m.rollout(state, controls, forces, None if offsets is None else offsets[i])
                              for i, m in enumerate(self.members)])
        arrays, rest = stacked
        if offsets is None:
            return jax.vmap(lambda a: eqx.combine(a, rest).rollout(state, controls, forces))(arrays)
        return jax.vmap(lambda a, o: eqx.combine(a, rest).rollout(state, controls, forces, o))(arrays, offsets)

    def offsets(self, states, controls, forces=None):
        """Each member's `AbstractEmulator.offsets` along one physical animation `states`
        `(steps + 1, S)`: `(M, steps, D)`."""
        return jnp.stack([m.offsets(states, controls, forces) for m in self.members])
