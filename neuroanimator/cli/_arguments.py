"""Argument helpers shared by the commands."""

from __future__ import annotations

import argparse
import contextlib
from pathlib import Path

from .._checks import field_argument
from .._errors import NeuroAnimatorError


class Parser(argparse.ArgumentParser):
    """argparse's parser with its errors on one line, `neuroanimator: error: ...`, as every
    other error of the command line (argparse prints the usage first, over several lines)."""

    def error(self, message):
        self.exit(2, f"neuroanimator: error: {message} (see `{self.prog} --help`)\n")


def model_argument(parser, default="pendulum-active", required=False):
    """`--model`: a registered name or an MJCF file."""
    parser.add_argument(
        "--model", default=None if required else default, required=required,
        help="a registered model name (see `neuroanimator models`) or a path to an MJCF .xml file"
        + ("" if required else f" (default: {default})"),
    )


def train_arguments(p, **defaults):
    """The network and training options, with `TrainConfig`'s defaults (or `defaults`)."""
    from ..train import METHODS, SELECTIONS, TrainConfig

    d = TrainConfig(**defaults)

    def kind(name):  # the option's type: the range that TrainConfig declares for the field
        return field_argument(TrainConfig, name)

    g = p.add_argument_group("network and training")
    g.add_argument("--hidden", type=kind("hidden"), default=d.hidden, help=f"hidden units (paper: 20 for the pendulum; default {d.hidden})")
    g.add_argument("--depth", type=kind("depth"), default=d.depth, help=f"hidden layers (paper: 1; default {d.depth})")
    g.add_argument("--activation", default=d.activation, choices=["sigmoid", "tanh", "relu", "silu"],
                   help="hidden-unit activation (paper: logistic sigmoid)")
    g.add_argument("--method", default=d.method, choices=METHODS,
                   help="adam (default, cosine-decayed), sgd-momentum (paper: mini-batch ~30 with momentum), "
                        "lbfgs (full batch, second order; the paper used conjugate gradient)")
    g.add_argument("--lr", type=kind("learning_rate"), default=None, help="learning rate (default: 3e-3 adam, 0.02 sgd-momentum, 1.0 lbfgs)")
    g.add_argument("--momentum", type=kind("momentum"), default=d.momentum, help=f"momentum for sgd-momentum (default {d.momentum})")
    g.add_argument("--batch-size", type=kind("batch_size"), default=None, help="mini-batch size (default: 64 adam, 30 sgd-momentum)")
    g.add_argument("--max-epochs", type=kind("max_epochs"), default=d.max_epochs, help=f"epoch budget (default {d.max_epochs})")
    g.add_argument("--patience", type=kind("patience"), default=d.patience,
                   help=f"stop after this many epochs without validation improvement (default {d.patience})")
    g.add_argument("--max-seconds", type=kind("max_seconds"), default=None,
                   help="stop training after this wall time (adam then anneals its learning rate over this budget)")
    g.add_argument("--normalisation", default=d.normalisation, choices=["per-variable", "pooled", "robust"],
                   help="T_sigma per variable (default), pooled per group (paper Appendix A), or robust: outputs "
                        "centred on their median and scaled by their median absolute deviation, so that rare large "
                        "changes (contacts) do not set the unit of the common small ones (beyond the paper)")
    g.add_argument("--loss", default=d.loss, choices=["mse", "huber"],
                   help="training loss on the normalised state change: mse (paper) or huber (squared within one "
                        "normalised unit, linear beyond: unfittable outliers pull less; beyond the paper)")
    g.add_argument("--selection", default=d.selection, choices=SELECTIONS,
                   help="the validation loss that keeps the best epoch and stops early: variable (default, the "
                        "training loss) or group: each output's error in its state group's unit (m, rad, m/s, "
                        "rad/s), so that an unpredictable small variable does not pick the epoch (beyond the paper)")
    g.add_argument("--input-noise", type=kind("input_noise"), default=d.input_noise,
                   help="train on input states perturbed by this many standard deviations of each variable's "
                        "one-step change, targets to the true next state (beyond the paper; default 0: off)")
    g.add_argument("--ceiling", type=kind("ceiling"), default=None,
                   help="a free body's height as the network sees it held at most this many metres: above the "
                        "ground's reach within a super step its height changes nothing, and a body that climbs "
                        "beyond the heights of its data stays within them (beyond the paper; default: none)")
    g.add_argument("--train-seed", type=kind("seed"), default=d.seed, help="seed for weights and mini-batch order")


def train_config(args):
    """The `TrainConfig` of `train_arguments`' options."""
    from ..train import TrainConfig

    return TrainConfig(
        method=args.method, hidden=args.hidden, depth=args.depth, activation=args.activation,
        learning_rate=args.lr, momentum=args.momentum, batch_size=args.batch_size, max_epochs=args.max_epochs,
        patience=args.patience, max_seconds=args.max_seconds, normalisation=args.normalisation,
        input_noise=args.input_noise, loss=args.loss, selection=args.selection, ceiling=args.ceiling,
        seed=args.train_seed,
    )


def refuse_existing(path: Path, flag="--overwrite"):
    """A one-line error if `path` exists."""
    if path.exists():
        raise NeuroAnimatorError(f"{path} exists; remove it or pass {flag}")


def check_output_file(path: Path, overwrite: bool = False) -> None:
    """Before any work: a one-line error if the output file `path` cannot be written (a file
    where one of its folders should be, a folder at its place) or exists without
    `overwrite`."""
    if path.is_dir():
        raise NeuroAnimatorError(f"cannot write {path}: it is a folder")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise NeuroAnimatorError(f"cannot write {path}: {parent} is a file, not a folder")
            break
    if not overwrite:
        refuse_existing(path)


def check_gltf(requested: bool) -> None:
    """Before any work: `--gltf` needs the gltf extra (a one-line error naming it)."""
    if requested:
        from ..gltf import check_available

        check_available()


def replan_defaults(tasks) -> tuple[str, str]:
    """For --help: the registered tasks' re-plan budgets ("5; lander-land 10") and re-planning
    rules ("always; pendulum-reach on-miss"), each the common value first, then the others."""
    from ..control import SynthesisSettings

    default = SynthesisSettings()

    def describe(name):
        common = getattr(default, name)
        others = [f"{t.name} {getattr(t.synthesis, name)}" for t in tasks.values() if getattr(t.synthesis, name) != common]
        return "; ".join([str(common), *others])

    return describe("replan_iterations"), describe("replan")


def csv(kind, cast=str):
    """An argparse type: comma-separated `kind`, each converted by `cast`."""

    def parse(text):
        try:
            items = tuple(cast(x.strip()) for x in text.split(",") if x.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind}, got {text!r}") from None
        except argparse.ArgumentTypeError as e:
            raise argparse.ArgumentTypeError(f"each of the comma-separated {kind} {e}") from None
        if not items:
            raise argparse.ArgumentTypeError(f"expected at least one {kind}")
        return items

    return parse


def ray_arguments(p, what: str, address_note: str = "") -> None:
    """`--workers` and `--address`: `what` runs as Ray tasks (the distributed extra)."""
    from .._checks import COUNT

    d = p.add_argument_group("parallel work on Ray (the distributed extra)")
    d.add_argument("--workers", type=COUNT.argument(), default=None,
                   help=f"run {what} as Ray tasks, this many at a time, on a local Ray cluster started for the run "
                        "and stopped after it (or, with --address, on that cluster)")
    d.add_argument("--address", default=None,
                   help="join a running Ray cluster instead: 'auto' (the one on this machine), HOST:PORT or "
                        f"ray://HOST:PORT{address_note}")


def ray_map(args, stack: contextlib.ExitStack):
    """`(map, workers)` for `ray_arguments`' options: a `RayRunner`'s ordered map (closed with
    `stack`) and its worker count, or `(None, None)` where neither option is given."""
    if args.workers is None and args.address is None:
        return None, None
    from ..distributed import RayRunner  # without Ray, a one-line error saying how to install it

    runner = stack.enter_context(RayRunner(args.workers, args.address))
    return runner.map, runner.workers
