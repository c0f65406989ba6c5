"""Plain helpers shared by several test files: a small emulator trained in one call, the dolphin's wave."""

import contextlib
import signal

import numpy as np

from neuroanimator.data import generate
from neuroanimator.train import TrainConfig, train

ROUND_TRIP_TOLERANCE = 1e-5  # float32, a handful of operations


def train_small_emulator(model, folder, examples: int, **config):
    """An emulator of `model` at N^50 trained on `examples` transitions (checkpoint in `folder`)."""
    data = generate(model, 50, examples, seed=0, progress=False)
    return train(data, folder / "emulator.npz", TrainConfig(**config), progress=False)[0]


def travelling_wave(model, seconds, frequency=0.5, lag=1.2):
    """Muscle controls (1, steps, 6) for the dolphin: a sine wave, the back half lagging the front."""
    t = np.arange(round(seconds / model.dt)) * model.dt
    u = np.zeros((len(t), 6))
    for half, delay in ((0, 0.0), (1, lag)):
        wave = np.sin(2 * np.pi * frequency * t - delay)
        u[:, 3 * half] = 0.5 * (1 + wave)
        u[:, 3 * half + 1] = u[:, 3 * half + 2] = 0.5 * (1 - wave)
    return u[None]


@contextlib.contextmanager
def interrupt_after(seconds: float):
    """Interrupt the block as a user's Ctrl-C would (KeyboardInterrupt) once it has run
    `seconds`, if it is still running."""

    def interrupt(*_):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
