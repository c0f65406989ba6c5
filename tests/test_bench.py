"""The benchmark harness on a tiny case: what it writes and how it computes, not the speeds."""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import run_cli

from neuroanimator.bench import BenchOptions, default_spec, run_fig12, run_table2, run_train, trained_emulator
from neuroanimator.bench._fig12 import release_trials
from neuroanimator.physics import load_model

TINY = {"examples": 400, "hidden": 8, "max_epochs": 2}


@pytest.fixture(scope="module")
def options(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    return BenchOptions(models=("pendulum-passive",), super_steps=(25, 50), out=out, report=out / "BENCHMARKS.md",
                        overrides=TINY, command="test", progress=False)


def test_table2_fields_and_ratio(options):
    result = run_table2(options, physical_steps=500, repeats=3, batch=4, batch_physical_steps=100, batch_repeats=1)
    saved = json.loads((options.out / "table2.json").read_text())
    assert saved["rows"] == result["rows"]
    assert [(r["model"], r["n"]) for r in saved["rows"]] == [("pendulum-passive", 25), ("pendulum-passive", 50)]
    for r in saved["rows"] + saved["batched"]:
        assert r["physical_seconds"] > 0 and r["emulator_seconds"] > 0 and r["compile_seconds"] > 0
        # the ratio is the two times of the same run, not anything else
        assert r["speedup"] == pytest.approx(r["physical_seconds"] / r["emulator_seconds"], rel=1e-12)
    assert saved["rows"][0]["physical_steps"] == 500 and saved["rows"][0]["super_steps"] == 20
    batched = saved["batched"][0]
    assert batched["trajectories"] == 4 and batched["n"] == 50
    assert batched["single_speedup"] == saved["rows"][1]["speedup"]
    assert saved["matmul_gflops"] > 0 and batched["gflops"] > 0
    assert saved["machine"]["cores"] >= 1 and "jax" in saved["machine"]["libraries"]
    report = (options.out / "BENCHMARKS.md").read_text()
    assert "## Table 2" in report and "| pendulum-passive | N^50 |" in report and "Command: `test`" in report


def test_fig12_fields_curve_and_plot(options):
    result = run_fig12(options, trials=3, seconds=3.0)
    saved = json.loads((options.out / "fig12.json").read_text())
    assert saved == json.loads(json.dumps(result))
    for n, steps in (("25", 12), ("50", 6)):
        v = saved["models"]["pendulum-passive"][n]
        assert len(v["curve"]) == len(v["times"]) == steps + 1
        assert v["curve"][0] == 0.0  # both start from the same state
        assert v["mean_abs_error"] == pytest.approx(np.mean(v["curve"][1:]))
        assert set(v["per_variable"]) == set(load_model("pendulum-passive").layout.state.names)
    assert (options.out / "fig12.png").read_bytes()[:4] == b"\x89PNG"
    report = (options.out / "BENCHMARKS.md").read_text()
    assert "## Fig. 12" in report and "## Table 2" in report  # the earlier section is kept


def test_dolphin_rows_join_table2_and_fig12(options):
    """`--models dolphin` adds the dolphin's rows (N^50, and with regularisation) and keeps
    the earlier run's rows of the other models."""
    run_table2(options, physical_steps=500, repeats=3, batch=4, batch_physical_steps=100, batch_repeats=1)
    run_fig12(options, trials=3, seconds=3.0)
    dolphin = dataclasses.replace(options, models=("dolphin",), super_steps=None, command="test dolphin")
    result = run_table2(dolphin, physical_steps=200, repeats=1)
    rows = {(r["model"], r["n"], r.get("variant")): r for r in result["rows"]}
    assert set(rows) == {("pendulum-passive", 25, None), ("pendulum-passive", 50, None), ("dolphin", 50, None),
                         ("dolphin", 50, "regularisation")}
    assert rows["pendulum-passive", 50, None]["command"] == "test" and rows["dolphin", 50, None]["command"] == "test dolphin"
    assert [b["model"] for b in result["batched"]] == ["pendulum-passive"]  # no batched line for the dolphin
    for r in rows.values():
        assert r["speedup"] == pytest.approx(r["physical_seconds"] / r["emulator_seconds"], rel=1e-12)
    fig = run_fig12(dolphin, trials=2, seconds=2.0)
    assert set(fig["models"]) == {"pendulum-passive", "dolphin"}
    v = fig["models"]["dolphin"]["50"]
    assert len(v["curve"]) == 5 and v["shape_error"] > 0 and v["regularised"]["shape_error"] > 0
    assert v["regularised"]["curve"] != v["curve"]
    report = (options.out / "BENCHMARKS.md").read_text()
    assert "| dolphin | N^50 + regularisation |" in report
    assert "Command: `test`  \n" in report and "Command: `test dolphin`  \n" in report  # each run in its own tables


def test_fig12_trials_follow_the_protocol():
    model = load_model("pendulum-active")
    s0, u, _ = release_trials(model, 30, 60.0, seed=0)
    assert s0.shape == (30, 6) and u.shape == (30, 6000, 3)
    assert np.all(np.abs(s0[:, :3]) <= np.pi / 2) and np.all(s0[:, 3:] == 0)
    assert np.all(np.abs(u) <= 1.0)
    s0_again, u_again, _ = release_trials(model, 30, 60.0, seed=0)
    assert np.array_equal(s0, s0_again) and np.array_equal(u, u_again)


def test_cache_reuses_and_retrains(options):
    spec = default_spec("pendulum-passive", 50, **TINY)
    first, record = trained_emulator(spec, options.cache, progress=False)
    assert record["cached"]  # trained by the table2 test above, same key
    again, record_again = trained_emulator(spec, options.cache, progress=False)
    assert record_again["cached"] and record_again["path"] == record["path"]
    assert jnp.array_equal(first.network.layers[0].weight, again.network.layers[0].weight)
    other = default_spec("pendulum-passive", 50, **{**TINY, "examples": 500})
    assert other.cache_key("h") != spec.cache_key("h")
    _, record_new = trained_emulator(spec, options.cache, retrain=True, progress=False)
    assert not record_new["cached"] and record_new["train_seconds"] > 0


def test_train_bench_fields(options):
    result = run_train(dataclasses.replace(options, retrain=True))
    rows = json.loads((options.out / "train.json").read_text())["rows"]
    assert rows == result["rows"] and len(rows) == 2
    for r in rows:
        assert r["train_seconds"] > 0 and r["data_seconds"] > 0 and np.isfinite(r["validation_loss"])
        assert r["examples"] == 400 and r["hidden"] == 8 and not r["cached"]
        assert r["trained_on"]["cores"] >= 1
    assert "## Training time" in (options.out / "BENCHMARKS.md").read_text()


def test_bench_cli_tiny(tmp_path):
    out = tmp_path / "b"
    r = run_cli("bench", "fig12", "--models", "pendulum-passive", "--n", "50", "--examples", 300, "--hidden", 8,
                "--max-epochs", 1, "--trials", 2, "--seconds", 2, "--out", out, "--report", tmp_path / "B.md")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "fig12.json").read_text())["command"].startswith("neuroanimator bench fig12")
    assert "## Fig. 12" in (tmp_path / "B.md").read_text()


@pytest.mark.parametrize("args, message", [
    (("--models", "nonesuch"), "unknown model"),
    (("--n", "0"), "super timesteps must be positive"),
])
def test_bench_cli_bad_input(tmp_path, args, message):
    r = run_cli("bench", "table2", *args, "--out", tmp_path / "b", "--no-report")
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "b" / "table2.json").exists()


def test_one_trajectory_rollout_is_one_kernel(trained):
    """The speed of a one-trajectory emulation rests on XLA compiling the whole scan into one
    kernel (the small-while-loop limit the package raises on import)."""
    emulator = trained[0]
    args = (jnp.zeros(6), jnp.zeros((40, 3)), jnp.zeros((40, 0)))
    text = jax.jit(lambda *a: emulator.rollout(*a)).lower(*args).compile().as_text()
    assert 'xla_cpu_small_call="true"' in text


def test_spec_keys_record_new_settings_only_when_set():
    """Settings added later (`starts`, `loss`) appear in a spec only when set, so the cache
    keys of the emulators trained before them stay valid; set, they change the keys."""
    plain = default_spec("lander", 50)
    assert "starts" not in plain.to_json() and "loss" not in plain.to_json()["training"]
    landing = default_spec("lander", 50, starts="landing", loss="huber", normalisation="robust")
    assert landing.to_json()["starts"] == "landing" and landing.to_json()["training"]["loss"] == "huber"
    assert landing.data_key("h") != plain.data_key("h") and landing.cache_key("h") != plain.cache_key("h")
    assert default_spec("lander", 50, loss="huber").data_key("h") == plain.data_key("h")
