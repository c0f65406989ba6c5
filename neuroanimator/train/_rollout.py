"""Multi-step ("rollout") training: an option beyond the paper's one-step training (sec. 3.5).

A trained emulator of any kind is fine-tuned on short windows of physical trajectories, its
networks trained through `K` of its own composed steps (and through its regularisation steps
where it has them), so that what is learnt is the error of a free-running emulation and not
of one step from the true state. The loss is the mean squared error of every predicted state
in the window, in the local frame of the true state (`T_0`: no place or heading is special),
each variable divided by the spread of its one-step change. Normalisations stay as fitted.

The window loss cannot see a small bias that only adds up over tens of seconds, so `select`
can pick the epoch by a score over long free runs instead.
"""

from __future__ import annotations

from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..emulator import AbstractEmulator
from ._loop import Budget, Checkpointer, Problem, adam_over_budget, run, trainable_partition


def train_rollout(emulator: AbstractEmulator, windows: dict, validation: dict, *, max_seconds: float | None = None,
                  max_epochs: int = 20, batch_size: int = 32, learning_rate: float = 3e-4, seed: int = 0,
                  select=None, checkpoint: str | Path | None = None, resume: bool = False,
                  metadata: dict | None = None, progress: bool = True,
                  desc: str = "rollout training"):
    """Fine-tune `emulator`'s networks through `K`-step rollouts.

    - `windows`, `validation`: `states` `(W, K + 1, S)` (the first the start), `controls`
      `(W, K, U)`, optionally `forces` `(W, K, F)` (see `data.sample_windows`).
    - Trains with Adam, its rate annealed over `max_epochs` or `max_seconds`, whichever
      ends first; keeps the networks of the best validation loss, or, where `select` is
      given (a function of the emulator, lower is better: e.g. an error over long free runs
      of validation data, which short windows cannot see), of the best `select` score among
      the emulator as given (epoch 0) and after each epoch. Scoring counts in the time budget.
    - `checkpoint`: a file written after every epoch; `resume=True` continues the run in it;
      `metadata` is recorded in it (the `model` and its `model_hash`, the data).

    Returns the emulator (its regulariser as given) and a record of the training: the
    loop's `progress`, and `rollout_steps`, `windows`, `initial_validation_loss`,
    `validation_loss` (of the kept epoch), `epochs`, `best_epoch`, `seconds`, `history` (the
    validation loss after each epoch) and, with `select`, `scores` (epoch 0 first) and `score`.
    """
    arrays = lambda w: tuple(jnp.asarray(a, jnp.float32) for a in (
        w["states"], w["controls"], w.get("forces", np.zeros((*w["controls"].shape[:2], 0)))))
    data = arrays(windows)
    states = data[0]
    frame = emulator.frame
    change = jax.vmap(frame.change_to_local)(states[:, 0], states[:, 1] - states[:, 0])
    scale = jnp.std(change, axis=0) + 1e-6
    params, static = trainable_partition(emulator)

    def loss(p, batch):
        e = eqx.combine(p, static)

        def one(w, u, f):
            predicted = e.rollout(w[0], u, f)
            error = jax.vmap(frame.change_to_local)(w[1:], predicted - w[1:]) / scale
            return jnp.mean(error**2)

        return jnp.mean(jax.vmap(one)(*batch))

    problem = Problem(loss=loss, data=data, validation=arrays(validation), batch_size=batch_size)
    settings = {"kind": "rollout", "steps": int(data[1].shape[1]), "max_epochs": max_epochs, "max_seconds": max_seconds,
                "batch_size": batch_size, "learning_rate": learning_rate, "seed": seed}
    score = (lambda p: float(select(eqx.combine(p, static)))) if select is not None else None
    state = run(problem, params, adam_over_budget(learning_rate), Budget(max_epochs, max_seconds),
                key=jax.random.PRNGKey(seed), select=score, initial_is_candidate=True, divergence="stop",
                checkpoint=_checkpointer(checkpoint, static, {**(metadata or {}), "training": settings}), resume=resume,
                progress=progress, desc=desc)
    p = state.progress
    history = [val for _, val in p["history"]]
    chosen = p["best_epoch"]
    return eqx.combine(state.best_params, static), {
        "progress": p, "rollout_steps": int(data[1].shape[1]), "windows": int(states.shape[0]),
        "initial_validation_loss": p["initial_validation"], "validation_loss": p["best_validation"],
        "epochs": p["epoch"], "best_epoch": chosen, "seconds": p["elapsed"], "history": history,
        **({"scores": p["scores"], "score": p["scores"][chosen]} if select is not None else {})}


def _checkpointer(path, static, metadata: dict) -> Checkpointer | None:
    """A checkpoint of the emulator with the trained networks (`trainable_partition`'s
    `static` half), resumable only with the same settings. `metadata` should name the
    `model` and its `model_hash` (unknown here: None)."""
    if path is None:
        return None
    return Checkpointer(path, lambda p: eqx.combine(p, static), {"model": None, "model_hash": None, **metadata},
                        match=("training",))
