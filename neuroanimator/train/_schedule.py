"""A learning-rate schedule for a budget of epochs or seconds, shared by the trainers
(`train`, `train_rollout`, `train_hierarchical`)."""

from __future__ import annotations

import math

import jax.numpy as jnp
import optax


def annealed_adam(learning_rate: float):
    """Adam whose learning rate `set_progress` moves along a cosine from `learning_rate` down
    to 2% of it, by the fraction of the budget spent (epochs or seconds, whichever runs out
    first): a schedule that ends annealed when a time budget, not an epoch count, stops
    training."""
    return optax.inject_hyperparams(optax.adam)(learning_rate=learning_rate)


def set_progress(opt_state, learning_rate: float, progress: float, alpha: float = 0.02):
    scale = alpha + (1 - alpha) * 0.5 * (1 + math.cos(math.pi * min(max(progress, 0.0), 1.0)))
    opt_state.hyperparams["learning_rate"] = jnp.asarray(learning_rate * scale, jnp.float32)
    return opt_state


def budget_progress(epochs_done: int, max_epochs: int, elapsed: float, max_seconds: float | None) -> float:
    spent = epochs_done / max_epochs
    return max(spent, elapsed / max_seconds) if max_seconds else spent
