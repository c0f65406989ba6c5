"""matplotlib on demand: pyplot with the Agg backend, imported by the first figure drawn, not
by `import neuroanimator` (it costs about half a second of every command's start)."""

from __future__ import annotations

from types import ModuleType


def pyplot() -> ModuleType:
    """`matplotlib.pyplot`, drawing off screen (Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
