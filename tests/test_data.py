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


def _windowed(model, examples, **kwargs):
    from neuroanimator.data import generate

    return generate(model, 50, examples, seed=3, windows=3, window_runs=5, window_seconds=3.0, progress=False, **kwargs)


def test_generate_records_windows_beside_the_one_step_examples(active_model, tmp_path):
    from neuroanimator.data import generate

    ds = _windowed(active_model, 500)
    plain = generate(active_model, 50, 500, seed=3, progress=False)
    # the windows come from a stream of their own: the one-step examples are unchanged
    for k in ("states", "controls", "forces", "next_states"):
        np.testing.assert_array_equal(ds.arrays[k], plain.arrays[k])
    w = ds.metadata["windows"]
    # 5 runs of 6 super steps, each cut into 4 windows of 3; the last run validates
    assert (w["steps"], w["count"], w["splits"]) == (3, 20, {"train": 16, "validation": 4})
    assert ds.arrays["window_states"].shape == (20, 4, 6) and ds.arrays["window_controls"].shape == (20, 3, 3)
    np.testing.assert_array_equal(ds.arrays["window_states"][1, 0], ds.arrays["window_states"][0, 1])
    # each window is the physics driven by its controls, held over each super step
    start, controls = ds.arrays["window_states"][5, :1].astype(np.float64), ds.arrays["window_controls"][5:6]
    again = every_super_step(active_model.simulate(start, hold(controls, 50)), 50)[0]
    np.testing.assert_allclose(again, ds.arrays["window_states"][5, 1:], atol=1e-4)
    # saved and loaded, cut to fewer steps for training
    ds.save(tmp_path / "w.npz")
    loaded = Dataset.load(tmp_path / "w.npz")
    v = loaded.windows("validation", 2)
    assert v["states"].shape == (4, 3, 6) and v["controls"].shape == (4, 2, 3) and v["forces"].shape == (4, 2, 0)
    with pytest.raises(NeuroAnimatorError, match="hold 3 super steps"):
        loaded.windows("train", 4)
    with pytest.raises(NeuroAnimatorError, match="--windows"):
        plain.windows("train")


def test_windows_alone_give_their_first_steps_as_one_step_examples(active_model):
    ds = _windowed(active_model, 0)
    w = ds.arrays["window_states"]
    np.testing.assert_array_equal(ds.arrays["states"], w[:, 0])
    np.testing.assert_array_equal(ds.arrays["next_states"], w[:, 1])
    assert ds.metadata["splits"] == {"train": 16, "validation": 4, "test": 0}
    assert len(ds.split("train")["states"]) == 16


@pytest.mark.parametrize("kwargs, message", [
    ({"windows": -1}, "windows must be"),
    ({"windows": 9, "window_seconds": 3.0}, "fewer than the 9"),
    ({"windows": 2, "window_runs": 1}, "window_runs must be an integer >= 2, got 1"),
    ({"examples": 0}, "at least 10 examples"),
    ({"n": 0}, "n must be an integer >= 1, got 0"),
])
def test_bad_sampling_settings_are_one_line_errors(active_model, kwargs, message):
    from neuroanimator.data import generate

    settings = {"n": 50, "examples": 100, **kwargs}
    with pytest.raises(NeuroAnimatorError, match=message):
        generate(active_model, settings.pop("n"), settings.pop("examples"), progress=False, **settings)


def test_runs_restart_where_they_leave_the_band(tmp_path):
    """gymnasium's hopper under random controls falls within a second or two: with its height
    band, from `generate --inside` or from the MJCF, a run restarts from a fresh start where it
    leaves the band, so no example lies outside it (without one, half of them lie on the
    floor), no example spans a restart, and the runs yield as many examples as without."""
    from pathlib import Path

    import gymnasium

    from neuroanimator.cli import main
    from neuroanimator.data import generate
    from neuroanimator.physics import MujocoModel

    text = (Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "hopper.xml").read_text()
    hopper = MujocoModel(text, name="hopper")
    height = hopper.layout.state.names.index("rootz")
    run = {"seed": 1, "run_seconds": 1.5, "progress": False}
    free = generate(hopper, 10, 600, **run)
    banded = generate(hopper, 10, 600, inside=("rootz", 0.9, 2.0), **run)
    assert np.mean(free.arrays["states"][:, height] < 0.9) > 0.2
    for key in ("states", "next_states"):
        assert np.all((banded.arrays[key][:, height] >= 0.9) & (banded.arrays[key][:, height] <= 2.0))
    assert banded.metadata["sampling"]["inside"] == ["rootz", 0.9, 2.0] and "inside" not in free.metadata["sampling"]
    assert banded.metadata["sampling"]["shards"] == free.metadata["sampling"]["shards"] == 1
    # every example is one physical super step from its state, none across a restart
    s, u, nxt = (banded.arrays[k][:60].astype(np.float64) for k in ("states", "controls", "next_states"))
    again = hopper.simulate(s, hold(u[:, None], 10))[:, -1]
    np.testing.assert_allclose(again, nxt, atol=2e-3)
    own = MujocoModel(text.replace("</mujoco>", '<custom><text name="neuroanimator:runs" data="inside=rootz 0.9 2.0"/>'
                                                 "</custom></mujoco>"), name="hopper")
    assert own.run_band == ("rootz", 0.9, 2.0)
    np.testing.assert_array_equal(generate(own, 10, 600, **run).arrays["states"], banded.arrays["states"])
    with pytest.raises(NeuroAnimatorError, match="the runs leave it at once"):
        generate(hopper, 10, 100, inside=("rootz", 5.0, 6.0), **run)
    for data in ("inside=rootz 1", "inside=nope 0 1", "outside=rootz 0 1"):
        with pytest.raises(NeuroAnimatorError, match="neuroanimator:runs"):
            MujocoModel(text.replace("</mujoco>", f'<custom><text name="neuroanimator:runs" data="{data}"/></custom>'
                                                  "</mujoco>"), name="bad")
    path = tmp_path / "hopper.xml"
    path.write_text(text)
    assert main(["generate", "--model", str(path), "--n", "10", "--examples", "300", "--run-seconds", "1.5",
                 "--inside", "rootz", "0.9", "2", "--out", str(tmp_path / "d.npz")]) == 0
    assert np.all(Dataset.load(tmp_path / "d.npz").arrays["states"][:, height] >= 0.9)


def test_control_families_stay_in_ctrlrange_and_have_their_shapes(tmp_path):
    """Bang-bang runs sit at the ends of each control's range, periodic ones swing about its
    middle, and every family stays inside `ctrlrange`; smooth alone draws the numbers it drew
    before the families were added. The MJCF and `generate --control-families` name them."""
    from neuroanimator.cli import main
    from neuroanimator.data import generate
    from neuroanimator.physics import Group, MujocoModel, smooth_random_inputs

    group = Group("control", ("a", "b"), (-1.0, 0.0), (1.0, 2.0))
    plain = smooth_random_inputs(np.random.default_rng(3), group, 60, 400, 0.01)
    again = smooth_random_inputs(np.random.default_rng(3), group, 60, 400, 0.01, families=("smooth",))
    np.testing.assert_array_equal(plain, again)
    mixed = smooth_random_inputs(np.random.default_rng(3), group, 60, 400, 0.01,
                                 families=("smooth", "bang-bang", "periodic"))
    assert np.all(mixed >= np.array([-1.0, 0.0]) - 1e-12) and np.all(mixed <= np.array([1.0, 2.0]) + 1e-12)
    at_ends = np.all(np.isin(mixed, [-1.0, 1.0]) | np.isin(mixed, [0.0, 2.0]), axis=(1, 2))
    assert 10 < at_ends.sum() < 35  # about a third of the runs are bang-bang
    bang = mixed[at_ends]
    assert np.any(np.diff(bang, axis=1) != 0, axis=(1, 2)).all()  # and they switch
    # periodic runs: sinusoids about the middle, reaching near both ends of the range
    smooth_like = ~at_ends & np.all(np.abs(mixed - plain) > 0, axis=(1, 2))
    assert smooth_like.sum() > 5
    swing = mixed[smooth_like][..., 1]
    assert np.all(swing.max(axis=1) > 1.8) and np.all(swing.min(axis=1) < 0.2)
    with pytest.raises(NeuroAnimatorError, match="bang-bang"):
        smooth_random_inputs(np.random.default_rng(0), group, 2, 10, 0.01, families=("square",))

    text = """<mujoco><option timestep="0.01"/><worldbody><body><joint name="j" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.05" mass="1"/></body></worldbody>
      <actuator><motor joint="j" ctrlrange="-0.5 0.5"/></actuator>{custom}</mujoco>"""
    own = MujocoModel(text.format(custom='<custom><text name="neuroanimator:runs" data="controls=bang-bang"/></custom>'),
                      name="swing")
    assert own.control_families == ("bang-bang",) and own.run_band is None
    data = generate(own, 10, 200, run_seconds=1.0, progress=False)
    assert data.metadata["sampling"]["control_families"] == ["bang-bang"]
    assert np.all(np.isin(data.arrays["controls"], [-0.5, 0.5]))
    with pytest.raises(NeuroAnimatorError, match="neuroanimator:runs"):
        MujocoModel(text.format(custom='<custom><text name="neuroanimator:runs" data="controls=wobbly"/></custom>'),
                    name="bad")
    path = tmp_path / "swing.xml"
    path.write_text(text.format(custom=""))
    out = tmp_path / "periodic.npz"
    assert main(["generate", "--model", str(path), "--n", "10", "--examples", "200", "--run-seconds", "1",
                 "--control-families", "periodic", "--out", str(out)]) == 0
    assert Dataset.load(out).metadata["sampling"]["control_families"] == ["periodic"]
    assert main(["generate", "--model", str(path), "--n", "10", "--examples", "200", "--control-families",
                 "smooth,jumpy", "--out", str(tmp_path / "bad.npz")]) != 0
    assert not (tmp_path / "bad.npz").exists()
