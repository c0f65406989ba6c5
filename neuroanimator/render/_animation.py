"""Side-by-side animations of a physical model's motion and its emulation, whatever the model."""

from __future__ import annotations

import numpy as np

from ..rotations import normalise_numpy


def render_animation(model, physical_frames, emulated_frames, path, *, fps: float, progress: bool,
                     controls=None, markers=(), top_down: bool = False) -> str:
    """The side-by-side mp4 of two animations (frames of states), drawn the model's way
    (`physics.AbstractModel.render_animation`: MuJoCo's renderer for a MuJoCo model, whose
    `controls`, per frame, light its flames; a shaded surface for the dolphin), with the
    goal `markers` (`Marker`s) and, with `top_down`, a view from above where the model's
    renderer draws them."""
    return model.render_animation(physical_frames, emulated_frames, path, fps=fps, progress=progress,
                                  controls=controls, markers=markers, top_down=top_down)


def unit_quaternions(layout, frames: np.ndarray) -> np.ndarray:
    """Linearly interpolated frames with their quaternions renormalised."""
    frames = np.array(frames, copy=True)
    for q in layout.quaternion_indices:
        frames[:, q : q + 4] = normalise_numpy(frames[:, q : q + 4])
    return frames
