"""The user's own models and tasks on the command line: plugin modules imported before the
parser is built, so that what they register (`physics.register_model`,
`physics.register_mjcf`, `control.register_task`) is there for every command.

A plugin is a module named in the `NEUROANIMATOR_PLUGINS` environment variable (comma
separated, importable from the current `PYTHONPATH`) or declared by an installed package as
an entry point of the group `neuroanimator.plugins`:

    [project.entry-points."neuroanimator.plugins"]
    my_models = "my_package.neuroanimator_models"
"""

from __future__ import annotations

import importlib
import os
from importlib.metadata import entry_points

from ._errors import NeuroAnimatorError

ENVIRONMENT = "NEUROANIMATOR_PLUGINS"
GROUP = "neuroanimator.plugins"


def load_plugins() -> list[str]:
    """Import every plugin module; returns their names. A plugin that fails to import is a
    one-line error naming it."""
    names = [n.strip() for n in os.environ.get(ENVIRONMENT, "").split(",") if n.strip()]
    loaded = []
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as e:  # any failure of the user's module is reported, not raised
            raise NeuroAnimatorError(f"cannot load plugin {name!r} (from {ENVIRONMENT}): {type(e).__name__}: {e}") from e
        loaded.append(name)
    for point in entry_points(group=GROUP):
        try:
            point.load()
        except Exception as e:
            raise NeuroAnimatorError(f"cannot load plugin {point.name!r} ({point.value}): {type(e).__name__}: {e}") from e
        loaded.append(point.value)
    return loaded
