"""One emulator step as an ONNX model: `export_onnx`.

The step is traced by JAX itself, for one sample, into a jaxpr of `jax.lax` primitives
(the frame `T_0`, the angle embedding, `T_sigma`, the network, `T_sigma^-1`, `T_0^-1`,
`T_Delta^-1` and the regularisation steps where the emulator has them); `jax2onnx` converts
that jaxpr, mapped over a batch axis that stays dynamic in the model. Converting JAX's own
jaxpr rather than the Python functions keeps the exporter's replacements of `jax.numpy`
functions out of the way (their batching of a vector dot product fails under `vmap`).
"""

from __future__ import annotations

import contextlib
import logging
import warnings
from collections.abc import Iterator
from pathlib import Path

import jax
import jax.numpy as jnp
import onnx
import onnxruntime
from jax.extend.core import jaxpr_as_fun
from jax2onnx import to_onnx

from .. import _io
from .._errors import NeuroAnimatorError
from ..emulator import AbstractEmulator, emulator_metadata
from ..physics import Layout
from ._graph import allow_zero_sized_reshapes
from ._metadata import FORMAT_VERSION, KIND, SOURCE_KEYS, from_props, to_props

OUTPUT = "next_state"
# Rather than the exporter's newest opset: older runtimes load it, and every operator the step needs is in it.
OPSET = 17


def step_inputs(layout: Layout) -> list[tuple[str, int]]:
    """The exported step's inputs, `(name, size)`: the state, then the controls and external
    forces where the model has them (an empty group is left out)."""
    groups = (("state", layout.state.size), ("control", layout.control.size), ("force", layout.force.size))
    return [(name, size) for name, size in groups if name == "state" or size > 0]


def _one_sample_step(emulator: AbstractEmulator):
    """`emulator.step` of the present inputs only, absent groups filled with zeros."""
    layout = emulator.layout
    names = [name for name, _ in step_inputs(layout)]

    def step(*arrays):
        given = dict(zip(names, arrays))
        zeros = lambda size: jnp.zeros((size,), jnp.float32)
        return emulator.step(given["state"], given.get("control", zeros(layout.control.size)),
                             given.get("force", zeros(layout.force.size)))

    return step


def _batched_jaxpr_step(emulator: AbstractEmulator):
    """The step as JAX's jaxpr for one float32 sample, mapped over a leading batch axis."""
    specs = [jax.ShapeDtypeStruct((size,), jnp.float32) for _, size in step_inputs(emulator.layout)]
    one = jaxpr_as_fun(jax.make_jaxpr(_one_sample_step(emulator))(*specs))
    return lambda *batch: jax.vmap(lambda *sample: one(*sample)[0])(*batch)


@contextlib.contextmanager
def _quiet_exporter() -> Iterator[None]:
    """Silence the exporter's and its IR library's per-value warnings (and their own uses of
    deprecated Python) while converting."""
    loggers = [logging.getLogger(name) for name in ("jax2onnx", "onnx_ir")]
    levels = [log.level for log in loggers]
    for log in loggers:
        log.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=DeprecationWarning, module="jax2onnx")
            yield
    finally:
        for log, level in zip(loggers, levels):
            log.setLevel(level)


def _one_line(e: BaseException) -> str:
    text = str(e).strip().splitlines()
    return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__


def _metadata(emulator: AbstractEmulator, metadata: dict) -> dict:
    """What the exported model records (see `_metadata`), checked against the emulator."""
    for key in ("model", "model_hash"):
        if not isinstance(metadata.get(key), str):
            raise NeuroAnimatorError(f"the emulator's metadata names no {key!r} (it is recorded with the export)")
    own = emulator_metadata(emulator)
    for key in ("emulator", "n", "dt"):
        if key in metadata and metadata[key] != own[key]:
            raise NeuroAnimatorError(f"the metadata describes another emulator ({key} {metadata[key]!r}, "
                                     f"the emulator's {own[key]!r})")
    inputs = step_inputs(emulator.layout)
    regulariser = emulator.regulariser
    return {
        "format": _io.FORMAT, "format_version": FORMAT_VERSION, "kind": KIND,
        "model": metadata["model"], "model_hash": metadata["model_hash"],
        **own, "super_dt": emulator.dt,
        "regularised": regulariser is not None,
        "regulariser": None if regulariser is None else type(regulariser).__name__,
        "inputs": [[name, size] for name, size in inputs],
        "output": [OUTPUT, emulator.layout.state.size],
        "checkpoint_sha256": metadata.get("arrays_sha256"),
        **{k: metadata[k] for k in SOURCE_KEYS if k in metadata},
    }


def build_onnx(emulator: AbstractEmulator, metadata: dict, *, opset: int = OPSET) -> onnx.ModelProto:
    """The ONNX model of one step of `emulator` (see `export_onnx`), in memory."""
    if not isinstance(emulator, AbstractEmulator):
        raise NeuroAnimatorError(f"cannot export a {type(emulator).__name__}: an emulator is needed")
    meta = _metadata(emulator, metadata)
    inputs = step_inputs(emulator.layout)
    names = [name for name, _ in inputs]
    label = f"{meta['model']} N^{emulator.n} {emulator.kind} emulator's step"
    try:
        with _quiet_exporter():
            model = to_onnx(_batched_jaxpr_step(emulator), [("batch", size) for _, size in inputs],
                            model_name="neuroanimator_step", opset=opset, input_names=names, output_names=[OUTPUT])
    except Exception as e:  # the exporter raises many kinds, each for an unsupported construct
        raise NeuroAnimatorError(f"cannot export the {label} to ONNX: {_one_line(e)}") from e
    allow_zero_sized_reshapes(model.graph)
    model.doc_string = (f"The NeuroAnimator {label}, one super timestep (DT = {emulator.dt:g} s): "
                        f"({', '.join(names)}) -> {OUTPUT}, float32, batch first.")
    del model.metadata_props[:]
    for key, value in to_props(meta).items():
        model.metadata_props.add(key=key, value=value)
    try:
        onnx.checker.check_model(model)
        options = onnxruntime.SessionOptions()
        options.log_severity_level = 3
        onnxruntime.InferenceSession(model.SerializeToString(), options, providers=["CPUExecutionProvider"])
    except Exception as e:  # the checker's and the runtime's own error types
        raise NeuroAnimatorError(f"the {label} converted to ONNX, but ONNX Runtime refuses it: {_one_line(e)}") from e
    return model


def export_onnx(emulator: AbstractEmulator, metadata: dict, path: str | Path, *, opset: int = OPSET) -> dict:
    """Write one step of `emulator` as an ONNX model to `path`, atomically; returns the
    metadata recorded in it (its `metadata_props`, see `read_onnx_metadata`).

    - Inputs `state` `(batch, S)`, then `control` `(batch, U)` and `force` `(batch, F)` where
      the model has them; output `next_state` `(batch, S)`; float32; `batch` is dynamic.
    - Every operator of the step is inside: `T_0`, the angle embedding, `T_sigma`, the
      network(s), `T_Delta`, and the regularisation steps where the emulator has them
      (`with_regulariser`); monolithic and hierarchical emulators alike.
    - `metadata`: the checkpoint's (`load_checkpoint`, `train`), at least its `model` and
      `model_hash`.

    A construct the exporter cannot convert, or a model ONNX Runtime cannot load, is a
    one-line `NeuroAnimatorError`, and nothing is written.
    """
    model = build_onnx(emulator, metadata, opset=opset)
    _io.atomic_write_bytes(path, model.SerializeToString())
    return from_props({p.key: p.value for p in model.metadata_props})
