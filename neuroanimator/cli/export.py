"""`neuroanimator export`: one emulator step as a standalone model for other runtimes (ONNX)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .._errors import NeuroAnimatorError
from ._arguments import check_output_file

FORMATS = ("onnx",)


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="write one emulator step as an ONNX model",
                       description="Write one super timestep of a trained emulator as an ONNX model with every "
                                   "operator inside (T_0, the angle embedding, T_sigma, the network, T_Delta): inputs "
                                   "state, control and force (where the model has them), output next_state, float32, "
                                   "a dynamic batch axis first. The model, its hash, n, dt and the format version "
                                   "are recorded in the model's metadata.")
    p.add_argument("--checkpoint", required=True, help="trained emulator from `neuroanimator train`")
    p.add_argument("--format", default="onnx", choices=FORMATS, help="model format (default onnx)")
    p.add_argument("--regularise", action="store_true",
                   help="put the model's regularisation steps after the step (the dolphin's; paper sec. 5.3)")
    p.add_argument("--verify", action="store_true",
                   help="then compare ONNX Runtime with JAX on 1000 random in-range inputs and time one step")
    p.add_argument("--data", default=None,
                   help="dataset of the checkpoint's model whose states --verify draws from (default: within two "
                        "standard deviations of the emulator's input statistics; a hierarchical emulator needs one)")
    p.add_argument("--out", required=True, help="model file to write (.onnx)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.set_defaults(func=run)


def _with_regularisation(emulator, meta: dict, checkpoint: str):
    from ..emulator import check_checkpoint_matches
    from ..physics import load_model

    model = load_model(meta["model"])
    check_checkpoint_matches(meta, model.name, model.content_hash, path=checkpoint)
    regulariser = model.regulariser()
    if regulariser is None:
        raise NeuroAnimatorError(f"model {model.name!r} has no regularisation steps; export without --regularise")
    return emulator.with_regulariser(regulariser)


def _verification_states(args: argparse.Namespace, emulator, meta: dict):
    """The states --verify draws from: the dataset's, or None (the emulator's statistics)."""
    from ..data import Dataset
    from ..emulator import Emulator

    if args.data is None:
        if not isinstance(emulator, Emulator):
            raise NeuroAnimatorError(f"--verify of a {emulator.kind} emulator needs --data (a dataset of its model)")
        return None
    dataset = Dataset.load(args.data)
    dataset.check_matches(meta["model"], meta["model_hash"], meta["n"], path=args.data)
    return dataset.arrays["states"]


def run(args: argparse.Namespace) -> None:
    from ..emulator import load_checkpoint

    out = Path(args.out)
    if args.data is not None and not args.verify:
        raise NeuroAnimatorError("--data gives the states that --verify draws from; pass --verify too")
    check_output_file(out, args.overwrite)
    try:
        from ..export import export_onnx, verify_onnx
    except ImportError as e:
        raise NeuroAnimatorError(str(e)) from e
    emulator, meta, _ = load_checkpoint(args.checkpoint)
    if not isinstance(meta["model"], str) or not isinstance(meta["model_hash"], str):
        raise NeuroAnimatorError(f"{args.checkpoint} names no physical model, which the export records")
    if args.regularise:
        emulator = _with_regularisation(emulator, meta, args.checkpoint)
    states = _verification_states(args, emulator, meta) if args.verify else None
    start = time.perf_counter()
    recorded = export_onnx(emulator, meta, out)
    inputs = ", ".join(f"{name} (batch, {size})" for name, size in recorded["inputs"])
    print(f"wrote {out}: {recorded['model']} N^{recorded['n']} {recorded['emulator']} emulator step"
          f"{' with regularisation' if recorded['regularised'] else ''}, {inputs} -> next_state "
          f"(batch, {recorded['output'][1]}), in {time.perf_counter() - start:.1f} s")
    if args.verify:
        agreement = verify_onnx(emulator, out, states=states)
        print(agreement.summary())
        if not agreement.passed():
            raise NeuroAnimatorError(f"{out} was written, but ONNX Runtime and JAX differ by "
                                     f"{agreement.max_relative_error:.2g} of {agreement.worst}'s spread, and "
                                     "ONNX Runtime is farther from the float64 step than float32 explains")
