"""Random inputs within a group's ranges: where controls and forces come from when a model
has no typical inputs of its own (paper sec. 3.4)."""

from __future__ import annotations

import numpy as np

from .._errors import NeuroAnimatorError
from ._base import Group

# The families of random inputs a run may draw (`smooth_random_inputs`'s `families`): smooth
# piecewise-linear signals (the paper's), bang-bang switching between the ends of each range
# (what time-optimal controllers do), and sinusoids (the gaits and strokes that travel finds).
INPUT_FAMILIES = ("smooth", "bang-bang", "periodic")


def check_input_families(families, what: str) -> tuple[str, ...]:
    """`families` as a tuple of distinct `INPUT_FAMILIES`, or a one-line error naming `what`."""
    families = tuple(str(f) for f in families)
    unknown = [f for f in families if f not in INPUT_FAMILIES]
    if not families or unknown or len(set(families)) != len(families):
        raise NeuroAnimatorError(f"{what}: need distinct families of {', '.join(INPUT_FAMILIES)}, got "
                                 f"{' '.join(families) or 'none'}")
    return families


def smooth_random_inputs(
    rng: np.random.Generator,
    group: Group,
    batch: int,
    steps: int,
    dt: float,
    knot_seconds: tuple[float, float] = (0.25, 2.0),
    amplitude_range: tuple[float, float] = (1.0, 1.0),
    families: tuple[str, ...] = ("smooth",),
) -> np.ndarray:
    """Piecewise-linear random signals through knots uniform in the group's range.

    Each trajectory draws its own knot spacing from `knot_seconds`, so the data holds slow
    and fast inputs alike, and its own amplitude from `amplitude_range`: the knots are
    scaled towards the middle of the range by it (1: the whole range), so that gentle inputs
    are in the data too. Returns shape `(batch, steps, group.size)`.

    `families` (of `INPUT_FAMILIES`): each trajectory draws one of them with equal chance.
    `bang-bang` holds each input at one end of its range (scaled by the amplitude) and
    switches at times the knot spacing apart, each input's end drawn anew at each switch;
    `periodic` is a sinusoid per input about the middle of its range, with a period of two
    knot spacings and a phase of its own. Only `smooth` draws exactly the numbers it drew
    before the other families were added, so earlier data keep their seeds.
    """
    families = check_input_families(families, "input families")
    if group.size == 0:
        return np.zeros((batch, steps, 0))
    low, high = np.asarray(group.low), np.asarray(group.high)
    spacing = rng.uniform(*knot_seconds, size=(batch, 1)) / dt  # in steps
    knots = int(np.ceil(steps / spacing.min())) + 2
    values = rng.uniform(low, high, size=(batch, knots, group.size))
    middle, half = 0.5 * (low + high), 0.5 * (high - low)
    amplitude = np.ones((batch, 1, 1))
    if tuple(amplitude_range) != (1.0, 1.0):
        amplitude = rng.uniform(*amplitude_range, size=(batch, 1, 1))
        values = middle + amplitude * (values - middle)
    position = (np.arange(steps)[None, :] + rng.uniform(0, 1, (batch, 1)) * spacing) / spacing
    left = np.floor(position).astype(np.int64)
    frac = (position - left)[..., None]
    v0 = np.take_along_axis(values, left[..., None], axis=1)
    v1 = np.take_along_axis(values, left[..., None] + 1, axis=1)
    smooth = v0 * (1 - frac) + v1 * frac
    if families == ("smooth",):
        return smooth
    # The other families from draws after the smooth ones: the knot spacing and the amplitude
    # each trajectory drew are kept, and `position` counts knot spacings from a random offset.
    family = rng.integers(len(families), size=batch)
    ends = rng.choice([-1.0, 1.0], size=(batch, knots, group.size))
    bang = middle + amplitude * half * np.take_along_axis(ends, left[..., None], axis=1)
    phase = rng.uniform(0, 2 * np.pi, size=(batch, 1, group.size))
    periodic = middle + amplitude * half * np.sin(np.pi * position[..., None] + phase)
    chosen = {"smooth": smooth, "bang-bang": bang, "periodic": periodic}
    out = np.empty_like(smooth)
    for i, name in enumerate(families):
        out[family == i] = chosen[name][family == i]
    return out
