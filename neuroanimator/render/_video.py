"""Videos with `mujoco.Renderer` and imageio-ffmpeg: the physical model on the left, the
emulator on the right with its moving parts tinted blue, rendered from the same camera."""

from __future__ import annotations

import contextlib
import copy
import time
import warnings
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np
from tqdm.auto import tqdm

from .._io import atomic_path

EMULATOR_RGBA = (0.25, 0.55, 1.0, 1.0)
# A geom named `flame:ACTUATOR` is a firing indicator: drawn with the strength of that
# actuator's control (0 invisible, the control limit fully), e.g. the lander's thrusters.
INDICATOR_PREFIX = "flame:"


def _indicators(mjmodel: mujoco.MjModel) -> list[tuple[int, int, float]]:
    """`(geom, actuator, full-scale control)` for every firing-indicator geom."""
    found = []
    for g in range(mjmodel.ngeom):
        name = mujoco.mj_id2name(mjmodel, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith(INDICATOR_PREFIX):
            a = mujoco.mj_name2id(mjmodel, mujoco.mjtObj.mjOBJ_ACTUATOR, name[len(INDICATOR_PREFIX):])
            if a >= 0:
                full = float(np.max(np.abs(mjmodel.actuator_ctrlrange[a]))) if mjmodel.actuator_ctrllimited[a] else 1.0
                found.append((g, a, full or 1.0))
    return found


def _tinted(mjmodel: mujoco.MjModel) -> mujoco.MjModel:
    """A copy whose geoms on moving bodies are drawn in the emulator's colour."""
    tinted = copy.copy(mjmodel)
    moving = tinted.geom_bodyid > 0
    moving[[g for g, _, _ in _indicators(mjmodel)]] = False
    tinted.geom_matid[moving] = -1
    tinted.geom_rgba[moving] = EMULATOR_RGBA
    return tinted


def write_mp4(path: str | Path, frames, *, fps: float) -> Path:
    """Write the images of the iterable `frames` (each `(height, width, 3)`) to an mp4 at
    `path`, through a temporary file renamed at the end, so a killed run leaves no half video."""
    path = Path(path)
    with atomic_path(path, suffix=".mp4") as tmp, warnings.catch_warnings():
        # ffmpeg starts (fork + exec) on the first frame; that is safe beside JAX's threads.
        warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
        writer = imageio.get_writer(str(tmp), fps=fps, codec="libx264", quality=7, macro_block_size=8,
                                    ffmpeg_log_level="error")
        try:
            try:
                for image in frames:
                    writer.append_data(image)
            finally:
                writer.close()
        except BaseException:
            # Interrupted (Ctrl-C), imageio kills ffmpeg without waiting for it; a process
            # being killed finishes the call it is in, which may create the file once more.
            # Give it time to exit before the temporary file is removed.
            time.sleep(0.2)
            raise
    return path


def render_side_by_side(
    mjmodel: mujoco.MjModel,
    physical_qpos: np.ndarray,
    emulated_qpos: np.ndarray | None,
    path: str | Path,
    *,
    fps: float = 30.0,
    width: int = 400,
    height: int = 304,  # a multiple of 16, so ffmpeg need not resize
    camera: str | int | None = None,
    progress: bool = True,
    controls: np.ndarray | None = None,
) -> Path:
    """Write an mp4: `physical_qpos` frames left, `emulated_qpos` frames right (`(frames, nq)`).

    The camera is the model's `follow` camera (one that tracks a moving body), else its
    `front` camera, else MuJoCo's free camera. `controls` `(frames, nu)`, the controls in
    force at each frame, drive the firing indicators (`flame:ACTUATOR` geoms).
    Written to a temporary file and renamed, so a killed run leaves no half video.
    """
    if camera is None:
        camera = -1
        for name in ("follow", "front"):
            if mujoco.mj_name2id(mjmodel, mujoco.mjtObj.mjOBJ_CAMERA, name) >= 0:
                camera = name
                break
    if controls is None:  # nothing to drive firing indicators with: draw none
        indicators, controls = [], np.zeros((len(physical_qpos), 0))
    else:
        indicators = _indicators(mjmodel)
    base_alpha = {g: float(mjmodel.geom_rgba[g, 3]) for g, _, _ in indicators}
    views = [(mjmodel, physical_qpos)]
    if emulated_qpos is not None:
        views.append((_tinted(mjmodel), emulated_qpos))
    renderers: list[mujoco.Renderer] = []
    datas = [mujoco.MjData(m) for m, _ in views]

    def frame(i: int) -> np.ndarray:
        images = []
        for (m, qpos), data, renderer in zip(views, datas, renderers):
            for g, a, full in indicators:
                m.geom_rgba[g, 3] = base_alpha[g] * min(1.0, abs(float(controls[i, a])) / full)
            data.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, data)
            mujoco.mj_comPos(m, data)  # centres of mass, which tracking cameras follow
            mujoco.mj_camlight(m, data)  # cameras and lights follow the bodies
            renderer.update_scene(data, camera=camera)
            # Shadows and reflections multiply the frame time in software OpenGL (docs/design.md).
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            images.append(renderer.render())
        return np.concatenate(images, axis=1)

    try:
        for m, _ in views:
            renderers.append(mujoco.Renderer(m, height, width))
        frames = (frame(i) for i in tqdm(range(len(physical_qpos)), desc="rendering", unit="frame",
                                         disable=not progress))
        return write_mp4(path, frames, fps=fps)
    finally:
        # Interrupted inside an OpenGL call (Ctrl-C), a context may refuse to close: that must
        # not replace the interruption, and the context goes with the process anyway.
        for renderer in renderers:
            with contextlib.suppress(Exception):
                renderer.close()
