"""`bench ecosystem`: the emulators where users work, measured. For each model's benchmark
emulator at the super timestep nearest 50: gymnasium environment steps per second, one
environment and a vector of them, against `mujoco.rollout` for the same simulated time
(`envs.env_steps_per_second`); and its ONNX export (`export.export_onnx`) checked against
JAX by ONNX Runtime on random in-range inputs drawn from its training data, with each
runtime's single-step latency (`export.verify_onnx`)."""

from __future__ import annotations

import numpy as np
from tqdm.auto import tqdm

from .._errors import NeuroAnimatorError
from ..emulator import load_checkpoint
from ..physics import load_model
from ._machine import machine_info
from ._options import BenchOptions, write_result
from ._suite import cached_dataset, default_spec

# The models with actuators among the benchmark's (an environment needs an action).
ECOSYSTEM_MODELS = ("pendulum-active", "lander", "truck")


def run_ecosystem(options: BenchOptions, *, num_envs: int = 1024, onnx_inputs: int = 1000) -> dict:
    """Environment speed and ONNX agreement and latency per model (see the module)."""
    try:
        from ..envs import ENVIRONMENTS, env_steps_per_second
        from ..export import export_onnx, verify_onnx
    except ImportError as e:
        raise NeuroAnimatorError(f"bench ecosystem needs the gym and export extras: {e}") from e
    tasks = {model: task for model, task in ENVIRONMENTS.values()}
    rows = []
    for name in tqdm(options.models, desc="bench ecosystem", unit="model", disable=not options.progress):
        if name not in tasks:
            raise NeuroAnimatorError(f"bench ecosystem measures {', '.join(tasks)}; {name!r} has no environment")
        n = min(options.steps_for(name), key=lambda k: (abs(k - 50), k))
        emulator, record = options.emulator(name, n)
        _, meta, _ = load_checkpoint(record["path"])
        envs = env_steps_per_second(record["path"], num_envs=num_envs, task=tasks[name], seed=options.seed)
        model = load_model(name)
        assert options.cache is not None  # BenchOptions sets it
        data, _ = cached_dataset(default_spec(name, n, seed=options.seed, **options.overrides), options.cache,
                                 model, progress=options.progress)
        path = options.cache / f"{name}-N{n}-step.onnx"  # beside the emulator it was exported from
        exported = export_onnx(emulator, meta, path)
        agreement = verify_onnx(emulator, path, n=onnx_inputs, seed=options.seed, states=data.split("test")["states"])
        rows.append({
            "model": name, "n": n, "task": tasks[name], "envs": envs,
            "onnx": {"path": str(path), "bytes": path.stat().st_size, "inputs": exported["inputs"],
                     "examples": agreement.examples, "max_relative_error": agreement.max_relative_error,
                     "worst": agreement.worst, "tolerance": agreement.tolerance,
                     "within_tolerance": bool(agreement.max_relative_error <= agreement.tolerance),
                     "max_abs_error": agreement.max_abs_error,
                     "variables": len(agreement.names),
                     "over_tolerance": {k: {"relative_error": e, "float32_step": r}
                                        for k, (e, r) in agreement.over_tolerance().items()},
                     "onnx_float64_error": _largest(agreement.onnx_float64_error),
                     "jax_float64_error": _largest(agreement.jax_float64_error),
                     "onnx_latency_s": agreement.onnx_latency_s, "jax_latency_s": agreement.jax_latency_s,
                     "calls": agreement.calls},
        })
    result = {"command": options.command, "machine": machine_info(), "num_envs": num_envs, "rows": rows}
    write_result(options, "ecosystem", result)
    return result


def _largest(errors: np.ndarray | None) -> float | None:
    return None if errors is None else float(np.max(errors))


def ecosystem_summary(result: dict) -> str:
    """The table `bench ecosystem` prints."""
    header = (f"{'model':<17}{'env steps/s':>13}{'vector steps/s':>16}{'vs MuJoCo':>11}{'ONNX rel. error':>17}"
              f"{'ORT / JAX step (us)':>21}")
    lines = [header]
    for r in result["rows"]:
        single, vector, onnx = r["envs"]["single"], r["envs"]["vector"], r["onnx"]
        ratio = vector["env"]["simulated_seconds_per_second"] / vector["physics"]["simulated_seconds_per_second"]
        lines.append(f"{r['model'] + ' N^' + str(r['n']):<17}{single['env']['env_steps_per_second']:>13,.0f}"
                     f"{vector['env']['env_steps_per_second']:>16,.0f}{ratio:>10.0f}x{onnx['max_relative_error']:>17.2g}"
                     f"{onnx['onnx_latency_s'] * 1e6:>12.0f} / {onnx['jax_latency_s'] * 1e6:<7.0f}")
    return "\n".join(lines)
