"""Controller synthesis by backpropagation through time (paper sec. 4)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.control import (
    Controller,
    Objective,
    animation_function,
    effort,
    final_state,
    load_controller,
    replay,
    save_controller,
    synthesise,
)

# Central differences in float32 with h = 1e-2 on an O(1) objective: ~1e-3 rounding and
# O(h^2) truncation; a wrong gradient is off by O(1).
GRADIENT_TOLERANCE = 2e-2


def _task(emulator, goal, steps=10, knots=5):
    layout = emulator.layout
    controller = Controller.create(layout.control, steps, knots)
    objective = Objective.of(effort=(1e-3, effort(layout.control.low, layout.control.high)),
                             final=(1.0, final_state(layout, range(6), np.r_[goal, 0, 0, 0], [0.3] * 3 + [1.0] * 3)))
    return controller, objective


def test_controller_maps_variables_within_limits(active_model):
    for interpolation in ("constant", "linear"):
        c = Controller.create(active_model.layout.control, 40, 20, interpolation)
        u = np.asarray(c.controls(jnp.asarray(np.random.default_rng(0).normal(size=(20, 3)) * 10)))
        assert u.shape == (40, 3) and np.all(np.abs(u) <= 1.0)
        target = np.linspace(-0.9, 0.9, 60).reshape(20, 3)
        if interpolation == "constant":
            np.testing.assert_allclose(np.asarray(c.controls(c.variables_for(target)))[::2], target, atol=1e-4)
    with pytest.raises(ValueError):
        Controller.create(active_model.layout.control, 10, 11)


def test_bptt_gradient_matches_finite_differences(trained):
    emulator = trained[0]
    controller, objective = _task(emulator, [0.4, -0.2, 0.1])
    animate = animation_function(emulator, controller, objective, np.zeros(6))
    v = jnp.asarray(np.random.default_rng(1).normal(size=controller.shape) * 0.5, jnp.float32)
    grad = np.asarray(jax.grad(lambda x: animate(x)[0])(v))
    h = 1e-2
    rng = np.random.default_rng(2)
    for _ in range(6):
        i, j = rng.integers(controller.shape[0]), rng.integers(controller.shape[1])
        e = jnp.zeros_like(v).at[i, j].set(h)
        numeric = (float(animate(v + e)[0]) - float(animate(v - e)[0])) / (2 * h)
        assert abs(numeric - grad[i, j]) <= GRADIENT_TOLERANCE * max(1.0, abs(numeric))


def test_synthesis_reaches_an_easy_goal_on_the_emulator(trained):
    emulator = trained[0]
    goal = np.array([0.3, 0.0, 0.0])
    controller, objective = _task(emulator, goal)

    def met(states):
        d = states[-1] - np.r_[goal, 0, 0, 0]
        return bool(np.all(np.abs(d[:3]) < 0.1) and np.all(np.abs(d[3:]) < 0.3))

    result = synthesise(emulator, controller, objective, np.zeros(6), method="momentum", learning_rate=0.3,
                        iterations=300, success=met, progress=False)
    assert result.succeeded, result.message
    assert result.history[-1] < result.history[0]
    assert result.controls.shape == (10, 3) and np.all(np.abs(result.controls) <= 1.0)


def test_diverging_synthesis_stops_and_keeps_the_best(trained):
    emulator = trained[0]
    controller, objective = _task(emulator, [0.3, 0.0, 0.0])
    result = synthesise(emulator, controller, objective, np.zeros(6), method="gradient-descent",
                        learning_rate=float("nan"), iterations=5, progress=False)
    assert "diverged" in result.message and result.iterations == 1
    assert np.all(np.isfinite(result.controls))
    with pytest.raises(NeuroAnimatorError, match="unknown synthesis method"):
        synthesise(emulator, controller, objective, np.zeros(6), method="annealing", progress=False)


def test_controller_file_round_trips_and_replays(active_model, tmp_path):
    controls = np.random.default_rng(3).uniform(-1, 1, (8, 3))
    s0 = np.array([0.2, -0.1, 0.0, 0.0, 0.0, 0.0])
    path = tmp_path / "controller.npz"
    save_controller(path, controls=controls, variables=np.zeros((4, 3)), initial_state=s0,
                    metadata={"model": active_model.name, "model_hash": active_model.content_hash, "n": 50})
    arrays, meta = load_controller(path)
    assert meta["n"] == 50 and np.array_equal(arrays["controls"], controls)
    states = replay(active_model, arrays["initial_state"], arrays["controls"], meta["n"])
    assert states.shape == (9, 6) and np.array_equal(states[0], s0)
    direct = active_model.simulate(s0[None], np.repeat(controls[None], 50, axis=1))[0, 49::50]
    np.testing.assert_array_equal(states[1:], direct)
