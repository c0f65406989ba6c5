"""Registered physical models: a name maps to a shipped MJCF file and its sampling ranges."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from .._errors import NeuroAnimatorError
from ._mujoco import MujocoModel

# Pendulum runs start where animations start (the Fig. 12 protocol: each joint anywhere up to
# horizontal, nearly at rest); the swings that follow a release are in the runs. Measured on
# the N^50 active pendulum (64 hidden units, 100k examples): against the wider ranges used
# before (angles +-0.6 pi, velocities +-1.5) the validation loss fell 5x (5.6e-2 -> 1.2e-2)
# and the Fig. 12 error from 0.081 to 0.053: the network's capacity goes where motion is.
_PENDULUM = dict(initial_angle_range=(-0.5 * np.pi, 0.5 * np.pi), initial_velocity_range=(-0.3, 0.3))

_MODELS: dict[str, tuple[str, dict]] = {
    "pendulum-passive": ("pendulum-passive.xml", _PENDULUM),
    "pendulum-active": ("pendulum-active.xml", _PENDULUM),
    "pendulum-force": ("pendulum-force.xml", _PENDULUM),
}


def model_names() -> list[str]:
    return sorted(_MODELS)


def register_model(name: str, xml_path: str | Path, **sampling) -> None:
    """Register an MJCF file under a name (sampling: initial angle / velocity ranges)."""
    _MODELS[name] = (str(xml_path), sampling)


def load_model(name_or_path: str, **kwargs) -> MujocoModel:
    """A registered model by name, or any MJCF file by path."""
    if name_or_path in _MODELS:
        asset, sampling = _MODELS[name_or_path]
        path = Path(asset)
        if not path.is_absolute():
            xml = resources.files("neuroanimator.physics").joinpath("assets", asset).read_text()
        else:
            xml = path.read_text()
        return MujocoModel(xml, name=name_or_path, **{**sampling, **kwargs})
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
