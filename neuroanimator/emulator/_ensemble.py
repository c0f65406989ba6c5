"""`Ensemble`: several emulators of one model as one, each step the mean of their steps.

Emulators trained from other seeds err differently where a controller takes them (their
errors are partly their own, not the data's), so a plan made on their mean drifts less from
the physics than a plan made on any one of them (docs/design.md, "Several emulators").
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar, cast

import equinox as eqx
import jax

from .._errors import NeuroAnimatorError
from ..physics import AbstractFrame, Layout
from ._base import AbstractEmulator
from ._emulator import Emulator
from ._members import check_one_model


def _same_static(a, b) -> bool:
    """Two modules of static fields only (frames, embeddings, `T_Delta`), equal."""
    return not jax.tree.leaves(a) and eqx.tree_equal(a, b) is True


class Ensemble(AbstractEmulator):
    """The mean of `members`' steps: from one state, each member's state change (`T_Delta`,
    its quaternion part a body-frame rotation vector) is averaged, and the mean change
    applied, then the regularisation steps where set (once, not once per member). Members that
    share `T_0`, the embedding and `T_Delta` (monolithic emulators of one model) average their
    networks' local changes instead, the same mean to float32 rounding: one frame, embedding
    and `T_Delta` a step in place of one per member, half the operations to trace and compile
    in a plan on three lander emulators.

    Built from trained emulators (`Ensemble.of`) and kept as their checkpoints: it has no
    file of its own."""

    kind: ClassVar[str] = "ensemble"
    members: tuple[AbstractEmulator, ...]
    frame: AbstractFrame
    layout: Layout = eqx.field(static=True)
    n: int = eqx.field(static=True)
    simulator_dt: float = eqx.field(static=True)
    regulariser: Any = eqx.field(default=None, kw_only=True)

    @classmethod
    def of(cls, members: Sequence[AbstractEmulator]) -> Ensemble:
        """The ensemble of emulators of one model (layout, `N` and simulator timestep); the
        first member's regularisation steps, where it has them, follow each mean step."""
        members = tuple(members)
        check_one_model(members)
        first = members[0]
        return cls(members=tuple(m.with_regulariser(None) for m in members), frame=first.frame,
                   layout=first.layout, n=first.n, simulator_dt=first.simulator_dt, regulariser=first.regulariser)

    @property
    def shared_frame(self) -> bool:
        """Whether every member has the same `frame_parts` (monolithic emulators of one model):
        a step then computes them once and averages the networks' local changes."""
        parts = [m.frame_parts() for m in self.members]
        return all(p is not None and _same_static(p, parts[0]) for p in parts)

    def step(self, state, control, force):
        if self.shared_frame:  # the same function, `T_0` and `T_Delta` being linear in the change
            frame, embed, delta = cast(tuple, self.members[0].frame_parts())
            embedded = embed(frame(state))
            members = cast(tuple[Emulator, ...], self.members)  # `of` shares frames among `Emulator`s only
            local = sum(m.local_change(embedded, control, force) for m in members) / len(members)
            return self.regularised(delta.inverse(state, frame.change_to_world(state, local)), control)
        delta = self._t_delta()
        changes = [delta(state, m.step(state, control, force)) for m in self.members]
        return self.regularised(delta.inverse(state, sum(changes) / len(changes)), control)

    def for_one_trajectory(self) -> Ensemble:
        return eqx.tree_at(lambda e: e.members, self, tuple(m.for_one_trajectory() for m in self.members))

    def trainable(self):
        return tuple(m.trainable() for m in self.members)

    def hyperparameters(self) -> dict:
        raise NeuroAnimatorError("an ensemble is kept as its emulators' checkpoints, not as one file")

    @classmethod
    def skeleton(cls, layout: Layout, n: int, simulator_dt: float, **hyperparameters) -> Ensemble:
        raise NeuroAnimatorError("an ensemble is kept as its emulators' checkpoints, not as one file")
