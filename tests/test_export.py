"""ONNX export of one emulator step: ONNX Runtime agrees with JAX for the paper's models, the
regularisation steps and the hierarchy are inside, the command writes a file and refuses to
overwrite it, and bad input is a one-line error."""

import argparse

import equinox as eqx
import jax
import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.cli import export as export_command
from neuroanimator.data import generate
from neuroanimator.emulator import Emulator, HierarchicalEmulator
from neuroanimator.physics import Segments, load_model
from neuroanimator.train import TrainConfig, train

# The export extra (jax2onnx, onnx, onnxruntime); without it there is nothing to test here.
pytest.importorskip("jax2onnx")
onnxruntime = pytest.importorskip("onnxruntime")
from neuroanimator.export import FORMAT_VERSION, TOLERANCE, export_onnx, read_onnx_metadata, verify_onnx

CALLS = 20  # timed calls per runtime where the latency is looked at (elsewhere 0: untimed)


def one_line_error(call, *fragments):
    with pytest.raises(NeuroAnimatorError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message, message
    for fragment in fragments:
        assert fragment in message, message
    return message


def tiny(name):
    """A small N^50 emulator of model `name` (300 examples, 3 epochs), its metadata and states."""
    model = load_model(name)
    data = generate(model, 50, 300, seed=0, progress=False)
    config = TrainConfig(hidden=8, max_epochs=3, patience=3, method="sgd-momentum", seed=0)
    emulator, meta = train(data, None, config, progress=False)
    return emulator, meta, data.arrays["states"]


@pytest.fixture(scope="module")
def free_bodies():
    return {name: tiny(name) for name in ("lander", "truck")}


@pytest.fixture(scope="module")
def dolphin_states(dolphin):
    """Dolphin states at rest, their velocities stirred so that every variable has a spread."""
    rng = np.random.default_rng(0)
    states = dolphin.sample_initial_states(rng, 200)
    states[:, states.shape[1] // 2 :] += rng.normal(0.0, 0.1, (200, states.shape[1] // 2))
    return states


def run_command(*argv):
    parser = argparse.ArgumentParser(prog="neuroanimator")
    export_command.add_parser(parser.add_subparsers())
    args = parser.parse_args(["export", *map(str, argv)])
    args.func(args)


def test_active_pendulum_step_agrees_with_jax(trained, tmp_path):
    emulator, meta, _ = trained
    path = tmp_path / "step.onnx"
    recorded = export_onnx(emulator, meta, path)
    assert recorded == read_onnx_metadata(path)
    assert recorded["model"] == "pendulum-active" and recorded["model_hash"] == meta["model_hash"]
    assert (recorded["n"], recorded["dt"], recorded["format_version"]) == (50, 0.01, FORMAT_VERSION)
    assert recorded["inputs"] == [["state", 6], ["control", 3]] and not recorded["regularised"]
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["state", "control"]
    assert all(isinstance(i.shape[0], str) for i in session.get_inputs())  # a dynamic batch axis
    for batch in (1, 7):
        zeros = {"state": np.zeros((batch, 6), np.float32), "control": np.zeros((batch, 3), np.float32)}
        out = session.run(None, zeros)
        assert out[0].shape == (batch, 6) and out[0].dtype == np.float32
    agreement = verify_onnx(emulator, path, calls=CALLS)
    assert agreement.examples == 1000 and agreement.max_relative_error <= TOLERANCE, agreement.summary()
    assert agreement.passed() and agreement.onnx_float64_error is None  # no float64 look needed
    assert agreement.onnx_latency_s > 0 and agreement.jax_latency_s > 0


@pytest.mark.parametrize("name", ["lander", "truck"])
def test_free_body_steps_agree_with_jax(free_bodies, name, tmp_path):
    emulator, meta, states = free_bodies[name]
    path = tmp_path / f"{name}.onnx"
    assert export_onnx(emulator, meta, path)["inputs"] == [["state", emulator.layout.state.size],
                                                           ["control", emulator.layout.control.size]]
    # A dataset's states; the lander's also from its normalisation statistics.
    for drawn in (states, None) if name == "lander" else (states,):
        agreement = verify_onnx(emulator, path, states=drawn, calls=0)
        assert agreement.passed(), agreement.summary()
        for variable, (error, step) in agreement.over_tolerance().items():
            assert error > agreement.tolerance and 0 < step < 1, variable
    if name == "truck":
        # The entries of the local rotation of second order in the tilt of a truck on flat
        # ground vary by a few 1e-6: computed centred and heading-free they keep their own
        # precision, so they stay inputs of unit spread, and no input's float32 rounding
        # reaches 1e-4 of its spread (where the plain matrix gave 1-10%).
        std = np.asarray(emulator.sigma_state.std)
        assert np.all(std[[0, 1, 4, 8]] < 1e-4) and std[3] == 1.0, std[:9]  # [3]: the heading's, 0
        scaled = std != 1.0
        assert np.all(emulator.input_rounding(states)[scaled] < 1e-4 * std[scaled])


def test_dolphin_regularisation_steps_are_inside(dolphin, dolphin_states, tmp_path):
    emulator = Emulator.create(dolphin.layout, 50, dolphin.dt, key=jax.random.PRNGKey(0))
    regularised = emulator.with_regulariser(dolphin.regulariser())
    path = tmp_path / "dolphin.onnx"
    meta = {"model": dolphin.name, "model_hash": dolphin.content_hash}
    assert export_onnx(regularised, meta, path)["regularised"]
    agreement = verify_onnx(regularised, path, states=dolphin_states, calls=0)
    assert agreement.passed(), agreement.summary()
    one_line_error(lambda: verify_onnx(emulator, path, states=dolphin_states), "regularisation")
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    s, u = dolphin_states[:8].astype(np.float32), np.full((8, 6), 0.5, np.float32)
    plain = np.asarray(jax.jit(jax.vmap(emulator.step))(s, u, np.zeros((8, 0), np.float32)))
    assert np.abs(session.run(None, {"state": s, "control": u})[0] - plain).max() > 1e-4  # the steps act


def test_hierarchical_step_agrees_with_jax(dolphin, dolphin_states, tmp_path):
    # One of the dolphin's six segments keeps the export short (the exporter's time grows with
    # the square of the step's size); the step's code is the same for any number of them.
    whole = dolphin.segments()
    one = Segments(whole.nodes[:1], whole.triads[:1], 1)
    emulator = HierarchicalEmulator.create(dolphin.layout, one, 50, dolphin.dt, global_hidden=8, local_hidden=8,
                                           key=jax.random.PRNGKey(0))
    path = tmp_path / "hierarchy.onnx"
    meta = {"model": dolphin.name, "model_hash": dolphin.content_hash}
    assert export_onnx(emulator, meta, path)["emulator"] == "hierarchical"
    agreement = verify_onnx(emulator, path, states=dolphin_states, calls=0)
    assert agreement.passed(), agreement.summary()
    one_line_error(lambda: verify_onnx(emulator, path), "needs states")


class _Callback(eqx.Module):
    """Regularisation steps through a host callback, which has no ONNX counterpart."""

    def __call__(self, state, control):
        return jax.pure_callback(np.asarray, jax.ShapeDtypeStruct(state.shape, state.dtype), state,
                                 vmap_method="sequential")


def test_what_cannot_be_exported_is_refused_in_one_line(trained, tmp_path):
    emulator, meta, _ = trained
    path = tmp_path / "step.onnx"
    one_line_error(lambda: export_onnx(emulator.with_regulariser(_Callback()), meta, path), "cannot export")
    one_line_error(lambda: export_onnx(emulator, {"model": "pendulum-active"}, path), "model_hash")
    one_line_error(lambda: export_onnx(emulator, {**meta, "n": 25}, path), "another emulator")
    assert not path.exists() and not list(tmp_path.iterdir())


def test_command_writes_the_step_and_refuses_to_overwrite(trained, tmp_path, capsys):
    _, _, checkpoint = trained
    out = tmp_path / "models" / "step.onnx"
    run_command("--checkpoint", checkpoint, "--format", "onnx", "--out", out, "--verify")
    printed = capsys.readouterr().out
    assert f"wrote {out}" in printed and "ONNX Runtime vs JAX on 1000 inputs" in printed
    assert read_onnx_metadata(out)["model"] == "pendulum-active"
    before = out.read_bytes()
    one_line_error(lambda: run_command("--checkpoint", checkpoint, "--out", out), "exists", "--overwrite")
    assert out.read_bytes() == before
    run_command("--checkpoint", checkpoint, "--out", out, "--overwrite")
    one_line_error(lambda: run_command("--checkpoint", checkpoint, "--out", tmp_path / "r.onnx", "--regularise"),
                   "no regularisation steps")
    one_line_error(lambda: run_command("--checkpoint", checkpoint, "--out", tmp_path / "d.onnx", "--data", checkpoint),
                   "--verify")
    with pytest.raises(SystemExit):
        run_command("--checkpoint", checkpoint, "--format", "tflite", "--out", tmp_path / "x")


def test_bad_input_is_a_one_line_error(dataset_file, trained, tmp_path):
    out = tmp_path / "step.onnx"
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a checkpoint at all")
    one_line_error(lambda: run_command("--checkpoint", junk, "--out", out), str(junk))
    one_line_error(lambda: run_command("--checkpoint", dataset_file, "--out", out), "dataset")
    one_line_error(lambda: run_command("--checkpoint", tmp_path / "none.npz", "--out", out), "not found")
    assert not out.exists()
    one_line_error(lambda: read_onnx_metadata(junk), "not an ONNX model")
    emulator, _, _ = trained
    one_line_error(lambda: verify_onnx(emulator, junk), "not an ONNX model")


def test_bench_ecosystem_measures_environments_and_the_onnx_step(tmp_path):
    pytest.importorskip("gymnasium")
    import json

    from neuroanimator.bench import BenchOptions, run_ecosystem

    options = BenchOptions(models=("pendulum-active",), super_steps=(50,), out=tmp_path, report=tmp_path / "B.md",
                           overrides={"examples": 300, "hidden": 8, "max_epochs": 2}, command="test", progress=False)
    result = run_ecosystem(options, num_envs=8, onnx_inputs=50)
    row = result["rows"][0]
    assert row["model"] == "pendulum-active" and row["task"] == "pendulum-reach"
    vector = row["envs"]["vector"]
    assert vector["trajectories"] == 8 and vector["env"]["env_steps_per_second"] > 0
    assert vector["env"]["simulated_seconds_per_second"] == pytest.approx(
        vector["env"]["env_steps_per_second"] * row["envs"]["dt"])
    onnx = row["onnx"]
    assert onnx["examples"] == 50 and onnx["within_tolerance"] and onnx["max_relative_error"] <= TOLERANCE
    assert read_onnx_metadata(onnx["path"])["model"] == "pendulum-active"
    assert json.loads((tmp_path / "ecosystem.json").read_text())["rows"][0]["onnx"]["bytes"] == onnx["bytes"]
    assert "## Gymnasium environments and ONNX export" in (tmp_path / "B.md").read_text()
