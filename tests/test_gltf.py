"""glTF export: body positions read back from the `.glb` match the frames they came from."""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import numpy as np
import pygltflib
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator._io import load
from neuroanimator.gltf import check_available, read_glb_body_positions, read_glb_metadata, write_glb
from neuroanimator.physics import NODES, load_model

TOLERANCE = 1e-6  # m; keyframes are float32


def mujoco_positions(model, frames) -> np.ndarray:
    """World positions `(frames, nbody, 3)` of every body, by forward kinematics."""
    data = mujoco.MjData(model.mjmodel)
    out = []
    for q in model.qpos(frames):
        data.qpos[:] = q
        mujoco.mj_kinematics(model.mjmodel, data)
        out.append(data.xpos.copy())
    return np.asarray(out)


def assert_round_trip(model, path, views: dict[str, np.ndarray]) -> None:
    back = read_glb_body_positions(path)
    bodies = read_glb_metadata(path)["bodies"]
    assert set(back) == set(views)
    for view, frames in views.items():
        expected = mujoco_positions(model, frames)[:, 1:]
        got = np.stack([back[view][b] for b in bodies], axis=1)
        assert got.shape == expected.shape
        assert np.abs(got - expected).max() <= TOLERANCE


def test_emulate_gltf_round_trip(trained, tmp_path):
    _, _, checkpoint = trained
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "neuroanimator", "emulate", "--checkpoint", str(checkpoint),
                             "--seconds", "2", "--no-video", "--gltf", "--out", str(out)],
                            capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"]["gltf"] == str(out / "emulation.glb") and "video" not in summary["files"]
    arrays, _ = load(out / "trajectories.npz", "trajectories")
    model = load_model("pendulum-active")
    assert_round_trip(model, out / "emulation.glb",
                      {"physical": arrays["physical_frames"], "emulated": arrays["emulated_frames"]})
    meta = read_glb_metadata(out / "emulation.glb")
    assert (meta["model"], meta["model_hash"], meta["n"], meta["fps"]) == (model.name, model.content_hash, 50, 30.0)
    assert meta["frames"] == len(arrays["physical_frames"]) == 61
    assert meta["offsets"][1] != [0.0, 0.0, 0.0]  # the emulation stands beside the physical model


def test_twenty_seconds_of_pendulum_fit_in_a_megabyte(active_model, tmp_path):
    rng = np.random.default_rng(0)
    every = round(1 / 30 / active_model.dt)
    steps = 20 * 30 * every
    u = np.zeros((1, steps, active_model.layout.control.size))
    trajectory = active_model.simulate(active_model.sample_release_states(rng, 1), u, steps=steps)[0]
    frames = trajectory[every - 1 :: every]
    path = write_glb(active_model, frames, frames[::-1].copy(), tmp_path / "a.glb", fps=30, n=50)
    assert len(frames) == 600 and path.stat().st_size <= 1_000_000
    gltf = pygltflib.GLTF2.load_from_bytes(path.read_bytes())
    assert gltf.asset.version == "2.0" and len(gltf.animations) == 1
    times = gltf.accessors[gltf.animations[0].samplers[0].input]
    assert times.count == 600 and times.max[0] == pytest.approx(599 / 30)


@pytest.mark.parametrize("name", ["truck", "lander"])
def test_free_body_round_trip(name, tmp_path):
    model = load_model(name)
    frames = model.sample_release_states(np.random.default_rng(1), 5)
    path = write_glb(model, frames, frames[::-1].copy(), tmp_path / "f.glb", fps=30)
    assert_round_trip(model, path, {"physical": frames, "emulated": frames[::-1]})
    gltf = pygltflib.GLTF2.load_from_bytes(path.read_bytes())
    names = {node.name for node in gltf.nodes}
    assert not any("flame:" in n or "contact_" in n for n in names)  # indicators and collision-only geoms


def test_dolphin_round_trip(dolphin, tmp_path):
    rng = np.random.default_rng(2)
    frames = dolphin.sample_initial_states(rng, 4)
    path = write_glb(dolphin, frames, frames + 0.01, tmp_path / "d.glb", fps=10)
    back = read_glb_body_positions(path)
    for view, states in (("physical", frames), ("emulated", frames + 0.01)):
        nodes = states[:, : 3 * NODES].reshape(len(states), NODES, 3)
        got = np.stack([back[view][f"node{i}"] for i in range(NODES)], axis=1)
        assert np.abs(got - nodes).max() <= TOLERANCE
    gltf = pygltflib.GLTF2.load_from_bytes(path.read_bytes())
    assert len(gltf.skins) == 2 and all(len(skin.joints) == NODES for skin in gltf.skins)


def test_bad_frames_are_refused(active_model, tmp_path):
    frames = np.zeros((3, active_model.layout.state.size))
    with pytest.raises(NeuroAnimatorError, match="differ in number"):
        write_glb(active_model, frames, frames[:2], tmp_path / "x.glb", fps=30)
    with pytest.raises(NeuroAnimatorError, match="shape"):
        write_glb(active_model, frames[:, :2], None, tmp_path / "x.glb", fps=30)
    assert not (tmp_path / "x.glb").exists()


def test_missing_extra_is_named(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygltflib", None)
    with pytest.raises(NeuroAnimatorError, match="gltf extra"):
        check_available()


def test_goal_markers_in_every_view(tmp_path):
    """A ghost pose stands at the goal's body positions in each view; spots and arrows are
    static meshes there too, and the bounds a viewer frames hold them."""
    from neuroanimator.control import get_task

    model = load_model("pendulum-active")
    frames = np.zeros((3, model.layout.state.size))
    goal = np.array([0.4, -0.2, 0.1])
    pose = get_task("pendulum-reach").markers(model, goal)
    far = get_task("truck-park").markers(load_model("truck"), np.array([9.0, -4.0, 1.0]))
    path = write_glb(model, frames, frames, tmp_path / "a.glb", fps=10, markers=(*pose, *far))
    gltf = pygltflib.GLTF2.load(str(path))
    meta = read_glb_metadata(path)
    expected = mujoco_positions(model, np.concatenate([goal, np.zeros(3)])[None])[0]
    for view in ("physical", "emulated"):
        for b, body in enumerate(meta["bodies"], start=1):
            ghost = [n for n in gltf.nodes if n.name == f"{view}/goal0/{body}"]
            assert len(ghost) == 1
            assert np.abs(np.array(ghost[0].translation) - expected[b]).max() <= TOLERANCE
        groups = [n for n in gltf.nodes if n.name == view]
        assert len([c for c in groups[0].children if gltf.nodes[c].name.startswith("goal/")]) == 2
    assert [m["kind"] for m in meta["markers"]] == ["pose", "spot", "arrow"]
    assert meta["bounds"]["max"][0] >= 9.0 + 2.4 * np.cos(1.0) - 1e-6 and meta["bounds"]["min"][1] <= -4.0
    static = {c.target.node for a in gltf.animations for c in a.channels}
    assert not static & {i for i, n in enumerate(gltf.nodes) if "goal" in (n.name or "")}  # markers never move
