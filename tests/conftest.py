"""Shared fixtures: one small trained emulator for the whole session (a few seconds to train)."""

import subprocess
import sys

import numpy as np
import pytest

from neuroanimator.data import generate
from neuroanimator.physics import load_model
from neuroanimator.train import TrainConfig, train


@pytest.fixture(scope="session")
def active_model():
    return load_model("pendulum-active")


@pytest.fixture(scope="session")
def small_dataset(active_model):
    return generate(active_model, 50, 20000, seed=0, progress=False)


@pytest.fixture(scope="session")
def dataset_file(small_dataset, tmp_path_factory):
    path = tmp_path_factory.mktemp("data") / "dataset.npz"
    small_dataset.save(path)
    return path


@pytest.fixture(scope="session")
def trained(small_dataset, tmp_path_factory):
    """An N^50 emulator of the active pendulum: (emulator, metadata, checkpoint path)."""
    path = tmp_path_factory.mktemp("ckpt") / "emulator.npz"
    emulator, meta = train(small_dataset, path, TrainConfig(hidden=64, max_epochs=60, seed=0), progress=False)
    return emulator, meta, path


def run_cli(*args, timeout=600):
    """Run the command line in a subprocess; returns the CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "neuroanimator", *map(str, args)], check=False,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
