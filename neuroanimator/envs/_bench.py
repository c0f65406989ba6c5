"""How fast the environments step, against the physical model for the same simulated time.

Each side runs the same motion after a warm-up: the single environment `steps` steps of one
episode, the vector environment `vector_steps` steps of `num_envs` episodes, and the physical
model (`model.simulate`: `mujoco.rollout` for a MuJoCo model) the same simulated seconds of
one and of `num_envs` trajectories under the same controls, timed with the emulator's own
compiled rollout by `emulate.time_against_physics`. Every figure is a median of `repeats`.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..data import typical_controls
from ..emulate import time_against_physics
from ._env import EmulatorEnv
from ._source import Checkpoint, load_source
from ._vector import EmulatorVectorEnv


def _time_env(env: EmulatorEnv | EmulatorVectorEnv, actions: np.ndarray, repeats: int, seed: int) -> float:
    """Median seconds of one episode of `len(actions)` steps (the reset excluded)."""
    env.reset(seed=seed)
    env.step(actions[0])  # compiles
    seconds = []
    for _ in range(repeats):
        env.reset(seed=seed)
        started = time.perf_counter()
        for a in actions:
            env.step(a)
        seconds.append(time.perf_counter() - started)
    return float(np.median(seconds))


def _rates(steps: int, seconds: float, step_seconds: float, trajectories: int = 1) -> dict[str, float]:
    return {"seconds": seconds, "env_steps_per_second": trajectories * steps / seconds,
            "simulated_seconds_per_second": trajectories * steps * step_seconds / seconds}


def env_steps_per_second(checkpoint: Checkpoint, *, steps: int = 200, num_envs: int = 1024, vector_steps: int = 20,
                         repeats: int = 5, seed: int = 0, **env_options: Any) -> dict[str, Any]:
    """Environment steps per second, single and vectorised, and simulated seconds per wall
    second of each, next to the physical model's and the emulator's own rollout for the
    same simulated time (`env_options` as `EmulatorEnv` takes them: a task, frame_skip...).

    Returns `{"model", "n", "dt" (simulated seconds per env step), "repeats", "single",
    "vector"}`; `single` and `vector` each hold `env` (`seconds` of the run,
    `env_steps_per_second`, `simulated_seconds_per_second`), `physics` and
    `emulator_rollout` (`seconds`, `simulated_seconds_per_second`), and the `trajectories`
    and `steps` of the run."""
    source = load_source(checkpoint)
    model = source.model
    rng = np.random.default_rng([seed, 3])
    result: dict[str, Any] = {"model": model.name, "n": source.emulator.n, "repeats": repeats}
    for name, count, length in (("single", 1, steps), ("vector", num_envs, vector_steps)):
        env: EmulatorEnv | EmulatorVectorEnv
        if name == "single":
            env = EmulatorEnv(source, max_steps=length + 1, **env_options)
        else:
            env = EmulatorVectorEnv(source, count, max_steps=length + 1, **env_options)
        setup = env.setup
        step_seconds, frame_skip = setup.dt, setup.frame_skip
        controls = typical_controls(model, rng, count, length, step_seconds)
        controls = np.clip(controls, setup.action_space.low, setup.action_space.high).astype(np.float32)
        actions = controls[0] if name == "single" else controls.transpose(1, 0, 2)
        env_seconds = _time_env(env, actions, repeats, seed)
        # The same motion on the physics and the emulator's rollout: each action held over
        # the step's `frame_skip` super steps, from the environment's starts.
        s0 = setup.sample_starts(np.random.default_rng(seed), count).astype(np.float64)
        u = np.repeat(controls, frame_skip, axis=1)
        f = np.zeros(u.shape[:2] + (model.layout.force.size,))
        timing = time_against_physics(model, setup.source.emulator, s0, u, f, repeats=repeats)
        simulated = count * length * step_seconds
        result["dt"] = step_seconds
        result[name] = {
            "trajectories": count, "steps": length,
            "env": _rates(length, env_seconds, step_seconds, count),
            "physics": {"seconds": timing["physical_seconds"],
                        "simulated_seconds_per_second": simulated / timing["physical_seconds"]},
            "emulator_rollout": {"seconds": timing["emulator_seconds"],
                                 "simulated_seconds_per_second": simulated / timing["emulator_seconds"]},
        }
        env.close()
    return result
