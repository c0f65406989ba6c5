"""Controllers as files, and replay on the physical model (paper sec. 6: the controller found
on the emulator drives the original model)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import _io
from .._errors import NeuroAnimatorError
from ..physics import AbstractModel, every_super_step, hold

KIND = "controller"


def save_controller(path: str | Path, *, controls: np.ndarray, variables: np.ndarray, initial_state: np.ndarray,
                    metadata: dict) -> None:
    """Write a controller: the per-super-step controls `(steps, U)`, the variables they come
    from, the initial state, and what produced them (model, hash, n, task, goal, ...)."""
    _io.save(path, KIND, {"controls": np.asarray(controls, np.float64), "variables": np.asarray(variables),
                          "initial_state": np.asarray(initial_state, np.float64)}, metadata)


def load_controller(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """A controller file (`save_controller`): its arrays (`controls`, `variables`,
    `initial_state`) and metadata, or a one-line error for a file that is not one."""
    arrays, meta = _io.load(path, KIND)
    for key in ("controls", "variables", "initial_state"):
        if key not in arrays:
            raise NeuroAnimatorError(f"{path} is not a controller file (no {key!r})")
    return arrays, meta


def replay(model: AbstractModel, initial_state: np.ndarray, controls: np.ndarray, n: int) -> np.ndarray:
    """The physical animation of super-step controls `(steps, U)`, each held for `n`
    simulator steps: states at the super steps, `(steps + 1, S)`, the first the initial state."""
    s0 = np.asarray(initial_state, np.float64)[None]
    return every_super_step(model.simulate(s0, hold(np.asarray(controls)[None], n)), n, s0)[0]
