"""The ecosystem section: gymnasium environments and ONNX export."""

from __future__ import annotations

from ._format import _fmt, _prose, _run_header, _table


def _ecosystem_section(result: dict, relative) -> str:
    env_rows, onnx_rows = [], []
    for r in result["rows"]:
        name = f"{r['model']} N^{r['n']}"
        single, vector, onnx = r["envs"]["single"], r["envs"]["vector"], r["onnx"]
        for label, run in (("one environment", single), (f"vector of {vector['trajectories']:,}", vector)):
            physics = run["physics"]["simulated_seconds_per_second"]
            env_rows.append([name, label, run["env"]["env_steps_per_second"], run["env"]["simulated_seconds_per_second"],
                             physics, f"{run['env']['simulated_seconds_per_second'] / physics:,.0f}x",
                             run["emulator_rollout"]["simulated_seconds_per_second"]])
        onnx_rows.append([name, onnx["examples"], onnx["max_relative_error"], onnx["worst"],
                          onnx["within_tolerance"], onnx["jax_float64_error"], onnx["onnx_float64_error"],
                          onnx["onnx_latency_s"] * 1e6, onnx["jax_latency_s"] * 1e6, f"{onnx['bytes'] / 1e3:,.0f} kB"])
        if "over_tolerance" in onnx:
            over = onnx["over_tolerance"]
            onnx_rows[-1].insert(5, "; ".join(f"{k} {_fmt(v['relative_error'])} ({_fmt(v['float32_step'])})"
                                              for k, v in over.items()) or f"none of {onnx['variables']}")
        else:
            onnx_rows[-1].insert(5, "-")
    tolerance = result["rows"][0]["onnx"]["tolerance"] if result["rows"] else None
    return "\n".join([
        "## Gymnasium environments and ONNX export",
        "",
        _run_header(result["command"], result.get("machine")),
        "",
        _prose("Each model's benchmark emulator as a gymnasium environment (`neuroanimator.envs`, rewarded by its "
               "control task; one step is one super timestep): steps per second of one environment stepped from "
               "Python and of a vector of them stepped in one compiled call, in simulated seconds per wall second "
               "beside MuJoCo (`mujoco.rollout`) for the same simulated time, one trajectory and the same batch, "
               "and beside the emulator's own compiled rollout. Medians of repeated runs."),
        "",
        _table(["emulator", "environments", "steps/s", "simulated s per s", "MuJoCo, simulated s per s",
                "environment / MuJoCo", "compiled rollout, simulated s per s"], env_rows),
        "",
        _prose("The same emulators exported as one ONNX step (`neuroanimator export`) and run by ONNX Runtime on "
               "random in-range inputs (states from the test split of the training data): the largest difference "
               f"from JAX as a share of each variable's spread (target {_fmt(tolerance)}), the variable where it "
               "is largest, the variables over the target (each with one float32 step at its largest value, as "
               "a share of its spread: the least difference float32 can show there), the distance of each runtime "
               "from the same step in float64 (as a share of the spread), and the median latency of one "
               "single-sample step (ONNX Runtime on one thread, the jitted JAX step)."),
        "",
        _table(["emulator", "inputs", "ONNX vs JAX", "worst variable", "within target",
                "variables over target (float32 step)", "JAX vs float64",
                "ONNX vs float64", "ONNX Runtime step (us)", "JAX step (us)", "file"], onnx_rows),
        "",
    ])
