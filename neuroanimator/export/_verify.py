"""ONNX Runtime against JAX on one exported step: `verify_onnx`.

Both run the same random in-range inputs: states from the caller (a dataset's) or drawn
within two standard deviations of the emulator's own input statistics, controls and forces
uniform within the layout's limits. The agreement is each state variable's largest
difference relative to that variable's spread over the sample; the latency is the median
wall time of single-sample calls, each runtime given its own arrays.

Two float32 runtimes round differently (fused operations, other orders of sums). Where an
emulator amplifies rounding (a normalisation that divides an input varying by little more
than float32 rounding by its tiny spread) they differ by more than any fixed tolerance, and
so does JAX's float32 step from the same step in float64. Where they differ by more than
the tolerance, both are therefore measured against the float64 step: an export whose
distance from it is within twice JAX's own is as good as float32 allows.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import onnxruntime

from .._errors import NeuroAnimatorError
from ..emulate import median_seconds
from ..emulator import AbstractEmulator, Emulator, emulator_metadata
from ..physics import Group, normalise_quaternions
from ._metadata import read_onnx_metadata
from ._onnx import OUTPUT, step_inputs

TOLERANCE = 1e-5
# How much farther than JAX's float32 step from the float64 step the export may be: either
# float32 answer lies about its own rounding error away from the float64 one.
FLOAT32_MARGIN = 2.0


@dataclasses.dataclass(frozen=True)
class OnnxAgreement:
    """How an exported step agrees with the emulator's JAX step, and how fast each runs.

    Per state variable, each the largest over the sample divided by the variable's spread
    (the standard deviation of JAX's next states):

    - `relative_error`: `|onnx - jax|`;
    - `onnx_float64_error`, `jax_float64_error`: `|onnx - exact|`, `|jax - exact|`, where
      `exact` is the same step in float64; measured only where `relative_error` exceeds
      `tolerance` somewhere (None otherwise);
    - `resolution`: one float32 step at the variable's largest |value|: the smallest
      difference float32 can show there (a variable whose values span fewer than
      `1 / tolerance` float32 steps cannot agree within `tolerance` of its spread).

    `onnx_latency_s`, `jax_latency_s`: median seconds of one single-sample step (ONNX Runtime
    on one thread; the jitted JAX step), over `calls` calls (NaN where none).
    """

    examples: int
    names: tuple[str, ...]
    tolerance: float
    relative_error: np.ndarray
    max_abs_error: float
    onnx_float64_error: np.ndarray | None
    jax_float64_error: np.ndarray | None
    resolution: np.ndarray
    onnx_latency_s: float
    jax_latency_s: float
    calls: int

    @property
    def max_relative_error(self) -> float:
        return float(np.max(self.relative_error))

    def over_tolerance(self) -> dict[str, tuple[float, float]]:
        """The variables whose difference exceeds `tolerance`: `name -> (relative_error,
        resolution)`, largest first."""
        over = np.nonzero(self.relative_error > self.tolerance)[0]
        order = over[np.argsort(-self.relative_error[over])]
        return {self.names[i]: (float(self.relative_error[i]), float(self.resolution[i])) for i in order}

    @property
    def worst(self) -> str:
        """The state variable of the largest relative difference."""
        return self.names[int(np.argmax(self.relative_error))]

    def passed(self) -> bool:
        """Whether ONNX Runtime agrees with JAX within `tolerance` of each variable's spread,
        or its largest distance from the float64 step is within `FLOAT32_MARGIN` times JAX's
        (the largest over the variables: one variable's maximum over a sample is too noisy)."""
        if self.max_relative_error <= self.tolerance:
            return True
        if self.onnx_float64_error is None or self.jax_float64_error is None:
            return False
        bound = max(self.tolerance, FLOAT32_MARGIN * float(np.max(self.jax_float64_error)))
        return bool(np.max(self.onnx_float64_error) <= bound)

    def summary(self) -> str:
        """One line: the agreement, both runtimes' distance from float64, the latencies."""
        text = (f"ONNX Runtime vs JAX on {self.examples} inputs: max |difference| {self.max_relative_error:.2g} "
                f"of a variable's spread (worst {self.worst}; {self.max_abs_error:.2g} absolute)")
        over = self.over_tolerance()
        if over:
            text += (f"; {len(over)} of {len(self.names)} variables over {self.tolerance:g} (with one float32 step "
                     "at their values, as a share of the spread): "
                     + ", ".join(f"{name} {error:.2g} ({step:.2g})" for name, (error, step) in over.items()))
        if self.onnx_float64_error is not None and self.jax_float64_error is not None:
            text += (f"; from the float64 step: ONNX Runtime {np.max(self.onnx_float64_error):.2g}, "
                     f"JAX {np.max(self.jax_float64_error):.2g}")
        if self.calls <= 0:
            return text
        return (f"{text}; one step {1e6 * self.onnx_latency_s:.0f} us ONNX Runtime, "
                f"{1e6 * self.jax_latency_s:.0f} us JAX (median of {self.calls})")


def _in_range(rng: np.random.Generator, group: Group, count: int) -> np.ndarray:
    """Uniform within the group's limits (within [-1, 1] where a limit is infinite)."""
    low, high = np.asarray(group.low, np.float64), np.asarray(group.high, np.float64)
    low, high = np.where(np.isfinite(low), low, -1.0), np.where(np.isfinite(high), high, 1.0)
    return rng.uniform(low, high, (count, group.size))


def _states_from_statistics(emulator: AbstractEmulator, rng: np.random.Generator, count: int) -> np.ndarray:
    """States whose network inputs lie within two standard deviations of the training data's
    (each embedded entry uniform there, then back through the angle embedding)."""
    if not isinstance(emulator, Emulator):
        raise NeuroAnimatorError(f"verifying a {emulator.kind} emulator's export needs states (a dataset's): "
                                 "its normalisation is not of the state")
    mean, std = np.asarray(emulator.sigma_state.mean), np.asarray(emulator.sigma_state.std)
    embedded = mean + std * rng.uniform(-2.0, 2.0, (count, mean.size))
    states = np.asarray(jax.vmap(emulator.embed.inverse)(jnp.asarray(embedded, jnp.float32)), np.float64)
    return normalise_quaternions(emulator.layout, states)


def _states(emulator: AbstractEmulator, states: np.ndarray | None, rng: np.random.Generator, count: int) -> np.ndarray:
    if states is None:
        return _states_from_statistics(emulator, rng, count)
    states = np.asarray(states, np.float64)
    size = emulator.layout.state.size
    if states.ndim != 2 or states.shape[1] != size or len(states) == 0:
        raise NeuroAnimatorError(f"states to verify with must have shape (count, {size}), got {states.shape}")
    if not np.all(np.isfinite(states)):
        raise NeuroAnimatorError("states to verify with contain NaN or infinite values")
    picked = states[rng.choice(len(states), count, replace=len(states) < count)]
    return normalise_quaternions(emulator.layout, picked)


def _check_same_emulator(emulator: AbstractEmulator, meta: dict, path: Path) -> None:
    own = emulator_metadata(emulator)
    recorded = {k: meta.get(k) for k in ("emulator", "n", "dt", "layout")}
    if json.loads(json.dumps({k: own[k] for k in recorded})) != recorded:
        raise NeuroAnimatorError(f"{path} is the step of another emulator ({meta.get('model')} N^{meta.get('n')} "
                                 f"{meta.get('emulator')})")
    if meta.get("regularised") != (emulator.regulariser is not None):
        held = "holds" if meta.get("regularised") else "lacks"
        raise NeuroAnimatorError(f"{path} {held} the regularisation steps, the emulator does not match")


@eqx.filter_jit
def _jax_steps(emulator: AbstractEmulator, states, controls, forces):
    """The JAX step over a batch, compiled once per emulator structure, shape and dtype."""
    return jax.vmap(emulator.step)(states, controls, forces)


def _float64_steps(emulator: AbstractEmulator, inputs: list[np.ndarray]) -> np.ndarray:
    """The same step in float64: the emulator's float32 arrays and the float32 inputs widened."""
    with jax.enable_x64(True):
        wide = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.float64) if eqx.is_inexact_array(a) else a,
                                      emulator)
        return np.asarray(_jax_steps(wide, *[jnp.asarray(np.float32(a), jnp.float64) for a in inputs]))


def _median_seconds(call, calls: int) -> float:
    """Median seconds of `calls` calls after one warm-up call (NaN for no calls: untimed)."""
    if calls <= 0:
        return float("nan")
    call()
    return median_seconds(call, calls)


def verify_onnx(emulator: AbstractEmulator, path: str | Path, n: int = 1000, seed: int = 0, *,
                states: np.ndarray | None = None, calls: int = 300, tolerance: float = TOLERANCE) -> OnnxAgreement:
    """Compare the exported step at `path` (ONNX Runtime) with `emulator`'s JAX step on `n`
    random in-range inputs, and time one single-sample step of each (median of `calls`;
    0: no timing).

    `states`: `(count, S)` to draw the states from (a dataset's); without them they are drawn
    from the emulator's input statistics (monolithic emulators only). `tolerance`: of each
    variable's spread, beyond which both runtimes are measured against the float64 step.
    """
    if n < 2:
        raise NeuroAnimatorError(f"verifying an export needs at least 2 inputs (a spread), not {n}")
    path = Path(path)
    meta = read_onnx_metadata(path)
    _check_same_emulator(emulator, meta, path)
    rng = np.random.default_rng(seed)
    layout = emulator.layout
    inputs = {"state": _states(emulator, states, rng, n), "control": _in_range(rng, layout.control, n),
              "force": _in_range(rng, layout.force, n)}
    feed = {name: inputs[name].astype(np.float32) for name, _ in step_inputs(layout)}
    options = onnxruntime.SessionOptions()
    options.log_severity_level = 3
    options.intra_op_num_threads = 1
    session = onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    onnx_next = np.asarray(session.run([OUTPUT], feed)[0], np.float64)
    ordered = [inputs[k] for k in ("state", "control", "force")]
    args = [jnp.asarray(a, jnp.float32) for a in ordered]
    jax_next = np.asarray(_jax_steps(emulator, *args), np.float64)
    spread = np.std(jax_next, axis=0)
    spread = np.where(spread > 1e-6 * np.maximum(1.0, np.abs(jax_next).mean(axis=0)), spread, 1.0)
    relative = lambda a, b: np.abs(a - b).max(axis=0) / spread
    difference = relative(onnx_next, jax_next)
    exact = _float64_steps(emulator, ordered) if np.max(difference) > tolerance else None
    one_feed = {k: v[:1] for k, v in feed.items()}
    one_args = [a[:1] for a in args]
    step = jax.jit(jax.vmap(emulator.step))  # the emulator's arrays compiled in, as a caller's own jit has them
    return OnnxAgreement(
        examples=n, names=layout.state.names, tolerance=tolerance, relative_error=difference,
        max_abs_error=float(np.abs(onnx_next - jax_next).max()),
        onnx_float64_error=None if exact is None else relative(onnx_next, exact),
        jax_float64_error=None if exact is None else relative(jax_next, exact),
        resolution=np.spacing(np.abs(jax_next).max(axis=0).astype(np.float32)).astype(np.float64) / spread,
        onnx_latency_s=_median_seconds(lambda: session.run([OUTPUT], one_feed), calls),
        jax_latency_s=_median_seconds(lambda: step(*one_args).block_until_ready(), calls), calls=calls,
    )
