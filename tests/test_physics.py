"""The MuJoCo-backed physical model against MuJoCo's own step function."""

import mujoco
import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.physics import hold, load_model, model_names, wrap_angle_differences

# `mujoco.rollout` runs the same C `mj_step` as the reference loop, so the two must agree to
# the last bits; a looser bound would hide a wrong state layout or control mapping.
MJ_STEP_TOLERANCE = 1e-12


def _reference(model, s0, controls, forces):
    m = model.mjmodel
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = s0[: m.nq], s0[m.nq :]
    out = []
    for t in range(controls.shape[0]):
        d.ctrl[:] = controls[t]
        d.xfrc_applied[:] = 0
        for i, force in enumerate(model.forces):
            d.xfrc_applied[force.body, :3] = forces[t, i] * np.asarray(force.direction)
        mujoco.mj_step(m, d)
        out.append(np.concatenate([d.qpos, d.qvel]))
    return np.array(out)


@pytest.mark.parametrize("name", ["pendulum-passive", "pendulum-active", "pendulum-force"])
def test_batched_simulation_agrees_with_mj_step(name, rng):
    model = load_model(name)
    lay = model.layout
    s0 = model.sample_initial_states(rng, 3)
    u = rng.uniform(lay.control.low, lay.control.high, size=(3, 150, lay.control.size)) if lay.control.size else None
    f = rng.uniform(lay.force.low, lay.force.high, size=(3, 150, lay.force.size)) if lay.force.size else None
    states = model.simulate(s0, u, f, steps=150)
    assert states.shape == (3, 150, 6)
    for b in range(3):
        ub = u[b] if u is not None else np.zeros((150, 0))
        fb = f[b] if f is not None else np.zeros((150, 0))
        np.testing.assert_allclose(states[b], _reference(model, s0[b], ub, fb), atol=MJ_STEP_TOLERANCE, rtol=0)


def test_pendulum_layouts_match_the_paper():
    sizes = {name: (m.layout.state.size, m.layout.force.size, m.layout.control.size)
             for name in model_names() for m in [load_model(name)]}
    assert sizes == {"pendulum-passive": (6, 0, 0), "pendulum-active": (6, 0, 3), "pendulum-force": (6, 3, 3),
                     "lander": (13, 0, 4), "truck": (19, 0, 2), "dolphin": (138, 0, 6)}
    m = load_model("pendulum-force")
    assert m.dt == 0.01
    assert m.layout.angle_indices == (0, 1, 2)
    assert m.layout.control.low == (-1.0,) * 3 and m.layout.control.high == (1.0,) * 3
    assert m.layout.force.low == (-2.0,) * 3 and m.layout.force.high == (2.0,) * 3
    assert np.allclose(m.mjmodel.body_mass[2:], 1.0) and np.allclose(m.mjmodel.dof_damping, 0.3)


def test_external_force_pushes_the_pendulum(rng):
    """A horizontal push on the bottom link from rest moves the pendulum in the push direction."""
    m = load_model("pendulum-force")
    s0 = np.zeros((1, 6))
    f = np.zeros((1, 20, 3))
    f[..., 2] = 2.0
    states = m.simulate(s0, np.zeros((1, 20, 3)), f)
    # A positive rotation about +y takes a hanging link towards -x, so a +x push on the
    # bottom link swings the top joint negative.
    assert states[0, -1, 0] < -1e-3


def test_damping_brings_a_passive_pendulum_to_rest():
    m = load_model("pendulum-passive")
    s0 = np.array([[1.0, -0.5, 0.3, 0.0, 0.0, 0.0]])
    states = m.simulate(s0, steps=6000)
    speed = np.abs(states[0, :, 3:]).max(axis=1)
    # The slowest mode keeps swinging for a while; over 60 s its speed falls by > 10x.
    assert speed[-500:].max() < 0.1 * speed[:500].max()
    assert np.abs(wrap_angle_differences(m.layout, states[0, -1, :3])).max() < 0.1


def test_hold_repeats_each_super_step_input():
    u = np.arange(6.0).reshape(1, 3, 2)
    held = hold(u, 4)
    assert held.shape == (1, 12, 2)
    assert (held[0, 4:8] == u[0, 1]).all()


def test_wrap_angle_differences_only_wraps_angles(active_model):
    d = np.array([2 * np.pi + 0.1, -2 * np.pi - 0.2, np.pi, 7.0, -7.0, 0.0])
    w = wrap_angle_differences(active_model.layout, d)
    np.testing.assert_allclose(w, [0.1, -0.2, np.pi, 7.0, -7.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    "bad, message",
    [
        ("pendulum-nope", "unknown model"),
        ("/nonexistent/model.xml", "not found"),
    ],
)
def test_bad_model_names(bad, message):
    with pytest.raises(NeuroAnimatorError, match=message):
        load_model(bad)


def test_malformed_mjcf_reports_the_parser_message(tmp_path):
    path = tmp_path / "broken.xml"
    path.write_text("<mujoco>\n  <worldbody>\n    <body><geom type='sphere' size='0.1'/>\n</mujoco>\n")
    with pytest.raises(NeuroAnimatorError, match="cannot load MJCF") as info:
        load_model(str(path))
    assert "\n" not in str(info.value)


def test_any_mjcf_file_is_a_model(tmp_path, rng):
    path = tmp_path / "slider.xml"
    path.write_text(
        "<mujoco><worldbody><body><joint name='s' type='slide' axis='1 0 0' damping='1'/>"
        "<geom type='box' size='.1 .1 .1' mass='1'/></body></worldbody>"
        "<actuator><motor joint='s' ctrlrange='-1 1'/></actuator></mujoco>"
    )
    m = load_model(str(path))
    assert m.layout.state.names == ("s", "s.vel") and m.layout.angle_indices == ()
    out = m.simulate(np.zeros((2, 2)), np.ones((2, 10, 1)))
    assert (out[:, -1, 1] > 0).all()


def test_inputs_with_nan_or_wrong_shape_are_refused(active_model):
    s0 = np.zeros((1, 6))
    with pytest.raises(NeuroAnimatorError, match="NaN"):
        active_model.simulate(np.full((1, 6), np.nan), np.zeros((1, 5, 3)))
    with pytest.raises(NeuroAnimatorError, match="NaN"):
        active_model.simulate(s0, np.full((1, 5, 3), np.inf))
    with pytest.raises(NeuroAnimatorError, match="shape"):
        active_model.simulate(s0, np.zeros((1, 5, 2)))
    with pytest.raises(NeuroAnimatorError, match="shape"):
        active_model.simulate(np.zeros((1, 5)), np.zeros((1, 5, 3)))
