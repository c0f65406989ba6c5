"""`neuroanimator view`: a run's animation in the browser."""

from __future__ import annotations

import argparse
from pathlib import Path

from .._checks import NON_NEGATIVE, Range
from .._errors import NeuroAnimatorError
from ._arguments import check_output_file

PORT = Range(0, 65535, integer=True)
PIXELS = Range(64, 8192, integer=True)


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="write (and serve) a browser page that plays a run's glTF animation",
                       description="Write a self-contained HTML page that plays the .glb animation a run wrote "
                                   "with --gltf (neuroanimator emulate, demo or control: the physical model beside "
                                   "its emulation, the goal markers in each view), with orbit, pause, scrub and "
                                   "speed controls and the run's plot and summary beside it. The page holds "
                                   "everything (three.js, the animation, the plot): it opens from disk, offline.")
    p.add_argument("folder", metavar="OUT_DIR",
                   help="a run's output folder (its control.glb, else emulation.glb, else its only .glb), or a .glb")
    p.add_argument("--out", default=None, help="page to write (default OUT_DIR/view.html)")
    p.add_argument("--overwrite", action="store_true", help="replace the page if it exists")
    p.add_argument("--serve", action="store_true",
                   help="then serve the page on localhost until Ctrl-C (open the printed address in a browser)")
    p.add_argument("--port", type=PORT.argument(), default=8000, help="port for --serve (default 8000; 0: any free)")
    p.add_argument("--screenshot", default=None, metavar="PNG",
                   help="then load the page in headless Chromium and save what it shows (needs the viewer extra "
                        "and a Chromium: $NEUROANIMATOR_CHROMIUM or one on PATH); replaced if it exists")
    p.add_argument("--at", type=NON_NEGATIVE.argument(), default=None, metavar="SECONDS",
                   help="with --screenshot: the animation time shown (default: wherever playing has reached)")
    p.add_argument("--size", type=PIXELS.argument(), nargs=2, default=(1280, 720), metavar=("WIDTH", "HEIGHT"),
                   help="with --screenshot: the browser window in pixels (default 1280 720)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from ..view import PAGE, find_animation, screenshot, serve, write_page

    if args.at is not None and args.screenshot is None:
        raise NeuroAnimatorError("--at sets the time a screenshot shows; pass --screenshot too")
    glb = find_animation(args.folder)
    out = Path(args.out) if args.out is not None else glb.parent / PAGE
    check_output_file(out, args.overwrite)
    if args.screenshot is not None:
        check_output_file(Path(args.screenshot), overwrite=True)
    page = write_page(glb, out=out)
    print(f"wrote {page} ({page.stat().st_size / 1e6:.1f} MB): {glb.name} in the browser, offline")
    if args.screenshot is not None:
        shot = screenshot(page, args.screenshot, width=args.size[0], height=args.size[1], at=args.at)
        print(f"wrote {shot.path}: the page after {shot.frames} frames"
              + (f"; the page logged {len(shot.errors)} error(s): {shot.errors[0]}" if shot.errors else ""))
        if shot.errors:
            raise NeuroAnimatorError(f"the page logged errors in the browser: {shot.errors[0]}")
    if args.serve:
        serve(page, port=args.port, ready=lambda url: print(f"serving {url} (Ctrl-C stops)", flush=True))
