"""What an exported step records about itself, in the ONNX model's `metadata_props`.

The keys mirror a checkpoint's metadata: the format and its version, the model's name and
hash, the emulator's kind, layout, `n`, `dt` and network settings, whether the
regularisation steps are inside, and the step's inputs and output. Text values are stored as
they are, the others as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import onnx
from google.protobuf.message import DecodeError

from .. import _io
from .._errors import NeuroAnimatorError

KIND = "emulator-step"
# Version of this ONNX export's interface (inputs, output, metadata keys).
FORMAT_VERSION = 1
_TEXT = ("format", "kind", "model", "model_hash", "emulator", "regulariser", "checkpoint_sha256")
# What an export copies from the checkpoint's metadata where it is there: the data and training behind it.
SOURCE_KEYS = ("seed", "dataset", "training", "validation_loss")


def to_props(meta: dict) -> dict[str, str]:
    """Metadata as ONNX `metadata_props` strings (a None value is left out)."""
    return {k: v if k in _TEXT and isinstance(v, str) else json.dumps(v) for k, v in meta.items() if v is not None}


def from_props(props: dict[str, str]) -> dict:
    """The inverse of `to_props`."""
    out: dict = {}
    for k, v in props.items():
        if k in _TEXT:
            out[k] = v
        else:
            try:
                out[k] = json.loads(v)
            except json.JSONDecodeError:
                out[k] = v
    return out


def read_onnx_metadata(path: str | Path) -> dict:
    """The metadata of an emulator step that `export_onnx` wrote; a one-line error for a
    file that is not one (or of another format version)."""
    path = Path(path)
    if not path.is_file():
        raise NeuroAnimatorError(f"ONNX file not found: {path}")
    try:
        model = onnx.load_model(str(path), load_external_data=False)
    except (DecodeError, OSError, ValueError) as e:
        raise NeuroAnimatorError(f"{path} is not an ONNX model, or it is truncated ({type(e).__name__})") from e
    meta = from_props({p.key: p.value for p in model.metadata_props})
    if meta.get("format") != _io.FORMAT or meta.get("kind") != KIND:
        raise NeuroAnimatorError(f"{path} is not an emulator step exported by neuroanimator")
    if meta.get("format_version") != FORMAT_VERSION:
        raise NeuroAnimatorError(f"{path} has export format version {meta.get('format_version')}, "
                                 f"this neuroanimator reads {FORMAT_VERSION}")
    return meta
