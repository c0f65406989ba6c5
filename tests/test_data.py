"""Training data: windows sampled from the physics, and dataset files that refuse corruption."""

import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.data import Dataset, sample_windows
from neuroanimator.physics import every_super_step, hold


def test_windows_are_consecutive_physical_super_steps(dolphin):
    w = sample_windows(dolphin, 50, 3, 3.0, 2, seed=0, progress=False)
    assert w["states"].shape == (3 * 5, 3, 138) and w["controls"].shape == (3 * 5, 2, 6)
    # windows of one run overlap: the next window starts one super step later
    np.testing.assert_array_equal(w["states"][1, 0], w["states"][0, 1])
    # every run starts where animations start: undeformed at rest
    assert np.abs(w["states"][0, 0, 69:]).max() == 0
    # the window's states are the physics driven by its controls, held over each super step
    again = every_super_step(dolphin.simulate(w["states"][2, :1].astype(np.float64), hold(w["controls"][2:3], 50)), 50)[0]
    np.testing.assert_allclose(again, w["states"][2, 1:], atol=1e-4)


def test_corrupted_bytes_are_detected(dataset_file, tmp_path):
    data = bytearray(dataset_file.read_bytes())
    data[len(data) // 3] ^= 0xFF
    broken = tmp_path / "flipped.npz"
    broken.write_bytes(bytes(data))
    with pytest.raises(NeuroAnimatorError, match="corrupted|not a neuroanimator"):
        Dataset.load(broken)
