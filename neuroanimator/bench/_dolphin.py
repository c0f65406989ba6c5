"""`bench dolphin`: the deformable dolphin (paper sec. 3.3, 5.3, Table 1-2).

Trains a monolithic `N^50` (one network over the 138-value state, `T_0` the body's frame)
and the hierarchical one (a global network over the 6 segments' frames, a local network per
segment), each without and with noise injection (beyond the paper), and each with noise
injection and then multi-step training through 4-step rollouts (beyond the paper,
`train.train_rollout`), all for the same wall time on the same data (the rollout-trained
ones also on windows of swimming runs of their own), then for each, with and without the
regularisation steps:

- Table 2: 20,000 physical steps of one trajectory on our JAX simulator against the emulator
  (medians of a few repeats in alternating blocks, compilation apart);
- Fig. 12: 60 s of swimming with typical strokes from rest (trials drawn from a stream the
  data never use): the mean |state error|, the shape error (mean |spring length| deviation
  from the physical model's, metres) and the forward distance swum against the physical
  model's: the centre of mass's travel along the body's own forward axis. Beside it, the
  displacement along the start heading and the heading error at the end, which measure
  turning: the trials' strokes pitch and turn the body, so the start heading's displacement
  is a small, turning-dominated part of the swim (docs/design.md, "Forward distance").
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np
from tqdm.auto import tqdm

from .._checks import COUNT, NON_NEGATIVE, SECONDS, Range, check_fields
from .._errors import NeuroAnimatorError
from ..data import Dataset, Map, sample_windows, super_step_runs, typical_controls
from ..emulate import compare, time_against_physics
from ..emulator import HierarchicalEmulator, load_checkpoint
from ..physics import hold, load_model
from ..train import TrainConfig, train, train_hierarchical, train_rollout
from . import _paper
from ._machine import machine_info
from ._options import write_result
from ._suite import cached_dataset, default_spec

N = 50
_STREAM = 12  # the Fig. 12 trials' generator stream (training data use default_rng(seed))
SHAPE_BOUND = _paper.DOLPHIN_SHAPE_BOUND  # the shape target, stated and argued there
FORWARD_TOLERANCE = _paper.DOLPHIN_FORWARD_TOLERANCE


def swum(model, states) -> np.ndarray:
    """Distance swum forward (m) along `(B, T, S)` super-step states: each step's
    centre-of-mass displacement along the body's forward axis (the mean of the step's two
    ends), summed."""
    com = model.centre_of_mass(states.reshape(-1, states.shape[-1])).reshape(*states.shape[:2], 3)
    axis = forward_axes(model, states)
    mid = axis[:, 1:] + axis[:, :-1]
    mid /= np.linalg.norm(mid, axis=-1, keepdims=True)
    return np.einsum("btk,btk->b", np.diff(com, axis=1), mid)


def forward_axes(model, states) -> np.ndarray:
    """`(..., 3)`: the body's forward (tail-to-nose) axis in each state."""
    axes = jax.vmap(model.layout.frame.axes)(np.asarray(states, np.float32).reshape(-1, states.shape[-1]))
    return np.asarray(axes, np.float64)[..., 0].reshape(*states.shape[:-1], 3)


def trials(model, count: int, seconds: float, seed: int):
    rng = np.random.default_rng([seed, _STREAM])
    steps = round(seconds / (model.dt * N))
    s0 = model.sample_release_states(rng, count)
    u = typical_controls(model, rng, count, steps, model.dt * N)
    return s0, u


def fidelity(model, emulator, s0, u, physical: np.ndarray | None = None) -> dict:
    """Fig. 12 for the dolphin: state error, shape error and forward distance over the trials
    (`physical`: their physical super-step states where already simulated)."""
    f = np.zeros((*u.shape[:2], 0))
    result = compare(model, emulator, s0, u, f, physical=physical)
    physical, emulated = result.physical, result.emulated
    shape = np.abs(model.spring_lengths(emulated) - model.spring_lengths(physical))
    start = model.centre_of_mass(s0)
    heading = forward_axes(model, s0)  # the axis the distance swum and the heading error use
    along_start = lambda states: np.einsum("bk,bk->b", model.centre_of_mass(states[:, -1]) - start, heading)
    d_phys, d_emu = along_start(physical), along_start(emulated)
    f_phys, f_emu = swum(model, physical), swum(model, emulated)
    ends = forward_axes(model, physical[:, -1]), forward_axes(model, emulated[:, -1])
    heading_error = np.degrees(np.arccos(np.clip(np.einsum("bk,bk->b", *ends), -1.0, 1.0)))
    return {
        "mean_abs_error": float(result.error[:, 1:].mean()),
        "curve": result.error.mean(axis=(0, 2)).tolist(),
        "shape_error": float(shape[:, 1:].mean()),
        "shape_curve": shape.mean(axis=(0, 2)).tolist(),
        "forward_physical": f_phys.tolist(), "forward_emulated": f_emu.tolist(),
        "forward_ratio": float(np.mean(f_emu) / np.mean(f_phys)),
        "start_heading_physical": d_phys.tolist(), "start_heading_emulated": d_emu.tolist(),
        "start_heading_ratio": float(np.mean(d_emu) / np.mean(d_phys)),
        "heading_error_degrees": heading_error.tolist(),
        "finite": bool(np.all(np.isfinite(emulated))),
    }


def dataset(options, examples: int, progress: bool) -> tuple[Dataset, dict]:
    """The benchmark dolphin's training data (shared with the control task's emulator)."""
    model = load_model("dolphin")
    spec = default_spec("dolphin", N, seed=options.seed, examples=examples)
    ds, seconds = cached_dataset(spec, options.cache, model, retrain=options.retrain, progress=progress,
                                 map=options.map)
    return ds, {"cached": seconds == 0.0, "seconds": seconds, "key": spec.data_key(model.cache_key)}


def _monolithic(options, ds, data_record, hidden: int, seconds: float, noise: float):
    """A monolithic `N^50` trained one step at a time for `seconds`, from the cache where it is."""
    # keyed by the data (model, strokes, sampling) too, so that new data trains anew; "cos":
    # the learning rate's cosine runs over the time budget, not over `max_epochs` (checkpoints
    # trained under the older schedule lack it and are not reused)
    key = f"{data_record['key']}-H{hidden}-T{seconds:g}-s{options.seed}" + (f"-noise{noise:g}" if noise else "") + "-cos"
    path = options.cache / f"dolphin-N{N}-monolithic-{key}.npz"
    if path.exists() and not options.retrain:
        emulator, meta, _ = load_checkpoint(path)
        return emulator, {"validation_loss": meta["validation_loss"], "cached": True,
                          "train_seconds": meta["progress"].get("elapsed"), "epochs": meta["progress"]["epoch"]}
    t = time.perf_counter()
    config = TrainConfig(hidden=hidden, max_epochs=2000, patience=2000, max_seconds=seconds, input_noise=noise,
                         seed=options.seed)
    emulator, meta = train(ds, path, config, progress=options.progress)
    return emulator, {"validation_loss": meta["validation_loss"], "cached": False,
                      "train_seconds": time.perf_counter() - t, "epochs": meta["progress"]["epoch"]}


def _hierarchical(options, model, train_split, validation, seconds: float, noise: float, label: str, seed: int):
    hier = HierarchicalEmulator.create(model.layout, model.segments(), N, model.dt, key=jax.random.PRNGKey(seed))
    t = time.perf_counter()
    hier, meta = train_hierarchical(hier, train_split, validation, max_seconds=seconds, max_epochs=2000,
                                    seed=seed, input_noise=noise, progress=options.progress, desc=f"training {label}")
    return hier, {"validation_loss": meta["validation_loss"], "cached": False,
                  "train_seconds": time.perf_counter() - t, "epochs": meta["epochs"]}


def validation_fidelity(model, runs: dict):
    """`emulator -> (distance ratio, shape error)` over whole validation runs
    (`data.sample_windows`'s `run_states`, `run_controls`), free-running from their starts: the
    ratio of the runs' mean distances swum, emulated / physical, and the mean spring-length
    deviation from the physical runs (m), as `fidelity` measures them on the trials."""
    s0, u = runs["run_states"][:, 0], runs["run_controls"]
    physical = swum(model, runs["run_states"]).mean()
    lengths = model.spring_lengths(runs["run_states"])

    def measure(emulator) -> tuple[float, float]:
        emulated = np.concatenate([s0[:, None], emulator.simulate(s0, u)], axis=1)
        shape = np.abs(model.spring_lengths(emulated) - lengths)[:, 1:].mean()
        return float(swum(model, emulated).mean() / physical), float(shape)

    return measure


def _validation_score(model, runs: dict, of):
    """`emulator -> of(distance ratio, shape error)` over the validation runs (see
    `validation_fidelity`), infinite where that is not finite."""
    measure = validation_fidelity(model, runs)

    def score(emulator) -> float:
        value = of(*measure(emulator))
        return float(value) if np.isfinite(value) else np.inf

    return score


def swim_score(model, runs: dict):
    """`|emulated / physical - 1|` of the distance swum over whole validation runs (see
    `validation_fidelity`). Short windows cannot see it: the water damps gliding weakly, so a
    small bias in the velocity change adds up over tens of seconds."""
    return _validation_score(model, runs, lambda ratio, shape: abs(ratio - 1))


def targets_score(model, runs: dict):
    """How far the validation runs are from the dolphin's two targets, the worse one as a
    fraction of its allowance: `max(|distance ratio - 1| / FORWARD_TOLERANCE, shape error /
    SHAPE_BOUND)` (below 1: both met). Rollout training moves the hierarchy's distance and its
    shape error in opposite directions, so a score on distance alone can keep a deformed epoch."""
    return _validation_score(model, runs,
                             lambda ratio, shape: max(abs(ratio - 1) / FORWARD_TOLERANCE, shape / SHAPE_BOUND))


SCORES = {"targets": targets_score, "swim": swim_score}
# The rate the rollout-trained rows of `bench dolphin` are measured at (`train_rollout`'s default
# is 3e-3; the dolphin was not measured at it).
DOLPHIN_ROLLOUT_RATE = 3e-4


def _rollout_tuned(options, model, emulator, record, windows, label: str, seconds: float, regulariser,
                   select: str | None, seed: int):
    """`emulator` fine-tuned through `K`-step rollouts with its regularisation steps for
    `seconds` (its one-step training took the rest of the equal time), keeping the epoch of
    the best `SCORES[select]` over the validation runs, or of the best validation windows
    where `select` is None."""
    t = time.perf_counter()
    tuned, meta = train_rollout(emulator.with_regulariser(regulariser), windows["train"], windows["validation"],
                                max_seconds=seconds, max_epochs=200, learning_rate=DOLPHIN_ROLLOUT_RATE, seed=seed,
                                select=SCORES[select](model, windows["validation"]) if select else None,
                                progress=options.progress, desc=f"rollout training {label}")
    tuned = tuned.with_regulariser(None)
    return tuned, {**record, "one_step_train_seconds": record["train_seconds"],
                   "train_seconds": record["train_seconds"] + time.perf_counter() - t, "rollout": {
                       k: meta[k] for k in ("rollout_steps", "windows", "initial_validation_loss", "validation_loss",
                                            "epochs", "best_epoch", "seconds", "history", "scores") if k in meta}}


def rollout_windows(model, steps: int, runs: int, seconds: float, validation_runs: int, validation_seconds: float,
                    seed: int, progress: bool, map: Map | None = None) -> tuple[dict, float]:
    """Training and validation windows for rollout training, from streams of their own (the
    validation runs as long as the trials, for `SCORES`), simulated here or through `map`."""
    t = time.perf_counter()
    train_w = sample_windows(model, N, runs, seconds, steps, seed=seed, progress=progress, map=map)
    val_w = sample_windows(model, N, validation_runs, validation_seconds, steps, seed=seed + 1000, progress=progress,
                           map=map)
    return {"train": train_w, "validation": val_w}, time.perf_counter() - t


@dataclasses.dataclass(frozen=True)
class DolphinSettings:
    """What `bench dolphin` trains and measures.

    - Data and training: `examples` one-step examples; every emulator gets `train_seconds`;
      the monolithic network has `monolithic_hidden` units; noise injection `input_noise`.
    - Rollout training ("4-step"): `rollout_share` of the time on `rollout_steps`-step
      windows of `window_runs` runs of `window_seconds`, after one-step training with noise
      injection for the rest, keeping the epoch of the best `SCORES[select]` over
      `validation_runs` validation runs as long as the trials (`select` None: the lowest
      validation window loss); the rollout-trained hierarchy with `tuned_seeds` seeds.
    - Measures: `trial_count` trials of `seconds` for fidelity; `physical_steps` steps timed,
      median of `repeats`; `video` renders the swim.
    """

    examples: int = dataclasses.field(default=40_000, metadata=Range(100, integer=True).field())
    train_seconds: float = dataclasses.field(default=240.0, metadata=SECONDS.field())
    trial_count: int = dataclasses.field(default=30, metadata=COUNT.field())
    seconds: float = dataclasses.field(default=60.0, metadata=SECONDS.field())
    repeats: int = dataclasses.field(default=5, metadata=COUNT.field())
    monolithic_hidden: int = dataclasses.field(default=128, metadata=COUNT.field())
    video: bool = True
    physical_steps: int = dataclasses.field(default=20_000, metadata=COUNT.field())
    input_noise: float = dataclasses.field(default=0.03, metadata=NON_NEGATIVE.field())
    rollout_steps: int = dataclasses.field(default=4, metadata=COUNT.field())
    rollout_share: float = dataclasses.field(default=0.6, metadata=Range(0, 1, above=True, below=True).field())
    window_runs: int = dataclasses.field(default=200, metadata=Range(2, integer=True).field())
    window_seconds: float = dataclasses.field(default=40.0, metadata=SECONDS.field())
    validation_runs: int = dataclasses.field(default=60, metadata=COUNT.field())
    select: str | None = "targets"
    tuned_seeds: int = dataclasses.field(default=3, metadata=COUNT.field())

    def __post_init__(self):
        check_fields(self)
        if self.select is not None and self.select not in SCORES:
            raise NeuroAnimatorError(f"select is one of {', '.join(SCORES)} or None, not {self.select!r}")


def run_dolphin(options, settings: DolphinSettings = DolphinSettings()) -> dict:
    """Train every dolphin emulator for the same wall time, then measure each with and
    without its regularisation steps (see `DolphinSettings`). "targets" selection keeps the
    epoch nearest both the distance and the shape targets; "swim" the one nearest the
    physical distance swum. The rollout-trained hierarchy's rows "(seed k)" beyond the first
    show how much its figures depend on training's randomness."""
    c = settings
    examples, train_seconds, trial_count, seconds = c.examples, c.train_seconds, c.trial_count, c.seconds
    repeats, monolithic_hidden, video, physical_steps = c.repeats, c.monolithic_hidden, c.video, c.physical_steps
    input_noise, rollout_steps, rollout_share = c.input_noise, c.rollout_steps, c.rollout_share
    window_runs, window_seconds, validation_runs = c.window_runs, c.window_seconds, c.validation_runs
    select, tuned_seeds = c.select, c.tuned_seeds
    model = load_model("dolphin")
    ds, data_record = dataset(options, examples, options.progress)
    train_split, validation = ds.split("train"), ds.split("validation")
    emulators, records = {}, {}
    regulariser = model.regulariser()
    one_step = train_seconds * (1 - rollout_share)
    windows, window_seconds_taken = rollout_windows(model, rollout_steps, window_runs, window_seconds,
                                                    validation_runs, seconds, options.seed, options.progress,
                                                    options.map)
    data_record["windows"] = {"runs": window_runs, "seconds": window_seconds, "steps": rollout_steps,
                              "count": int(windows["train"]["states"].shape[0]),
                              "validation_runs": validation_runs, "validation_seconds": seconds,
                              "select": select or "windows", "sampling_seconds": window_seconds_taken}
    tuned = f"noise {input_noise:g}, {rollout_steps}-step"

    for label, noise in (("monolithic", 0.0), (f"monolithic, noise {input_noise:g}", input_noise)):
        emulators[label], records[label] = _monolithic(options, ds, data_record, monolithic_hidden, train_seconds, noise)
    first, record = _monolithic(options, ds, data_record, monolithic_hidden, one_step, input_noise)
    emulators[f"monolithic, {tuned}"], records[f"monolithic, {tuned}"] = _rollout_tuned(
        options, model, first, record, windows, "monolithic", train_seconds - one_step, regulariser, select,
        options.seed)

    for label, noise in (("hierarchical", 0.0), (f"hierarchical, noise {input_noise:g}", input_noise)):
        emulators[label], records[label] = _hierarchical(options, model, train_split, validation, train_seconds,
                                                         noise, label, options.seed)
    for seed in range(options.seed, options.seed + tuned_seeds):  # the recipe's spread over training seeds
        name = f"hierarchical, {tuned}" + ("" if seed == options.seed else f" (seed {seed})")
        first, record = _hierarchical(options, model, train_split, validation, one_step, input_noise, "hierarchical",
                                      seed)
        emulators[name], records[name] = _rollout_tuned(options, model, first, record, windows, "hierarchical",
                                                        train_seconds - one_step, regulariser, select, seed)

    variants = {}
    for name, e in emulators.items():
        variants[name] = e
        variants[name + "+regularisation"] = e.with_regulariser(regulariser)

    s0, u = trials(model, trial_count, seconds, options.seed)
    # one physical run serves every variant
    physical = super_step_runs(model, s0, u, np.zeros((*u.shape[:2], 0)), N, map=options.map)
    rows = {}
    for name, e in tqdm(variants.items(), desc="dolphin fidelity", disable=not options.progress):
        rows[name] = fidelity(model, e, s0, u, physical)
    timing_s0, timing_u = trials(model, 1, physical_steps * model.dt, options.seed + 1)
    timings = {}
    timed = {name: e for name, e in variants.items() if "(seed" not in name}  # the other seeds time the same
    for name, e in tqdm(timed.items(), desc="dolphin timing", disable=not options.progress):
        timings[name] = time_against_physics(model, e, timing_s0, timing_u, np.zeros((1, timing_u.shape[1], 0)),
                                             repeats=repeats)
    files = {}
    if video:
        from ..emulate import resample
        from ..render import render_animation

        # the emulator that keeps the shape best over the trials
        shown = min(rows, key=lambda name: rows[name]["shape_error"])
        files["video_emulator"] = shown
        best = variants[shown]
        vs0, vu = s0[:1], u[:1, :40]
        phys = np.concatenate([vs0, model.simulate(vs0, hold(vu, N))[0]])
        emu = np.concatenate([vs0, best.simulate(vs0, vu)[0]])
        files["video"] = render_animation(model, resample(phys, model.dt, 30.0), resample(emu, model.dt * N, 30.0),
                                          options.out / "dolphin" / "swim.mp4", fps=30.0, progress=options.progress)
    result = {"command": options.command, "machine": machine_info(), "n": N, "examples": examples,
              "train_seconds": train_seconds, "rollout_share": rollout_share, "trials": trial_count,
              "tuned_seeds": tuned_seeds,
              "seconds": seconds, "shape_bound": SHAPE_BOUND,
              "data": data_record, "training": records, "fidelity": rows, "timing": timings, "files": files,
              "physical_us_per_step": timings["monolithic"]["physical_seconds"] / timings["monolithic"]["physical_steps"] * 1e6}
    write_result(options, "dolphin", result)
    return result


def dolphin_summary(result: dict) -> str:
    """`bench dolphin`'s table on the terminal (`run_dolphin`'s result)."""
    lines = [(f"{'dolphin emulator':<60}{'state err':>10}{'shape err m':>12}{'forward':>9}{'start heading':>14}"
              f"{'speed-up':>10}")]
    for name, r in result["fidelity"].items():
        timed = result["timing"].get(name)  # the hierarchy's other training seeds are not timed again
        lines.append(f"{name:<60}{r['mean_abs_error']:>10.4f}{r['shape_error']:>12.4f}{r['forward_ratio']:>9.2f}"
                     f"{r['start_heading_ratio']:>14.2f}" + (f"{timed['speedup']:>9.0f}x" if timed else f"{'-':>10}"))
    return "\n".join(lines)
