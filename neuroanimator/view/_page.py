"""`write_page`: the viewer's HTML page for a run's folder, everything inline."""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from .. import _io
from .._errors import NeuroAnimatorError

STATIC = Path(__file__).parent / "static"
BUNDLE = STATIC / "viewer.js"
PAGE = "view.html"
# The animation and the plot each run writes, in the order a folder's files are chosen.
ANIMATIONS = ("control.glb", "emulation.glb")
PLOTS = ("error.png", "convergence.png")
_ROWS = 12  # summary values shown beside the animation


def bundle() -> str:
    """The bundled viewer script, or a one-line error saying how to build it."""
    if not BUNDLE.is_file():
        raise NeuroAnimatorError("the viewer's script is not built: run `make viewer` (needs Node.js and npm) "
                                 "in the source tree, then reinstall")
    return BUNDLE.read_text(encoding="utf-8")


def find_animation(folder: str | Path) -> Path:
    """The `.glb` in a run's folder (control.glb, else emulation.glb, else the only .glb), or
    a one-line error."""
    folder = Path(folder)
    if folder.is_file() and folder.suffix == ".glb":
        return folder
    if not folder.is_dir():
        raise NeuroAnimatorError(f"{folder}: no such folder")
    for name in ANIMATIONS:
        if (folder / name).is_file():
            return folder / name
    found = sorted(folder.glob("*.glb"))
    if len(found) == 1:
        return found[0]
    if not found:
        raise NeuroAnimatorError(f"{folder} holds no .glb animation: write one with --gltf "
                                 "(neuroanimator emulate, demo or control)")
    raise NeuroAnimatorError(f"{folder} holds {len(found)} .glb files and none of {', '.join(ANIMATIONS)}: "
                             "name one")


def _summary_rows(summary: dict) -> list[tuple[str, str]]:
    """The summary values worth a line beside the animation."""
    rows = []
    for key in ("task", "model", "n", "seconds", "goal", "mean_abs_error", "final_abs_error", "speedup"):
        if key in summary:
            rows.append((key.replace("_", " "), _short(summary[key])))
    for replay in ("open_loop", "closed_loop", "corrected"):
        part = summary.get(replay)
        if isinstance(part, dict):
            met = "met" if part.get("met") else "missed"
            rows.append((replay.replace("_", " "), f"{met}: {_short(part.get('errors', {}))}"))
    return rows[:_ROWS]


def _short(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k} {_short(v)}" for k, v in value.items())
    if isinstance(value, list):
        return ", ".join(_short(v) for v in value)
    return str(value)


def _inline_json(value) -> str:
    """JSON that cannot end the <script> element holding it."""
    return json.dumps(value).replace("</", "<\\/")


def page_html(glb: Path, *, plot: Path | None = None, summary: dict | None = None) -> str:
    """The page for `glb` (with `plot` and `summary` beside it), as text."""
    from ..gltf import read_glb_metadata

    meta = read_glb_metadata(glb)
    title = str(summary.get("task") if summary and summary.get("task") else meta.get("model", glb.stem))
    title = f"{title}: physical model and emulator"
    side = []
    if summary:
        side.append("<table>" + "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>"
                                        for k, v in _summary_rows(summary)) + "</table>")
    if plot is not None:
        data = base64.b64encode(plot.read_bytes()).decode()
        side.append(f'<img id="plot" alt="{html.escape(plot.stem)} plot" src="data:image/png;base64,{data}">')
    goal_key = ('\n    <span class="key" style="background:#e626bf"></span>goal' if meta.get("markers") else "")
    inline = {"meta": meta, "glb": base64.b64encode(glb.read_bytes()).decode()}
    text = (STATIC / "page.html").read_text(encoding="utf-8")
    for key, value in (("{{TITLE}}", html.escape(title)), ("{{GOAL_KEY}}", goal_key), ("{{SIDE}}", "\n  ".join(side)),
                       ("{{DATA}}", _inline_json(inline)), ("{{SCRIPT}}", bundle().replace("</script", "<\\/script"))):
        text = text.replace(key, value)
    return text


def write_page(folder: str | Path, *, out: str | Path | None = None) -> Path:
    """Write the viewer page of a run's folder (or of one `.glb`): its animation, with its
    plot (error.png or convergence.png) and summary.json beside it when the folder has them.
    The page goes to `out` (default `view.html` beside the animation), written atomically;
    it needs no server and no network."""
    glb = find_animation(folder)
    where = glb.parent
    plot = next((where / p for p in PLOTS if (where / p).is_file()), None)
    summary = None
    if (where / "summary.json").is_file():
        try:
            summary = json.loads((where / "summary.json").read_text())
        except (OSError, ValueError):
            summary = None  # a summary is a nicety; the animation is the page
    target = Path(out) if out is not None else where / PAGE
    _io.atomic_write_bytes(target, page_html(glb, plot=plot, summary=summary).encode("utf-8"))
    return target
