"""Table 2: wall time of the same motion on the physical model and on an emulator.

Both sides are measured in one run, after compilation, as medians of repeats in alternating
blocks (`emulate.time_against_physics`), so that a noisy machine slows both alike. The
emulator's compile time is reported on its own.
"""

from __future__ import annotations

import jax
import numpy as np

from ..data import Dataset, smooth_random_inputs, typical_controls
from ..emulate import compiled_rollout, median_seconds, time_against_physics, warm_up
from ..emulator import AbstractEmulator, Emulator, HierarchicalEmulator
from ..physics import AbstractModel, DolphinModel
from ..train import train_hierarchical

# The motion timed: 20,000 physical timesteps (paper Table 2).
PHYSICAL_STEPS = 20_000
BATCH = 1024
BATCH_PHYSICAL_STEPS = 2_000  # 20 s per trajectory: 1,024 x 20,000 steps would take minutes on MuJoCo
# The batch sizes of the emulator's sweep: how near a batch's rate comes to the machine's
# matrix multiply (MuJoCo at these sizes would take minutes, so its rate is the batched line's).
BATCH_SWEEP = (1024, 4096, 16384, 65536)


def _inputs(model: AbstractModel, batch: int, super_steps: int, n: int, seed: int):
    rng = np.random.default_rng([seed, 2])
    s0 = model.sample_release_states(rng, batch)
    u = typical_controls(model, rng, batch, super_steps, emulator_dt := model.dt * n)
    f = smooth_random_inputs(rng, model.layout.force, batch, super_steps, emulator_dt)
    return s0, u, f


# The hierarchy timed in Table 2: the `bench dolphin` architecture, trained this long on the
# monolithic emulator's data. A step's cost does not depend on the weights, so a short
# training times the same computation as `bench dolphin`'s (whose emulators train 240 s each).
HIERARCHY_TRAIN_SECONDS = 20.0


def hierarchical_for_timing(model: DolphinModel, dataset: Dataset, *, seconds: float = HIERARCHY_TRAIN_SECONDS,
                            seed: int = 0, progress: bool = False) -> HierarchicalEmulator:
    """A hierarchical `N^n` for `model` (one with body segments: the dolphin), trained
    `seconds` on `dataset`, for its Table 2 rows."""
    emulator = HierarchicalEmulator.create(model.layout, model.segments(), dataset.n, model.dt,
                                           key=jax.random.PRNGKey(seed))
    emulator, _ = train_hierarchical(emulator, dataset.split("train"), dataset.split("validation"),
                                     max_seconds=seconds, max_epochs=2000, seed=seed,
                                     progress=progress, desc="training the hierarchy (Table 2)")
    return emulator


def network_units(emulator: Emulator) -> int:
    """Hidden units of one network evaluation: the activations a step computes."""
    return int(sum(layer.weight.shape[0] for layer in emulator.network.layers[:-1]))


def rate_bound(flops: int, units: int, matmul_gflops: float, activations_per_second: float) -> float:
    """The largest share of the matrix multiply's rate a step of `flops` multiply-add FLOPs and
    `units` activations can reach, if its products ran at `matmul_gflops` and nothing but its
    activations, at `activations_per_second`, cost anything more."""
    products = flops / (matmul_gflops * 1e9)
    return products / (products + units / activations_per_second)


def network_flops(emulator: Emulator) -> int:
    """Multiply-add FLOPs of one network evaluation (2 per weight); the operators around it
    and the activations are not counted."""
    return int(sum(2 * layer.weight.size for layer in emulator.network.layers))


def time_model_and_emulator(model: AbstractModel, emulator: AbstractEmulator, *, batch: int = 1,
                            physical_steps: int = PHYSICAL_STEPS, repeats: int = 21, seed: int = 0) -> dict:
    """Time `physical_steps` simulator steps of `batch` trajectories on both
    (`emulate.time_against_physics`, on inputs drawn here), adding the emulator's `gflops`
    (network multiply-adds per second)."""
    n = emulator.n
    s0, u, f = _inputs(model, batch, physical_steps // n, n, seed)
    timing = time_against_physics(model, emulator, s0, u, f, repeats=repeats)
    if isinstance(emulator, Emulator):
        timing["gflops"] = batch * timing["super_steps"] * network_flops(emulator) / timing["emulator_seconds"] / 1e9
    return timing


def time_emulator_batch(model: AbstractModel, emulator: Emulator, batch: int, physical_steps: int, *,
                        repeats: int = 3, seed: int = 0) -> dict:
    """The `vmap`ped emulator alone on `batch` trajectories of `physical_steps` simulator steps:
    median seconds, compile seconds, `gflops` (network multiply-adds per second) and
    `steps_per_second` (simulated physical steps of all trajectories per second)."""
    n = emulator.n
    s0, u, f = _inputs(model, batch, physical_steps // n, n, seed)
    run, compile_seconds = compiled_rollout(emulator, s0, u, f)
    warm_up(run)
    seconds = median_seconds(run, repeats)
    super_steps = u.shape[1]
    return {"trajectories": batch, "physical_steps": super_steps * n, "super_steps": super_steps,
            "emulator_seconds": seconds, "compile_seconds": compile_seconds, "repeats": repeats,
            "gflops": batch * super_steps * network_flops(emulator) / seconds / 1e9,
            "steps_per_second": batch * super_steps * n / seconds}


def table2_summary(result: dict) -> str:
    """`bench table2`'s table on the terminal (`run_table2`'s result)."""
    lines = [f"{'model':<18}{'N':>5}{'':<17}{'physical ms':>12}{'emulator ms':>13}{'speed-up':>10}"]
    for r in result["rows"]:
        variant = f"+ {r['variant']}" if "variant" in r else ""
        lines.append(f"{r['model']:<18}{r['n']:>5} {variant:<16}{r['physical_seconds'] * 1e3:>12.3f}"
                     f"{r['emulator_seconds'] * 1e3:>13.4f}{r['speedup']:>9.0f}x")
    for b in result["batched"]:
        lines.append(f"{b['model']:<18}{b['n']:>5}  batch of {b['trajectories']}: speed-up {b['speedup']:.0f}x "
                     f"({b['speedup'] / b['single_speedup']:.2f}x one trajectory's), emulator {b['gflops']:.1f} GFLOP/s")
    for w in result.get("sweep", []):
        lines.append(f"{w['model']:<18}{w['n']:>5}  {w['trajectories']:>6} trajectories: {w['gflops']:.1f} GFLOP/s "
                     f"({w['gflops'] / w['matmul_gflops']:.0%} of matmul), {w['steps_per_second']:.3g} steps/s, "
                     f"speed-up {w['speedup']:.0f}x")
    lines.append(f"matmul {result['matmul_gflops']:.0f} GFLOP/s")
    return "\n".join(lines)
