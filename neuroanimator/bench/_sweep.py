"""`neuroanimator sweep`: a grid of training settings on one dataset, each point trained and
judged (validation loss, the Fig. 12 error on fresh release trials, training time), the
points run one after another here or as Ray tasks (`distributed.RayRunner.map`)."""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from .. import _io
from .._checks import declared_range
from .._errors import NeuroAnimatorError
from ..data import Dataset
from ..train import TrainConfig
from ._fig12 import drift, release_trials

FORMAT_VERSION = 1
# Grid names beside TrainConfig's fields: the training examples used (the first of the split).
DATA_SETTINGS = ("examples",)


def parse_grid(items: Iterable[str]) -> dict[str, list]:
    """`NAME=V1,V2,...` items as `{name: [values]}`, each value checked as `TrainConfig` takes
    it (or a count of examples), with a one-line error for an unknown name or a bad value."""
    fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    grid: dict[str, list] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip().replace("-", "_")
        if not sep or not values.strip():
            raise NeuroAnimatorError(f"--grid takes NAME=V1,V2,..., got {item!r}")
        if name not in fields and name not in DATA_SETTINGS:
            known = ", ".join(sorted([*DATA_SETTINGS, *(f for f in fields if f != "seed")]))
            raise NeuroAnimatorError(f"--grid {name}: not a training setting (one of {known})")
        if name in grid:
            raise NeuroAnimatorError(f"--grid {name} is given twice")
        grid[name] = [_value(name, text.strip()) for text in values.split(",") if text.strip()]
    return grid


def _value(name: str, text: str) -> Any:
    if name == "examples":
        if not text.isdigit() or int(text) < 10:
            raise NeuroAnimatorError(f"--grid examples: each value must be an integer >= 10, got {text!r}")
        return int(text)
    bounds = declared_range(TrainConfig, name)
    value: Any = text
    if bounds is not None:  # a number: the Range the field declares converts and checks it
        try:
            value = bounds.argument()(text)
        except argparse.ArgumentTypeError as e:
            raise NeuroAnimatorError(f"--grid {name}: {e}") from None
    TrainConfig(**{name: value})  # the field's own check: a one-line error for an out-of-range value
    return value


def grid_points(grid: dict[str, list]) -> list[dict]:
    """Every combination of the grid's values, in order (the last name varying fastest)."""
    names = list(grid)
    return [dict(zip(names, values)) for values in itertools.product(*(grid[n] for n in names))]


def subset(dataset: Dataset, examples: int) -> Dataset:
    """The dataset with only the first `examples` of its training split (validation and test
    kept whole), or a one-line error where it has fewer."""
    s = dataset.metadata["splits"]
    if examples > s["train"]:
        raise NeuroAnimatorError(f"examples={examples}: the dataset has {s['train']} training examples")
    keep = np.r_[0:examples, s["train"]:s["train"] + s["validation"] + s["test"]]
    arrays = {k: v[keep] if len(v) == int(dataset.metadata["examples"]) else v for k, v in dataset.arrays.items()}
    meta = {**dataset.metadata, "examples": len(keep), "splits": {**s, "train": examples}}
    meta.pop("arrays_sha256", None)
    return Dataset(arrays, meta)


@dataclasses.dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: its index and settings."""

    index: int
    settings: dict

    def __str__(self) -> str:
        return f"sweep point {self.index} ({', '.join(f'{k}={v}' for k, v in self.settings.items())})"


@dataclasses.dataclass(frozen=True)
class SweepTask:
    """Train and judge one point, picklable, so a Ray worker can run it: the dataset is read
    from `data` and the emulator written to `out/point-INDEX.npz` (a folder every worker sees);
    `base` holds the `TrainConfig` settings the grid does not set, `seed` draws the trials."""

    data: str
    out: str
    base: dict
    trials: int
    seconds: float
    seed: int

    def __call__(self, point: SweepPoint) -> dict:
        from .._plugins import load_plugins
        from ..physics import load_model
        from ..train import train

        load_plugins()
        dataset = Dataset.load(self.data)
        model = load_model(dataset.metadata["model"])
        dataset.check_matches(model.name, model.content_hash, path=self.data)
        settings = dict(point.settings)
        if "examples" in settings:
            dataset = subset(dataset, int(settings.pop("examples")))
        config = TrainConfig(**{**self.base, **settings})
        checkpoint = Path(self.out) / f"point-{point.index}.npz"
        start = time.perf_counter()
        emulator, meta = train(dataset, checkpoint, config, progress=False)
        seconds = time.perf_counter() - start
        s0, u, f = release_trials(model, self.trials, self.seconds, self.seed)
        curve = drift(model, emulator, s0, u, f)
        return {"index": point.index, "settings": point.settings, "examples": dataset.metadata["splits"]["train"],
                "validation_loss": float(meta["validation_loss"]), "fig12_error": curve["mean_abs_error"],
                "train_seconds": seconds, "epochs": int(meta["progress"]["epoch"]),
                "best_epoch": int(meta["progress"]["best_epoch"]), "checkpoint": str(checkpoint)}


def run_sweep(data: str | Path, grid: dict[str, list], out: str | Path, *, base: dict | None = None, trials: int = 10,
              seconds: float = 20.0, seed: int = 0, map: Callable[[Callable, Iterable], Iterable] | None = None,
              progress: bool = True, command: str = "neuroanimator sweep", workers: int = 1) -> dict:
    """Train every grid point on `data` (see the module); `map` runs the points (default:
    here, one after another). Writes `out/sweep.json` after every finished point, atomically,
    and `out/sweep.md` at the end; returns the result."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dataset = Dataset.load(data)  # a bad file is a one-line error before any work
    points = [SweepPoint(i, p) for i, p in enumerate(grid_points(grid))]
    for point in points:  # every setting checked before the first point trains
        TrainConfig(**{**(base or {}), **{k: v for k, v in point.settings.items() if k not in DATA_SETTINGS}})
        if "examples" in point.settings and point.settings["examples"] > dataset.metadata["splits"]["train"]:
            subset(dataset, point.settings["examples"])
    task = SweepTask(str(Path(data).resolve()), str(out.resolve()), dict(base or {}), trials, seconds, seed)
    result: dict[str, Any] = {"format_version": FORMAT_VERSION, "command": command, "data": str(data),
                              "model": dataset.metadata["model"], "n": dataset.n, "grid": grid, "base": base or {},
                              "trials": trials, "trial_seconds": seconds, "seed": seed, "workers": workers, "rows": []}
    start = time.perf_counter()
    results = (map or _serial)(task, points)
    for row in tqdm(results, total=len(points), desc="sweep", unit="point", disable=not progress):
        result["rows"].append(row)
        result["elapsed_seconds"] = time.perf_counter() - start
        _io.atomic_write_bytes(out / "sweep.json", json.dumps(result, indent=2).encode())
    _io.atomic_write_bytes(out / "sweep.md", (sweep_table(result) + "\n").encode())
    return result


def _serial(fn: Callable, items: Iterable) -> Iterable:
    return (fn(item) for item in items)


def sweep_table(result: dict) -> str:
    """The sweep as a markdown table, one row per point, the best Fig. 12 error marked."""
    names = list(result["grid"])
    best = min((r["fig12_error"] for r in result["rows"]), default=None)
    error = f"Fig. 12 error ({result['trials']} trials of {result['trial_seconds']:g} s)"
    lines = ["| " + " | ".join([*names, "validation loss", error, "training s", "epochs"]) + " |",
             "|" + "---|" * (len(names) + 4)]
    for r in result["rows"]:
        mark = " (best)" if r["fig12_error"] == best else ""
        lines.append("| " + " | ".join([*(str(r["settings"][n]) for n in names), f"{r['validation_loss']:.3g}",
                                        f"{r['fig12_error']:.4f}{mark}", f"{r['train_seconds']:.1f}",
                                        str(r["epochs"])]) + " |")
    return "\n".join(lines)
