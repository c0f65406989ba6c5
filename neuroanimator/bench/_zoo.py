"""`bench zoo`: MuJoCo models no one here wrote, from an empty cache to a trained emulator.

By default gymnasium's `half_cheetah.xml`, `hopper.xml` and `swimmer.xml` (the `gym` extra
ships them): planar roots, ground contact, joint limits, armature, RK4 and (the swimmer)
fluid forces; any MJCF file may be named instead. Nothing here is specific to them: each is
loaded, sampled and trained as `neuroanimator train --model FILE.xml` would, with one set of
settings (`ZOO_SETTINGS`).

Per model and super timestep `N`: the examples, sampling and training time; the one-step
validation loss; 30 trials of 10 s under fresh random controls from the model's own starts,
the mean error per state group (`state_groups`) and the valid horizon (the median over the
trials of the time until the root's position error exceeds 0.1 m or any joint angle's
0.2 rad), beside the physics' own (started 1e-6 away); the speed-up over MuJoCo, one
trajectory and a batch; and a video of one trial (MuJoCo left, the emulator right).

Per model also the `travel` task (default goal and length, on its task emulator, trained and
refined on first use as `neuroanimator control travel --model FILE.xml` does): the distance
BPTT's plan promised, what physics travelled open loop and re-planned every super step, and
what each gradient-free baseline on physics reached in `TRAVEL_BASELINE_FACTOR` times BPTT's
synthesis time, with a video of the open-loop replay beside the plan.
"""

from __future__ import annotations

import dataclasses
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from .._checks import COUNT, SECONDS, check
from .._errors import NeuroAnimatorError
from ..control import BASELINES, TaskProblem, baselines_in_budget, solve, task_for, write_outputs
from ..data import suggested_super_step
from ..emulate import compare
from ..emulator import Emulator
from ..physics import AbstractModel, Layout, LocalFrame, load_model
from . import _fig12, _table2
from ._fig12 import fidelity, release_trials, state_groups, super_step_inputs
from ._machine import machine_info
from ._options import BenchOptions, earlier_result, write_result
from ._suite import cache_stem, default_spec, is_mjcf_file, task_emulator, task_starts, trained_emulator
from ._zoo_settings import (
    JOINT_LIMIT_RAD,
    ROOT_LIMIT_M,
    TRAVEL_BASELINE_FACTOR,
    TRAVEL_CORRECT,
    TRAVEL_HEADINGS,
    TRAVEL_HEADINGS_STREAM,
    TRAVEL_MORE_STARTS,
    ZOO_BATCH,
    ZOO_BATCH_STEPS,
    ZOO_MODELS,
    ZOO_SETTINGS,
    kept_share,
)

ZOO_RANGES = {"trials": COUNT, "seconds": SECONDS, "repeats": COUNT, "physical_steps": COUNT, "batch": COUNT,
              "batch_physical_steps": COUNT}


def gym_asset(name: str) -> Path:
    """gymnasium's MJCF file `name.xml` (the `gym` extra), or a one-line error."""
    try:
        import gymnasium
    except ImportError:
        raise NeuroAnimatorError(f"the zoo's {name} comes with gymnasium: pip install 'neuroanimator[gym]', "
                                 "or name an MJCF file") from None
    path = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / f"{name}.xml"
    if not path.is_file():
        raise NeuroAnimatorError(f"gymnasium {gymnasium.__version__} has no {name}.xml")
    return path


def zoo_model_path(name: str) -> str:
    """A zoo model's MJCF path: an MJCF file as given, else one of gymnasium's by name."""
    return name if is_mjcf_file(name) else str(gym_asset(name))


def source(path: str) -> str:
    """Where a zoo model's MJCF came from, as results record it: gymnasium's own, or the file."""
    gym = Path("gymnasium") / "envs" / "mujoco" / "assets"
    return f"gymnasium's {Path(path).name}" if str(gym) in str(Path(path).parent) else path


def label(name: str) -> str:
    """How the report names a model: as the cache's file names begin (a file by its stem)."""
    return cache_stem(name)


def _horizon_groups(layout: Layout) -> dict[str, tuple[list[int], float]]:
    """The groups the valid horizon watches, with their limits: the root's position (a free
    root's, or the slides'), the joint angles."""
    groups = state_groups(layout)
    watched = {"joint positions (rad)": JOINT_LIMIT_RAD,
               ("position (m)" if isinstance(layout.frame, LocalFrame) else "positions (m)"): ROOT_LIMIT_M}
    return {g: (groups[g], limit) for g, limit in watched.items() if g in groups}


def valid_horizon(layout: Layout, error: np.ndarray, step_seconds: float) -> float:
    """Median over trials of the time until the root's position error first exceeds 0.1 m or
    any joint angle's 0.2 rad (`error`: `(trials, super_steps + 1, change_size)`); a trial
    that stays within both counts its whole length."""
    error = np.asarray(error)
    over = np.zeros(error.shape[:2], bool)
    for idx, limit in _horizon_groups(layout).values():
        over |= error[:, :, idx].max(axis=2) > limit
    last = error.shape[1] - 1
    first = np.where(over.any(axis=1), over.argmax(axis=1), last)
    return float(np.median(first) * step_seconds)


def zoo_row(model: AbstractModel, name: str, n: int, options: BenchOptions, *, trials: int, seconds: float,
            repeats: int, video: Path | None, timing: dict) -> dict:
    """One model at one `N`: trained (or from the cache), its fidelity, floor and speed."""
    given = {k: v for k, v in options.overrides.items() if v is not None}  # the command line's, else the zoo's
    spec = default_spec(name, n, seed=options.seed, **{**ZOO_SETTINGS, **given})
    assert options.cache is not None  # BenchOptions sets it
    emulator, record = trained_emulator(spec, options.cache, retrain=options.retrain, progress=options.progress,
                                        map=options.map)
    s0, u, f = release_trials(model, trials, seconds, options.seed)
    comparison = compare(model, emulator, s0, *super_step_inputs(u, f, n), map=options.map)
    step = comparison.super_step_seconds
    fid = fidelity(model.layout, comparison.error, step)
    floor_error = _fig12.floor_error(model, s0, u, f, n, np.random.default_rng([options.seed, 17]),
                                     reference=comparison.physical, map=options.map)
    floor = fidelity(model.layout, floor_error, step)
    assert isinstance(emulator, Emulator)  # the zoo's emulators are monolithic
    one = _table2.time_model_and_emulator(model, emulator, physical_steps=timing["physical_steps"], repeats=repeats,
                                          seed=options.seed)
    batch = _table2.time_model_and_emulator(model, emulator, batch=timing["batch"],
                                            physical_steps=timing["batch_physical_steps"], repeats=3, seed=options.seed)
    row = {
        "model": label(name), "source": source(name), "n": n, "dt": model.dt, "examples": spec.examples,
        "hidden": spec.config.hidden, "epochs": record["epochs"], "cached": record["cached"],
        "data_seconds": record["data_seconds"], "train_seconds": record["train_seconds"],
        "validation_loss": record["validation_loss"], "trials": trials, "seconds": seconds,
        "groups": fid["groups"], "valid_horizon": valid_horizon(model.layout, comparison.error, step),
        "floor_groups": floor["groups"], "floor_valid_horizon": valid_horizon(model.layout, floor_error, step),
        "speedup": one["speedup"], "physical_seconds": one["physical_seconds"],
        "emulator_seconds": one["emulator_seconds"], "physical_steps": one["physical_steps"],
        "batched_speedup": batch["speedup"], "batch": batch["trajectories"],
    }
    if video is not None:
        row["video"] = str(video)
        model.render_animation(comparison.physical[0], comparison.emulated[0], video, fps=1.0 / step,
                               progress=options.progress)
    return row


def travel_row(model: AbstractModel, name: str, options: BenchOptions, *, seconds: float | None,
               video: Path | None) -> dict | None:
    """`travel` on one model over `seconds` (None: the task's default): its task emulator
    (from the cache or trained and refined now, the command line's settings over the
    task's), BPTT's plan replayed on physics open loop and re-planned every super step, and
    each baseline on physics for `TRAVEL_BASELINE_FACTOR` times BPTT's synthesis time. None,
    with a line on stderr, for a model `travel` is not for (no actuators, a root that does
    not move)."""
    assert options.cache is not None  # BenchOptions sets it
    try:
        task = task_for("travel", model, seconds=seconds)
    except NeuroAnimatorError as e:
        tqdm.write(f"bench zoo: no travel row for {label(name)}: {e}", file=sys.stderr)
        return None
    emulator, record = task_emulator(task, options.cache, seed=options.seed, overrides=options.overrides,
                                     retrain=options.retrain, progress=options.progress, map=options.map)
    starts, chosen = task_starts(task, model, emulator, [record["path"]], options.cache, seed=options.seed,
                                 retrain=options.retrain, progress=options.progress)
    goal = task.check_goal(task.default_goal)
    problem = TaskProblem(task, model, emulator, goal, task.synthesis.method)
    result = solve(problem, starts=starts, replan_every=1, progress=False, correct=TRAVEL_CORRECT["correct"],
                   correct_iterations=TRAVEL_CORRECT["correct_iterations"])
    closed, corrected = result.closed_loop, result.corrected
    assert closed is not None and corrected is not None  # re-planned every super step; corrected
    synthesis = result.synthesis

    def farthest(seconds, objective):
        """The budget of `TRAVEL_BASELINE_FACTOR` x `seconds`, the baselines on physics for it,
        and the one that travelled farthest, with its distance."""
        budget = TRAVEL_BASELINE_FACTOR * seconds
        found = baselines_in_budget(problem, BASELINES, budget, objective, seed=options.seed)
        reached = {b: r["errors"]["distance"] for b, r in found.items() if "errors" in r}
        best = max(reached, key=lambda b: reached[b]) if reached else None
        return budget, found, best, reached.get(best) if best else None

    headings = _travel_headings(problem, options.seed)
    budget, baselines, best, best_distance = farthest(synthesis.seconds, result.open_loop.objective)
    later_budget, later, later_best, later_distance = farthest(corrected.seconds, corrected.objective)
    row = {
        "model": label(name), "source": source(name), "n": task.n, "seconds": task.seconds, "goal": list(goal),
        "emulator_seconds": record["train_seconds"] + record["data_seconds"], "cached": record["cached"],
        "synthesis_seconds": synthesis.seconds, "compile_seconds": synthesis.compile_seconds,
        "iterations": synthesis.iterations, "planned": result.open_loop.errors["planned_distance"],
        "open_loop": result.open_loop.errors["distance"], "shortfall": result.open_loop.errors["shortfall"],
        "met": result.open_loop.met,
        "closed_loop": closed.errors["distance"], "closed_loop_seconds": closed.seconds,
        "baseline_seconds": budget, "baselines": baselines, "best_baseline": best,
        "best_baseline_distance": best_distance,
        "corrected": {"distance": corrected.errors["distance"], "planned": corrected.errors["planned_distance"],
                      "shortfall": corrected.errors["shortfall"], "met": corrected.met,
                      "replays": corrected.replays, "seconds": corrected.seconds,
                      "baseline_seconds": later_budget, "baselines": later,
                      "best_baseline": later_best, "best_baseline_distance": later_distance},
        "headings": headings, "starts": starts,
        "starts_choice": None if chosen is None else {k: chosen[k] for k in ("mean_objective", "seconds", "cached")},
    }
    if video is not None:
        with tempfile.TemporaryDirectory() as folder:
            # the plain open-loop replay beside its plan, as the report says
            plain = dataclasses.replace(result, closed_loop=None, corrected=None)
            files = write_outputs(plain, problem, Path(folder), fps=30.0, video=True, progress=options.progress,
                                  metadata={})["files"]
            video.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(files["video"], video)
        row["video"] = str(video)
    return row


def _travel_headings(problem: TaskProblem, seed: int) -> dict[str, list[dict]]:
    """`TRAVEL_HEADINGS` more headings of `problem`'s task (its sampler, a seed stream of their
    own), each planned from one start and from `TRAVEL_MORE_STARTS` side by side and
    replayed open loop: per number of starts, a row per heading (the heading, the distances
    planned and travelled, the share kept, whether the goal was met, the synthesis seconds)."""
    task = problem.task
    rng = np.random.default_rng([seed, TRAVEL_HEADINGS_STREAM])
    goals = [task.goal_sampler(rng) for _ in range(TRAVEL_HEADINGS)]
    found: dict[str, list[dict]] = {}
    for starts in dict.fromkeys((1, TRAVEL_MORE_STARTS)):
        rows = []
        for goal in goals:
            plan, replay = problem.plan_and_replay(goal, starts=starts)
            rows.append({"heading": float(task.check_goal(goal)[0]), "planned": replay.errors["planned_distance"],
                         "open_loop": replay.errors["distance"], "shortfall": replay.errors["shortfall"],
                         "met": bool(replay.met), "synthesis_seconds": plan.seconds})
        found[str(starts)] = rows
    return found


def run_zoo(options: BenchOptions, *, models: tuple[str, ...] = ZOO_MODELS, super_steps: tuple[int, ...] | None = None,
            trials: int = 30, seconds: float = 10.0, repeats: int = 11, video: bool = True,
            physical_steps: int = _table2.PHYSICAL_STEPS, batch: int = ZOO_BATCH,
            batch_physical_steps: int = ZOO_BATCH_STEPS, travel: bool = True,
            travel_seconds: float | None = None) -> dict:
    """`bench zoo`: each model (a gymnasium asset by name, or an MJCF path) at each super
    timestep (default: `data.suggested_super_step`, the one `neuroanimator demo --model
    FILE.xml` takes), written to `<out>/zoo.json` and the report; rows of the models and
    super timesteps not run now are kept from the earlier result. The one-trajectory
    speed-up times `physical_steps` simulator steps, the batched one `batch` trajectories of
    `batch_physical_steps`. With `travel`, each model's `travel_row` over `travel_seconds`
    (None: the task's 5 s) too, under `travel` (models not run now keep theirs)."""
    check(ZOO_RANGES, trials=trials, seconds=seconds, repeats=repeats, physical_steps=physical_steps, batch=batch,
          batch_physical_steps=batch_physical_steps)
    timing = {"physical_steps": physical_steps, "batch": batch, "batch_physical_steps": batch_physical_steps}
    paths = [zoo_model_path(m) for m in models]
    loaded = [load_model(p) for p in paths]
    rows = []
    tasks = [(p, m, n) for p, m in zip(paths, loaded) for n in (super_steps or (suggested_super_step(m),))]
    travels = []
    with tqdm(total=len(tasks) + (len(paths) if travel else 0), desc="bench zoo", unit="emulator",
              disable=not options.progress) as bar:
        for path, model, n in tasks:
            bar.set_postfix_str(f"{label(path)} N^{n}")
            clip = options.out / "zoo" / f"{label(path)}-N{n}.mp4" if video else None
            rows.append(zoo_row(model, path, n, options, trials=trials, seconds=seconds, repeats=repeats, video=clip,
                                timing=timing))
            bar.update(1)
        for path, model in zip(paths, loaded) if travel else ():
            bar.set_postfix_str(f"{label(path)} travel")
            clip = options.out / "zoo" / f"{label(path)}-travel.mp4" if video else None
            trip = travel_row(model, path, options, seconds=travel_seconds, video=clip)
            travels += [trip] if trip is not None else []
            bar.update(1)
    earlier = earlier_result(options, "zoo")
    ran = {(r["model"], r["n"]) for r in rows}
    kept = [r for r in earlier.get("rows", []) if (r["model"], r["n"]) not in ran]
    travelled = {r["model"] for r in travels}
    kept_travel = [r for r in earlier.get("travel", []) if r["model"] not in travelled]
    machine = machine_info()
    stamp = {"command": options.command, "machine": machine}
    result = {**stamp, "rows": kept + [{**stamp, **r} for r in rows],
              "travel": kept_travel + [{**stamp, **r} for r in travels]}
    write_result(options, "zoo", result)
    return result


def zoo_summary(result: dict) -> str:
    """`bench zoo`'s table on the terminal (`run_zoo`'s result)."""
    head = f"{'model':<14}{'N':>4}{'train s':>9}{'loss':>10}{'horizon s':>11}{'floor s':>9}{'speed-up':>10}"
    lines = [head + f"{'batched':>9}"]
    for r in result["rows"]:
        lines.append(f"{r['model']:<14}{r['n']:>4}{r['data_seconds'] + r['train_seconds']:>9.0f}"
                     f"{r['validation_loss']:>10.2e}{r['valid_horizon']:>11.2f}{r['floor_valid_horizon']:>9.2f}"
                     f"{r['speedup']:>9.0f}x{r['batched_speedup']:>8.0f}x")
    if result.get("travel"):
        lines += ["", (f"{'travel':<14}{'planned m':>10}{'open loop m':>12}{'kept':>7}{'re-planned m':>13}"
                      f"{'best baseline m':>16}")]
        for r in result["travel"]:
            best = r["best_baseline_distance"]
            share = kept_share(r)
            kept = f"{'-':>7}" if share is None else f"{share:>7.0%}"
            lines.append(f"{r['model']:<14}{r['planned']:>10.2f}{r['open_loop']:>12.2f}{kept}{r['closed_loop']:>13.2f}"
                         + (f"{best:>16.2f} ({r['best_baseline']})" if best is not None else f"{'-':>16}"))
    return "\n".join(lines)
