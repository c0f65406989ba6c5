"""The `neuroanimator` command line: generate | train | emulate | demo | models."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from .._errors import NeuroAnimatorError


def _model_argument(parser, default="pendulum-active", required=False):
    parser.add_argument(
        "--model", default=None if required else default, required=required,
        help="a registered model name (see `neuroanimator models`) or a path to an MJCF .xml file"
        + ("" if required else f" (default: {default})"),
    )


def _train_arguments(p, **defaults):
    from ..train import METHODS, TrainConfig

    d = TrainConfig(**defaults)
    g = p.add_argument_group("network and training")
    g.add_argument("--hidden", type=int, default=d.hidden, help=f"hidden units (paper: 20 for the pendulum; default {d.hidden})")
    g.add_argument("--depth", type=int, default=d.depth, help=f"hidden layers (paper: 1; default {d.depth})")
    g.add_argument("--activation", default=d.activation, choices=["sigmoid", "tanh", "relu", "silu"],
                   help="hidden-unit activation (paper: logistic sigmoid)")
    g.add_argument("--method", default=d.method, choices=METHODS,
                   help="adam (default, cosine-decayed), sgd-momentum (paper: mini-batch ~30 with momentum), "
                        "lbfgs (full batch, second order; the paper used conjugate gradient)")
    g.add_argument("--lr", type=float, default=None, help="learning rate (default: 3e-3 adam, 0.02 sgd-momentum, 1.0 lbfgs)")
    g.add_argument("--momentum", type=float, default=d.momentum, help=f"momentum for sgd-momentum (default {d.momentum})")
    g.add_argument("--batch-size", type=int, default=None, help="mini-batch size (default: 64 adam, 30 sgd-momentum)")
    g.add_argument("--max-epochs", type=int, default=d.max_epochs, help=f"epoch budget (default {d.max_epochs})")
    g.add_argument("--patience", type=int, default=d.patience,
                   help=f"stop after this many epochs without validation improvement (default {d.patience})")
    g.add_argument("--max-seconds", type=float, default=None,
                   help="stop training after this wall time (adam then anneals its learning rate over this budget)")
    g.add_argument("--normalisation", default=d.normalisation, choices=["per-variable", "pooled", "robust"],
                   help="T_sigma per variable (default), pooled per group (paper Appendix A), or robust: outputs "
                        "centred on their median and scaled by their median absolute deviation, so that rare large "
                        "changes (contacts) do not set the unit of the common small ones (beyond the paper)")
    g.add_argument("--loss", default=d.loss, choices=["mse", "huber"],
                   help="training loss on the normalised state change: mse (paper) or huber (squared within one "
                        "normalised unit, linear beyond: unfittable outliers pull less; beyond the paper)")
    g.add_argument("--input-noise", type=float, default=d.input_noise,
                   help="train on input states perturbed by this many standard deviations of each variable's "
                        "one-step change, targets to the true next state (beyond the paper; default 0: off)")
    g.add_argument("--train-seed", type=int, default=d.seed, help="seed for weights and mini-batch order")


def _config_from(args):
    from ..train import TrainConfig

    return TrainConfig(
        method=args.method, hidden=args.hidden, depth=args.depth, activation=args.activation,
        learning_rate=args.lr, momentum=args.momentum, batch_size=args.batch_size, max_epochs=args.max_epochs,
        patience=args.patience, max_seconds=args.max_seconds, normalisation=args.normalisation,
        input_noise=args.input_noise, loss=args.loss, seed=args.train_seed,
    )


def _refuse_existing(path: Path, flag="--overwrite"):
    if path.exists():
        raise NeuroAnimatorError(f"{path} exists; remove it or pass {flag}")


def cmd_models(args):
    from ..physics import load_model, model_names

    rows = []
    for name in model_names():
        m = load_model(name)
        rows.append((name, m.layout.state.size, m.layout.control.size, m.layout.force.size, m.dt))
    print(f"{'model':<20}{'state':>7}{'control':>9}{'force':>7}{'dt (s)':>9}")
    for r in rows:
        print(f"{r[0]:<20}{r[1]:>7}{r[2]:>9}{r[3]:>7}{r[4]:>9.4g}")


def cmd_generate(args):
    from ..data import generate
    from ..physics import load_model

    out = Path(args.out)
    if not args.overwrite:
        _refuse_existing(out)
    model = load_model(args.model)
    t = time.perf_counter()
    ds = generate(model, args.n, args.examples, seed=args.seed, run_seconds=args.run_seconds)
    ds.save(out)
    s = ds.metadata["splits"]
    print(f"wrote {out}: {args.examples} examples of {model.name} N^{args.n} "
          f"(train {s['train']}, validation {s['validation']}, test {s['test']}) in {time.perf_counter() - t:.1f} s")


def cmd_train(args):
    from ..data import Dataset
    from ..physics import load_model
    from ..train import train

    ds = Dataset.load(args.data)
    if args.model is not None:
        model = load_model(args.model)
        ds.check_matches(model.name, model.content_hash, args.n, path=args.data)
    elif args.n is not None and ds.n != args.n:
        raise NeuroAnimatorError(f"{args.data} has super timestep N^{ds.n}, expected N^{args.n}")
    t = time.perf_counter()
    _, meta = train(ds, args.out, _config_from(args), resume=args.resume)
    p = meta["progress"]
    print(f"wrote {args.out}: {meta['model']} N^{meta['n']}, {p['epoch']} epochs, best validation loss "
          f"{meta['validation_loss']:.3e} (normalised MSE) at epoch {p['best_epoch']}, "
          f"{time.perf_counter() - t:.1f} s this run")


def _load_for_emulation(args):
    from ..emulator import check_checkpoint_matches, load_checkpoint
    from ..physics import load_model

    emulator, meta, _ = load_checkpoint(args.checkpoint)
    model = load_model(args.model or meta["model"])
    check_checkpoint_matches(meta, model.name, model.content_hash, args.n, path=args.checkpoint)
    return model, emulator, meta


def cmd_emulate(args):
    from ._emulation import parse_state, read_array, run_emulation

    out = Path(args.out)
    if not args.overwrite:
        _refuse_existing(out / "summary.json")
    model, emulator, _ = _load_for_emulation(args)
    s0 = parse_state(args.initial_state, emulator.layout.state.size) if args.initial_state else None
    u = read_array(args.controls, "controls") if args.controls else None
    f = read_array(args.forces, "forces") if args.forces else None
    summary = run_emulation(
        model, emulator, out, seconds=args.seconds, seed=args.seed, fps=args.fps, video=not args.no_video,
        initial_state=s0, controls=u, forces=f,
    )
    _print_summary(summary, out)


def _print_summary(summary, out):
    print(f"\n{summary['model']} N^{summary['n']}, {summary['seconds']:.1f} s of motion")
    print(f"  mean |state error| vs physics: {summary['mean_abs_error']:.4f}")
    t = summary["timing"]
    print(f"  physics {t['physical_seconds'] * 1e3:.3f} ms, emulator {t['emulator_seconds'] * 1e3:.3f} ms "
          f"-> speed-up {summary['speedup']:.0f}x (medians of {t['repeats']})")
    if "train_seconds" in summary:
        print(f"  training time                : {summary['train_seconds']:.1f} s")
    for k, v in summary["files"].items():
        print(f"  {k:<12} {v}")
    print(f"  summary      {out / 'summary.json'}")


def cmd_demo(args):
    from ..data import generate
    from ..physics import load_model
    from ..train import train
    from ._emulation import run_emulation

    out = Path(args.out)
    model = load_model(args.model)
    started = time.perf_counter()
    print(f"[1/3] sampling {args.examples} transitions of {model.name} for N^{args.n}")
    ds = generate(model, args.n, args.examples, seed=args.seed)
    out.mkdir(parents=True, exist_ok=True)
    ds.save(out / "dataset.npz")
    checkpoint = out / "emulator.npz"
    if checkpoint.exists():
        checkpoint.unlink()  # the demo trains from scratch; this file is its own earlier output
    print(f"[2/3] training the N^{args.n} emulator from scratch")
    t = time.perf_counter()
    emulator, meta = train(ds, checkpoint, _config_from(args))
    train_seconds = time.perf_counter() - t
    print(f"[3/3] emulating {args.seconds:g} s next to MuJoCo and rendering")
    summary = run_emulation(
        model, emulator, out, seconds=args.seconds, seed=args.seed + 1000, fps=args.fps, video=True,
        extra_summary={
            "train_seconds": train_seconds,
            "validation_loss": meta["validation_loss"],
            "epochs": meta["progress"]["epoch"],
            "examples": args.examples,
        },
    )
    summary["total_seconds"] = time.perf_counter() - started
    from .. import _io

    _io.atomic_write_bytes(out / "summary.json", json.dumps(summary, indent=2).encode())
    _print_summary(summary, out)
    print(f"  total wall time              : {summary['total_seconds']:.1f} s")


def _csv(kind, cast=str):
    def parse(text):
        try:
            items = tuple(cast(x.strip()) for x in text.split(",") if x.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected comma-separated {kind}, got {text!r}") from None
        if not items:
            raise argparse.ArgumentTypeError(f"expected at least one {kind}")
        return items

    return parse


def _bench_options(args):
    from ..bench import BenchOptions

    overrides = {"examples": args.examples, "hidden": args.hidden, "max_epochs": args.max_epochs,
                 "input_noise": args.input_noise}
    return BenchOptions(
        models=args.models, super_steps=args.super_steps, out=Path(args.out),
        report=None if args.no_report else Path(args.report), cache=args.cache, retrain=args.retrain,
        seed=args.seed, overrides=overrides, command="neuroanimator " + " ".join(sys.argv[1:]),
    )


def dolphin_summary(result: dict) -> str:
    """`bench dolphin`'s table on the terminal."""
    lines = [f"{'dolphin emulator':<60}{'state err':>10}{'shape err m':>12}{'forward':>9}{'start heading':>14}"
             f"{'speed-up':>10}"]
    for name, r in result["fidelity"].items():
        timed = result["timing"].get(name)  # the hierarchy's other training seeds are not timed again
        lines.append(f"{name:<60}{r['mean_abs_error']:>10.4f}{r['shape_error']:>12.4f}{r['forward_ratio']:>9.2f}"
                     f"{r['start_heading_ratio']:>14.2f}" + (f"{timed['speedup']:>9.0f}x" if timed else f"{'-':>10}"))
    return "\n".join(lines)


def cmd_bench(args):
    from .. import bench

    options = _bench_options(args)
    if args.benchmark == "table2":
        result = bench.run_table2(options, physical_steps=args.steps, repeats=args.repeats, batch=args.batch,
                                  batch_physical_steps=args.batch_steps)
        print(f"\n{'model':<18}{'N':>5}{'':<17}{'physical ms':>12}{'emulator ms':>13}{'speed-up':>10}")
        for r in result["rows"]:
            variant = f"+ {r['variant']}" if "variant" in r else ""
            print(f"{r['model']:<18}{r['n']:>5} {variant:<16}{r['physical_seconds'] * 1e3:>12.3f}"
                  f"{r['emulator_seconds'] * 1e3:>13.4f}{r['speedup']:>9.0f}x")
        for b in result["batched"]:
            print(f"{b['model']:<18}{b['n']:>5}  batch of {b['trajectories']}: speed-up {b['speedup']:.0f}x, "
                  f"emulator {b['gflops']:.1f} GFLOP/s (matmul {result['matmul_gflops']:.0f} GFLOP/s)")
    elif args.benchmark == "fig12":
        result = bench.run_fig12(options, trials=args.trials, seconds=args.seconds)
        print(f"\n{'model':<18}{'N':>5}{'mean |error|':>14}")
        for model, by_n in result["models"].items():
            for n, v in by_n.items():
                print(f"{model:<18}{n:>5}{v['mean_abs_error']:>14.4f}")
        print(f"plot: {result['plot']}")
    elif args.benchmark == "control":
        from ..control import get_task

        for t in args.tasks:
            get_task(t)
        if args.goals < 1 or args.replan_every < 0 or args.baseline_evaluations < 1:
            raise NeuroAnimatorError("--goals and --baseline-evaluations must be positive, --replan-every >= 0")
        result = bench.run_control(options, tasks=args.tasks, goals=args.goals, replan_every=args.replan_every,
                                   replan_iterations=args.replan_iterations,
                                   baseline_evaluations=args.baseline_evaluations,
                                   baseline_seconds=args.baseline_seconds, video=not args.no_video)
        print(f"\n{'task':<16}{'iterations':>11}{'s':>7}{'compile s':>10}{'open met':>9}{'closed met':>11}"
              f"{'goals open':>11}{'goals closed':>13}  vs best baseline (open, closed loop)")
        for name, t in result["tasks"].items():
            s, g = t["synthesis"], t["random_goals"]
            print(f"{name:<16}{s['iterations']:>11}{s['seconds']:>7.2f}{s['compile_seconds']:>10.2f}"
                  f"{str(t['open_loop']['met']):>9}{str((t['closed_loop'] or {}).get('met')):>11}"
                  f"{g['open_loop_met']:>8}/{g['count']:<2}{g['closed_loop_met']:>10}/{g['count']:<2}"
                  "  " + ", ".join(f"{'>' if v['lower_bound'] else ''}{v['speedup']:.0f}x" for v in t["speedups"].values()))
    elif args.benchmark == "dolphin":
        if args.examples_dolphin < 100 or args.train_seconds <= 0 or args.trials < 1:
            raise NeuroAnimatorError("--dolphin-examples >= 100, --train-seconds > 0 and --trials >= 1 are needed")
        if (args.rollout_steps < 1 or not 0 < args.rollout_share < 1 or args.tuned_seeds < 1
                or args.validation_runs < 1):
            raise NeuroAnimatorError("--rollout-steps >= 1, --rollout-share between 0 and 1, --tuned-seeds >= 1 and "
                                     "--validation-runs >= 1 are needed")
        result = bench.run_dolphin(options, examples=args.examples_dolphin, train_seconds=args.train_seconds,
                                   trial_count=args.trials, seconds=args.seconds, repeats=args.repeats,
                                   video=not args.no_video, rollout_steps=args.rollout_steps,
                                   rollout_share=args.rollout_share,
                                   select=None if args.select == "windows" else args.select,
                                   tuned_seeds=args.tuned_seeds, validation_runs=args.validation_runs)
        print("\n" + dolphin_summary(result))
    else:
        result = bench.run_train(options)
        print(f"\n{'model':<18}{'N':>5}{'sampling s':>12}{'training s':>12}{'validation':>12}")
        for r in result["rows"]:
            print(f"{r['model']:<18}{r['n']:>5}{r['data_seconds']:>12.1f}{r['train_seconds']:>12.1f}"
                  f"{r['validation_loss']:>12.2e}")
    print(f"results: {options.out / (args.benchmark + '.json')}" + ("" if args.no_report else f", report: {args.report}"))


def _control_emulator(task, args):
    """The emulator a control task runs on: `--checkpoint`, or the task's benchmark emulator
    from the cache (trained there on first use)."""
    from ..bench._suite import default_spec, trained_emulator
    from ..emulator import check_checkpoint_matches, load_checkpoint
    from ..physics import load_model

    model = load_model(task.model)
    if args.checkpoint:
        emulator, meta, _ = load_checkpoint(args.checkpoint)
        check_checkpoint_matches(meta, model.name, model.content_hash, task.n, path=args.checkpoint)
        return model, emulator, {"emulator": str(args.checkpoint)}
    spec = default_spec(task.model, task.n, seed=args.seed, **task.emulator)
    cache = Path(args.cache)
    print(f"emulator: {task.model} N^{task.n} from {cache} (trained there on first use)")
    emulator, record = trained_emulator(spec, cache)
    return model, emulator, {"emulator": record["path"]}


def compilation_cache(folder: Path) -> None:
    """Keep compiled functions in `folder` (JAX's persistent compilation cache): a later
    process compiling the same function (same emulator, task and update rule; the goal is an
    argument) loads it from there."""
    import jax

    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)


def cmd_control(args):
    from ..control import get_task
    from ..control._solve import TaskProblem, solve
    from ._control import write_outputs

    task = get_task(args.task)
    goal = task.check_goal(task.default_goal if args.goal is None else args.goal)
    out = Path(args.out)
    if not args.overwrite:
        _refuse_existing(out / "summary.json")
    model, emulator, source = _control_emulator(task, args)
    method = args.method or task.method
    if not args.no_compilation_cache:
        compilation_cache(Path(args.cache) / "xla")
    problem = TaskProblem(task, model, emulator, goal, method)
    result = solve(problem, learning_rate=args.lr, momentum=args.momentum,
                   iterations=args.iterations, replan_every=args.replan_every,
                   replan_iterations=args.replan_iterations, progress=True)
    summary = write_outputs(result, problem, out, fps=args.fps, video=not args.no_video, progress=True,
                            metadata={**source, "model_hash": model.content_hash, "method": method,
                                      "seed": args.seed})
    s = result.synthesis
    print(f"\n{task.name}: goal {', '.join(f'{k}={v:g}' for k, v in summary['goal'].items())}")
    print(f"  synthesis: {s.iterations} iterations, {s.seconds:.2f} s (+ {s.compile_seconds:.2f} s compilation); "
          f"{s.message}")
    rows = [("emulator", result.emulator_errors, None), ("physics, open loop", result.open_loop.errors, result.open_loop.met)]
    if result.closed_loop is not None:
        rows.append((f"physics, re-planned every {args.replan_every}", result.closed_loop.errors, result.closed_loop.met))
    for label, errors, met in rows:
        text = ", ".join(f"{k} {v:.3g}" for k, v in errors.items())
        print(f"  {label:<30} {text}" + ("" if met is None else ("  -> goal met" if met else "  -> goal missed")))
    print(f"  tolerances: {', '.join(f'{k} {v:g}' for k, v in task.tolerances.items())}")
    for k, v in summary["files"].items():
        print(f"  {k:<12} {v}")
    print(f"  summary      {out / 'summary.json'}")


def _add_control_parser(sub):
    from ..control import METHODS, TASKS

    lines = "; ".join(f"{t.name}: {t.description}, goal {','.join(t.goal_names)} (e.g. "
                      f"{','.join(f'{g:g}' for g in t.default_goal)})" for t in TASKS.values())
    p = sub.add_parser("control", help="synthesise a controller by backpropagation through the emulator (paper sec. 4, 6)",
                       description="Find the controls that meet a task's goal on the emulator, replay them on the "
                                   "physical model, and write controller.npz, convergence.png, control.mp4 "
                                   f"(physical left, emulated plan right) and summary.json. Tasks: {lines}.")
    p.add_argument("task", choices=list(TASKS), metavar="TASK", help=f"one of {', '.join(TASKS)}")
    p.add_argument("--goal", type=_csv("numbers", float), default=None,
                   help="comma-separated goal (see above; default: the task's example goal); a goal that starts with a minus sign is written --goal=-2,2,0")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier result in --out")
    p.add_argument("--method", default=None, choices=METHODS,
                   help="update rule: gradient-descent (paper eq. 13), momentum (eq. 14-15), adam, or "
                        "levenberg-marquardt (Gauss-Newton steps on a sum-of-squares objective). Default: the "
                        "task's, levenberg-marquardt except dolphin-swim's momentum")
    p.add_argument("--lr", type=float, default=None,
                   help="learning rate eta for gradient-descent, momentum and adam (default: the task's)")
    p.add_argument("--momentum", type=float, default=None,
                   help="momentum alpha (paper: 0.5; default: the task's, 0.5 except dolphin-swim's 0.3)")
    p.add_argument("--iterations", type=int, default=None, help="iteration budget (default: the task's, 30)")
    p.add_argument("--replan-every", type=int, default=0,
                   help="close the loop: re-plan from the physical state every this many super steps "
                        "(0, the default: open loop, as in the paper)")
    p.add_argument("--replan-iterations", type=int, default=5, help="iterations per re-plan (default 5)")
    p.add_argument("--checkpoint", default=None, help="emulator checkpoint (default: the task's benchmark emulator)")
    p.add_argument("--cache", default="benchmarks/cache", help="folder of cached benchmark emulators (default benchmarks/cache)")
    p.add_argument("--seed", type=int, default=0, help="seed of the benchmark emulator's data and training (default 0)")
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate (default 30)")
    p.add_argument("--no-video", action="store_true", help="skip rendering the mp4")
    p.add_argument("--no-compilation-cache", action="store_true",
                   help="compile from scratch: by default the compiled synthesis function is kept in --cache/xla "
                        "(JAX's persistent cache), so a later run of the task with the same emulator, any goal, "
                        "loads it instead of compiling")
    p.set_defaults(func=cmd_control)


def _add_bench_parser(sub):
    from ..bench._suite import MODELS

    p = sub.add_parser("bench", help="benchmarks: the paper's Table 2 (speed), Fig. 12 (fidelity), training time",
                       description="Run a benchmark, write <out>/<benchmark>.json and regenerate the report "
                                   "(BENCHMARKS.md). Emulators are trained once and cached under <out>/cache, "
                                   "keyed by model, super timestep, data and seed.")
    benches = p.add_subparsers(dest="benchmark", required=True, metavar="BENCHMARK")
    helps = {
        "table2": "wall time of 20,000 physical steps on MuJoCo vs the emulator, one trajectory and a batch",
        "fig12": "emulation error over 60 s from releases up to horizontal, 30 trials, per super timestep",
        "train": "wall time to sample data and train each benchmark emulator (as measured when trained; "
                 "--retrain measures again)",
        "dolphin": "the deformable dolphin: monolithic and hierarchical N^50 emulators trained for the same "
                   "time (one step at a time, with noise injection, and then through 4-step rollouts), with and "
                   "without regularisation: speed against our simulator, 60 s fidelity and shape",
        "control": "controller synthesis per task: BPTT iterations and time, replay on physics (open and "
                   "closed loop), random goals, gradient-free baselines on physics, Fig. 14",
    }
    for name, text in helps.items():
        b = benches.add_parser(name, help=text, description=text)
        b.add_argument("--models", type=_csv("model names"), default=MODELS,
                       help=f"comma-separated models (default {','.join(MODELS)})")
        b.add_argument("--n", dest="super_steps", type=_csv("integers", int), default=None,
                       help="comma-separated super timesteps (default: the paper's Table 2 rows, "
                            "25,50,100 for the pendulums and 50 for the lander and truck)")
        b.add_argument("--out", default="benchmarks", help="folder for results, plots and the cache (default benchmarks)")
        b.add_argument("--report", default="BENCHMARKS.md", help="report to regenerate (default BENCHMARKS.md)")
        b.add_argument("--no-report", action="store_true", help="write the results only")
        b.add_argument("--cache", default=None, help="folder of cached emulators (default <out>/cache)")
        b.add_argument("--retrain", action="store_true", help="train the emulators again even if cached")
        b.add_argument("--seed", type=int, default=0, help="seed for data, training and trials (default 0)")
        g = b.add_argument_group("emulator settings (defaults: the benchmark's, see BENCHMARKS.md)")
        g.add_argument("--examples", type=int, default=None, help="training examples per emulator")
        g.add_argument("--hidden", type=int, default=None, help="hidden units")
        g.add_argument("--max-epochs", type=int, default=None, help="training epoch budget")
        g.add_argument("--input-noise", type=float, default=None,
                       help="noise injection during training, in standard deviations of the one-step change")
        if name == "table2":
            b.add_argument("--steps", type=int, default=20000, help="physical timesteps timed (default 20000, paper)")
            b.add_argument("--repeats", type=int, default=21, help="timing repeats, median reported (default 21)")
            b.add_argument("--batch", type=int, default=1024, help="trajectories in the batched line (default 1024)")
            b.add_argument("--batch-steps", type=int, default=2000,
                           help="physical timesteps per trajectory in the batched line (default 2000)")
        if name == "control":
            from ..control import TASKS

            b.add_argument("--tasks", type=_csv("task names"), default=tuple(TASKS),
                           help=f"comma-separated tasks (default {','.join(TASKS)})")
            b.add_argument("--goals", type=int, default=20, help="random goals per task (default 20)")
            b.add_argument("--replan-every", type=int, default=1,
                           help="closed loop: re-plan every this many super steps (default 1; 0: open loop only)")
            b.add_argument("--replan-iterations", type=int, default=5, help="iterations per re-plan (default 5)")
            b.add_argument("--baseline-evaluations", type=int, default=20_000,
                           help="evaluation budget of each gradient-free baseline (default 20000; the 120 s time budget "
                                "usually ends them first)")
            b.add_argument("--baseline-seconds", type=float, default=120.0,
                           help="time budget of each gradient-free baseline (default 120)")
            b.add_argument("--no-video", action="store_true", help="skip the mp4 of each task")
        if name == "dolphin":
            b.add_argument("--dolphin-examples", dest="examples_dolphin", type=int, default=40000,
                           help="training examples (default 40000; paper Table 1: 64,000 global, 32,000 local)")
            b.add_argument("--train-seconds", type=float, default=240.0,
                           help="training wall time of each emulator (equal for all; default 240)")
            b.add_argument("--trials", type=int, default=30, help="swimming trials for fidelity (default 30)")
            b.add_argument("--seconds", type=float, default=60.0, help="seconds per trial (default 60)")
            b.add_argument("--repeats", type=int, default=5, help="timing repeats, median reported (default 5)")
            b.add_argument("--rollout-steps", type=int, default=4,
                           help="super steps per window of the rollout-trained emulators (default 4)")
            b.add_argument("--tuned-seeds", type=int, default=3,
                           help="training seeds of the rollout-trained hierarchy, to show its spread (default 3)")
            b.add_argument("--rollout-share", type=float, default=0.6,
                           help="share of --train-seconds the rollout-trained emulators spend on rollouts, after "
                                "one-step training for the rest (default 0.6)")
            b.add_argument("--select", choices=("targets", "swim", "windows"), default="targets",
                           help="which epoch of rollout training to keep, by the free validation runs (as long as the "
                                "trials): 'targets' the one nearest both the 10%% distance and the shape targets, "
                                "max(|distance ratio - 1| / 0.1, shape error / 0.02 m) (default); 'swim' the one whose "
                                "distance swum is nearest the physical one; 'windows' the one of the lowest validation "
                                "loss on the short windows")
            b.add_argument("--validation-runs", type=int, default=60,
                           help="validation runs for rollout training and --select targets|swim (default 60)")
            b.add_argument("--no-video", action="store_true", help="skip the mp4")
        if name == "fig12":
            b.add_argument("--trials", type=int, default=30, help="trials (default 30, paper)")
            b.add_argument("--seconds", type=float, default=60.0, help="seconds per trial (default 60, paper)")
        b.set_defaults(func=cmd_bench)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="neuroanimator",
        description="Learn fast neural-network emulators of physics-based models (NeuroAnimator, SIGGRAPH 1998).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("models", help="list the registered physical models")
    p.set_defaults(func=cmd_models)

    p = sub.add_parser("generate", help="sample training transitions from a physical model (paper sec. 3.4)",
                       description="Simulate long runs under smooth random controls and record examples "
                                   "([s, f, u] at t, s at t + DT) at lags uniform in [DT, 5 DT].")
    _model_argument(p)
    p.add_argument("--n", type=int, default=50, help="super timestep in simulator steps, DT = n dt (default 50)")
    p.add_argument("--examples", type=int, default=30000, help="number of examples (default 30000)")
    p.add_argument("--run-seconds", type=float, default=5.0, help="length of each run before a restart from a fresh state (default 5)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", required=True, help="dataset file to write (.npz)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("train", help="train an emulator on a dataset (paper sec. 3.5)",
                       description="Train the network inside the emulator on one-step transitions; checkpoints "
                                   "are written atomically, and --resume continues a killed run.")
    p.add_argument("--data", required=True, help="dataset file from `neuroanimator generate`")
    p.add_argument("--out", required=True, help="checkpoint file to write (.npz)")
    p.add_argument("--model", default=None, help="check that the dataset was made from this model (name or MJCF path)")
    p.add_argument("--n", type=int, default=None, help="check that the dataset has this super timestep")
    p.add_argument("--resume", action="store_true", help="continue the training run recorded in --out")
    _train_arguments(p)
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("emulate", help="emulate next to the physical model; write video, error plot, summary",
                       description="Emulate from a fresh initial state at rest (or --initial-state) with fresh "
                                   "smooth random controls (or --controls), next to MuJoCo driven by the same inputs.")
    p.add_argument("--checkpoint", required=True, help="trained emulator from `neuroanimator train`")
    p.add_argument("--model", default=None, help="physical model (default: the checkpoint's)")
    p.add_argument("--n", type=int, default=None, help="check that the checkpoint has this super timestep")
    p.add_argument("--seconds", type=float, default=20.0, help="duration of the animation (default 20)")
    p.add_argument("--fps", type=float, default=30.0, help="animation frame rate for resampling (default 30)")
    p.add_argument("--seed", type=int, default=1000, help="seed for the fresh initial state and controls (default 1000)")
    p.add_argument("--initial-state", default=None, help="comma-separated initial state (angles, then velocities)")
    p.add_argument("--controls", default=None, help=".npy or .csv file, shape (super steps, control size)")
    p.add_argument("--forces", default=None, help=".npy or .csv file, shape (super steps, force size)")
    p.add_argument("--no-video", action="store_true", help="skip rendering the mp4")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier emulation in --out")
    p.set_defaults(func=cmd_emulate)

    p = sub.add_parser("demo", help="the whole pipeline on pendulum-active: data, training, emulation, video",
                       description="Generate data, train an N^50 emulator from scratch, emulate 20 s next to "
                                   "MuJoCo, and write the video, the error plot and summary.json.")
    _model_argument(p)
    p.add_argument("--n", type=int, default=50, help="super timestep in simulator steps (default 50)")
    p.add_argument("--examples", type=int, default=100000, help="training examples (default 100000)")
    p.add_argument("--seconds", type=float, default=20.0, help="emulated duration (default 20)")
    p.add_argument("--fps", type=float, default=30.0, help="video frame rate (default 30)")
    p.add_argument("--seed", type=int, default=0, help="seed for data (the emulation uses seed + 1000)")
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    # The paper's network shape (one sigmoid hidden layer), wider than its 20 units: on this
    # energetic pendulum 64 units cut the 60 s error about 4x (0.28 -> 0.067, 30k examples) for
    # the same training time.
    _train_arguments(p, hidden=64)
    p.set_defaults(func=cmd_demo)

    _add_control_parser(sub)
    _add_bench_parser(sub)

    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.func(args)
    except NeuroAnimatorError as e:
        print(f"neuroanimator: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("neuroanimator: interrupted", file=sys.stderr)
        return 130
    return 0
