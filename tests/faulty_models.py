"""Models for the distributed tests, imported as a plugin (NEUROANIMATOR_PLUGINS) by the
test process and by Ray's workers alike:

- `pendulum-kill-once`: the active pendulum, except that the first simulation anywhere, in
  whichever process, kills that process (os._exit) and leaves the marker file named by
  $KILL_ONCE_MARKER, so every later simulation runs as the pendulum's;
- `pendulum-nan`: the active pendulum whose motion is all NaN."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from neuroanimator.physics import MujocoModel, load_model, register_model


class _KillOnce(MujocoModel):
    def simulate(self, *args, **kwargs):
        marker = os.environ.get("KILL_ONCE_MARKER")
        if marker:
            try:
                Path(marker).open("x").close()  # exactly one process wins the marker
            except FileExistsError:
                pass
            else:
                os._exit(1)
        return super().simulate(*args, **kwargs)


class _NaN(MujocoModel):
    def simulate(self, *args, **kwargs):
        return np.full_like(super().simulate(*args, **kwargs), np.nan)


def _pendulum(cls, name):
    source = load_model("pendulum-active")
    return lambda **kwargs: cls(source.xml, name=name, initial_angle_range=source.initial_angle_range,
                                initial_velocity_range=source.initial_velocity_range, **kwargs)


register_model("pendulum-kill-once", _pendulum(_KillOnce, "pendulum-kill-once"))
register_model("pendulum-nan", _pendulum(_NaN, "pendulum-nan"))
