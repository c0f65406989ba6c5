"""One interface for every physical model: `AbstractModel`.

The MuJoCo models (any MJCF) and the mass-spring dolphin answer it, so that sampling,
emulation, control, benchmarks and rendering are written once and never ask which model
they have. A user's own model subclasses it and is registered by name
(`physics.register_model`).

Physical models are not JAX pytrees (a MuJoCo model holds C structures and thread pools),
so the interface is an `abc.ABC`; emulators and frames, which are pytrees, use
`equinox.Module` abstract classes in the same manner.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any

import numpy as np

from ._base import Layout
from ._inputs import smooth_random_inputs


class AbstractModel(abc.ABC):
    """A physical model: the ground truth an emulator learns.

    - `name`: the registered name or the MJCF path.
    - `content_hash`: SHA-256 of what defines the model (its MJCF text, its parameters);
      datasets and checkpoints record it, so a file made from another model is refused.
    - `layout`: the state and input groups and the model's frame `T_0` (`layout.frame`).
    - `initial_angle_range`, `initial_velocity_range`: where training runs start by default
      (recorded in datasets).
    """

    name: str
    content_hash: str
    layout: Layout
    initial_angle_range: tuple[float, float] = (-np.pi, np.pi)
    initial_velocity_range: tuple[float, float] = (-1.0, 1.0)

    @property
    @abc.abstractmethod
    def dt(self) -> float:
        """The simulator timestep in seconds."""

    @abc.abstractmethod
    def simulate(self, initial_states, controls=None, forces=None, *, steps: int | None = None) -> np.ndarray:
        """Advance a batch: `(batch, S)` states and `(batch, steps, size)` inputs in,
        `(batch, steps, S)` float64 states out (see `physics.check_inputs`)."""

    @abc.abstractmethod
    def sample_initial_states(self, rng: np.random.Generator, count: int, *,
                              angle_range: tuple[float, float] | None = None,
                              velocity_range: tuple[float, float] | None = None,
                              starts: str | None = None) -> np.ndarray:
        """Where training runs start, `(count, S)`; `starts` names one of the model's own
        start distributions where it has several."""

    @property
    def label(self) -> str:
        """How progress bars and messages name the model: the registered name, or the MJCF
        file's name without its folder."""
        return self.name.replace("\\", "/").rsplit("/", 1)[-1]

    @property
    def run_band(self) -> tuple[str, float, float] | None:
        """`(state variable, low, high)`: a training run ends where that variable leaves the
        band (a body fallen below a height), or None: runs last their length."""
        return None

    @property
    def control_families(self) -> tuple[str, ...] | None:
        """The families of random controls (`INPUT_FAMILIES`) the model's training runs draw
        from where it names them (None: `generate`'s default, smooth)."""
        return None

    def sample_release_states(self, rng: np.random.Generator, count: int) -> np.ndarray:
        """Where animations and fidelity trials start, `(count, S)` (by default: where
        training runs start)."""
        return self.sample_initial_states(rng, count)

    def sample_beyond_states(self, rng: np.random.Generator, count: int) -> np.ndarray | None:
        """Where fidelity trials start beyond both the training runs' and the releases'
        starts, within the model's limits, `(count, S)`; None (by default): the model has no
        such distribution."""
        return None

    def typical_controls(self, rng: np.random.Generator, batch: int, steps: int, dt: float,
                         **kwargs) -> np.ndarray:
        """Controls where animations and data come from, one every `dt` seconds:
        `(batch, steps, control_size)`. By default smooth random signals within the actuator
        limits (`smooth_random_inputs`, `kwargs` passed on)."""
        return smooth_random_inputs(rng, self.layout.control, batch, steps, dt, **kwargs)

    @property
    def cache_key(self) -> str:
        """What identifies the model for caches of its data and emulators: its content
        hash, and the version of its own typical controls where they are its own."""
        return self.content_hash

    def regulariser(self, **settings) -> Callable[[Any, Any], Any] | None:
        """The regularisation steps for emulators of this model (paper sec. 5.3): a callable
        `(state, control) -> state` module, or None where the model needs none."""
        return None

    def extra_errors(self, emulated: np.ndarray, physical: np.ndarray) -> dict[str, float]:
        """Fidelity measures of this model beside the state error, over trajectories
        `(batch, T, S)` from `t = 0` (the dolphin: its shape error); none by default."""
        return {}

    @abc.abstractmethod
    def render_animation(self, physical_frames: np.ndarray, emulated_frames: np.ndarray, path, *, fps: float,
                         progress: bool = True, controls: np.ndarray | None = None, markers=(),
                         top_down: bool = False) -> str:
        """Write the side-by-side mp4 of two animations, frames of states `(frames, S)`
        (`controls` per frame, where the renderer shows them; the goal `markers`,
        `render.Marker`s with pose states of this model, and with `top_down` a view from
        above, where the renderer draws them); returns its path."""

    def close(self) -> None:
        """Release what the model holds (thread pools); it stays usable."""
