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



def _yaw_quaternions(heading: np.ndarray, roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Unit quaternions (w x y z) of heading about z after roll about x and pitch about y."""
    half = 0.5 * np.stack([roll, pitch, heading], axis=-1)
    c, s = np.cos(half), np.sin(half)
    cr, cp, cy, sr, sp, sy = c[:, 0], c[:, 1], c[:, 2], s[:, 0], s[:, 1], s[:, 2]
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


def _lander_states(model: MujocoModel, rng: np.random.Generator, count: int) -> np.ndarray:
    """Lander runs start in flight, 2-10 m up, anywhere within 5 m, any heading, tilted up to
    0.25 rad, drifting (+-1 m/s sideways, -2 to +0.5 m/s vertically) and turning slowly;
    most runs touch down under their random thrust."""
    position = np.stack([rng.uniform(-5, 5, count), rng.uniform(-5, 5, count), rng.uniform(2.0, 10.0, count)], -1)
    quaternion = _yaw_quaternions(rng.uniform(-np.pi, np.pi, count), rng.uniform(-0.25, 0.25, count),
                                  rng.uniform(-0.25, 0.25, count))
    velocity = np.stack([rng.uniform(-1, 1, count), rng.uniform(-1, 1, count), rng.uniform(-2.0, 0.5, count)], -1)
    angular = rng.uniform(-0.3, 0.3, (count, 3))
    return np.concatenate([position, quaternion, velocity, angular], axis=1)


LANDING_FRACTION = 0.5
LANDER_REST_HEIGHT = 1.1  # the root's height when the lander stands upright on level ground (measured: 1.09998)


def _lander_landing_states(model: MujocoModel, rng: np.random.Generator, count: int, *,
                           fraction: float = LANDING_FRACTION) -> np.ndarray:
    """The `landing` starts, for the emulators of landing tasks: a `fraction` of the runs
    start low (0-2 m above standing height), nearly upright (tilt up to 0.1 rad), drifting
    gently (+-0.5 m/s sideways, -1 to +0.2 m/s vertically) and barely turning, so that the
    data hold gentle touchdowns, standing on the ground under thrust and lift-offs, not only
    the hard crashes of random thrust from high up; the others are the flight starts above.
    Caches know these starts by their name alone: a change to them needs a new name.
    """
    states = _lander_states(model, rng, count)
    low = rng.uniform(size=count) < fraction
    k = int(low.sum())
    states[low, 2] = LANDER_REST_HEIGHT + rng.uniform(0.0, 2.0, k)
    states[low, 3:7] = _yaw_quaternions(rng.uniform(-np.pi, np.pi, k), rng.uniform(-0.1, 0.1, k),
                                        rng.uniform(-0.1, 0.1, k))
    states[low, 7:9] = rng.uniform(-0.5, 0.5, (k, 2))
    states[low, 9] = rng.uniform(-1.0, 0.2, k)
    states[low, 10:13] = rng.uniform(-0.1, 0.1, (k, 3))
    return states


TRUCK_REST_HEIGHT = 0.5496  # chassis height when the truck stands on level ground (measured)
_TRUCK_WHEEL_RADIUS = 0.3


def _truck_states(model: MujocoModel, rng: np.random.Generator, count: int) -> np.ndarray:
    """Truck runs start on its wheels anywhere within 5 m, any heading, rolling at -2 to
    5 m/s (wheels turning with it), the steering anywhere within +-0.4 rad."""
    heading = rng.uniform(-np.pi, np.pi, count)
    speed = rng.uniform(-2.0, 5.0, count)
    position = np.stack([rng.uniform(-5, 5, count), rng.uniform(-5, 5, count), np.full(count, TRUCK_REST_HEIGHT)], -1)
    quaternion = _yaw_quaternions(heading, np.zeros(count), np.zeros(count))
    steer = rng.uniform(-0.4, 0.4, count)
    velocity = np.stack([speed * np.cos(heading), speed * np.sin(heading), np.zeros(count)], -1)
    angular = np.zeros((count, 3))
    spin = np.repeat((speed / _TRUCK_WHEEL_RADIUS)[:, None], 4, axis=1)
    return np.concatenate([position, quaternion, steer[:, None], velocity, angular, np.zeros((count, 1)), spin], axis=1)


_MODELS: dict[str, tuple[str, dict]] = {
    "pendulum-passive": ("pendulum-passive.xml", _PENDULUM),
    "pendulum-active": ("pendulum-active.xml", _PENDULUM),
    "pendulum-force": ("pendulum-force.xml", _PENDULUM),
    "lander": ("lander.xml", {"initial_state_sampler": _lander_states,
                              "samplers": {"landing": _lander_landing_states}}),
    "truck": ("truck.xml", {"initial_state_sampler": _truck_states}),
}


def model_names() -> list[str]:
    return sorted([*_MODELS, "dolphin"])


def register_model(name: str, xml_path: str | Path, **sampling) -> None:
    """Register an MJCF file under a name (sampling: initial angle / velocity ranges)."""
    _MODELS[name] = (str(xml_path), sampling)


def load_model(name_or_path: str, **kwargs) -> MujocoModel:
    """A registered model by name, or any MJCF file by path."""
    if name_or_path == "dolphin":
        from ._dolphin import DolphinModel

        return DolphinModel()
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
