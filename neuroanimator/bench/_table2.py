"""Table 2: wall time of the same motion on the physical model and on an emulator.

Both sides are measured in one run, after compilation, as medians of repeats in alternating
blocks (`emulate.time_against_physics`), so that a noisy machine slows both alike. The
emulator's compile time is reported on its own.
"""

from __future__ import annotations

import numpy as np

from ..data import smooth_random_inputs, typical_controls
from ..emulate import time_against_physics
from ..emulator import Emulator
from ..physics import AbstractModel

# The motion timed: 20,000 physical timesteps (paper Table 2).
PHYSICAL_STEPS = 20_000
BATCH = 1024
BATCH_PHYSICAL_STEPS = 2_000  # 20 s per trajectory: 1,024 x 20,000 steps would take minutes on MuJoCo


def _inputs(model: AbstractModel, batch: int, super_steps: int, n: int, seed: int):
    rng = np.random.default_rng([seed, 2])
    s0 = model.sample_release_states(rng, batch)
    u = typical_controls(model, rng, batch, super_steps, emulator_dt := model.dt * n)
    f = smooth_random_inputs(rng, model.layout.force, batch, super_steps, emulator_dt)
    return s0, u, f


def network_flops(emulator: Emulator) -> int:
    """Multiply-add FLOPs of one network evaluation (2 per weight); the operators around it
    and the activations are not counted."""
    return int(sum(2 * layer.weight.size for layer in emulator.network.layers))


def time_model_and_emulator(model: AbstractModel, emulator: Emulator, *, batch: int = 1,
                            physical_steps: int = PHYSICAL_STEPS, repeats: int = 21, seed: int = 0) -> dict:
    """Time `physical_steps` simulator steps of `batch` trajectories on both
    (`emulate.time_against_physics`, on inputs drawn here), adding the emulator's `gflops`
    (network multiply-adds per second)."""
    n = emulator.n
    s0, u, f = _inputs(model, batch, physical_steps // n, n, seed)
    timing = time_against_physics(model, emulator, s0, u, f, repeats=repeats)
    timing["gflops"] = batch * timing["super_steps"] * network_flops(emulator) / timing["emulator_seconds"] / 1e9
    return timing


def table2_summary(result: dict) -> str:
    """`bench table2`'s table on the terminal (`run_table2`'s result)."""
    lines = [f"{'model':<18}{'N':>5}{'':<17}{'physical ms':>12}{'emulator ms':>13}{'speed-up':>10}"]
    for r in result["rows"]:
        variant = f"+ {r['variant']}" if "variant" in r else ""
        lines.append(f"{r['model']:<18}{r['n']:>5} {variant:<16}{r['physical_seconds'] * 1e3:>12.3f}"
                     f"{r['emulator_seconds'] * 1e3:>13.4f}{r['speedup']:>9.0f}x")
    for b in result["batched"]:
        lines.append(f"{b['model']:<18}{b['n']:>5}  batch of {b['trajectories']}: speed-up {b['speedup']:.0f}x, "
                     f"emulator {b['gflops']:.1f} GFLOP/s (matmul {result['matmul_gflops']:.0f} GFLOP/s)")
    return "\n".join(lines)
