"""`neuroanimator sweep`: training settings swept over a grid on one dataset."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from .._checks import COUNT, SECONDS, SEED
from .._errors import NeuroAnimatorError
from ._arguments import ray_arguments, ray_map, refuse_existing, train_arguments, train_config


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="train a grid of settings on one dataset and compare them",
                       description="Train one emulator per point of a grid of training settings on one dataset and "
                                   "judge each: its validation loss, its Fig. 12 error (mean |emulated - physical| "
                                   "over fresh release trials) and its training time. Writes OUT/sweep.json (after "
                                   "every point), OUT/sweep.md and OUT/point-K.npz. The points run one after "
                                   "another, or as Ray tasks with --workers or --address.")
    p.add_argument("--data", required=True, help="dataset from `neuroanimator generate`")
    p.add_argument("--grid", action="append", required=True, metavar="NAME=V1,V2,...",
                   help="a training setting and its values, e.g. hidden=32,64,96 or learning-rate=1e-3,3e-3; "
                        "`examples` takes that many of the training split. Repeat for more names: every "
                        "combination is a point")
    p.add_argument("--trials", type=COUNT.argument(), default=10, help="release trials for the Fig. 12 error (default 10)")
    p.add_argument("--seconds", type=SECONDS.argument(), default=20.0, help="seconds per trial (default 20)")
    p.add_argument("--seed", type=SEED.argument(), default=0,
                   help="seed of the release trials (default 0; --train-seed seeds the training)")
    train_arguments(p)
    ray_arguments(p, "the points", "; its workers must see --data and --out at the same paths")
    p.add_argument("--out", required=True, help="folder for sweep.json, sweep.md and the emulators")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier sweep in --out")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from ..bench import parse_grid, run_sweep, sweep_table

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise NeuroAnimatorError(f"cannot write into {out}: it is a file, not a folder")
    if not args.overwrite:
        refuse_existing(out / "sweep.json")
    grid = parse_grid(args.grid)
    config = train_config(args)
    base = dict(vars(config))
    for name in grid:  # the grid's values replace the options' own
        base.pop(name, None)
    with contextlib.ExitStack() as stack:
        points_map, workers = ray_map(args, stack)
        result = run_sweep(args.data, grid, out, base=base, trials=args.trials, seconds=args.seconds, seed=args.seed,
                           map=points_map, command="neuroanimator " + " ".join(args.argv), workers=workers or 1)
    print(sweep_table(result))
    print(f"wrote {out / 'sweep.json'} and {out / 'sweep.md'}: {len(result['rows'])} points in "
          f"{result['elapsed_seconds']:.1f} s" + (f" on {workers} Ray worker(s)" if workers else ""))
