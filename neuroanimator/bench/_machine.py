"""What the benchmarks ran on, and this machine's large-matrix-multiply rate."""

from __future__ import annotations

import datetime
import importlib.metadata
import os
import platform

import jax
import jax.numpy as jnp
import numpy as np

from ..emulate import median_seconds

_LIBRARIES = ("jax", "jaxlib", "equinox", "optax", "mujoco", "numpy")


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict:
    """Cores, CPU model, platform, library versions, JAX device and the date (UTC)."""
    versions: dict[str, str | None] = {}
    for name in _LIBRARIES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "cpu": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "jax_device": str(jax.devices()[0].device_kind),
        "libraries": versions,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }


def matmul_gflops(size: int = 2048, repeats: int = 5) -> float:
    """Float32 `size x size` matrix multiply rate with JAX on this machine, GFLOP/s."""
    a = jnp.asarray(np.random.default_rng(0).standard_normal((size, size)), jnp.float32)
    multiply = jax.jit(lambda x: x @ x).lower(a).compile()
    multiply(a).block_until_ready()
    seconds = median_seconds(lambda: multiply(a).block_until_ready(), repeats)
    return 2 * size**3 / seconds / 1e9


def activation_rate(activation, size: int = 1 << 22, repeats: int = 5) -> float:
    """Elements per second of an element-wise `activation` (a network's hidden units, as
    `jax.nn.sigmoid`) on a float32 array of `size` entries with JAX on this machine."""
    x = jnp.asarray(np.random.default_rng(0).standard_normal(size), jnp.float32)
    apply = jax.jit(activation).lower(x).compile()
    apply(x).block_until_ready()
    return size / median_seconds(lambda: apply(x).block_until_ready(), repeats)
