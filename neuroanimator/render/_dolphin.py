"""Video of the dolphin as a shaded surface (matplotlib), the physical model left and the
emulator (or a second animation) right, written with imageio-ffmpeg like the MuJoCo videos."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
from tqdm.auto import tqdm

from ._markers import Marker
from ._mpl import pyplot
from ._video import write_mp4

if TYPE_CHECKING:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

_LIGHT = np.array([0.3, -0.4, 0.87]) / np.linalg.norm([0.3, -0.4, 0.87])
_COLOURS = {"physical": np.array([0.45, 0.5, 0.58]), "emulated": np.array([0.25, 0.55, 1.0])}


def _shade(vertices: np.ndarray, faces: np.ndarray, colour: np.ndarray, two_sided: bool = False) -> np.ndarray:
    p0, p1, p2 = (vertices[faces[:, k]] for k in range(3))
    n = np.cross(p1 - p0, p2 - p0)
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    light = n @ _LIGHT
    light = np.abs(light) if two_sided else np.clip(light, 0, 1)
    rgb = colour[None] * (0.35 + 0.65 * light[:, None])
    return np.concatenate([np.clip(rgb, 0, 1), np.ones((len(faces), 1))], axis=1)


def _draw_arrow(ax, marker, centre: np.ndarray) -> None:
    """The heading of an arrow marker, below the view's centre (the view follows the
    dolphin, so the arrow goes along with it), in the marker's colour: a shaft and a head
    lying in the horizontal plane."""
    direction = marker.direction
    start = centre - [0.0, 0.0, 0.55] - 0.8 * direction
    tip = start + 1.6 * direction
    barbs = [tip + 0.35 * np.array([np.cos(a), np.sin(a), 0.0]) for a in marker.yaw + np.pi + np.radians([-30, 30])]
    points = np.array([start, tip, barbs[0], tip, barbs[1]])
    # a line needs no translucency to leave the body visible: drawn opaque, it reads better
    ax.plot(*points.T, color=marker.rgba[:3], linewidth=3, solid_capstyle="round", solid_joinstyle="round")


@contextlib.contextmanager
def dolphin_frames(structure, physical: np.ndarray, emulated: np.ndarray | None, *,
                   size: tuple[int, int] = (400, 304), follow: bool = True,
                   markers: Sequence[Marker] = ()) -> Iterator[Callable[[int], np.ndarray]]:
    """Yield `frame(i)`, the image of frame `i` of the dolphin video (`render_dolphin`);
    the figure closes on leaving."""
    views = [("physical", physical)] + ([("emulated", emulated)] if emulated is not None else [])
    arrows = [m for m in markers if m.kind == "arrow"]
    width, height = size
    dpi = 100
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    plt = pyplot()
    figure = plt.figure(figsize=(width * len(views) / dpi, height / dpi), dpi=dpi)
    axes = [figure.add_subplot(1, len(views), i + 1, projection="3d") for i in range(len(views))]
    figure.subplots_adjust(0, 0, 1, 1, 0, 0)
    body, fluke = structure.body_faces, structure.fluke_faces
    # drawn only: the tail stock between the last ring and the fluke's root (no water force)
    top, left, right = structure.segments[-1][:3]
    root_left, root_right = structure.segments[-1][3:5]
    fluke = np.concatenate([fluke, [[left, root_left, top], [right, top, root_right], [left, right, root_right],
                                    [left, root_right, root_left]]])

    def frame(i: int) -> np.ndarray:
        for ax, (kind, frames) in zip(axes, views):
            centre = frames[i].mean(0) if follow else frames[0].mean(0)  # each view follows its dolphin
            ax.cla()
            x = frames[i]
            polys = [x[f] for f in body] + [x[f] for f in fluke]
            colours = np.concatenate([_shade(x, body, _COLOURS[kind]), _shade(x, fluke, _COLOURS[kind], True)])
            ax.add_collection3d(Poly3DCollection(polys, facecolors=colours, edgecolors="none"))
            for marker in arrows:
                _draw_arrow(ax, marker, centre)
            ax.set_xlim(centre[0] - 1.1, centre[0] + 1.1)
            ax.set_ylim(centre[1] - 1.1, centre[1] + 1.1)
            ax.set_zlim(centre[2] - 0.8, centre[2] + 0.8)
            ax.set_box_aspect((1, 1, 0.75))
            ax.view_init(elev=25, azim=-60)
            ax.set_axis_off()
            ax.set_title(kind, fontsize=8, y=0.92)
        figure.canvas.draw()
        # The Agg backend (`pyplot`'s) draws on a `FigureCanvasAgg`, which holds the pixels.
        return np.array(cast("FigureCanvasAgg", figure.canvas).buffer_rgba())[..., :3]

    try:
        yield frame
    finally:
        plt.close(figure)


def render_dolphin(structure, physical: np.ndarray, emulated: np.ndarray | None, path: str | Path, *,
                   fps: float = 30.0, size: tuple[int, int] = (400, 304), progress: bool = True,
                   follow: bool = True, markers: Sequence[Marker] = ()) -> Path:
    """Write an mp4 of node positions `(frames, 23, 3)` (and a second animation beside it).
    Each view's camera follows its own dolphin's centre, looking from the side and above;
    `markers`' arrows (the goal heading) are drawn under it (other kinds are not drawn)."""
    with dolphin_frames(structure, physical, emulated, size=size, follow=follow, markers=markers) as frame:
        return write_mp4(path, (frame(i) for i in tqdm(range(len(physical)), desc="rendering", unit="frame",
                                                       disable=not progress)), fps=fps)
