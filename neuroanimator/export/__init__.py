"""Emulators outside Python: one emulator step as an ONNX model (`export_onnx`), checked
against JAX with ONNX Runtime (`verify_onnx`).

The model holds every operator of the step (`T_0`, the angle embedding, `T_sigma`, the
network, `T_Delta`, the regularisation steps where the emulator has them); its
`metadata_props` record the model, its hash, `n`, `dt` and the format version
(`read_onnx_metadata`). Needs the `export` extra: jax2onnx, onnx and onnxruntime.
"""

try:
    import jax2onnx as _jax2onnx  # noqa: F401
    import onnx as _onnx  # noqa: F401
    import onnxruntime as _onnxruntime  # noqa: F401
except ImportError as _e:
    raise ImportError(f"ONNX export needs the export extra ({_e.name} is not installed): "
                      "pip install 'neuroanimator[export]'") from _e

from ._metadata import FORMAT_VERSION as FORMAT_VERSION
from ._metadata import read_onnx_metadata as read_onnx_metadata
from ._onnx import build_onnx as build_onnx
from ._onnx import export_onnx as export_onnx
from ._onnx import step_inputs as step_inputs
from ._verify import FLOAT32_MARGIN as FLOAT32_MARGIN
from ._verify import TOLERANCE as TOLERANCE
from ._verify import OnnxAgreement as OnnxAgreement
from ._verify import verify_onnx as verify_onnx
