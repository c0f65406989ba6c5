"""The registry of physical models, in Brax's manner: a name maps to a factory that builds
the model. The shipped MJCF models and the dolphin are registered here; a user registers
their own with `register_model(name, factory)` (any `AbstractModel`) or
`register_mjcf(name, path, **sampling)`, and every command that takes `--model` finds it.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import resources
from pathlib import Path

import numpy as np

from .._errors import NeuroAnimatorError
from ._dolphin import DolphinModel
from ._model import AbstractModel
from ._mujoco import BEYOND, MujocoModel
from ._rigid import (
    lander_beyond_states,
    lander_landing_states,
    lander_states,
    truck_beyond_states,
    truck_states,
)

# Pendulum runs start where animations start (the Fig. 12 protocol: each joint anywhere up to
# horizontal, nearly at rest); the swings that follow a release are in the runs, and the
# network's capacity goes where motion is.
_PENDULUM = {"initial_angle_range": (-0.5 * np.pi, 0.5 * np.pi), "initial_velocity_range": (-0.3, 0.3)}

_MODELS: dict[str, Callable[..., AbstractModel]] = {}


def register_model(name: str, factory: Callable[..., AbstractModel]) -> None:
    """Register a physical model: `factory(**kwargs)` builds it (kwargs from `load_model`)."""
    _MODELS[name] = factory


def register_mjcf(name: str, xml_path: str | Path, **sampling) -> None:
    """Register an MJCF file under a name; `sampling` as `MujocoModel` takes it (initial
    angle and velocity ranges, samplers)."""

    def factory(**kwargs) -> MujocoModel:
        return MujocoModel(Path(xml_path).read_text(), name=name, **{**sampling, **kwargs})

    register_model(name, factory)


def _asset(name: str) -> Path:
    return Path(str(resources.files("neuroanimator.physics").joinpath("assets", name)))


register_mjcf("pendulum-passive", _asset("pendulum-passive.xml"), **_PENDULUM)
register_mjcf("pendulum-active", _asset("pendulum-active.xml"), **_PENDULUM)
register_mjcf("pendulum-force", _asset("pendulum-force.xml"), **_PENDULUM)
register_mjcf("lander", _asset("lander.xml"), initial_state_sampler=lander_states,
              samplers={"landing": lander_landing_states, BEYOND: lander_beyond_states})
register_mjcf("truck", _asset("truck.xml"), initial_state_sampler=truck_states,
              samplers={BEYOND: truck_beyond_states})
register_model("dolphin", DolphinModel)


def model_names() -> list[str]:
    """The registered model names, sorted (`register_model`, `register_mjcf`)."""
    return sorted(_MODELS)


def load_model(name_or_path: str, **kwargs) -> AbstractModel:
    """A registered model by name, or any MJCF file by path."""
    if name_or_path in _MODELS:
        return _MODELS[name_or_path](**kwargs)
    path = Path(name_or_path)
    if path.suffix.lower() != ".xml" and not path.exists():
        raise NeuroAnimatorError(
            f"unknown model {name_or_path!r}: use one of {', '.join(model_names())} or a path to an MJCF .xml file"
        )
    if not path.is_file():
        raise NeuroAnimatorError(f"MJCF file not found: {name_or_path}")
    try:
        xml = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise NeuroAnimatorError(f"cannot read MJCF file {name_or_path}: {e}") from e
    return MujocoModel(xml, name=str(path), **kwargs)
