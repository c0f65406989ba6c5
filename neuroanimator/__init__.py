"""neuroanimator: fast neural-network emulation and control of physics-based models.

An implementation of NeuroAnimator (Grzeszczuk, Terzopoulos, Hinton, SIGGRAPH 1998) on JAX,
Equinox, Optax and MuJoCo.
"""

import os as _os

# MuJoCo picks its OpenGL platform when first imported; EGL renders headless.
_os.environ.setdefault("MUJOCO_GL", "egl")

from ._errors import NeuroAnimatorError as NeuroAnimatorError

__version__ = "0.1.0"
