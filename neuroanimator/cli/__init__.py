"""The `neuroanimator` command line: models | generate | train | emulate | demo | control | bench.

Each command is a module here with `add_parser(sub)`, which adds its subparser and sets its
`run(args)` as the parsed arguments' `func`. The user's plugins (`_plugins`) are imported
first, so that the models and tasks they register are known to every command."""

from __future__ import annotations

import argparse
import sys

from .._errors import NeuroAnimatorError
from . import bench, control, demo, emulate, generate, models, train
from ._plugins import load_plugins

COMMANDS = (models, generate, train, emulate, demo, control, bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="neuroanimator",
        description="Learn fast neural-network emulators of physics-based models (NeuroAnimator, SIGGRAPH 1998).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv=None) -> int:
    try:
        load_plugins()
    except NeuroAnimatorError as e:
        print(f"neuroanimator: error: {e}", file=sys.stderr)
        return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except NeuroAnimatorError as e:
        print(f"neuroanimator: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("neuroanimator: interrupted", file=sys.stderr)
        return 130
    return 0
