"""Data where the controllers go: refining a task's emulator by data aggregation (DAgger;
PETS/MBPO-style model-based control), beyond the paper.

A controller drives the model into states the random-control data rarely visit (the lander
hovering and descending gently, the truck manoeuvring slowly near its goal), and there the
emulator is least trained. Each round synthesises controllers on the current emulator for a
few goals, replays them on the physical model (with perturbed copies around each, so that
the data covers the neighbourhood the next synthesis will search), adds the replays'
super-step transitions to the training data, and fine-tunes the emulator on the union. The
goals of the rounds come from a seed stream of their own (`REFINE_STREAM`): never a
benchmark's goals.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from tqdm.auto import tqdm

from .._errors import NeuroAnimatorError
from ..data import Dataset
from ..emulator import AbstractEmulator, Emulator
from ..physics import AbstractModel
from ..train import TrainConfig, train
from ._refine_settings import REFINE_STREAM, RefineSettings
from ._solve import TaskProblem
from ._task import Task


@dataclasses.dataclass
class Aggregated:
    """Transitions gathered from replays on the physical model, with the goal each came from."""

    states: np.ndarray  # (T, S)
    controls: np.ndarray  # (T, U)
    next_states: np.ndarray  # (T, S)
    goals: list[list[float]]

    @classmethod
    def empty(cls, state_size: int, control_size: int) -> Aggregated:
        return cls(np.zeros((0, state_size), np.float32), np.zeros((0, control_size), np.float32),
                   np.zeros((0, state_size), np.float32), [])

    def add(self, states: np.ndarray, controls: np.ndarray, goal) -> None:
        """Add replays: super-step `states` `(batch, steps + 1, S)` under `controls`
        `(batch, steps, U)`."""
        size = states.shape[-1]
        self.states = np.concatenate([self.states, states[:, :-1].reshape(-1, size).astype(np.float32)])
        self.next_states = np.concatenate([self.next_states, states[:, 1:].reshape(-1, size).astype(np.float32)])
        self.controls = np.concatenate([self.controls, controls.reshape(-1, controls.shape[-1]).astype(np.float32)])
        self.goals.append([float(g) for g in goal])

    def __len__(self) -> int:
        return len(self.states)


def _with_aggregated(dataset: Dataset, aggregated: Aggregated, share: float, rng: np.random.Generator) -> Dataset:
    """The dataset's training and validation splits with the aggregated transitions (a tenth
    of them for validation), repeated to make up `share` of each."""
    order = rng.permutation(len(aggregated))
    cut = max(1, len(order) // 10)
    forces = np.zeros((len(aggregated), dataset.layout.force.size), np.float32)
    extra = {"states": aggregated.states, "controls": aggregated.controls, "forces": forces,
             "next_states": aggregated.next_states}
    parts = {}
    for name, idx in (("train", order[cut:]), ("validation", order[:cut])):
        base = dataset.split(name)
        repeat = max(1, round(share / (1 - share) * len(base["states"]) / max(len(idx), 1)))
        parts[name] = {k: np.concatenate([base[k], np.tile(extra[k][idx], (repeat, 1))]) for k in base}
    arrays = {k: np.concatenate([parts["train"][k], parts["validation"][k]]) for k in parts["train"]}
    splits = {"train": len(parts["train"]["states"]), "validation": len(parts["validation"]["states"]), "test": 0}
    return Dataset(arrays, {**dataset.metadata, "splits": splits, "examples": splits["train"] + splits["validation"],
                            "refined_with": len(aggregated)})


def refine(task: Task, model: AbstractModel, emulator: AbstractEmulator, dataset: Dataset, settings: RefineSettings, *,
           config: TrainConfig | None = None, goals: tuple = (), progress: bool = True) -> tuple[Emulator, dict]:
    """Refine `emulator` (trained on `dataset` with `config`: its loss and noise injection
    carry over to the fine-tuning) for `task` by `settings.rounds` rounds of data
    aggregation; `goals` are synthesised for in every round beside the random ones.

    Returns the refined emulator and a record: per round the goals, how many of their
    open-loop replays met the goal on the physical model (before that round's fine-tuning),
    the transitions added, the validation loss and the seconds; and the totals.
    """
    if not isinstance(emulator, Emulator):
        raise NeuroAnimatorError(f"refinement fine-tunes a monolithic emulator, not a {emulator.kind} one")
    dataset.check_matches(model.name, model.content_hash, task.n)
    rng = np.random.default_rng([settings.seed, REFINE_STREAM])
    layout = model.layout
    aggregated = Aggregated.empty(layout.state.size, layout.control.size)
    config = dataclasses.replace(config or TrainConfig(), max_epochs=settings.epochs, patience=settings.epochs,
                                 max_seconds=None, learning_rate=settings.learning_rate, seed=settings.seed)
    rounds, started = [], time.perf_counter()
    fixed = [task.check_goal(g) for g in goals]
    for r in tqdm(range(settings.rounds), desc=f"refining {task.name}", unit="round", disable=not progress):
        t = time.perf_counter()
        round_goals = fixed + [task.goal_sampler(rng) for _ in range(settings.goals)]
        first = TaskProblem(task, model, emulator, round_goals[0])
        met, before = 0, len(aggregated)
        for goal in round_goals:
            problem = first if goal is round_goals[0] else TaskProblem(task, model, emulator, goal, like=first)
            synthesis = problem.synthesise()
            variables = np.asarray(synthesis.variables, np.float32)
            batch = [variables] + [variables + settings.perturbation * rng.standard_normal(variables.shape)
                                   .astype(np.float32) for _ in range(settings.perturbed)]
            controls = np.stack([problem.controls(v) for v in batch])
            states = problem.physics_batch(controls)
            met += int(problem.replay(controls[0], synthesis.seconds, synthesis.iterations, synthesis.states).met)
            aggregated.add(states, controls, goal)
        data = _with_aggregated(dataset, aggregated, settings.share, rng)
        emulator, meta = train(data, None, config, init=emulator, progress=False)
        rounds.append({"goals": [np.asarray(g).tolist() for g in round_goals], "open_loop_met": met,
                       "transitions_added": len(aggregated) - before, "validation_loss": meta["validation_loss"],
                       "seconds": time.perf_counter() - t})
    return emulator, {"settings": settings.to_json(), "rounds": rounds, "transitions": len(aggregated),
                      "seconds": time.perf_counter() - started}
