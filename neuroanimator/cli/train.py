"""`neuroanimator train`: an emulator trained on a dataset (paper sec. 3.5)."""

from __future__ import annotations

import time
from pathlib import Path

from .._checks import COUNT, Range, field_argument
from .._errors import NeuroAnimatorError
from ._arguments import check_output_file, train_arguments, train_config


def add_parser(sub):
    from ..train import ROLLOUT_SCALES, RolloutConfig

    def kind(name):  # the option's type: the range that RolloutConfig declares for the field
        return field_argument(RolloutConfig, name)

    p = sub.add_parser("train", help="train an emulator on a dataset (paper sec. 3.5)",
                       description="Train the network inside the emulator on one-step transitions; checkpoints "
                                   "are written atomically, and --resume continues a killed run.")
    p.add_argument("--data", required=True, help="dataset file from `neuroanimator generate`")
    p.add_argument("--out", required=True, help="checkpoint file to write (.npz)")
    p.add_argument("--model", default=None, help="check that the dataset was made from this model (name or MJCF path)")
    p.add_argument("--n", type=COUNT.argument(), default=None, help="check that the dataset has this super timestep")
    p.add_argument("--resume", action="store_true", help="continue the training run recorded in --out")
    train_arguments(p)
    g = p.add_argument_group("multi-step training (beyond the paper)",
                             "After one-step training (or from --init), train the network through K of its own "
                             "composed steps on the dataset's windows (`generate --windows K`), so that it learns "
                             "the error of a free-running emulation, not of one step from the true state. Both "
                             "stages are checkpointed to --out; --resume continues either.")
    g.add_argument("--rollout", type=Range(0, integer=True).argument(), default=0, metavar="K",
                   help="super steps per training window (default 0: one-step training only, the paper's)")
    g.add_argument("--init", default=None, metavar="CHECKPOINT",
                   help="fine-tune this checkpoint through rollouts instead of training one-step first")
    g.add_argument("--rollout-epochs", type=kind("max_epochs"), default=20, help="epoch budget of the rollout stage (default 20)")
    g.add_argument("--rollout-seconds", type=kind("max_seconds"), default=None, help="time budget of the rollout stage")
    g.add_argument("--rollout-lr", type=kind("learning_rate"), default=3e-3,
                   help="Adam's learning rate in the rollout stage, annealed over its budget (default 3e-3)")
    g.add_argument("--rollout-batch-size", type=kind("batch_size"), default=32, help="windows per mini-batch (default 32)")
    g.add_argument("--rollout-noise", type=kind("input_noise"), default=0.0,
                   help="noise injection on the windows' start states, in standard deviations of each variable's "
                        "one-step change (default 0: off)")
    g.add_argument("--rollout-scale", choices=ROLLOUT_SCALES, default="variable",
                   help="the unit of each state entry's error: 'variable' (default), the spread of its own "
                        "one-step change; 'group', that spread pooled over its state group (position, orientation, "
                        "velocities, joints), so that errors count in metres and radians and entries that barely "
                        "move weigh little")
    g.add_argument("--regularise", action="store_true",
                   help="train through the model's regularisation steps (deformable models; needs --model or a "
                        "registered model)")
    p.set_defaults(func=run)


def run(args):
    from ..data import Dataset
    from ..physics import load_model
    from ..train import train

    # Before any work: --out must be writable (its existence is refused by training itself
    # unless --resume continues the run recorded there).
    check_output_file(Path(args.out), overwrite=True)
    ds = Dataset.load(args.data)
    if args.model is not None:
        model = load_model(args.model)
        ds.check_matches(model.name, model.content_hash, args.n, path=args.data)
    elif args.n is not None and ds.n != args.n:
        raise NeuroAnimatorError(f"{args.data} has super timestep N^{ds.n}, expected N^{args.n}")
    t = time.perf_counter()
    if not args.rollout:
        if args.init or args.regularise:
            raise NeuroAnimatorError("--init and --regularise are options of multi-step training: add --rollout K")
        _, meta = train(ds, args.out, train_config(args), resume=args.resume)
        p = meta["progress"]
        by = " (kept by the group-scaled loss)" if args.selection == "group" else ""
        print(f"wrote {args.out}: {meta['model']} N^{meta['n']}, {p['epoch']} epochs, kept epoch {p['best_epoch']}"
              f"{by}, validation loss {meta['validation_loss']:.3e} (normalised MSE), "
              f"{time.perf_counter() - t:.1f} s this run")
        return
    _, meta = _multistep(args, ds)
    r = meta["rollout"]
    print(f"wrote {args.out}: {meta['model']} N^{ds.n}, {r['epochs']} epochs through {r['rollout_steps']}-step "
          f"rollouts on {r['windows']} windows, validation loss {r['initial_validation_loss']:.3e} -> "
          f"{r['validation_loss']:.3e} (mean over the window, normalised) at epoch {r['best_epoch']}, "
          f"{time.perf_counter() - t:.1f} s this run")


def _multistep(args, ds):
    from ..emulator import load_checkpoint
    from ..physics import load_model
    from ..train import RolloutConfig, train_multistep

    rollout = RolloutConfig(steps=args.rollout, max_epochs=args.rollout_epochs, max_seconds=args.rollout_seconds,
                            batch_size=args.rollout_batch_size, learning_rate=args.rollout_lr,
                            input_noise=args.rollout_noise, scale=args.rollout_scale, regularise=args.regularise,
                            seed=args.train_seed)
    init = None
    if args.init:
        emulator, meta, _ = load_checkpoint(args.init)
        init = (emulator, meta)
    regulariser = None
    if args.regularise:
        regulariser = load_model(args.model or ds.metadata["model"]).regulariser()
    return train_multistep(ds, args.out, train_config(args), rollout, init=init, regulariser=regulariser,
                           resume=args.resume)
