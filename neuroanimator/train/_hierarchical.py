"""One-step training of a hierarchical emulator (paper sec. 3.3, Table 1), on the one training
loop: the normalisations are fitted once, then the global and local networks are trained
together on one loss, the sum of their normalised mean squared errors, each local network
on the true frame change (teacher forcing)."""

from __future__ import annotations

from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..emulator import HierarchicalEmulator, TSigma
from ._loop import Budget, Problem, adam_over_budget, run, trainable_partition
from ._rollout import _checkpointer


def train_hierarchical(emulator: HierarchicalEmulator, split: dict, validation: dict, *, max_seconds: float | None,
                       max_epochs: int = 300, batch_size: int = 64, learning_rate: float = 3e-3, seed: int = 0,
                       input_noise: float = 0.0, checkpoint: str | Path | None = None, resume: bool = False,
                       metadata: dict | None = None,
                       progress: bool = True, desc: str = "training hierarchy") -> tuple[HierarchicalEmulator, dict]:
    """Fit the normalisation, then train the global and local networks together with Adam,
    its rate annealed along a cosine over `max_epochs` or `max_seconds`, whichever ends
    first; keeps the epoch of the lowest validation loss.

    `input_noise` (beyond the paper, as for the monolithic emulator): each epoch the input
    states are moved by Gaussian noise of that many times the spread of each variable's
    one-step change, the global and local targets taken from the moved state's frames to the
    true next state's, so that every network learns to pull a drifting emulation back.

    `checkpoint`: a file written after every epoch; `resume=True` continues the run in it;
    `metadata` is recorded in it (the `model` and its `model_hash`, the data).

    Returns the emulator and a record: the loop's `progress`, `validation_loss`, `epochs`,
    `best_epoch`, `seconds`, `history` (the validation loss after each epoch)."""
    pairs = jax.jit(jax.vmap(emulator.training_pairs))
    g_in, g_out, l_in, l_out = pairs(*(jnp.asarray(split[k], jnp.float32) for k in ("states", "controls", "next_states")))
    fit = lambda a: TSigma.fit(np.asarray(a))
    emulator = eqx.tree_at(
        lambda e: (e.sigma_global_in, e.sigma_global_out, e.sigma_local_in, e.sigma_local_out, e.sigma_control),
        emulator, (fit(g_in), fit(g_out), tuple(fit(a) for a in l_in), tuple(fit(a) for a in l_out),
                   fit(split["controls"])))

    def normalised(e, data):
        gi, go, li, lo = pairs(*(jnp.asarray(data[k], jnp.float32) for k in ("states", "controls", "next_states")))
        u = jax.vmap(e.sigma_control)(jnp.asarray(data["controls"], jnp.float32))
        x = [jnp.concatenate([jax.vmap(e.sigma_global_in)(gi), u], 1)]
        y = [jax.vmap(e.sigma_global_out)(go)]
        for k in range(e.segments.count):
            x.append(jnp.concatenate([jax.vmap(e.sigma_local_in[k])(li[k]), u], 1))
            y.append(jax.vmap(e.sigma_local_out[k])(lo[k]))
        return x, y

    states = jnp.asarray(split["states"], jnp.float32)
    scale = input_noise * jnp.std(jnp.asarray(split["next_states"], jnp.float32) - states, axis=0)
    params, static = trainable_partition(emulator)

    def loss(p, batch):
        xs, ys = batch
        e = eqx.combine(p, static)
        g, ls = e.global_net, e.local_nets
        total = jnp.mean((jax.vmap(g)(xs[0]) - ys[0]) ** 2)
        for k, net in enumerate(ls):
            total = total + jnp.mean((jax.vmap(net)(xs[k + 1]) - ys[k + 1]) ** 2)
        return total / (1 + len(ls))

    def refresh(key):
        noise = scale * jax.random.normal(jax.random.fold_in(key, 1), states.shape)
        return normalised(emulator, {**split, "states": states + noise})

    settings = {"kind": "hierarchical", "max_epochs": max_epochs, "max_seconds": max_seconds, "batch_size": batch_size,
                "learning_rate": learning_rate, "seed": seed, "input_noise": input_noise}
    problem = Problem(loss=loss, data=normalised(emulator, split), validation=normalised(emulator, validation),
                      batch_size=batch_size, refresh=refresh if input_noise > 0 else None)
    state = run(problem, params, adam_over_budget(learning_rate), Budget(max_epochs, max_seconds),
                key=jax.random.PRNGKey(seed), divergence="stop", progress=progress, desc=desc,
                checkpoint=_checkpointer(checkpoint, static, {**(metadata or {}), "training": settings}), resume=resume)
    p = state.progress
    return eqx.combine(state.best_params, static), {
        "progress": p, "validation_loss": p["best_validation"], "epochs": p["epoch"], "best_epoch": p["best_epoch"],
        "seconds": p["elapsed"], "history": [val for _, val in p["history"]]}
