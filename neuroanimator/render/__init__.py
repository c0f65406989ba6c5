"""Rendering: mp4 videos of physical and emulated motion, error plots."""

from ._plot import plot_state_error as plot_state_error
from ._plot import save_figure as save_figure
from ._video import render_side_by_side as render_side_by_side
