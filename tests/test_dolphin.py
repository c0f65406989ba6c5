"""The deformable dolphin's physics: structure, integrator, conservation, swimming."""

import json
from importlib import resources

import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.physics import NODES, DolphinModel, every_super_step, load_model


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


def _wave(model, seconds, frequency=0.5, lag=1.2):
    t = np.arange(round(seconds / model.dt)) * model.dt
    u = np.zeros((len(t), 6))
    for half, delay in ((0, 0.0), (1, lag)):
        wave = np.sin(2 * np.pi * frequency * t - delay)
        u[:, 3 * half] = 0.5 * (1 + wave)
        u[:, 3 * half + 1] = u[:, 3 * half + 2] = 0.5 * (1 - wave)
    return u[None]


def _masses(model):
    return model.structure.masses


def _centre(model, states):
    x = states[..., : 3 * NODES].reshape(*states.shape[:-1], NODES, 3)
    m = _masses(model)
    return np.einsum("...nk,n->...k", x, m) / m.sum()


def _momentum(model, states):
    v = states[..., 3 * NODES :].reshape(*states.shape[:-1], NODES, 3)
    return np.einsum("...nk,n->...k", v, _masses(model))


@pytest.fixture(scope="module")
def dolphin():
    return load_model("dolphin")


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
        swim = dolphin.simulate(s0[None], _wave(dolphin, 10.0))[0]
        moved = _centre(dolphin, swim[-1]) - _centre(dolphin, s0)
        assert moved @ forward > 3.0, moved  # metres in 10 s
        still = dolphin.simulate(s0[None], np.zeros((1, 1000, 6)))[0]
        assert np.linalg.norm(_centre(dolphin, still[-1]) - _centre(dolphin, s0)) < 1e-4


def test_forward_distance_is_travel_along_the_body_axis(dolphin):
    """The bench's forward distance (`bench._dolphin.swum`) counts travel along the body's own
    forward axis, wherever it points: 1 m ahead, a quarter turn on the spot, 1 m ahead again
    is 2 m swum (and 1 m along the start heading); 1 m sideways is none."""
    from neuroanimator.bench._dolphin import swum

    centre = dolphin.centre_of_mass(dolphin.rest_state())

    def body(place, heading):
        turn = np.array([[np.cos(heading), -np.sin(heading), 0], [np.sin(heading), np.cos(heading), 0], [0, 0, 1]])
        return dolphin.rest_state(position=np.asarray(place) - turn @ centre, heading=heading)

    ahead = [body((0.1 * i, 0, 0), 0.0) for i in range(11)]
    turned = [body((1.0, 0.1 * i, 0), np.pi / 2) for i in range(11)]
    path = np.stack(ahead + turned)[None]
    assert swum(dolphin, path)[0] == pytest.approx(2.0, abs=1e-5)
    assert dolphin.centre_of_mass(path[0, -1]) @ np.array([1.0, 0, 0]) == pytest.approx(1.0, abs=1e-5)
    sideways = np.stack([body((0, 0.1 * i, 0), 0.0) for i in range(11)])[None]
    assert swum(dolphin, sideways)[0] == pytest.approx(0.0, abs=1e-5)


def test_coasts_to_rest(dolphin):
    """Released at 1 m/s without muscles the water slows it monotonically, below 10% of its
    speed within 60 s (drag vanishes with speed, so rest is approached, not reached)."""
    s0 = dolphin.rest_state()
    s0[3 * NODES :] = np.tile([1.0, 0.0, 0.0], NODES)
    out = dolphin.simulate(s0[None], np.zeros((1, 6000, 6)))[0]
    speed = np.linalg.norm(_momentum(dolphin, out) / _masses(dolphin).sum(), axis=-1)
    assert speed[-1] < 0.1 and np.all(np.diff(speed[::100]) <= 1e-6)


def test_hierarchy_round_trips_the_state(dolphin):
    """Segment frames and local coordinates describe the state exactly: composing them back
    gives the state, and applying the true frame change gives the next frames."""
    import jax
    import jax.numpy as jnp

    from neuroanimator.emulator import HierarchicalEmulator

    e = HierarchicalEmulator.create(dolphin.layout, dolphin.segments(), 50, dolphin.dt, key=jax.random.PRNGKey(0))
    rng = np.random.default_rng(3)
    s0 = dolphin.sample_initial_states(rng, 1)
    out = dolphin.simulate(s0, _wave(dolphin, 1.0))[0]
    a, b = jnp.asarray(out[40], jnp.float32), jnp.asarray(out[99], jnp.float32)
    frames = e.frames(a)
    np.testing.assert_allclose(np.asarray(e.compose(e.local_inputs(a, frames), frames)), out[40], atol=2e-4)
    moved = e.apply_frame_change(a, frames, e.frame_targets(a, frames, e.frames(b)))
    for (c, r, vc, w), (c1, r1, vc1, w1) in zip(moved, e.frames(b)):
        for x, y in ((c, c1), (r, r1), (vc, vc1), (w, w1)):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=2e-4)
    g_in, g_out, l_in, l_out = e.training_pairs(a, jnp.zeros(6), b)
    assert g_in.shape == (90,) and g_out.shape == (72,) and len(l_in) == len(l_out) == 6
    assert [x.shape[0] for x in l_out] == [6 * len(seg) for seg in dolphin.structure.segments]


def test_regulariser_keeps_momentum_and_pulls_towards_rest_shape(dolphin):
    import jax.numpy as jnp

    reg = dolphin.regulariser()
    rng = np.random.default_rng(4)
    s = dolphin.rest_state()
    s[: 3 * NODES] += rng.normal(scale=0.03, size=3 * NODES)
    s[3 * NODES :] = rng.normal(scale=0.2, size=3 * NODES)
    out = np.asarray(reg(jnp.asarray(s, jnp.float32), jnp.zeros(6)), np.float64)
    np.testing.assert_allclose(_momentum(dolphin, out), _momentum(dolphin, s), atol=1e-4)
    rest = dolphin.structure.rest_lengths
    from neuroanimator.bench._dolphin import spring_lengths

    assert np.abs(spring_lengths(dolphin, out) - rest).mean() < np.abs(spring_lengths(dolphin, s) - rest).mean()


def test_bench_dolphin_tiny(tmp_path):
    from neuroanimator.bench import BenchOptions, DolphinSettings, run_dolphin

    options = BenchOptions(out=tmp_path, report=tmp_path / "B.md", command="test", progress=False)
    result = run_dolphin(options, DolphinSettings(
        examples=300, train_seconds=2.0, trial_count=2, seconds=5.0, repeats=1, monolithic_hidden=16, video=False,
        physical_steps=200, window_runs=4, window_seconds=4.0, validation_runs=3, tuned_seeds=2))
    names = {"monolithic", "monolithic, noise 0.03", "hierarchical", "hierarchical, noise 0.03",
             "monolithic, noise 0.03, 4-step", "hierarchical, noise 0.03, 4-step",
             "hierarchical, noise 0.03, 4-step (seed 1)"}
    assert set(result["fidelity"]) == names | {n + "+regularisation" for n in names}
    for name, f in result["fidelity"].items():
        assert len(f["curve"]) == 11 and f["curve"][0] == 0.0 and f["shape_curve"][0] == pytest.approx(0, abs=1e-5)
    for t in result["timing"].values():
        assert t["speedup"] == pytest.approx(t["physical_seconds"] / t["emulator_seconds"], rel=1e-12)
    assert result["training"]["hierarchical"]["train_seconds"] >= 2.0
    # the other training seed is measured for fidelity, not timed again
    assert "hierarchical, noise 0.03, 4-step (seed 1)+regularisation" not in result["timing"]
    for name in ("monolithic, noise 0.03, 4-step", "hierarchical, noise 0.03, 4-step"):
        # the epoch kept is the one that swims the validation runs nearest both targets
        r = result["training"][name]["rollout"]
        assert len(r["scores"]) == r["epochs"] + 1 and r["scores"][r["best_epoch"]] == min(r["scores"])
    f = result["fidelity"]["hierarchical+regularisation"]
    assert len(f["forward_emulated"]) == len(f["start_heading_emulated"]) == len(f["heading_error_degrees"]) == 2
    assert f["forward_ratio"] == pytest.approx(np.mean(f["forward_emulated"]) / np.mean(f["forward_physical"]))
    # Regularisation reduces the shape error of every trained emulator (measured 3-4x here).
    for name in names:
        assert result["fidelity"][name + "+regularisation"]["shape_error"] < result["fidelity"][name]["shape_error"]
    report = (tmp_path / "B.md").read_text()
    assert "## The dolphin" in report and "nearest both targets" in report
    from neuroanimator.bench import dolphin_summary

    lines = dolphin_summary(result).splitlines()  # what `bench dolphin` prints: every row, untimed ones too
    assert len(lines) == 1 + len(result["fidelity"]) and lines[-1].endswith(" -")


@pytest.fixture(scope="module")
def tiny_emulator(dolphin, tmp_path_factory):
    from neuroanimator.data import generate
    from neuroanimator.train import TrainConfig, train

    ds = generate(dolphin, 50, 300, seed=0, run_seconds=10.0, progress=False)
    path = tmp_path_factory.mktemp("dolphin") / "tiny.npz"
    emulator, _ = train(ds, path, TrainConfig(hidden=16, max_epochs=20, patience=20, seed=0), progress=False)
    return emulator


def test_muscle_work_is_paid_only_for_moving_muscles(dolphin):
    from neuroanimator.control.tasks.dolphin_swim import _muscle_work

    work = _muscle_work(dolphin)
    still = np.tile(dolphin.rest_state(), (21, 1)).astype(np.float32)
    u = np.full((20, 6), 0.8, np.float32)
    s = dolphin.simulate(dolphin.rest_state()[None], np.repeat(_wave(dolphin, 10.0)[0, ::50], 50, axis=0)[None])
    moving = every_super_step(s[0], 50, dolphin.rest_state()).astype(np.float32)
    assert float(work(moving, u, 20)) > 0.5
    # a body that does not deform costs (almost: the smoothing of |dl| at 0) nothing
    assert float(work(still, u, 20)) < 0.01 * float(work(moving, u, 20))
    assert float(work(moving, 0.5 * u, 20)) == pytest.approx(0.5 * float(work(moving, u, 20)), rel=1e-5)
    assert float(work(moving, u, 10)) < float(work(moving, u, 20))  # steps after `end` count for nothing


def test_dolphin_swim_synthesises_replays_and_compares_with_the_plan(dolphin, tiny_emulator, tmp_path):
    from neuroanimator.control import TaskProblem, get_task, solve

    task = get_task("dolphin-swim")
    problem = TaskProblem(task, dolphin, tiny_emulator, [0.2], task.synthesis.method)
    assert problem.emulator.regulariser is not None  # the task runs with regularisation steps
    result = solve(problem, iterations=6, progress=False)
    s = result.synthesis
    assert 1 <= s.iterations <= 6 and min(s.history) < s.history[0]  # swims further than standing still
    assert s.controls.shape == (20, 6) and np.all((s.controls >= 0) & (s.controls <= 1))
    emulated = result.emulator_errors["distance"]
    open_loop = result.open_loop.errors
    assert open_loop["planned_distance"] == pytest.approx(emulated, rel=1e-6)
    if emulated > 0.1:
        assert open_loop["shortfall"] == pytest.approx(max(0.0, 1 - open_loop["distance"] / emulated), rel=1e-9)
    else:
        assert open_loop["shortfall"] == np.inf and not result.open_loop.met
    assert result.open_loop.met == (open_loop["shortfall"] <= 0.1)
    with pytest.raises(NeuroAnimatorError, match="outside"):
        task.check_goal([2.0])
    # the controller file round-trips and drives the dolphin simulator to the same animation
    from neuroanimator.control import load_controller, replay, save_controller

    path = tmp_path / "controller.npz"
    save_controller(path, controls=result.open_loop.controls, variables=s.variables,
                    initial_state=result.initial_state, metadata={"task": task.name, "n": task.n})
    arrays, meta = load_controller(path)
    states = replay(dolphin, arrays["initial_state"], arrays["controls"], meta["n"])
    np.testing.assert_allclose(states, result.open_loop.states, atol=1e-9)


def test_windows_are_consecutive_physical_super_steps(dolphin):
    from neuroanimator.data import sample_windows
    from neuroanimator.physics import hold

    w = sample_windows(dolphin, 50, 3, 3.0, 2, seed=0, progress=False)
    assert w["states"].shape == (3 * 5, 3, 138) and w["controls"].shape == (3 * 5, 2, 6)
    # windows of one run overlap: the next window starts one super step later
    np.testing.assert_array_equal(w["states"][1, 0], w["states"][0, 1])
    # every run starts where animations start: undeformed at rest
    assert np.abs(w["states"][0, 0, 69:]).max() == 0
    # the window's states are the physics driven by its controls, held over each super step
    again = every_super_step(dolphin.simulate(w["states"][2, :1].astype(np.float64), hold(w["controls"][2:3], 50)), 50)[0]
    np.testing.assert_allclose(again, w["states"][2, 1:], atol=1e-4)


def test_rollout_training_lowers_the_multi_step_error_and_keeps_the_operators(dolphin, tiny_emulator):
    import jax

    from neuroanimator.data import sample_windows
    from neuroanimator.train import train_rollout

    windows = sample_windows(dolphin, 50, 6, 4.0, 3, seed=0, progress=False)
    validation = sample_windows(dolphin, 50, 2, 4.0, 3, seed=1, progress=False)
    tuned, record = train_rollout(tiny_emulator, windows, validation, max_epochs=15, learning_rate=1e-3)
    assert record["epochs"] == 15 and record["rollout_steps"] == 3 and record["windows"] == 36
    assert record["validation_loss"] < 0.9 * record["initial_validation_loss"]
    # only the network is trained: the normalisations are the one-step fit's
    for a, b in zip(jax.tree_util.tree_leaves(tiny_emulator.sigma_output), jax.tree_util.tree_leaves(tuned.sigma_output)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # and the free-running emulation of the validation windows is closer to the physics
    s0, u = validation["states"][:, 0], validation["controls"]
    err = lambda e: np.abs(e.simulate(s0, u) - validation["states"][:, 1:]).mean()
    assert err(tuned) < err(tiny_emulator)


def test_rollout_training_keeps_the_epoch_its_select_score_prefers(dolphin, tiny_emulator):
    import jax

    from neuroanimator.data import sample_windows
    from neuroanimator.train import train_rollout

    windows = sample_windows(dolphin, 50, 4, 3.0, 2, seed=0, progress=False)
    validation = sample_windows(dolphin, 50, 2, 3.0, 2, seed=1, progress=False)
    leaves = lambda e: [np.asarray(a) for a in jax.tree_util.tree_leaves(e.network)]
    # a score lowest after the second epoch keeps that epoch, whatever the window loss says
    calls = iter([5.0, 4.0, 1.0, 3.0, 2.0])
    tuned, record = train_rollout(tiny_emulator, windows, validation, max_epochs=4, learning_rate=1e-3,
                                  select=lambda e: next(calls))
    assert record["best_epoch"] == 2 and record["scores"] == [5.0, 4.0, 1.0, 3.0, 2.0]
    assert record["validation_loss"] == record["history"][1]
    # lowest before any epoch: the emulator comes back as it was given
    calls = iter([0.0, 4.0, 3.0])
    same, record = train_rollout(tiny_emulator, windows, validation, max_epochs=2, learning_rate=1e-3,
                                 select=lambda e: next(calls))
    assert record["best_epoch"] == 0 and record["validation_loss"] == record["initial_validation_loss"]
    for a, b in zip(leaves(tiny_emulator), leaves(same)):
        np.testing.assert_array_equal(a, b)
    assert any(np.any(a != b) for a, b in zip(leaves(tiny_emulator), leaves(tuned)))


def test_swim_score_is_zero_for_the_physics_and_grows_with_a_slower_swimmer(dolphin):
    """`bench._dolphin.swim_score` compares distances swum over whole validation runs: the
    physical model itself scores 0; a swimmer whose every step covers 80% of the physical
    step scores 0.2. `targets_score` adds the shape error, each as a share of its target."""
    from neuroanimator.bench._dolphin import swim_score, targets_score, validation_fidelity
    from neuroanimator.data import sample_windows
    from neuroanimator.physics import hold

    runs = sample_windows(dolphin, 50, 3, 5.0, 2, seed=0, progress=False)

    class Replay:
        def __init__(self, slowdown):
            self.slowdown = slowdown

        def simulate(self, s0, u):
            states = every_super_step(dolphin.simulate(s0.astype(np.float64), hold(u, 50)), 50)
            x = states[..., : 3 * NODES].reshape(*states.shape[:2], NODES, 3)
            start = s0[:, None, : 3 * NODES].reshape(len(s0), 1, NODES, 3)
            x = start + self.slowdown * (x - start)  # every node's path shrunk about its start
            return np.concatenate([x.reshape(*states.shape[:2], -1), states[..., 3 * NODES :]], axis=-1)

    score = swim_score(dolphin, runs)
    assert score(Replay(1.0)) == pytest.approx(0.0, abs=1e-4)
    assert score(Replay(0.8)) == pytest.approx(0.2, abs=0.02)
    # shrunk paths shrink the body too: `targets_score` takes the worse of the two targets
    ratio, shape = validation_fidelity(dolphin, runs)(Replay(0.8))
    assert ratio == pytest.approx(0.8, abs=0.02) and shape > 0.001
    assert targets_score(dolphin, runs)(Replay(0.8)) == pytest.approx(max(abs(ratio - 1) / 0.1, shape / 0.02))
    assert targets_score(dolphin, runs)(Replay(1.0)) == pytest.approx(0.0, abs=1e-3)


def test_a_time_budget_anneals_the_learning_rate():
    from neuroanimator.train import Budget, budget_schedule, scale_by_budget

    lr = lambda p: float(budget_schedule(1e-3)(p))
    assert lr(0.0) == pytest.approx(1e-3) and lr(1.0) == pytest.approx(2e-5) and lr(0.5) == pytest.approx(5.1e-4)
    # the transformation scales updates by the rate at the budget spent that the loop passes
    step = scale_by_budget(budget_schedule(1e-3))
    updates, _ = step.update({"w": np.ones(2, np.float32)}, step.init(None), budget_progress=1.0)
    np.testing.assert_allclose(np.asarray(updates["w"]), -2e-5, rtol=1e-5)
    # progress is the share of the budget spent, epochs or seconds, whichever runs out first
    assert Budget(100, 60.0).progress(10, 30.0) == 0.5 and Budget(100, 60.0).progress(50, 3.0) == 0.5
    assert Budget(100).progress(50, 1e9) == 0.5
