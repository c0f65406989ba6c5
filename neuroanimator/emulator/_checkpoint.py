"""Checkpoints of any emulator kind: weights and fitted operators as named arrays plus metadata
(Equinox's manner: a skeleton rebuilt from recorded hyperparameters, its array leaves filled).

The metadata says how to rebuild the emulator's skeleton (its kind, layout, `n`, `dt`, its
hyperparameters) and what produced it (model name and hash, dataset, seed, training settings); the arrays are
the pytree's leaves in order. Optional extra pytrees (the optimiser state, for `--resume`)
are stored under their own prefix.
"""

from __future__ import annotations

from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _io
from .._errors import NeuroAnimatorError
from ..physics import Layout
from ._base import AbstractEmulator
from ._emulator import Emulator
from ._hierarchical import HierarchicalEmulator

KIND = "checkpoint"
# Every emulator kind a checkpoint can hold, by `AbstractEmulator.kind`.
EMULATOR_KINDS: dict[str, type[AbstractEmulator]] = {cls.kind: cls for cls in (Emulator, HierarchicalEmulator)}


def tree_to_arrays(tree, prefix: str) -> dict[str, np.ndarray]:
    """The array leaves of a pytree (an emulator, an optimiser state) as named arrays,
    `prefix/0000`, `prefix/0001`, ... in leaf order (`tree_from_arrays` puts them back)."""
    leaves = jax.tree_util.tree_leaves(eqx.filter(tree, eqx.is_array))
    return {f"{prefix}/{i:04d}": np.asarray(leaf) for i, leaf in enumerate(leaves)}


def tree_from_arrays(skeleton, arrays: dict[str, np.ndarray], prefix: str, *, path="checkpoint"):
    """Fill the array leaves of `skeleton` from `arrays[prefix/0000...]`, checking shapes."""
    dynamic, static = eqx.partition(skeleton, eqx.is_array)
    leaves, treedef = jax.tree_util.tree_flatten(dynamic)
    keys = sorted(k for k in arrays if k.startswith(prefix + "/"))
    if len(keys) != len(leaves):
        raise NeuroAnimatorError(f"{path} does not match its own metadata ({prefix}: {len(keys)} arrays, expected {len(leaves)})")
    new = []
    for key, leaf in zip(keys, leaves):
        a = arrays[key]
        if a.shape != leaf.shape:
            raise NeuroAnimatorError(f"{path} does not match its own metadata ({key}: shape {a.shape}, expected {leaf.shape})")
        new.append(jnp.asarray(a, dtype=leaf.dtype))
    return eqx.combine(jax.tree_util.tree_unflatten(treedef, new), static)


def emulator_metadata(emulator: AbstractEmulator) -> dict:
    """What rebuilds `emulator`'s skeleton: kind, layout, `n`, `dt` and its hyperparameters."""
    return {
        "emulator": emulator.kind,
        "layout": emulator.layout.to_json(),
        "n": emulator.n,
        "dt": emulator.simulator_dt,
        "network": emulator.hyperparameters(),
    }


def skeleton_from_metadata(meta: dict) -> AbstractEmulator:
    kind = meta.get("emulator", Emulator.kind)  # files from before other kinds hold the monolithic one
    if kind not in EMULATOR_KINDS:
        raise NeuroAnimatorError(f"unknown emulator kind {kind!r}: this neuroanimator knows {', '.join(EMULATOR_KINDS)}")
    return EMULATOR_KINDS[kind].skeleton(Layout.from_json(meta["layout"]), meta["n"], meta["dt"], **meta["network"])


def save_checkpoint(path: str | Path, emulator: AbstractEmulator, metadata: dict, extra: dict | None = None) -> None:
    """Write `emulator` (and any `extra` pytrees, by prefix) atomically to `path`."""
    arrays = tree_to_arrays(emulator.with_regulariser(None), "emulator")
    for prefix, tree in (extra or {}).items():
        arrays.update(tree_to_arrays(tree, prefix))
    _io.save(path, KIND, arrays, {**metadata, **emulator_metadata(emulator)})


def load_checkpoint(path: str | Path) -> tuple[AbstractEmulator, dict, dict[str, np.ndarray]]:
    """Load an emulator; returns it, the metadata, and all arrays (for resuming)."""
    arrays, meta = _io.load(path, KIND)
    for key in ("layout", "n", "dt", "network", "model", "model_hash"):
        if key not in meta:
            raise NeuroAnimatorError(f"{path} is not a complete checkpoint (no {key!r} in its metadata)")
    try:
        skeleton = skeleton_from_metadata(meta)
    except NeuroAnimatorError as e:
        raise NeuroAnimatorError(f"{path}: {e}") from e
    except (KeyError, TypeError, ValueError) as e:
        raise NeuroAnimatorError(f"{path} has malformed metadata: {e}") from e
    return tree_from_arrays(skeleton, arrays, "emulator", path=path), meta, arrays


def check_checkpoint_matches(meta: dict, model_name: str, model_hash: str, n: int | None = None, *, path="checkpoint"):
    """Refuse a checkpoint trained on another model (or version of it) or super timestep."""
    if meta["model_hash"] != model_hash:
        raise NeuroAnimatorError(
            f"{path} emulates model {meta['model']!r} (hash {meta['model_hash'][:12]}), "
            f"not {model_name!r} (hash {model_hash[:12]}); retrain it for this model file"
        )
    if n is not None and meta["n"] != n:
        raise NeuroAnimatorError(f"{path} has super timestep N^{meta['n']}, expected N^{n}")
