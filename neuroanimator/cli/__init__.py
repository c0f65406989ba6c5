"""The `neuroanimator` command line: models | generate | train | emulate | demo | control | bench | export | view | sweep.

Each command is a module here with `add_parser(sub)`, which adds its subparser and sets its
`run(args)` as the parsed arguments' `func`. The user's plugins (`_plugins`) are imported
first, so that the models and tasks they register are known to every command."""

from __future__ import annotations

import ctypes
import os
import sys

from .._errors import NeuroAnimatorError
from .._plugins import load_plugins
from . import bench, control, demo, emulate, export, generate, models, sweep, train, view
from ._arguments import Parser

COMMANDS = (models, generate, train, emulate, demo, control, bench, export, view, sweep)


def build_parser() -> Parser:
    parser = Parser(
        prog="neuroanimator",
        description="Learn fast neural-network emulators of physics-based models (NeuroAnimator, SIGGRAPH 1998).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def _fail(message: str, code: int = 2) -> int:
    print(f"neuroanimator: error: {message}", file=sys.stderr)
    return code


def main(argv=None) -> int:
    """Run the command line; every failure ends in one line on stderr and a non-zero exit.

    Input problems are `NeuroAnimatorError`s. What the system refuses (a full disk, a
    permission, memory) is reported in one line too. Anything else is a bug of ours: it is
    reported in one line that says so, and `NEUROANIMATOR_DEBUG=1` shows its traceback."""
    try:
        return _run(argv)
    except KeyboardInterrupt:
        print("neuroanimator: interrupted", file=sys.stderr)
        return 130


def _run(argv) -> int:
    try:
        load_plugins()
    except NeuroAnimatorError as e:
        return _fail(str(e))
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help (0), or a bad argument already reported on one line (2)
        return e.code if isinstance(e.code, int) else 2
    args.argv = list(sys.argv[1:] if argv is None else argv)  # what results record as their command
    try:
        args.func(args)
    except NeuroAnimatorError as e:
        return _fail(str(e))
    except MemoryError:
        return _fail("out of memory: ask for less (fewer examples, a smaller batch or network, a shorter run)")
    except OSError as error:
        where = f" ({error.filename})" if error.filename else ""
        return _fail(f"{error.strerror or error}{where}")
    except Exception as e:
        if isinstance(e, ctypes.ArgumentError) and "KeyboardInterrupt" in str(e):
            # Ctrl-C while a ctypes call (OpenGL, MuJoCo's rendering) converted its arguments
            raise KeyboardInterrupt from e
        if os.environ.get("NEUROANIMATOR_DEBUG"):
            raise
        first = (str(e).strip().splitlines() or [""])[0]
        return _fail(f"internal error, please report it: {type(e).__name__}: {first} "
                     "(NEUROANIMATOR_DEBUG=1 shows the traceback)", 70)
    return 0
