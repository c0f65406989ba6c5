"""Every MJCF file that gymnasium ships, not only the zoo's three, goes through what a user
gets from `--model FILE.xml`: the root kind `T_0` is derived for, starts inside the joint
ranges, controls inside `ctrlrange`, data sampled, and an emulator trained and rolled out, the
same wherever along x its root starts."""

import pathlib

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from neuroanimator.data import generate, suggested_super_step
from neuroanimator.physics import load_model
from neuroanimator.train import TrainConfig, train

gymnasium = pytest.importorskip("gymnasium")
ASSETS = pathlib.Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets"

# The root `T_0` takes off: a free body, planar slides (and a vertical hinge), or none (the world
# frame: a fixed base, or slides with limits, as the inverted pendulum's cart).
FRAMES = {
    "ant": "free-body", "humanoid": "free-body", "humanoidstandup": "free-body",
    "half_cheetah": "planar", "hopper": "planar", "walker2d": "planar", "walker2d_v5": "planar",
    "swimmer": "planar", "point": "planar",
    "inverted_pendulum": "world", "inverted_double_pendulum": "world", "reacher": "world", "pusher": "world",
    "pusher_v5": "world",
}
FILES = sorted(ASSETS.glob("*.xml"))


def test_every_shipped_file_is_listed():
    # a new gymnasium file gets a row above, so that it is checked too
    assert {p.stem for p in FILES} == set(FRAMES)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_a_gymnasium_file_from_its_starts_to_an_emulated_rollout(path, tmp_path):
    model = load_model(str(path))
    m, layout = model.mjmodel, model.layout
    assert layout.frame.kind == FRAMES[path.stem]

    rng = np.random.default_rng(0)
    qpos = model.qpos(model.sample_initial_states(rng, 64))
    for j in np.flatnonzero(m.jnt_limited):
        if int(m.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            q = qpos[:, m.jnt_qposadr[j]]
            assert np.all((q >= m.jnt_range[j, 0] - 1e-9) & (q <= m.jnt_range[j, 1] + 1e-9)), m.joint(j).name
    u = model.typical_controls(rng, 4, 50, model.dt)
    limited = m.actuator_ctrllimited.astype(bool)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    assert np.all((u[..., limited] >= lo[limited]) & (u[..., limited] <= hi[limited]))

    n = suggested_super_step(model)
    data = generate(model, n, 96, seed=0, progress=False, run_seconds=1.0)
    assert np.isfinite(data.arrays["states"]).all() and np.isfinite(data.arrays["next_states"]).all()
    emulator = train(data, tmp_path / "emulator.npz", TrainConfig(hidden=8, max_epochs=1), progress=False)[0]
    state = jnp.asarray(data.arrays["states"][0], jnp.float32)
    controls = jnp.asarray(data.arrays["controls"][:3], jnp.float32)
    out = np.array(emulator.rollout(state, controls))
    assert out.shape == (3, layout.state.size) and np.isfinite(out).all()
    if layout.frame.kind != "world":  # `T_0`: the same motion 7 m along x emulates the same, shifted
        x = layout.frame.position if layout.frame.kind == "free-body" else layout.frame.slides[0]
        shifted = np.asarray(emulator.rollout(state.at[x].add(7.0), controls))
        out[:, x] += 7.0
        np.testing.assert_allclose(shifted, out, atol=1e-4)
