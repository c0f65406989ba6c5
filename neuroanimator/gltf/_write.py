"""`write_glb`: an animation, the physical model and its emulation side by side, as one
`.glb`; `read_glb_body_positions` and `read_glb_metadata` read one back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .. import _io
from .._errors import NeuroAnimatorError
from ..physics import AbstractModel, DolphinModel, MujocoModel
from ..render import markers_extent

FORMAT_VERSION = 1
VIEWS = ("physical", "emulated")


def check_available() -> None:
    """Nothing where the `gltf` extra is installed, else a one-line error naming it."""
    _require()


def _require():
    """pygltflib and trimesh, or a one-line error naming the extra that installs them."""
    try:
        import pygltflib
        import trimesh
    except ImportError as e:
        raise NeuroAnimatorError(f"glTF export needs the gltf extra ({e.name} is not installed): "
                                 "pip install 'neuroanimator[gltf]'") from e
    return pygltflib, trimesh


def glb_bytes(model: AbstractModel, physical_frames, emulated_frames, *, fps: float, n: int | None = None,
              extras: dict | None = None, markers=()) -> bytes:
    """The `.glb` of `write_glb`, as bytes."""
    _require()
    from ._document import Z_UP_TO_Y_UP, Document
    from ._markers import add_markers

    if not fps > 0:
        raise NeuroAnimatorError(f"fps must be positive, got {fps}")
    views = [("physical", np.asarray(physical_frames, np.float64))]
    if emulated_frames is not None:
        views.append(("emulated", np.asarray(emulated_frames, np.float64)))
    size = model.layout.state.size
    for view, frames in views:
        if frames.ndim != 2 or frames.shape[1] != size or len(frames) < 1:
            raise NeuroAnimatorError(f"{view} frames must have shape (frames >= 1, {size}), got {frames.shape}")
        if not np.isfinite(frames).all():
            raise NeuroAnimatorError(f"{view} frames hold non-finite values")
    if len(views) == 2 and len(views[0][1]) != len(views[1][1]):
        raise NeuroAnimatorError(f"physical and emulated frames differ in number: "
                                 f"{len(views[0][1])} and {len(views[1][1])}")
    count = len(views[0][1])
    document = Document({})
    document.node("neuroanimator", rotation=Z_UP_TO_Y_UP)  # node 0, the parent of every view
    document.keyframe_times(np.arange(count) / fps)
    if isinstance(model, MujocoModel):
        from ._mujoco import add_mujoco

        reach = float(np.abs(markers_extent(markers)[:, :2]).max(initial=0.0))
        scene = add_mujoco(document, model, views, [(m.state, m.rgba) for m in markers if m.kind == "pose"],
                           goal_reach=reach)
    elif isinstance(model, DolphinModel):
        from ._dolphin import add_dolphin

        scene = add_dolphin(document, model, views)
    else:
        raise NeuroAnimatorError(f"glTF export knows MuJoCo models and the dolphin, not {model.name} "
                                 f"({type(model).__name__})")
    add_markers(document, markers, scene["view_nodes"])
    _bound_markers(scene, markers)
    document.gltf.asset.extras = {"neuroanimator": {
        "format_version": FORMAT_VERSION, "model": model.name, "model_hash": model.content_hash, "fps": float(fps),
        "n": n, "frames": count, "views": [view for view, _ in views], "up": "z", **scene,
        "markers": [m.to_json() for m in markers], **(extras or {}),
    }}
    return document.glb(f"{model.name}: {' beside '.join(view for view, _ in views)}")


def write_glb(model: AbstractModel, physical_frames, emulated_frames, path: str | Path, *, fps: float,
              n: int | None = None, extras: dict | None = None, markers=()) -> Path:
    """Write a binary glTF 2.0 animation of state frames `(frames, state_size)` at `fps`:
    the physical model, and (unless `emulated_frames` is None) the emulation beside it,
    tinted. A MuJoCo model is one node per body keyed with its world pose, its geoms as
    meshes; the dolphin is a skinned surface whose joints are its mass points. Model name,
    hash, `fps`, `n` and `extras` go in `asset.extras["neuroanimator"]`. `markers`
    (`render.Marker`) show a goal in every view: spots and arrows as static meshes, poses as
    translucent copies of a MuJoCo model (a dolphin draws none). Written atomically; needs
    the `gltf` extra (pygltflib, trimesh)."""
    path = Path(path)
    _io.atomic_write_bytes(path, glb_bytes(model, physical_frames, emulated_frames, fps=fps, n=n, extras=extras,
                                           markers=markers))
    return path


def _load(path: str | Path):
    pygltflib, _ = _require()
    p = Path(path)
    if not p.is_file():
        raise NeuroAnimatorError(f"glTF file not found: {path}")
    try:
        return pygltflib.GLTF2.load_from_bytes(p.read_bytes())
    except Exception as e:  # pygltflib raises whatever its parser meets
        raise NeuroAnimatorError(f"cannot read glTF from {path}: {e}") from e


def _bound_markers(scene: dict, markers) -> None:
    """Widen `scene["bounds"]` to hold the spots and arrows in every view (viewers frame it)."""
    points = markers_extent(markers)
    if len(points):
        placed = np.concatenate([points + np.asarray(o) for o in scene["offsets"]])
        scene["bounds"] = {"min": np.minimum(scene["bounds"]["min"], placed.min(0)).tolist(),
                           "max": np.maximum(scene["bounds"]["max"], placed.max(0)).tolist()}


def read_glb_metadata(path: str | Path) -> dict[str, Any]:
    """The `asset.extras["neuroanimator"]` of a `.glb` that `write_glb` wrote."""
    extras = _load(path).asset.extras or {}
    if "neuroanimator" not in extras:
        raise NeuroAnimatorError(f"{path} was not written by neuroanimator (no asset.extras.neuroanimator)")
    return dict(extras["neuroanimator"])


def read_glb_body_positions(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """`{view: {body: positions (frames, 3)}}` from a `.glb` that `write_glb` wrote: each
    body's (MuJoCo) or mass point's (dolphin) keyed translation, in the model's own world
    frame (z up, without the view's sideways offset)."""
    gltf = _load(path)
    blob = gltf.binary_blob()
    positions: dict[str, dict[str, np.ndarray]] = {}
    for animation in gltf.animations:
        for channel in animation.channels:
            if channel.target.path != "translation":
                continue
            name = gltf.nodes[channel.target.node].name or ""
            view, _, body = name.partition("/")
            accessor = gltf.accessors[animation.samplers[channel.sampler].output]
            view_of = gltf.bufferViews[accessor.bufferView]
            start = (view_of.byteOffset or 0) + (accessor.byteOffset or 0)
            values = np.frombuffer(blob, np.float32, 3 * accessor.count, start).reshape(accessor.count, 3)
            positions.setdefault(view, {})[body] = values.astype(np.float64)
    return positions
