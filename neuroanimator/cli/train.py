"""`neuroanimator train`: an emulator trained on a dataset (paper sec. 3.5)."""

from __future__ import annotations

import time

from .._errors import NeuroAnimatorError
from ._arguments import train_arguments, train_config


def add_parser(sub):
    p = sub.add_parser("train", help="train an emulator on a dataset (paper sec. 3.5)",
                       description="Train the network inside the emulator on one-step transitions; checkpoints "
                                   "are written atomically, and --resume continues a killed run.")
    p.add_argument("--data", required=True, help="dataset file from `neuroanimator generate`")
    p.add_argument("--out", required=True, help="checkpoint file to write (.npz)")
    p.add_argument("--model", default=None, help="check that the dataset was made from this model (name or MJCF path)")
    p.add_argument("--n", type=int, default=None, help="check that the dataset has this super timestep")
    p.add_argument("--resume", action="store_true", help="continue the training run recorded in --out")
    train_arguments(p)
    p.set_defaults(func=run)


def run(args):
    from ..data import Dataset
    from ..physics import load_model
    from ..train import train

    ds = Dataset.load(args.data)
    if args.model is not None:
        model = load_model(args.model)
        ds.check_matches(model.name, model.content_hash, args.n, path=args.data)
    elif args.n is not None and ds.n != args.n:
        raise NeuroAnimatorError(f"{args.data} has super timestep N^{ds.n}, expected N^{args.n}")
    t = time.perf_counter()
    _, meta = train(ds, args.out, train_config(args), resume=args.resume)
    p = meta["progress"]
    print(f"wrote {args.out}: {meta['model']} N^{meta['n']}, {p['epoch']} epochs, best validation loss "
          f"{meta['validation_loss']:.3e} (normalised MSE) at epoch {p['best_epoch']}, "
          f"{time.perf_counter() - t:.1f} s this run")
