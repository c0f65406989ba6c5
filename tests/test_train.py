"""Training: one-step training and its options, rollout training, the time-budget schedule."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.data import Dataset, sample_windows
from neuroanimator.train import Budget, TrainConfig, budget_schedule, scale_by_budget, train, train_rollout


def test_small_training_run_learns(trained):
    """Validation loss is the normalised MSE of the state change; predicting no change from the
    normalised mean scores 1.0. Measured ~0.06 on this 20k-example run; 0.2 leaves noise room."""
    _, meta, _ = trained
    history = np.array(meta["progress"]["history"])
    assert meta["validation_loss"] < 0.2
    assert history[-1, 1] < 0.5 * history[0, 1]


def test_robust_normalisation_and_huber_loss_fit_past_outliers(small_dataset, tmp_path):
    """5% of the transitions get an unfittable jump in their velocity change (like contacts).
    Against the same training on clean data, the paper's normalisation and squared error fit
    the clean transitions much worse; the robust normalisation and the Huber loss lose little
    (measured: 0.71 and 0.47 against 0.37 clean, excess ratio 0.27; bound 0.5)."""
    arrays = {k: v.copy() for k, v in small_dataset.arrays.items()}
    total = len(arrays["states"])
    corrupt = np.random.default_rng(0).uniform(size=total) < 0.05
    arrays["next_states"][corrupt, 3:] += np.random.default_rng(1).normal(0.0, 30.0, (int(corrupt.sum()), 3))
    noisy = Dataset(arrays, small_dataset.metadata)
    splits = small_dataset.metadata["splits"]
    lo, hi = splits["train"], splits["train"] + splits["validation"]
    clean = {k: v[lo:hi][~corrupt[lo:hi]] for k, v in small_dataset.arrays.items()}

    def clean_error(data=noisy, **options):
        emulator, _ = train(data, tmp_path / f"{len(options)}-{data is noisy}.npz",
                            TrainConfig(hidden=32, max_epochs=15, seed=0, **options), progress=False)
        s, u, f, s1 = (jnp.asarray(clean[k], jnp.float32) for k in ("states", "controls", "forces", "next_states"))
        return float(jnp.mean((jax.vmap(emulator.step)(s, u, f) - s1)[:, 3:] ** 2))

    reference = clean_error(small_dataset)
    plain, robust = clean_error(), clean_error(normalisation="robust", loss="huber")
    assert robust - reference < 0.5 * (plain - reference), (reference, plain, robust)


def test_rollout_training_lowers_the_multi_step_error_and_keeps_the_operators(dolphin, tiny_emulator):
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
    # keep="last": the last epoch, whatever the validation loss, and the same networks as a
    # run of the same seed that keeps the epoch a score lowest at the end prefers
    last, record = train_rollout(tiny_emulator, windows, validation, max_epochs=3, learning_rate=1e-3, keep="last")
    assert record["best_epoch"] == 3 and record["validation_loss"] == record["history"][-1]
    calls = iter([3.0, 2.0, 1.0, 0.0])
    ranked, _ = train_rollout(tiny_emulator, windows, validation, max_epochs=3, learning_rate=1e-3,
                              select=lambda e: next(calls))
    for a, b in zip(leaves(last), leaves(ranked)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(NeuroAnimatorError, match="keep must be"):
        train_rollout(tiny_emulator, windows, validation, max_epochs=1, keep="first")


def test_a_time_budget_anneals_the_learning_rate():
    lr = lambda p: float(budget_schedule(1e-3)(p))
    assert lr(0.0) == pytest.approx(1e-3) and lr(1.0) == pytest.approx(2e-5) and lr(0.5) == pytest.approx(5.1e-4)
    # the transformation scales updates by the rate at the budget spent that the loop passes
    step = scale_by_budget(budget_schedule(1e-3))
    updates, _ = step.update({"w": np.ones(2, np.float32)}, step.init(None), budget_progress=1.0)
    np.testing.assert_allclose(np.asarray(updates["w"]), -2e-5, rtol=1e-5)
    # progress is the share of the budget spent, epochs or seconds, whichever runs out first
    assert Budget(100, 60.0).progress(10, 30.0) == 0.5 and Budget(100, 60.0).progress(50, 3.0) == 0.5
    assert Budget(100).progress(50, 1e9) == 0.5


def test_hierarchical_training_checkpoints_and_resumes_on_the_one_loop(dolphin, tmp_path, monkeypatch):
    """`train_hierarchical` runs on the same loop as one-step training: its checkpoint holds a
    `HierarchicalEmulator`, and a run interrupted after its second epoch's checkpoint and
    resumed ends with the weights and loss history of a run straight through (epoch keys
    depend on the epoch alone); a resume with another budget is refused."""
    import equinox as eqx

    from neuroanimator import NeuroAnimatorError
    from neuroanimator.data import generate
    from neuroanimator.emulator import HierarchicalEmulator, load_checkpoint
    from neuroanimator.train import Checkpointer, train_hierarchical

    ds = generate(dolphin, 50, 200, seed=0, run_seconds=10.0, progress=False)
    split, validation = ds.split("train"), ds.split("validation")
    start = HierarchicalEmulator.create(dolphin.layout, dolphin.segments(), 50, dolphin.dt, global_hidden=8,
                                        local_hidden=8, key=jax.random.PRNGKey(0))
    meta = {"model": dolphin.name, "model_hash": dolphin.content_hash}
    fit = lambda path, epochs, **kw: train_hierarchical(start, split, validation, max_seconds=None, max_epochs=epochs,
                                                        input_noise=0.03, checkpoint=path, metadata=meta,
                                                        progress=False, **kw)
    straight, record = fit(tmp_path / "straight.npz", 4)
    assert record["epochs"] == 4 and len(record["history"]) == 4
    loaded, saved, _ = load_checkpoint(tmp_path / "straight.npz")
    assert isinstance(loaded, HierarchicalEmulator) and saved["progress"]["finished"]
    leaves = lambda e: [np.asarray(a) for a in jax.tree_util.tree_leaves(eqx.filter(e, eqx.is_array))]
    for a, b in zip(leaves(straight), leaves(loaded)):
        np.testing.assert_array_equal(a, b)

    write, writes = Checkpointer.write, []

    def interrupted(self, state):
        write(self, state)
        writes.append(state.progress["epoch"])
        if len(writes) == 2:
            raise KeyboardInterrupt  # as a kill right after the second epoch's checkpoint

    monkeypatch.setattr(Checkpointer, "write", interrupted)
    with pytest.raises(KeyboardInterrupt):
        fit(tmp_path / "resumed.npz", 4)
    monkeypatch.setattr(Checkpointer, "write", write)
    assert load_checkpoint(tmp_path / "resumed.npz")[1]["progress"]["epoch"] == 2
    resumed, again = fit(tmp_path / "resumed.npz", 4, resume=True)
    assert again["history"] == record["history"] and again["best_epoch"] == record["best_epoch"]
    for a, b in zip(leaves(straight), leaves(resumed)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(NeuroAnimatorError, match="other settings"):
        fit(tmp_path / "resumed.npz", 5, resume=True)


@pytest.fixture(scope="module")
def windowed_dataset(active_model):
    from neuroanimator.data import generate

    return generate(active_model, 50, 4000, seed=0, windows=4, window_runs=40, window_seconds=5.0, progress=False)


def _free_running_error(emulator, windows):
    return float(np.abs(emulator.simulate(windows["states"][:, 0], windows["controls"]) - windows["states"][:, 1:]).mean())


def test_multistep_training_lowers_the_multi_step_error_of_its_one_step_start(windowed_dataset, tmp_path):
    from neuroanimator.emulator import load_checkpoint
    from neuroanimator.train import RolloutConfig, train_multistep

    config = TrainConfig(hidden=32, max_epochs=20, seed=0)
    one_step, _ = train(windowed_dataset, None, config, progress=False)
    tuned, meta = train_multistep(windowed_dataset, tmp_path / "c.npz", config,
                                  RolloutConfig(steps=4, max_epochs=10, learning_rate=1e-3, input_noise=0.03),
                                  progress=False)
    validation = windowed_dataset.windows("validation")
    assert _free_running_error(tuned, validation) < 0.9 * _free_running_error(one_step, validation)
    # the checkpoint records both stages and loads as the tuned emulator
    loaded, saved, _ = load_checkpoint(tmp_path / "c.npz")
    assert saved["training"]["kind"] == "rollout" and saved["training"]["steps"] == 4
    assert saved["training"]["input_noise"] == 0.03 and saved["one_step"]["training"]["hidden"] == 32
    assert saved["windows"]["steps"] == 4 and saved["progress"]["finished"]
    np.testing.assert_allclose(loaded.simulate(validation["states"][:3, 0], validation["controls"][:3]),
                               tuned.simulate(validation["states"][:3, 0], validation["controls"][:3]), atol=1e-6)
    assert meta["rollout"]["validation_loss"] <= meta["rollout"]["initial_validation_loss"]


@pytest.mark.parametrize("stop_after", [2, 5])  # in the one-step stage; in the rollout stage
def test_a_killed_multistep_run_resumes_where_it_stopped(windowed_dataset, tmp_path, monkeypatch, stop_after):
    """A run killed after a checkpoint write (the one-step stage has 3 epochs, the rollout
    stage 3) and resumed ends with the weights of a run straight through; the file is always
    a loadable checkpoint."""
    import equinox as eqx

    from neuroanimator import NeuroAnimatorError
    from neuroanimator.emulator import load_checkpoint
    from neuroanimator.train import Checkpointer, RolloutConfig, train_multistep

    config, rollout = TrainConfig(hidden=16, max_epochs=3, seed=0), RolloutConfig(steps=2, max_epochs=3)
    straight, _ = train_multistep(windowed_dataset, tmp_path / "straight.npz", config, rollout, progress=False)
    write, writes = Checkpointer.write, []

    def interrupted(self, state):
        write(self, state)
        writes.append(state.progress["epoch"])
        if len(writes) == stop_after:
            raise KeyboardInterrupt

    monkeypatch.setattr(Checkpointer, "write", interrupted)
    path = tmp_path / "killed.npz"
    with pytest.raises(KeyboardInterrupt):
        train_multistep(windowed_dataset, path, config, rollout, progress=False)
    monkeypatch.setattr(Checkpointer, "write", write)
    load_checkpoint(path)
    with pytest.raises(NeuroAnimatorError, match="--resume"):
        train_multistep(windowed_dataset, path, config, rollout, progress=False)
    resumed, meta = train_multistep(windowed_dataset, path, config, rollout, resume=True, progress=False)
    assert meta["rollout"]["epochs"] == 3
    leaves = lambda e: [np.asarray(a) for a in jax.tree_util.tree_leaves(eqx.filter(e, eqx.is_array))]
    for a, b in zip(leaves(straight), leaves(resumed)):
        np.testing.assert_array_equal(a, b)
    # other rollout settings on resume are refused
    with pytest.raises(NeuroAnimatorError, match="same options"):
        train_multistep(windowed_dataset, path, config, RolloutConfig(steps=2, max_epochs=4), resume=True,
                        progress=False)


def test_selection_by_group_counts_errors_in_each_groups_unit(small_dataset, tmp_path):
    """The weights turn each output's normalised squared error into its group's unit: within a
    group they average 1 (the group scale is the root mean square of its spreads), and the
    weighted error of a change equals the squared physical error over the squared scale."""
    from neuroanimator import NeuroAnimatorError
    from neuroanimator.physics import state_groups
    from neuroanimator.train import group_weights

    emulator, meta = train(small_dataset, tmp_path / "g.npz", TrainConfig(hidden=8, max_epochs=3, selection="group"),
                           progress=False)
    assert meta["training"]["selection"] == "group" and meta["progress"]["scores"]
    assert meta["progress"]["best_score"] in meta["progress"]["scores"]
    std = np.asarray(emulator.sigma_output.std, np.float64)
    weights = group_weights(emulator)
    for indices in state_groups(emulator.layout).values():
        scale = np.sqrt(np.mean(std[indices] ** 2))
        assert np.mean(weights[indices]) == pytest.approx(1.0)
        error = np.arange(1.0, len(indices) + 1)  # a physical error per output of the group
        assert np.sum(weights[indices] * (error / std[indices]) ** 2) == pytest.approx(np.sum(error ** 2) / scale ** 2)
    # from the data's spreads, an output that never changes weighs nothing and leaves the scale
    targets = np.random.default_rng(0).normal(size=(500, len(std)))
    some = next(iter(state_groups(emulator.layout).values()))
    targets[:, some[0]] = 0.25
    from_data = group_weights(emulator, targets)
    assert from_data[some[0]] == 0.0 and from_data[some[1:]].sum() > 0
    with pytest.raises(NeuroAnimatorError, match="unknown selection 'best'"):
        TrainConfig(selection="best")


def test_a_rollout_scale_outside_the_known_ones_is_a_one_line_error():
    from neuroanimator import NeuroAnimatorError
    from neuroanimator.train import ROLLOUT_SCALES, RolloutConfig

    assert [RolloutConfig(scale=s).scale for s in ROLLOUT_SCALES] == list(ROLLOUT_SCALES)
    with pytest.raises(NeuroAnimatorError, match="rollout scale must be one of variable, group, got 'metres'"):
        RolloutConfig(scale="metres")
