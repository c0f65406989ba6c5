"""How a task's emulator is refined by data aggregation (`control.refine`)."""

from __future__ import annotations

import dataclasses

from .._errors import NeuroAnimatorError

REFINE_STREAM = 31  # refinement goals and perturbations: `default_rng([seed, REFINE_STREAM])`


@dataclasses.dataclass(frozen=True)
class RefineSettings:
    """`rounds` of: `goals` random goals (plus the caller's own), a controller synthesised on
    the emulator for each, replayed on the physical model with `perturbed` copies whose
    control variables are moved by Gaussian noise of `perturbation` (in the squashed
    variables' units: 1 moves a mid-range control by about a quarter of its range); the
    transitions added, repeated so that they make up `share` of the training set; then
    `epochs` epochs of fine-tuning (Adam at `learning_rate`, annealed) on the union."""

    rounds: int = 3
    goals: int = 8
    perturbed: int = 4
    perturbation: float = 0.3
    share: float = 0.3
    epochs: int = 30
    learning_rate: float = 1e-3
    seed: int = 0

    def __post_init__(self):
        for name in ("rounds", "goals", "epochs"):
            if getattr(self, name) < 1:
                raise NeuroAnimatorError(f"refinement {name} must be at least 1, got {getattr(self, name)}")
        if self.perturbed < 0 or not self.perturbation >= 0:
            raise NeuroAnimatorError("refinement perturbations must be non-negative")
        if not 0 < self.share < 1:
            raise NeuroAnimatorError(f"the refinement data's share must be between 0 and 1, got {self.share}")

    def to_json(self) -> dict:
        return dataclasses.asdict(self)
