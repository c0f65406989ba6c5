"""Sampling on Ray: the same dataset whatever the number of workers (and the same as one
process writes), a killed worker's shard retried and neither lost nor duplicated, a shard's
own failure a one-line error naming it, and `--address` to a cluster started here."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from neuroanimator import NeuroAnimatorError
from neuroanimator.cli import main
from neuroanimator.data import Dataset, generate
from neuroanimator.distributed import RayRunner
from neuroanimator.physics import load_model

pytestmark = pytest.mark.slow
TESTS = Path(__file__).parent
RAY = str(Path(sys.executable).parent / "ray")
PORT = 26379 + os.getpid() % 1000  # apart from any other cluster on this machine


def assert_same(a: Dataset, b: Dataset) -> None:
    assert a.arrays.keys() == b.arrays.keys()
    for key in a.arrays:
        assert np.array_equal(a.arrays[key], b.arrays[key]), key


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start_head(env, temp: Path, port: int) -> subprocess.Popen | None:
    """`ray start --head` on `port` (its dashboard agent on a free port, so that a port another
    test holds cannot stop it), or None where the head exits at once; its log in `temp`."""
    log = (temp / f"head-{port}.log").open("w")
    head = subprocess.Popen([RAY, "start", "--head", "--block", f"--port={port}", "--num-cpus=3",
                             f"--dashboard-agent-listen-port={_free_port()}", "--include-dashboard=false",
                             f"--temp-dir={temp}", "--disable-usage-stats"],
                            env=env, stdout=log, stderr=subprocess.STDOUT)
    log.close()  # the head writes to its own copy
    deadline = time.monotonic() + 120
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return head
        except OSError:
            if head.poll() is not None:
                return None
            assert time.monotonic() < deadline, "the Ray head did not open its port in 120 s"
            time.sleep(0.5)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A Ray head started as a user would (`ray get-auth-token --generate`, then `ray start
    --head`, here in the foreground with `--block`, so that stopping it stops this cluster
    alone), 3 CPUs, the test plugins importable by its workers; stopped at the end. A head that
    exits at once (a port taken meanwhile) is started again on another port, up to three times."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]),
           "RAY_USAGE_STATS_ENABLED": "0"}
    temp = tmp_path_factory.mktemp("ray")
    # Ray authenticates by token by default, and `ray start` makes none: a user makes one first
    # (kept in ~/.ray/auth_token, made only where missing), which joining here then reads.
    subprocess.run([RAY, "get-auth-token", "--generate"], env=env, capture_output=True, check=True)
    for attempt in range(3):
        port = PORT + 1000 * attempt
        head = _start_head(env, temp, port)
        if head is not None:
            break
    else:
        logs = "".join(p.read_text()[-2000:] for p in sorted(temp.glob("head-*.log")))
        raise AssertionError(f"the Ray head did not start:\n{logs}")
    try:
        yield f"127.0.0.1:{port}"
    finally:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()


@pytest.fixture
def plugins(monkeypatch):
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv("NEUROANIMATOR_PLUGINS", "faulty_models")
    monkeypatch.syspath_prepend(str(TESTS))
    import faulty_models  # noqa: F401  (registers the test models here too)


def test_same_dataset_for_1_2_and_3_workers(cluster):
    model = load_model("pendulum-active")
    alone = generate(model, 50, 2500, seed=7, shard_runs=16, progress=False)
    for workers in (1, 2, 3):
        with RayRunner(workers, address=cluster) as runner:
            assert runner.workers == workers
            assert_same(generate(model, 50, 2500, seed=7, shard_runs=16, progress=False, map=runner.map), alone)
    assert alone.metadata["sampling"]["shards"] >= 9  # more shards than workers: they were shared out


def test_killed_worker_loses_and_duplicates_nothing(cluster, plugins, tmp_path, monkeypatch):
    marker = str(tmp_path / "killed")
    model = load_model("pendulum-kill-once")
    with RayRunner(2, address=cluster, env={"KILL_ONCE_MARKER": marker}) as runner:
        on_ray = generate(model, 50, 1500, seed=3, shard_runs=16, progress=False, map=runner.map)
    assert (tmp_path / "killed").exists()  # one worker died on its first shard
    monkeypatch.setenv("KILL_ONCE_MARKER", marker)  # it exists now: nothing is killed here
    alone = generate(model, 50, 1500, seed=3, shard_runs=16, progress=False)
    assert_same(on_ray, alone)
    rows = np.concatenate([on_ray.arrays["states"], on_ray.arrays["next_states"]], axis=1)
    assert len(np.unique(rows, axis=0)) == len(rows) == 1500


def test_a_shard_that_fails_names_itself(cluster, plugins):
    model = load_model("pendulum-nan")
    with pytest.raises(NeuroAnimatorError, match=r"shard 0 \(seed 4, child 0\).*finite"):
        generate(model, 50, 500, seed=4, shard_runs=16, progress=False)
    with RayRunner(2, address=cluster) as runner, \
            pytest.raises(NeuroAnimatorError, match=r"shard 0 \(seed 4, child 0\).*finite"):
        generate(model, 50, 500, seed=4, shard_runs=16, progress=False, map=runner.map)


def test_generate_workers_on_a_local_cluster_writes_the_same_arrays(tmp_path, capsys):
    common = ["generate", "--model", "pendulum-active", "--examples", "1200", "--shard-runs", "16", "--seed", "2"]
    assert main([*common, "--out", str(tmp_path / "one.npz")]) == 0
    assert main([*common, "--workers", "2", "--out", str(tmp_path / "two.npz")]) == 0
    assert "on 2 Ray worker(s)" in capsys.readouterr().out
    one, two = Dataset.load(tmp_path / "one.npz"), Dataset.load(tmp_path / "two.npz")
    assert_same(one, two)
    assert two.metadata["generation"]["workers"] == 2 and two.metadata["generation"]["ray"]
    assert main([*common, "--address", "127.0.0.1:1", "--out", str(tmp_path / "x.npz")]) == 2
    assert "cannot join the Ray cluster at 127.0.0.1:1: nothing answers there" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


def test_sweep_points_on_ray_match_the_local_ones(cluster, tmp_path):
    from neuroanimator.bench import run_sweep

    data = tmp_path / "data.npz"
    generate(load_model("pendulum-passive"), 50, 600, seed=1, progress=False).save(data)
    grid = {"hidden": [4, 8]}
    base = {"max_epochs": 10}
    local = run_sweep(data, grid, tmp_path / "local", base=base, trials=2, seconds=2, progress=False)
    with RayRunner(2, address=cluster) as runner:
        remote = run_sweep(data, grid, tmp_path / "ray", base=base, trials=2, seconds=2, progress=False,
                           map=runner.map, workers=2)
    for a, b in zip(local["rows"], remote["rows"], strict=True):
        assert a["settings"] == b["settings"]
        assert a["validation_loss"] == pytest.approx(b["validation_loss"], rel=1e-5)
        assert a["fig12_error"] == pytest.approx(b["fig12_error"], rel=1e-5)
        assert (tmp_path / "ray" / f"point-{b['index']}.npz").is_file()


def test_trials_floors_and_populations_on_ray_match_the_ones_here(cluster, trained, active_model):
    """Fig. 12's physical trials and floor, CMA-ES's populations on physics and the windows of
    multi-step training, simulated as Ray tasks in chunks: the same numbers as here, for
    MuJoCo's runs do not depend on the batch they are simulated in."""
    from neuroanimator.bench._fig12 import floor_rng, physics_floor, release_trials, super_step_inputs
    from neuroanimator.control import TaskProblem, get_task, run_baseline
    from neuroanimator.data import TASK_RUNS, super_step_runs

    s0, u, f = release_trials(active_model, 2 * TASK_RUNS + 3, 4.0, seed=3)
    us, fs = super_step_inputs(u, f, 50)
    here = super_step_runs(active_model, s0, us, fs, 50)
    task = get_task("pendulum-reach")
    problem = TaskProblem(task, active_model, trained[0], [0.35, 0.0, 0.0], "levenberg-marquardt")
    alone = run_baseline("cma-es", problem, -1.0, max_evaluations=40, max_seconds=60)
    floor_here = physics_floor(active_model, s0, u, f, 50, floor_rng(3))
    with RayRunner(2, address=cluster) as runner:
        assert np.array_equal(super_step_runs(active_model, s0, us, fs, 50, map=runner.map), here)
        assert np.array_equal(super_step_runs(active_model, s0, us, fs, 50, map=runner.map, chunk=5),
                              super_step_runs(active_model, s0, us, fs, 50, chunk=5))
        on_ray = run_baseline("cma-es", problem, -1.0, max_evaluations=40, max_seconds=60, map=runner.map)
        floor_on_ray = physics_floor(active_model, s0, u, f, 50, floor_rng(3), map=runner.map)
        windows = generate(active_model, 50, 0, seed=3, windows=2, window_runs=70, window_seconds=2.0,
                           progress=False, map=runner.map)  # 2 chunks of 64 runs
    assert_same(windows, generate(active_model, 50, 0, seed=3, windows=2, window_runs=70, window_seconds=2.0,
                                  progress=False))
    assert here.shape == (len(s0), us.shape[1] + 1, s0.shape[1]) and np.array_equal(here[:, 0], s0)
    assert on_ray.history == alone.history and on_ray.evaluations == alone.evaluations >= 40
    assert floor_on_ray["mean_abs_error"] == floor_here["mean_abs_error"] > 0
