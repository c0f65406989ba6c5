"""The small default emulators of the registered environments: trained once with the
package's own `generate` and `train` on a small budget (tens of seconds on two cores), and
cached as checkpoints in the user's cache folder, `$NEUROANIMATOR_CACHE/envs/` (default
`$XDG_CACHE_HOME/neuroanimator/envs/`, that is `~/.cache/neuroanimator/envs/`).

A cached checkpoint is keyed by everything that produced it (the model's cache key, `n`,
the settings), so a change of any trains a new one. It is written atomically, so that
processes that train the same one at once leave one whole file."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from .._errors import NeuroAnimatorError
from ..control import TASKS
from ..data import generate
from ..emulator import load_checkpoint, save_checkpoint
from ..physics import load_model
from ..train import TrainConfig, train, training_record

CACHE_VARIABLE = "NEUROANIMATOR_CACHE"
N = 50  # the super timestep of the tasks' emulators
# Bumped when the defaults below change in a way their settings do not record.
_VERSION = 1
# The sampling settings `generate` takes; every other setting is a `TrainConfig` field.
_SAMPLING = ("run_seconds", "angle_range", "velocity_range", "rest_fraction", "control_amplitude", "control_families",
             "starts")
# Per model, the small budget on top of its task's emulator settings (`Task.emulator.training`):
# examples, network size and training seconds. Models without an entry get `_GENERIC`.
_GENERIC: dict[str, Any] = {"examples": 8000, "hidden": 48, "max_seconds": 10.0}
DEFAULT_TRAINING: dict[str, dict[str, Any]] = {
    "pendulum-active": {"examples": 10_000, "hidden": 64, "max_seconds": 10.0},
    "lander": {"examples": 6000, "hidden": 50, "max_seconds": 10.0},
    "truck": {"examples": 4000, "hidden": 40, "input_noise": 0.1, "max_seconds": 10.0},
    "dolphin": {"examples": 400, "hidden": 32, "input_noise": 0.03, "run_seconds": 10.0, "max_seconds": 10.0},
}
_LOOP = {"max_epochs": 2000, "patience": 100}


def cache_dir() -> Path:
    """Where the default emulators are cached: `$NEUROANIMATOR_CACHE/envs`, else
    `$XDG_CACHE_HOME/neuroanimator/envs`, else `~/.cache/neuroanimator/envs`."""
    root = os.environ.get(CACHE_VARIABLE)
    if root:
        return Path(root).expanduser() / "envs"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base).expanduser() / "neuroanimator" / "envs"


def default_settings(model_name: str) -> dict[str, Any]:
    """The default emulator's sampling and training settings for `model_name`: its task's
    emulator settings (the first registered task of the model), then the small budget."""
    task = next((t for t in TASKS.values() if t.model == model_name), None)
    training = dict(task.emulator.training) if task is not None else {}
    return {**training, **_LOOP, **DEFAULT_TRAINING.get(model_name, _GENERIC)}


def _split(settings: dict[str, Any]) -> tuple[int, dict[str, Any], TrainConfig]:
    settings = dict(settings)
    examples = int(settings.pop("examples", _GENERIC["examples"]))
    sampling = {k: tuple(v) if isinstance(v, list) else v for k, v in settings.items() if k in _SAMPLING}
    fields = {f.name for f in dataclasses.fields(TrainConfig)}
    rest = {k: v for k, v in settings.items() if k not in _SAMPLING}
    unknown = sorted(set(rest) - fields)
    if unknown:
        raise NeuroAnimatorError(f"unknown default-emulator settings: {', '.join(unknown)}")
    return examples, sampling, TrainConfig(**rest)


def default_checkpoint(model_name: str, *, settings: dict[str, Any] | None = None, seed: int = 0,
                       folder: str | Path | None = None, quiet: bool = False) -> Path:
    """The path of the default N^50 emulator of `model_name`, trained now (with a one-line
    message on stderr) unless it is cached in `folder` (default `cache_dir()`).

    `settings` replace `default_settings(model_name)` entirely: `examples`, the sampling
    settings `generate` takes, and `TrainConfig` fields."""
    model = load_model(model_name)
    settings = default_settings(model_name) if settings is None else dict(settings)
    examples, sampling, config = _split({**settings, "seed": seed})
    record = {"version": _VERSION, "model": model.cache_key, "n": N, "examples": examples, "seed": seed,
              "sampling": sampling, "training": training_record(config)}
    key = hashlib.sha256(json.dumps(record, sort_keys=True, default=list).encode()).hexdigest()[:12]
    folder = cache_dir() if folder is None else Path(folder)
    path = folder / f"{Path(model.name).stem}-N{N}-{key}.npz"
    if path.exists():
        try:
            load_checkpoint(path)
            return path
        except NeuroAnimatorError:
            pass  # unreadable: train it again
    if not quiet:
        budget = f", then {config.max_seconds:g} s of training" if config.max_seconds else ""
        print(f"neuroanimator: no checkpoint given: training a small default emulator of {model.name} once "
              f"(sampling {examples} transitions{budget}), cached as {path}", file=sys.stderr, flush=True)
    started = time.perf_counter()
    data = generate(model, N, examples, seed=seed, progress=False, **sampling)
    emulator, metadata = train(data, None, config, progress=False)
    seconds = time.perf_counter() - started
    save_checkpoint(path, emulator, {**metadata, "default_emulator": {**record, "seconds": seconds}})
    return path
