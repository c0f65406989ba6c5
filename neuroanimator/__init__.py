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
