"""A dataset of transitions `([s, f, u] at t, s at t + DT)`: arrays plus metadata."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from .. import _io
from .._errors import NeuroAnimatorError
from ..physics import Layout

KIND = "dataset"
ARRAYS = ("states", "controls", "forces", "next_states")


@dataclasses.dataclass
class Dataset:
    """Shuffled examples; the first `splits['train']` are for training, then validation, test.

    - `states`, `next_states`: `(examples, state_size)`; `controls`: `(examples, control_size)`;
      `forces`: `(examples, force_size)`.
    """

    arrays: dict[str, np.ndarray]
    metadata: dict

    @property
    def layout(self) -> Layout:
        return Layout.from_json(self.metadata["layout"])

    @property
    def n(self) -> int:
        return int(self.metadata["n"])

    def split(self, name: str) -> dict[str, np.ndarray]:
        s = self.metadata["splits"]
        bounds = {"train": (0, s["train"]), "validation": (s["train"], s["train"] + s["validation"])}
        bounds["test"] = (bounds["validation"][1], bounds["validation"][1] + s["test"])
        lo, hi = bounds[name]
        return {k: v[lo:hi] for k, v in self.arrays.items()}

    def save(self, path: str | Path) -> None:
        _io.save(path, KIND, self.arrays, self.metadata)

    @classmethod
    def load(cls, path: str | Path) -> Dataset:
        arrays, meta = _io.load(path, KIND)
        missing = [k for k in ARRAYS if k not in arrays]
        if missing or "layout" not in meta or "splits" not in meta:
            raise NeuroAnimatorError(f"{path} is not a complete dataset (missing {', '.join(missing) or 'metadata'})")
        return cls(arrays, meta)

    def check_matches(self, model_name: str, model_hash: str, n: int | None = None, *, path="dataset") -> None:
        """Refuse a dataset made from another model (or another version of it) or super timestep."""
        if self.metadata["model_hash"] != model_hash:
            raise NeuroAnimatorError(
                f"{path} was made from model {self.metadata['model']!r} (hash {self.metadata['model_hash'][:12]}), "
                f"not {model_name!r} (hash {model_hash[:12]})"
            )
        if n is not None and self.n != n:
            raise NeuroAnimatorError(f"{path} has super timestep N^{self.n}, expected N^{n}")
