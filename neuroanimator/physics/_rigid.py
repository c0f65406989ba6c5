"""Where the shipped rigid bodies' training runs start: the lander in flight (and its
`landing` starts near the ground), the truck on its wheels; and the heights at which each
stands on level ground."""

from __future__ import annotations

import numpy as np

from ..rotations import euler_quaternions_numpy
from ._model import AbstractModel


def lander_states(model: AbstractModel, rng: np.random.Generator, count: int) -> np.ndarray:
    """Lander runs start in flight, 2-10 m up, anywhere within 5 m, any heading, tilted up to
    0.25 rad, drifting (+-1 m/s sideways, -2 to +0.5 m/s vertically) and turning slowly;
    most runs touch down under their random thrust."""
    position = np.stack([rng.uniform(-5, 5, count), rng.uniform(-5, 5, count), rng.uniform(2.0, 10.0, count)], -1)
    quaternion = euler_quaternions_numpy(rng.uniform(-np.pi, np.pi, count), rng.uniform(-0.25, 0.25, count),
                                  rng.uniform(-0.25, 0.25, count))
    velocity = np.stack([rng.uniform(-1, 1, count), rng.uniform(-1, 1, count), rng.uniform(-2.0, 0.5, count)], -1)
    angular = rng.uniform(-0.3, 0.3, (count, 3))
    return np.concatenate([position, quaternion, velocity, angular], axis=1)


def lander_beyond_states(model: AbstractModel, rng: np.random.Generator, count: int) -> np.ndarray:
    """Beyond the lander's data (`lander_states`) and fidelity trials: in flight as there, but
    tilted 0.25-0.6 rad (the data: up to 0.25), drifting 1-3 m/s sideways (up to 1) and
    turning at 0.3-1 rad/s about each axis (up to 0.3)."""
    states = lander_states(model, rng, count)
    tilt, direction = rng.uniform(0.25, 0.6, count), rng.uniform(-np.pi, np.pi, count)
    states[:, 3:7] = euler_quaternions_numpy(rng.uniform(-np.pi, np.pi, count), tilt * np.cos(direction),
                                             tilt * np.sin(direction))
    drift, heading = rng.uniform(1.0, 3.0, count), rng.uniform(-np.pi, np.pi, count)
    states[:, 7:9] = np.stack([drift * np.cos(heading), drift * np.sin(heading)], -1)
    states[:, 10:13] = rng.choice([-1.0, 1.0], (count, 3)) * rng.uniform(0.3, 1.0, (count, 3))
    return states


LANDING_FRACTION = 0.5
LANDER_REST_HEIGHT = 1.1  # root height of the lander upright on level ground (MuJoCo settles it at 1.09998)


def lander_landing_states(model: AbstractModel, rng: np.random.Generator, count: int, *,
                           fraction: float = LANDING_FRACTION) -> np.ndarray:
    """The `landing` starts, for the emulators of landing tasks: a `fraction` of the runs
    start low (0-2 m above standing height), nearly upright (tilt up to 0.1 rad), drifting
    gently (+-0.5 m/s sideways, -1 to +0.2 m/s vertically) and barely turning, so that the
    data hold gentle touchdowns, standing on the ground under thrust and lift-offs, not only
    the hard crashes of random thrust from high up; the others are the flight starts above.
    Caches know these starts by their name alone: a change to them needs a new name.
    """
    states = lander_states(model, rng, count)
    low = rng.uniform(size=count) < fraction
    k = int(low.sum())
    states[low, 2] = LANDER_REST_HEIGHT + rng.uniform(0.0, 2.0, k)
    states[low, 3:7] = euler_quaternions_numpy(rng.uniform(-np.pi, np.pi, k), rng.uniform(-0.1, 0.1, k),
                                        rng.uniform(-0.1, 0.1, k))
    states[low, 7:9] = rng.uniform(-0.5, 0.5, (k, 2))
    states[low, 9] = rng.uniform(-1.0, 0.2, k)
    states[low, 10:13] = rng.uniform(-0.1, 0.1, (k, 3))
    return states


TRUCK_REST_HEIGHT = 0.5496  # chassis height when the truck stands on level ground (where MuJoCo settles it)
_TRUCK_WHEEL_RADIUS = 0.3


def truck_states(model: AbstractModel, rng: np.random.Generator, count: int, *,
                 speeds: tuple[float, float] = (-2.0, 5.0)) -> np.ndarray:
    """Truck runs start on its wheels anywhere within 5 m, any heading, rolling at -2 to
    5 m/s (`speeds`; wheels turning with it), the steering anywhere within +-0.4 rad."""
    heading = rng.uniform(-np.pi, np.pi, count)
    speed = rng.uniform(*speeds, count)
    position = np.stack([rng.uniform(-5, 5, count), rng.uniform(-5, 5, count), np.full(count, TRUCK_REST_HEIGHT)], -1)
    quaternion = euler_quaternions_numpy(heading, np.zeros(count), np.zeros(count))
    steer = rng.uniform(-0.4, 0.4, count)
    velocity = np.stack([speed * np.cos(heading), speed * np.sin(heading), np.zeros(count)], -1)
    angular = np.zeros((count, 3))
    spin = np.repeat((speed / _TRUCK_WHEEL_RADIUS)[:, None], 4, axis=1)
    return np.concatenate([position, quaternion, steer[:, None], velocity, angular, np.zeros((count, 1)), spin], axis=1)


def truck_beyond_states(model: AbstractModel, rng: np.random.Generator, count: int) -> np.ndarray:
    """Beyond the truck's data (`truck_states`) and fidelity trials: as there, but rolling
    forward at 5-7 m/s (the data: -2 to 5)."""
    return truck_states(model, rng, count, speeds=(5.0, 7.0))
