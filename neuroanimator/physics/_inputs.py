"""Random inputs within a group's ranges: where controls and forces come from when a model
has no typical inputs of its own (paper sec. 3.4)."""

from __future__ import annotations

import numpy as np

from ._base import Group


def smooth_random_inputs(
    rng: np.random.Generator,
    group: Group,
    batch: int,
    steps: int,
    dt: float,
    knot_seconds: tuple[float, float] = (0.25, 2.0),
    amplitude_range: tuple[float, float] = (1.0, 1.0),
) -> np.ndarray:
    """Piecewise-linear random signals through knots uniform in the group's range.

    Each trajectory draws its own knot spacing from `knot_seconds`, so the data holds slow
    and fast inputs alike, and its own amplitude from `amplitude_range`: the knots are
    scaled towards the middle of the range by it (1: the whole range), so that gentle inputs
    are in the data too. Returns shape `(batch, steps, group.size)`.
    """
    if group.size == 0:
        return np.zeros((batch, steps, 0))
    low, high = np.asarray(group.low), np.asarray(group.high)
    spacing = rng.uniform(*knot_seconds, size=(batch, 1)) / dt  # in steps
    knots = int(np.ceil(steps / spacing.min())) + 2
    values = rng.uniform(low, high, size=(batch, knots, group.size))
    if tuple(amplitude_range) != (1.0, 1.0):
        middle = 0.5 * (low + high)
        values = middle + rng.uniform(*amplitude_range, size=(batch, 1, 1)) * (values - middle)
    position = (np.arange(steps)[None, :] + rng.uniform(0, 1, (batch, 1)) * spacing) / spacing
    left = np.floor(position).astype(np.int64)
    frac = (position - left)[..., None]
    v0 = np.take_along_axis(values, left[..., None], axis=1)
    v1 = np.take_along_axis(values, left[..., None] + 1, axis=1)
    return v0 * (1 - frac) + v1 * frac
