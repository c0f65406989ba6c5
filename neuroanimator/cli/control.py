"""`neuroanimator control TASK`: a controller synthesised by backpropagation through the
emulator (paper sec. 4, 6), replayed on the physical model."""

from __future__ import annotations

from pathlib import Path

from ._arguments import csv, refuse_existing


def add_parser(sub):
    from ..control import METHODS, TASKS

    lines = "; ".join(f"{t.name}: {t.description}, goal {','.join(t.goal_names)} (e.g. "
                      f"{','.join(f'{g:g}' for g in t.default_goal)})" for t in TASKS.values())
    p = sub.add_parser("control", help="synthesise a controller by backpropagation through the emulator (paper sec. 4, 6)",
                       description="Find the controls that meet a task's goal on the emulator, replay them on the "
                                   "physical model, and write controller.npz, convergence.png, control.mp4 "
                                   f"(physical left, emulated plan right) and summary.json. Tasks: {lines}.")
    # Checked against the registry when the command runs (`get_task`), so that tasks
    # registered after the parser was built are found too.
    p.add_argument("task", metavar="TASK", help=f"one of {', '.join(TASKS)}")
    p.add_argument("--goal", type=csv("numbers", float), default=None,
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
    p.set_defaults(func=run)


def _control_emulator(task, args):
    """The emulator a control task runs on: `--checkpoint`, or the task's benchmark emulator
    from the cache (trained there on first use)."""
    from ..bench import default_spec, trained_emulator
    from ..emulator import check_checkpoint_matches, load_checkpoint
    from ..physics import load_model

    model = load_model(task.model)
    if args.checkpoint:
        emulator, meta, _ = load_checkpoint(args.checkpoint)
        check_checkpoint_matches(meta, model.name, model.content_hash, task.n, path=args.checkpoint)
        return model, emulator, {"emulator": str(args.checkpoint)}
    spec = default_spec(task.model, task.n, seed=args.seed, **task.emulator.training)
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


def run(args):
    from ..control import TaskProblem, get_task, solve, write_outputs

    task = get_task(args.task)
    goal = task.check_goal(task.default_goal if args.goal is None else args.goal)
    out = Path(args.out)
    if not args.overwrite:
        refuse_existing(out / "summary.json")
    model, emulator, source = _control_emulator(task, args)
    method = args.method or task.synthesis.method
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
