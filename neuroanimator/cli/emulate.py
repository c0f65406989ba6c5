"""`neuroanimator emulate`: a trained emulator next to the physical model, with video, error
plot and summary."""

from __future__ import annotations

from pathlib import Path

from .._checks import COUNT, FPS, SECONDS, SEED
from ._arguments import check_gltf, refuse_existing


def add_parser(sub):
    p = sub.add_parser("emulate", help="emulate next to the physical model; write video, error plot, summary",
                       description="Emulate from a fresh initial state at rest (or --initial-state) with fresh "
                                   "smooth random controls (or --controls), next to MuJoCo driven by the same inputs.")
    p.add_argument("--checkpoint", required=True, help="trained emulator from `neuroanimator train`")
    p.add_argument("--model", default=None, help="physical model (default: the checkpoint's)")
    p.add_argument("--n", type=COUNT.argument(), default=None, help="check that the checkpoint has this super timestep")
    p.add_argument("--seconds", type=SECONDS.argument(), default=20.0, help="duration of the animation (default 20)")
    p.add_argument("--fps", type=FPS.argument(), default=30.0, help="animation frame rate for resampling (default 30)")
    p.add_argument("--seed", type=SEED.argument(), default=1000, help="seed for the fresh initial state and controls (default 1000)")
    p.add_argument("--initial-state", default=None, help="comma-separated initial state (angles, then velocities)")
    p.add_argument("--controls", default=None, help=".npy or .csv file, shape (super steps, control size)")
    p.add_argument("--forces", default=None, help=".npy or .csv file, shape (super steps, force size)")
    p.add_argument("--no-video", action="store_true", help="skip rendering the mp4")
    p.add_argument("--gltf", action="store_true", help="also write the animation as emulation.glb (the gltf extra)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier emulation in --out")
    p.set_defaults(func=run)


def _load_for_emulation(args):
    from ..emulator import check_checkpoint_matches, load_checkpoint
    from ..physics import load_model

    emulator, meta, _ = load_checkpoint(args.checkpoint)
    model = load_model(args.model or meta["model"])
    check_checkpoint_matches(meta, model.name, model.content_hash, args.n, path=args.checkpoint)
    return model, emulator, meta


def run(args):
    from ._emulation import parse_state, print_summary, read_array, run_emulation

    out = Path(args.out)
    check_gltf(args.gltf)
    if not args.overwrite:
        refuse_existing(out / "summary.json")
    model, emulator, _ = _load_for_emulation(args)
    s0 = parse_state(args.initial_state, emulator.layout.state.size) if args.initial_state else None
    u = read_array(args.controls, "controls") if args.controls else None
    f = read_array(args.forces, "forces") if args.forces else None
    summary = run_emulation(
        model, emulator, out, seconds=args.seconds, seed=args.seed, fps=args.fps, video=not args.no_video,
        gltf=args.gltf, initial_state=s0, controls=u, forces=f,
    )
    print_summary(summary, out)
