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
WINDOW_ARRAYS = ("window_states", "window_controls", "window_forces")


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
        return {k: self.arrays[k][lo:hi] for k in ARRAYS}

    @property
    def window_steps(self) -> int:
        """Super steps per window (0: the dataset has none)."""
        return int(self.metadata.get("windows", {}).get("steps", 0))

    def windows(self, name: str, steps: int | None = None) -> dict[str, np.ndarray]:
        """The `train` or `validation` windows as `train.train_rollout` takes them (`states`,
        `controls`, `forces`), cut to their first `steps` super steps (default: all)."""
        if not self.window_steps:
            raise NeuroAnimatorError("the dataset has no windows for multi-step training: generate it with --windows K")
        steps = self.window_steps if steps is None else steps
        if not 1 <= steps <= self.window_steps:
            raise NeuroAnimatorError(f"the dataset's windows hold {self.window_steps} super steps, "
                                     f"not {steps}: generate it with --windows {steps} or more")
        count = self.metadata["windows"]["splits"]["train"]
        part = slice(0, count) if name == "train" else slice(count, None)
        w = {k: self.arrays[f"window_{k}"][part] for k in ("states", "controls", "forces")}
        return {"states": w["states"][:, : steps + 1], "controls": w["controls"][:, :steps],
                "forces": w["forces"][:, :steps]}

    def save(self, path: str | Path) -> None:
        _io.save(path, KIND, self.arrays, self.metadata)

    @classmethod
    def load(cls, path: str | Path) -> Dataset:
        arrays, meta = _io.load(path, KIND)
        missing = [k for k in ARRAYS if k not in arrays]
        if "windows" in meta:
            missing += [k for k in WINDOW_ARRAYS if k not in arrays]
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
