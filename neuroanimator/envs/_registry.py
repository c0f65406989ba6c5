"""The registered environment ids, one per control task's model, each `gymnasium.make`-able
with a `checkpoint=` of that model, or without one on a small default emulator
(`default_checkpoint`)."""

from __future__ import annotations

from typing import Any

import gymnasium

from .._errors import NeuroAnimatorError
from ._defaults import default_checkpoint
from ._env import EmulatorEnv
from ._source import Checkpoint, Source, load_source
from ._vector import EmulatorVectorEnv

# id -> (model, task): the task gives the reward, the start and the episode's horizon.
ENVIRONMENTS: dict[str, tuple[str, str]] = {
    "neuroanimator/PendulumActive-v0": ("pendulum-active", "pendulum-reach"),
    "neuroanimator/Lander-v0": ("lander", "lander-land"),
    "neuroanimator/Truck-v0": ("truck", "truck-park"),
    "neuroanimator/Dolphin-v0": ("dolphin", "dolphin-swim"),
}


def _source(model: str, checkpoint: Checkpoint | None) -> Source:
    source = load_source(default_checkpoint(model) if checkpoint is None else checkpoint)
    if source.model.name != model:
        raise NeuroAnimatorError(f"this environment emulates {model!r}; {source.name} emulates {source.model.name!r}")
    return source


def make_env(*, model: str, checkpoint: Checkpoint | None = None, **kwargs: Any) -> EmulatorEnv:
    """The entry point of the registered ids: an `EmulatorEnv` of `model` (`kwargs` as it takes them)."""
    return EmulatorEnv(_source(model, checkpoint), **kwargs)


def make_vector_env(*, model: str, num_envs: int = 1, checkpoint: Checkpoint | None = None,
                    **kwargs: Any) -> EmulatorVectorEnv:
    """The vector entry point of the registered ids (`gymnasium.make_vec`)."""
    return EmulatorVectorEnv(_source(model, checkpoint), num_envs, **kwargs)


def register_environments() -> None:
    """Register every id of `ENVIRONMENTS` with gymnasium (once; an id taken is left alone)."""
    for env_id, (model, task) in ENVIRONMENTS.items():
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(env_id, entry_point=f"{__name__}:make_env",
                           vector_entry_point=f"{__name__}:make_vector_env", kwargs={"model": model, "task": task})
