"""`neuroanimator generate`: training transitions sampled from a physical model (paper sec. 3.4)."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

from ._arguments import check_output_file, model_argument, ray_arguments, ray_map


def add_parser(sub):
    from ..data import GENERATE_RANGES as R
    from ..data import SHARD_RUNS

    p = sub.add_parser("generate", help="sample training transitions from a physical model (paper sec. 3.4)",
                       description="Simulate long runs under smooth random controls and record examples "
                                   "([s, f, u] at t, s at t + DT) at lags uniform in [DT, 5 DT].")
    model_argument(p)
    p.add_argument("--n", type=R["n"].argument(), default=50, help="super timestep in simulator steps, DT = n dt (default 50)")
    p.add_argument("--examples", type=R["examples"].argument(), default=30000, help="number of examples (default 30000)")
    p.add_argument("--run-seconds", type=R["run_seconds"].argument(), default=5.0, help="length of each run before a restart from a fresh state (default 5)")
    p.add_argument("--seed", type=R["seed"].argument(), default=0, help="random seed (default 0)")
    p.add_argument("--inside", nargs=3, metavar=("NAME", "LOW", "HIGH"), default=None,
                   help="restart each run from a fresh start where state variable NAME leaves [LOW, HIGH] (a body "
                        "fallen below a height), so that no example lies outside it (default: the model's own band from "
                        "its MJCF's neuroanimator:runs text, else none)")
    p.add_argument("--control-families", default=None, metavar="FAMILY[,FAMILY...]",
                   help="families of random controls, each run drawing one with equal chance: smooth "
                        "(piecewise-linear through random knots, the paper's), bang-bang (each control at an end "
                        "of its range, switching at random times), periodic (a sinusoid per control) (default: "
                        "the model's own from its MJCF's neuroanimator:runs text, else smooth)")
    g = p.add_argument_group("windows for multi-step training (`neuroanimator train --rollout K`)")
    g.add_argument("--windows", type=R["windows"].argument(), default=0, metavar="K",
                   help="also record every window of K consecutive super steps of physical runs from the same "
                        "starts, inputs held over each super step (default 0: none). With --examples 0 the "
                        "one-step examples are the windows' first steps")
    g.add_argument("--window-runs", type=R["window_runs"].argument(), default=500,
                   help="physical runs cut into windows, a tenth of them for validation (default 500)")
    g.add_argument("--window-seconds", type=R["window_seconds"].argument(), default=10.0,
                   help="length of each window run in seconds (default 10)")
    ray_arguments(p, "the physical runs' shards (the dataset's arrays are the same as without --workers, "
                     "whatever the number)")
    p.add_argument("--shard-runs", type=R["shard_runs"].argument(), default=SHARD_RUNS,
                   help=f"physical runs per shard, each shard from its own child seed (default {SHARD_RUNS}); "
                        "changing it changes the dataset, the number of workers does not")
    p.add_argument("--out", required=True, help="dataset file to write (.npz)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.set_defaults(func=run)


def run(args):
    from ..data import generate
    from ..physics import load_model

    out = Path(args.out)
    check_output_file(out, args.overwrite)
    model = load_model(args.model)
    inside = None
    if args.inside is not None:
        from .._errors import NeuroAnimatorError

        name, low, high = args.inside
        try:
            inside = (name, float(low), float(high))
        except ValueError:
            raise NeuroAnimatorError(f"--inside: LOW and HIGH must be numbers, got {low!r} {high!r}") from None
    families = None if args.control_families is None else tuple(args.control_families.split(","))
    t = time.perf_counter()
    with contextlib.ExitStack() as stack:
        shards_map, workers = ray_map(args, stack)
        ds = generate(model, args.n, args.examples, seed=args.seed, run_seconds=args.run_seconds,
                      windows=args.windows, window_runs=args.window_runs, window_seconds=args.window_seconds,
                      shard_runs=args.shard_runs, inside=inside, control_families=families,
                      map=shards_map)
    seconds = time.perf_counter() - t
    ds.metadata["generation"] = {"workers": workers or 1, "address": args.address, "ray": workers is not None,
                                 "seconds": seconds}
    ds.save(out)
    s = ds.metadata["splits"]
    windows = ds.metadata.get("windows")
    extra = (f"; {windows['count']} windows of {windows['steps']} super steps (train {windows['splits']['train']}, "
             f"validation {windows['splits']['validation']})") if windows else ""
    print(f"wrote {out}: {ds.metadata['examples']} examples of {model.name} N^{args.n} "
          f"(train {s['train']}, validation {s['validation']}, test {s['test']}){extra} "
          f"in {seconds:.1f} s" + (f" on {workers} Ray worker(s)" if workers else ""))
