"""Physical models: MuJoCo against `mj_step`, the registry, the lander and truck, the mass-spring dolphin."""

import json
import warnings
from importlib import resources

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from helpers import travelling_wave

from neuroanimator import NeuroAnimatorError
from neuroanimator.physics import (
    LANDER_REST_HEIGHT,
    NODES,
    DolphinModel,
    MujocoModel,
    TZero,
    hold,
    load_model,
    model_names,
    wrap_angle_differences,
)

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
    shipped = {"pendulum-passive": (6, 0, 0), "pendulum-active": (6, 0, 3), "pendulum-force": (6, 3, 3),
               "lander": (13, 0, 4), "truck": (19, 0, 2), "dolphin": (138, 0, 6)}
    assert set(shipped) <= set(model_names())  # with any plugin's models that other tests registered
    sizes = {name: (m.layout.state.size, m.layout.force.size, m.layout.control.size)
             for name in shipped for m in [load_model(name)]}
    assert sizes == shipped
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


def test_layouts_are_derived_from_the_models(lander, truck):
    assert lander.layout.state.size == 13 and lander.layout.frame.root == (0, 3, 7, 10)
    assert lander.layout.quaternion_indices == (3,) and lander.layout.control.size == 4
    # truck: wheel angles left out (round wheels), their spin rates kept; the limited steering
    # hinge is a plain value, not a wrapped angle
    assert truck.layout.state.size == 19 and "wheel_fl" not in truck.layout.state.names
    assert "wheel_fl.vel" in truck.layout.state.names and truck.layout.angle_indices == ()
    assert truck.layout.control.names == ("drive", "steering_rate")
    assert isinstance(load_model("pendulum-active").layout.frame, TZero)


def test_non_unit_quaternion_is_normalised_with_a_warning_and_zero_refused(lander):
    s0 = lander.sample_initial_states(np.random.default_rng(6), 1)
    scaled = s0.copy()
    scaled[0, 3:7] *= 1.5
    with pytest.warns(UserWarning, match="not unit length"):
        out = lander.simulate(scaled, np.zeros((1, 5, 4)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(out, lander.simulate(s0, np.zeros((1, 5, 4))), atol=1e-9)
    zero = s0.copy()
    zero[0, 3:7] = 0
    with pytest.raises(NeuroAnimatorError, match="zero quaternion"):
        lander.simulate(zero, np.zeros((1, 5, 4)))
    with pytest.raises(NeuroAnimatorError, match=r"shape \(batch, 13\)"):
        lander.simulate(s0[:, :12], np.zeros((1, 5, 4)))


def test_landing_starts_are_low_and_gentle(lander):
    """The `landing` starts: half the runs low over the ground (standing height to 2 m above),
    nearly upright and slow; the rest the flight starts. An unknown name is a one-line error."""
    rng = np.random.default_rng(0)
    flight = lander.sample_initial_states(rng, 2000)
    landing = lander.sample_initial_states(rng, 2000, starts="landing")
    # flight starts are 2-10 m up; below 2 m (0.9 m of the low starts' 2 m) only low ones
    low = landing[:, 2] < 2.0
    assert np.all(flight[:, 2] >= 2.0) and 0.15 < low.mean() < 0.3
    assert np.all(landing[:, 2] >= LANDER_REST_HEIGHT) and np.all(np.abs(landing[low, 9]) <= 1.0)
    assert np.all(np.abs(landing[low, 7:9]) <= 0.5) and np.all(np.abs(landing[low, 10:13]) <= 0.1)
    np.testing.assert_allclose(np.linalg.norm(landing[:, 3:7], axis=1), 1.0, atol=1e-12)
    with pytest.raises(NeuroAnimatorError, match="no 'gentle' starts"):
        lander.sample_initial_states(rng, 10, starts="gentle")


def _params(**changes):
    params = json.loads(resources.files("neuroanimator.physics").joinpath("assets", "dolphin.json").read_text())
    for key, value in changes.items():
        section, _, field = key.partition("__")
        if field:
            params[section][field] = value
        else:
            params[section] = value
    return params


def _vacuum(**changes):
    water = {k: 0.0 for k in ("quadratic", "linear", "fluke_quadratic", "fluke_linear")}
    return _params(water=water, **changes)


def _masses(model):
    return model.structure.masses


def _centre(model, states):
    x = states[..., : 3 * NODES].reshape(*states.shape[:-1], NODES, 3)
    m = _masses(model)
    return np.einsum("...nk,n->...k", x, m) / m.sum()


def _momentum(model, states):
    v = states[..., 3 * NODES :].reshape(*states.shape[:-1], NODES, 3)
    return np.einsum("...nk,n->...k", v, _masses(model))


def test_structure_and_layout(dolphin):
    s = dolphin.structure
    assert dolphin.layout.state.size == 138 and dolphin.layout.control.size == 6 and dolphin.layout.force.size == 0
    assert s.rest_positions.shape == (NODES, 3) and len(s.segments) == 6
    assert sorted(i for seg in s.segments for i in seg) == list(range(NODES))  # each node in one segment
    assert set(s.muscle[s.muscle >= 0]) == set(range(6))
    # The body's faces close a surface, consistently oriented (every edge once each way),
    # pointing outwards (the divergence theorem gives a positive volume).
    edges = [(f[k], f[(k + 1) % 3]) for f in s.body_faces.tolist() for k in range(3)]
    assert len(set(edges)) == len(edges) and all((b, a) in set(edges) for a, b in edges)
    x = s.rest_positions
    p0, p1, p2 = (x[s.body_faces[:, k]] for k in range(3))
    volume = np.sum(np.einsum("fk,fk->f", p0, np.cross(p1, p2))) / 6
    assert volume > 0.05


def test_rest_stays_at_rest(dolphin):
    s0 = dolphin.rest_state(position=(2.0, -1.0, 0.5), heading=0.7)
    out = dolphin.simulate(s0[None], np.zeros((1, 300, 6)))[0]
    assert np.max(np.abs(out[-1] - s0)) < 1e-4  # float32: rest lengths and positions round at ~1e-7


def test_integrator_converges_at_first_order():
    """Linearised backward Euler is first order: halving dt halves the error against a
    small-dt reference (in a vacuum, from a deformed body, over 0.2 s)."""
    rng = np.random.default_rng(0)
    base = DolphinModel(_vacuum())
    s0 = base.rest_state()
    s0[: 3 * NODES] += rng.normal(scale=0.02, size=3 * NODES)
    seconds = 0.2

    def final(dt):
        model = DolphinModel(_vacuum(dt=dt))
        steps = round(seconds / dt)
        return model.simulate(s0[None], np.full((1, steps, 6), 0.3))[0, -1, : 3 * NODES]

    reference = final(0.00002)
    # the stiffest springs ring at ~70 rad/s: the asymptotic regime needs dt well below 1/70 s
    errors = [np.max(np.abs(final(dt) - reference)) for dt in (0.001, 0.0005, 0.00025)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert errors[0] > errors[1] > errors[2]
    for r in ratios:
        assert 1.6 < r < 2.6, (errors, ratios)  # order 1: ratio 2


def test_free_body_conserves_momentum_and_does_not_gain_energy():
    """No water, no damping: internal forces come in equal and opposite pairs, so linear
    momentum is constant and the centre of mass drifts in a straight line; the implicit step
    never adds energy."""
    model = DolphinModel(_vacuum(springs=dict(_params()["springs"], structural_damping=0.0, cross_damping=0.0,
                                              muscle_damping=0.0)))
    rng = np.random.default_rng(1)
    s0 = model.rest_state()
    s0[: 3 * NODES] += rng.normal(scale=0.02, size=3 * NODES)
    s0[3 * NODES :] = rng.normal(scale=0.3, size=3 * NODES) + np.tile([0.5, -0.2, 0.1], NODES)
    out = model.simulate(s0[None], np.zeros((1, 500, 6)))[0]
    p0 = _momentum(model, s0)
    np.testing.assert_allclose(_momentum(model, out), np.broadcast_to(p0, (500, 3)), atol=2e-3 * np.abs(p0).max())
    t = np.arange(1, 501) * model.dt
    drift = _centre(model, s0) + t[:, None] * p0 / _masses(model).sum()
    np.testing.assert_allclose(_centre(model, out), drift, atol=2e-3)

    def energy(states):
        v = states[..., 3 * NODES :].reshape(-1, NODES, 3)
        kinetic = 0.5 * np.einsum("bnk,n->b", v**2, _masses(model))
        x = states[..., : 3 * NODES].reshape(-1, NODES, 3)
        s = model.structure
        length = np.linalg.norm(x[:, s.springs[:, 1]] - x[:, s.springs[:, 0]], axis=-1)
        return kinetic + 0.5 * np.sum(s.stiffness * (length - s.rest_lengths) ** 2, axis=-1)

    e = energy(np.concatenate([s0[None], out]))
    assert np.all(np.diff(e) <= 1e-3 * e[0])  # never gains
    # Backward Euler damps the stiff vibrations away (numerical dissipation at dt = 0.01 s),
    # but never the drift: the centre of mass keeps its kinetic energy, |P|^2 / 2M.
    drift_energy = 0.5 * np.sum(p0**2) / _masses(model).sum()
    assert drift_energy * (1 - 1e-3) <= e[-1] < e[0]


def test_swims_forward_under_a_travelling_wave_and_not_without(dolphin):
    for heading in (0.0, 2.0):
        s0 = dolphin.rest_state(heading=heading)
        forward = np.array([np.cos(heading), np.sin(heading), 0.0])
        swim = dolphin.simulate(s0[None], travelling_wave(dolphin, 10.0))[0]
        moved = _centre(dolphin, swim[-1]) - _centre(dolphin, s0)
        assert moved @ forward > 3.0, moved  # metres in 10 s
        still = dolphin.simulate(s0[None], np.zeros((1, 1000, 6)))[0]
        assert np.linalg.norm(_centre(dolphin, still[-1]) - _centre(dolphin, s0)) < 1e-4


def test_coasts_to_rest(dolphin):
    """Released at 1 m/s without muscles the water slows it monotonically, below 10% of its
    speed within 60 s (drag vanishes with speed, so rest is approached, not reached)."""
    s0 = dolphin.rest_state()
    s0[3 * NODES :] = np.tile([1.0, 0.0, 0.0], NODES)
    out = dolphin.simulate(s0[None], np.zeros((1, 6000, 6)))[0]
    speed = np.linalg.norm(_momentum(dolphin, out) / _masses(dolphin).sum(), axis=-1)
    assert speed[-1] < 0.1 and np.all(np.diff(speed[::100]) <= 1e-6)


def test_regulariser_keeps_momentum_and_pulls_towards_rest_shape(dolphin):
    reg = dolphin.regulariser()
    rng = np.random.default_rng(4)
    s = dolphin.rest_state()
    s[: 3 * NODES] += rng.normal(scale=0.03, size=3 * NODES)
    s[3 * NODES :] = rng.normal(scale=0.2, size=3 * NODES)
    out = np.asarray(reg(jnp.asarray(s, jnp.float32), jnp.zeros(6)), np.float64)
    np.testing.assert_allclose(_momentum(dolphin, out), _momentum(dolphin, s), atol=1e-4)
    rest = dolphin.structure.rest_lengths
    assert np.abs(dolphin.spring_lengths(out) - rest).mean() < np.abs(dolphin.spring_lengths(s) - rest).mean()


def _gym_asset(name: str) -> str:
    from pathlib import Path

    import gymnasium

    return (Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / f"{name}.xml").read_text()


def test_a_moving_root_starts_near_its_pose_and_the_mjcf_may_say_how_near(tmp_path):
    """gymnasium's hopper, with no sampler of its own, starts near its qpos0 (not with its
    height and pitch anywhere in [-pi, pi]) and is still up 0.2 s later; `neuroanimator:starts` sets the spread, the velocity and the keyframe; fixed
    models keep the paper's releases."""
    text = _gym_asset("hopper")
    model = MujocoModel(text, name="hopper")
    rng = np.random.default_rng(0)
    states = model.sample_initial_states(rng, 200)
    names = model.layout.state.names
    height, pitch = states[:, names.index("rootz")], states[:, names.index("rooty")]
    assert np.all(np.abs(height - 1.25) <= 0.1 + 1e-12) and np.all(np.abs(pitch) <= 0.1 + 1e-12)
    assert 0.01 < np.std(states[:, model.layout.position_size:]) < 0.5  # moving, gently
    after = model.simulate(states, np.zeros((200, 100, model.layout.control.size)))[:, -1, names.index("rootz")]
    assert np.median(after) > 1.1  # 0.2 s later, unactuated, most hoppers still stand
    np.testing.assert_array_equal(model.sample_release_states(np.random.default_rng(1), 5),
                                  model.sample_initial_states(np.random.default_rng(1), 5))
    keyed = text.replace("</mujoco>", '<keyframe><key name="crouch" qpos="0 1.1 0.2 -0.5 -0.5 0.3"/></keyframe>'
                         '<custom><text name="neuroanimator:starts" data="spread=0 velocity=0 key=crouch"/></custom>'
                         "</mujoco>")
    still = MujocoModel(keyed, name="hopper-keyed").sample_initial_states(rng, 3)
    np.testing.assert_allclose(still[:, :6], np.tile([0, 1.1, 0.2, -0.5, -0.5, 0.3], (3, 1)))
    assert np.all(still[:, 6:] == 0)
    for data, match in (("spread=-1", "finite and >= 0"), ("spread=0 key=nope", "unknown keyframe"),
                        ("width=3", "must read")):
        bad = text.replace("</mujoco>", f'<custom><text name="neuroanimator:starts" data="{data}"/></custom></mujoco>')
        with pytest.raises(NeuroAnimatorError, match=match):
            MujocoModel(bad, name="bad")
    pendulum = load_model("pendulum-active").sample_release_states(rng, 100)
    assert np.all(np.abs(pendulum[:, :3]) <= np.pi / 2) and np.max(np.abs(pendulum[:, :3])) > 1.0


def test_group_scales_pool_each_state_group_in_its_own_unit():
    """Multi-step training's `scale="group"`: one scale per state group (the RMS of its
    entries'), the quaternion's four entries in the orientation group; groups stay apart."""
    from neuroanimator.physics import state_scale_by_group

    layout = load_model("truck").layout
    names = layout.state.names
    spread = np.linspace(0.001, 2.0, layout.state.size)
    pooled = state_scale_by_group(layout, spread)
    at = {name: i for i, name in enumerate(names)}
    xyz = [at["root.x"], at["root.y"], at["root.z"]]
    quaternion = [at[f"root.q{c}"] for c in "wxyz"]
    np.testing.assert_allclose(pooled[xyz], np.sqrt(np.mean(spread[xyz] ** 2)))
    np.testing.assert_allclose(pooled[quaternion], np.sqrt(np.mean(spread[quaternion] ** 2)))
    assert pooled[at["steer"]] == spread[at["steer"]]  # a group of one keeps its own
    assert len({round(float(pooled[i]), 9) for i in xyz + quaternion + [at["root.vx"]]}) == 3
