"""Multi-step ("rollout") training: an option beyond the paper's one-step training (sec. 3.5).

A trained emulator is fine-tuned on short windows of physical trajectories, its networks
trained through `K` of its own composed steps (and through its regularisation steps where it
has them), so that what is learnt is the error of a free-running emulation and not of one
step from the true state. The loss is the mean squared error of every predicted state in
the window, in the body frame of the true state (`T_0`: no place or heading is special),
each variable divided by the spread of its one-step change. Normalisations stay as fitted.

On the dolphin it quarters the monolithic emulator's 60 s state error and keeps its
distance swum within 1%; the hierarchy gains less (`benchmarks/NOTES.md`). The window loss
cannot see a small bias that only adds up over tens of seconds, so `select` can pick the
epoch by a score over long free runs instead.
"""

from __future__ import annotations

import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._schedule import annealed_adam, budget_progress, set_progress


def _networks(emulator):
    """What rollout training changes: the networks, not the normalisations or frames."""
    if hasattr(emulator, "global_net"):
        return lambda e: (e.global_net, e.local_nets)
    return lambda e: e.network


def _frame(emulator):
    return emulator.body if hasattr(emulator, "body") else emulator.frame


def train_rollout(emulator, windows: dict, validation: dict, *, max_seconds: float | None = None,
                  max_epochs: int = 20, batch_size: int = 32, learning_rate: float = 3e-4, seed: int = 0,
                  select=None, progress=None):
    """Fine-tune `emulator`'s networks through `K`-step rollouts.

    - `windows`, `validation`: `states` `(W, K + 1, S)` (the first the start), `controls`
      `(W, K, U)`, optionally `forces` `(W, K, F)` (see `data.sample_windows`).
    - Trains with Adam, its rate annealed over `max_epochs` or `max_seconds`, whichever
      ends first; keeps the networks of the best validation loss, or, where `select` is
      given (a function of the emulator, lower is better: e.g. an error over long free runs
      of validation data, which short windows cannot see), of the best `select` score among
      the emulator as given and after each epoch. Scoring counts in the time budget.

    Returns the emulator (its regulariser as given) and a record of the training."""
    states = jnp.asarray(windows["states"], jnp.float32)
    controls = jnp.asarray(windows["controls"], jnp.float32)
    count, horizon = states.shape[0], controls.shape[1]
    forces_of = lambda w: jnp.asarray(w.get("forces", np.zeros((*w["controls"].shape[:2], 0))), jnp.float32)
    forces = forces_of(windows)
    frame = _frame(emulator)
    change = jax.vmap(frame.change_to_local)(states[:, 0], states[:, 1] - states[:, 0])
    scale = jnp.std(change, axis=0) + 1e-6

    networks = _networks(emulator)
    spec = eqx.tree_at(networks, jax.tree_util.tree_map(lambda _: False, emulator),
                       replace=jax.tree_util.tree_map(eqx.is_inexact_array, networks(emulator)))
    params, static = eqx.partition(emulator, spec)

    def loss(p, w, u, f):
        e = eqx.combine(p, static)

        def one(w, u, f):
            predicted = e.rollout(w[0], u, f)
            error = jax.vmap(frame.change_to_local)(w[1:], predicted - w[1:]) / scale
            return jnp.mean(error**2)

        return jnp.mean(jax.vmap(one)(w, u, f))

    batch_size = min(batch_size, count)
    steps_per_epoch = max(1, count // batch_size)
    optimizer = annealed_adam(learning_rate)
    opt_state = optimizer.init(params)

    @jax.jit
    def epoch(p, s, key, w, u, f):
        order = jax.random.permutation(key, count)[: steps_per_epoch * batch_size].reshape(steps_per_epoch, batch_size)

        def body(carry, idx):
            p, s = carry
            value, grads = jax.value_and_grad(loss)(p, w[idx], u[idx], f[idx])
            updates, s = optimizer.update(grads, s, p)
            return (optax.apply_updates(p, updates), s), value

        (p, s), values = jax.lax.scan(body, (p, s), order)
        return p, s, values.mean()

    validate = jax.jit(loss)
    val_data = tuple(jnp.asarray(validation[k], jnp.float32) for k in ("states", "controls")) + (forces_of(validation),)
    initial = float(validate(params, *val_data))
    score = (lambda p: float(select(eqx.combine(p, static)))) if select is not None else None
    scores = [score(params)] if score else []
    best, history = (scores[0] if score else initial, params, 0), []  # (criterion, networks, epoch)
    key = jax.random.PRNGKey(seed)
    started = time.perf_counter()
    for i in range(max_epochs):
        opt_state = set_progress(opt_state, learning_rate,
                                 budget_progress(i, max_epochs, time.perf_counter() - started, max_seconds))
        key, sub = jax.random.split(key)
        params, opt_state, _ = epoch(params, opt_state, sub, states, controls, forces)
        value = float(validate(params, *val_data))
        if not np.isfinite(value):
            break
        history.append(value)
        if score:
            scores.append(score(params))
        criterion = scores[-1] if score else value
        if criterion < best[0]:
            best = (criterion, params, i + 1)
        if progress is not None:
            progress(i + 1, value)
        if max_seconds is not None and time.perf_counter() - started >= max_seconds:
            break
    tuned = eqx.combine(best[1], static)
    chosen = best[2]
    return tuned, {"rollout_steps": int(horizon), "windows": int(count), "initial_validation_loss": initial,
                   "validation_loss": history[chosen - 1] if chosen else initial, "epochs": len(history),
                   "best_epoch": chosen, "seconds": time.perf_counter() - started,
                   "history": history, **({"scores": scores, "score": scores[chosen]} if score else {})}
