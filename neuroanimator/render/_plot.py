"""Plots of emulation error over time."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .._io import atomic_write_bytes
from ._mpl import pyplot


def save_figure(figure, path: str | Path) -> Path:
    """Write a matplotlib figure to `path` as a PNG, atomically, and close it."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    pyplot().close(figure)
    atomic_write_bytes(path, buffer.getvalue())
    return Path(path)


def plot_state_error(times: np.ndarray, error: np.ndarray, names, path: str | Path, *, title: str) -> Path:
    """Absolute state error over time: the mean over all variables, and each variable.

    - `times`: `(steps,)`; `error`: `(batch, steps, state_size)` or `(steps, state_size)`.
    """
    error = np.asarray(error)
    if error.ndim == 3:
        error = error.mean(axis=0)
    figure, ax = pyplot().subplots(figsize=(8, 4.2))
    many = len(names) > 24  # a deformable body: too many to name, drawn faintly
    for i, name in enumerate(names):
        ax.plot(times, error[:, i], lw=0.6 if many else 0.9, alpha=0.25 if many else 0.6, label=None if many else name)
    ax.plot(times, error.mean(axis=1), color="black", lw=2.2, label="mean over state")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|emulated - physical|  (rad, rad/s)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, loc="upper left")
    figure.tight_layout()
    return save_figure(figure, path)


def plot_convergence(histories: dict[str, list[float]], path: str | Path, *, title: str,
                     ylabel: str = "objective J") -> Path:
    """Objective per iteration for one or more runs (log scale where every value is positive,
    linear otherwise, e.g. a forward distance to maximise), e.g. paper Fig. 14."""
    figure, ax = pyplot().subplots(figsize=(7, 4))
    for label, history in histories.items():
        ax.plot(np.arange(len(history)), history, marker="o", ms=3, lw=1.5, label=label)
    if all(v > 0 for h in histories.values() for v in h):
        ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    figure.tight_layout()
    return save_figure(figure, path)
