"""Physical runs of a batch, here or as tasks on other processes: `super_step_runs`.

Fig. 12's trials, the windows and validation runs of multi-step training and the
gradient-free baselines' populations all simulate independent physical runs from given
start states under given inputs, each held over its super timestep. `super_step_runs`
simulates them in chunks of a fixed number of runs, one after another here or through an
ordered map (`distributed.RayRunner.map`), each chunk a picklable `RunsTask` that a worker
process runs on the model it rebuilds by name (`worker_model`). The states are the same
wherever the chunks run and however many at once: a chunk's runs depend on its own inputs
alone.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable

import numpy as np
from tqdm.auto import tqdm

from .._errors import NeuroAnimatorError
from ..physics import AbstractModel, every_super_step, hold

# An ordered map: `(fn, items) -> fn(item) for each item, in order`, wherever fn runs
# (Python's `map` here; `distributed.RayRunner.map` on Ray).
Map = Callable[[Callable, Iterable], Iterable]

# Runs per task where a caller names no chunk: Fig. 12's 30 trials make 4 tasks.
TASK_RUNS = 8

_MODELS: dict[tuple[str, str], AbstractModel] = {}


def worker_model(name: str, model_hash: str) -> AbstractModel:
    """The model `name` in this process, built once (after the user's plugins, as the
    command line loads them), refused where its hash is not `model_hash`."""
    key = (name, model_hash)
    if key not in _MODELS:
        from .._plugins import load_plugins
        from ..physics import load_model

        load_plugins()
        model = load_model(name)
        if model.content_hash != model_hash:
            raise NeuroAnimatorError(f"model {name!r} rebuilt in a worker differs from the one asked for "
                                     f"(hash {model.content_hash[:12]}, not {model_hash[:12]})")
        _MODELS[key] = model
    return _MODELS[key]


@dataclasses.dataclass(frozen=True)
class RunsChunk:
    """Runs `first` to `first + len(s0) - 1` of a batch: start states `(runs, S)` and
    per-super-step controls and forces `(runs, T, size)` (forces None: none)."""

    first: int
    s0: np.ndarray
    u: np.ndarray
    f: np.ndarray | None

    def __str__(self) -> str:
        return f"runs {self.first}-{self.first + len(self.s0) - 1}"


@dataclasses.dataclass(frozen=True)
class RunsTask:
    """`chunk -> its super-step states (runs, T, S)` for a model known by name and hash,
    over super timesteps of `n` simulator steps: picklable, for a task on another process."""

    model: str
    model_hash: str
    n: int

    def __call__(self, chunk: RunsChunk) -> np.ndarray:
        return simulate_chunk(worker_model(self.model, self.model_hash), chunk, self.n)


def simulate_chunk(model: AbstractModel, chunk: RunsChunk, n: int) -> np.ndarray:
    """The chunk's states at the end of every super step `(runs, T, S)`, the inputs held over
    each super step of `n` simulator steps."""
    forces = None if chunk.f is None else hold(chunk.f, n)
    return every_super_step(model.simulate(chunk.s0, hold(chunk.u, n), forces), n)


def super_step_runs(model: AbstractModel, s0, u, f, n: int, *, map: Map | None = None, chunk: int | None = None,
                    progress: bool = False, desc: str | None = None) -> np.ndarray:
    """Physical runs from `s0` `(runs, S)` under per-super-step controls `u` and forces `f`
    `(runs, T, size)` (`f` None: none), each held over its super step of `n` simulator steps:
    the states at every super step from the start, `(runs, T + 1, S)`.

    The runs are simulated `chunk` at a time, here or by `map` (an ordered map, given a
    picklable `RunsTask` per chunk): the same `chunk` gives the same states wherever the
    chunks run. `chunk` None: all at once here, `TASK_RUNS` a task through `map`, the same
    states for a model whose runs do not depend on the batch they are simulated in
    (MuJoCo's; a float32 JAX model's batch may round differently by its size)."""
    s0, u = np.asarray(s0, np.float64), np.asarray(u, np.float64)
    f = None if f is None else np.asarray(f, np.float64)
    runs = len(s0)
    size = max(1, int(chunk) if chunk is not None else (runs if map is None else TASK_RUNS))
    chunks = [RunsChunk(i, s0[i:i + size], u[i:i + size], None if f is None else f[i:i + size])
              for i in range(0, runs, size)]
    if map is None:
        parts: Iterable[np.ndarray] = (simulate_chunk(model, c, n) for c in chunks)
    else:
        parts = map(RunsTask(model.name, model.content_hash, n), chunks)
    states = list(tqdm(parts, total=len(chunks), desc=desc or f"simulating {model.name}", unit="chunk",
                       disable=not progress or len(chunks) < 2))
    if not states:
        return s0[:, None]
    return np.concatenate([s0[:, None], np.concatenate(states)], axis=1)
