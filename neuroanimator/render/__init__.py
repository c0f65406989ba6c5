"""Rendering: mp4 videos of physical and emulated motion, error plots."""

from ._animation import render_animation as render_animation
from ._animation import unit_quaternions as unit_quaternions
from ._dolphin import render_dolphin as render_dolphin
from ._markers import GOAL_RGBA as GOAL_RGBA
from ._markers import Marker as Marker
from ._markers import markers_extent as markers_extent
from ._markers import markers_from_json as markers_from_json
from ._mpl import pyplot as pyplot
from ._plot import plot_convergence as plot_convergence
from ._plot import plot_state_error as plot_state_error
from ._plot import save_figure as save_figure
from ._video import render_side_by_side as render_side_by_side
from ._video import video_camera as video_camera
