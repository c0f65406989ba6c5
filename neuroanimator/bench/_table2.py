"""Table 2: wall time of the same motion on the physical model and on an emulator.

Both sides are measured in one run, after compilation, as medians of repeats in alternating
blocks (physical x k, emulator x k, ...), so that a noisy machine slows both alike. The
emulator's compile time is reported on its own.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from ..data import smooth_random_inputs
from ..emulator import Emulator
from ..physics import MujocoModel, hold

# The motion timed: 20,000 physical timesteps (paper Table 2).
PHYSICAL_STEPS = 20_000
BATCH = 1024
BATCH_PHYSICAL_STEPS = 2_000  # 20 s per trajectory: 1,024 x 20,000 steps would take minutes on MuJoCo


def _inputs(model: MujocoModel, batch: int, super_steps: int, n: int, seed: int):
    rng = np.random.default_rng([seed, 2])
    s0 = model.sample_initial_states(rng, batch, angle_range=(-np.pi / 2, np.pi / 2), velocity_range=(0.0, 0.0))
    u = smooth_random_inputs(rng, model.layout.control, batch, super_steps, emulator_dt := model.dt * n)
    f = smooth_random_inputs(rng, model.layout.force, batch, super_steps, emulator_dt)
    return s0, u, f


def network_flops(emulator: Emulator) -> int:
    """Multiply-add FLOPs of one network evaluation (2 per weight); the operators around it
    and the activations are not counted."""
    return int(sum(2 * layer.weight.size for layer in emulator.network.layers))


def _block_medians(physical, emulated, repeats: int, blocks: int = 3) -> tuple[float, float]:
    """Medians over `blocks` alternating blocks of back-to-back calls (physical x k, then
    emulator x k, ...). Each side is timed warm, as it runs in a loop: measured right after a
    35 ms MuJoCo call, a 0.2 ms emulator call takes 3x longer (its threads and caches are
    cold), which is not the emulator's speed. Alternating blocks spreads machine noise over
    both sides."""
    per_block = max(1, -(-repeats // blocks))
    times = {physical: [], emulated: []}
    for _ in range(blocks):
        for fn in (physical, emulated):
            for _ in range(per_block):
                t = time.perf_counter()
                fn()
                times[fn].append(time.perf_counter() - t)
    return float(np.median(times[physical])), float(np.median(times[emulated]))


def time_model_and_emulator(model: MujocoModel, emulator: Emulator, *, batch: int = 1,
                            physical_steps: int = PHYSICAL_STEPS, repeats: int = 21, seed: int = 0) -> dict:
    """Time `physical_steps` simulator steps of `batch` trajectories on both.

    One trajectory is the emulator's `rollout` under `jax.jit`; a batch is its `vmap`. The
    physical model runs `mujoco.rollout` (multi-threaded over a batch). Inputs are drawn
    once and held over each super timestep on both sides. Returns `physical_seconds`,
    `emulator_seconds`, `speedup`, `compile_seconds`, the emulator's `gflops` (network
    multiply-adds per second) and what was timed.
    """
    n = emulator.n
    super_steps = physical_steps // n
    s0, u, f = _inputs(model, batch, super_steps, n, seed)
    uh, fh = hold(u, n), hold(f, n)
    args = tuple(jnp.asarray(a, jnp.float32) for a in (s0, u, f))
    if batch == 1:
        rollout = lambda *a: emulator.rollout(*a)
        args = tuple(a[0] for a in args)
    else:
        rollout = jax.vmap(emulator.rollout)
    t = time.perf_counter()
    compiled = jax.jit(rollout).lower(*args).compile()  # weights are constants: a call passes only inputs
    compile_seconds = time.perf_counter() - t
    emulate = lambda: compiled(*args).block_until_ready()
    simulate = lambda: model.simulate(s0, uh, fh)
    emulate(), simulate()  # warm up both (first-call allocation, thread pool start)
    physical, emulated = _block_medians(simulate, emulate, repeats)
    return {
        "physical_seconds": physical,
        "emulator_seconds": emulated,
        "speedup": physical / emulated,
        "compile_seconds": compile_seconds,
        "gflops": batch * super_steps * network_flops(emulator) / emulated / 1e9,
        "trajectories": batch,
        "physical_steps": super_steps * n,
        "super_steps": super_steps,
        "repeats": repeats,
    }
