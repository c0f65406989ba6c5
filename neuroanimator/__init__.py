"""neuroanimator: fast neural-network emulation and control of physics-based models.

An implementation of NeuroAnimator (Grzeszczuk, Terzopoulos, Hinton, SIGGRAPH 1998) on JAX,
Equinox, Optax and MuJoCo.
"""

import os as _os

# MuJoCo picks its OpenGL platform when first imported; EGL renders headless.
_os.environ.setdefault("MUJOCO_GL", "egl")

# XLA:CPU runs each operation of a `lax.scan` body as a separate kernel call, whose fixed
# overhead is most of an emulator step's cost for one trajectory. Its small-while-loop pass
# compiles a small loop into one kernel instead; the default limit (1 kB per iteration) is
# below an emulator step's, so we raise it (the speed-up is in docs/design.md, Speed). Larger
# loops (batched rollouts, training epochs) stay above the limit and are compiled as before. It
# must be set before JAX creates its CPU backend, and is left alone if the user set it.
if "xla_backend_extra_options" not in _os.environ.get("XLA_FLAGS", ""):
    _os.environ["XLA_FLAGS"] = (
        _os.environ.get("XLA_FLAGS", "") + " --xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=100000"
    ).strip()

import jax as _jax

# A compiled call on the CPU is by default handed to a worker thread and awaited ("async
# dispatch"). Our calls (an emulation, a training epoch) are awaited at once, so the hand-off
# buys nothing and costs several times a short emulation's own time (docs/design.md, Speed).
# Like the flag above, it takes effect if set before JAX creates its CPU backend.
_jax.config.update("jax_cpu_enable_async_dispatch", False)

from ._errors import NeuroAnimatorError as NeuroAnimatorError

__version__ = "0.1.0"

# The names a notebook reaches for, from the package itself (`neuroanimator.load_model(...)`),
# imported from their subpackages on first use so that `import neuroanimator` stays light.
# Training is `neuroanimator.train.train`: the name `train` is its subpackage's.
API = {
    "load_model": "physics", "register_model": "physics", "register_mjcf": "physics", "model_names": "physics",
    "generate": "data", "Dataset": "data",
    "Emulator": "emulator", "HierarchicalEmulator": "emulator", "load_checkpoint": "emulator",
    "save_checkpoint": "emulator",
    "TrainConfig": "train", "RolloutConfig": "train", "train_multistep": "train",
    "compare": "emulate",
    "synthesise": "control", "SynthesisSettings": "control", "get_task": "control", "TaskProblem": "control",
    "solve": "control", "replay": "control",
}


def __getattr__(name: str):
    if name in API:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{API[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(API))
