"""Where an environment's emulator comes from: a checkpoint file, or an emulator already in
memory with its metadata; and the physical model it emulates, which gives the start states."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

from .._errors import NeuroAnimatorError
from ..emulator import AbstractEmulator, check_checkpoint_matches, load_checkpoint
from ..physics import AbstractModel, load_model

# What `EmulatorEnv` takes as its `checkpoint`: a path, or `(emulator, metadata)` as `train`
# returns it (`(emulator, metadata, arrays)` as `load_checkpoint` returns it is taken too).
Checkpoint = str | os.PathLike | tuple


@dataclasses.dataclass(frozen=True)
class Source:
    """An emulator, its checkpoint metadata, and the physical model it was trained on."""

    emulator: AbstractEmulator
    metadata: dict[str, Any]
    model: AbstractModel
    name: str  # the checkpoint's path, or "the given emulator"


def load_source(checkpoint: Checkpoint | Source) -> Source:
    """The emulator, metadata and physical model of `checkpoint`, checked against each other;
    refused with a one-line error where the model has no actuators to act with."""
    if isinstance(checkpoint, Source):
        return checkpoint
    if isinstance(checkpoint, (str, os.PathLike)):
        path = Path(checkpoint)
        emulator, metadata, _ = load_checkpoint(path)
        name = str(path)
    elif (isinstance(checkpoint, tuple) and len(checkpoint) in (2, 3)
          and isinstance(checkpoint[0], AbstractEmulator) and isinstance(checkpoint[1], dict)):
        emulator, metadata = checkpoint[0], checkpoint[1]
        name = "the given emulator"
    else:
        raise NeuroAnimatorError(f"checkpoint must be a path to a checkpoint .npz or an (emulator, metadata) pair, "
                                 f"got {type(checkpoint).__name__}")
    if not isinstance(metadata.get("model"), str):
        raise NeuroAnimatorError(f"{name} does not name the model it emulates (no 'model' in its metadata)")
    model = load_model(metadata["model"])
    if "model_hash" in metadata:
        check_checkpoint_matches(metadata, model.name, model.content_hash, path=name)
    if emulator.layout.to_json() != model.layout.to_json():
        raise NeuroAnimatorError(f"{name} has another state or input layout than model {model.name!r}")
    if emulator.layout.control.size == 0:
        raise NeuroAnimatorError(f"{name} emulates {model.name!r}, which has no actuators: an environment needs "
                                 "controls to act with")
    return Source(emulator, dict(metadata), model, name)
