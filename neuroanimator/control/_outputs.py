"""What a solved task leaves on disk: the controller, the convergence plot, the side-by-side
video and summary.json (`neuroanimator control TASK` and `bench control`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import _io
from ..emulate import resample
from ..gltf import write_glb
from ..render import plot_convergence, render_animation, unit_quaternions
from ._replay import save_controller
from ._solve import TaskResult


def replay_summary(replay) -> dict:
    """A replay on the physical model as summary.json records it (objective, errors, met, cost)."""
    return {"objective": replay.objective, "errors": replay.errors, "met": replay.met, "seconds": replay.seconds,
            "iterations": replay.iterations, "replays": replay.replays, "member": replay.member,
            "members": replay.members}


def result_summary(result: TaskResult) -> dict:
    """A task's result as summary.json records it: task, goal, synthesis, and each replay."""
    s = result.synthesis
    return {
        "task": result.task.name, "model": result.task.model, "goal": dict(zip(result.task.goal_names, result.goal.tolist())),
        "tolerances": result.task.tolerances,
        "synthesis": {"iterations": s.iterations, "starts": s.starts, "seconds": s.seconds,
                      "compile_seconds": s.compile_seconds,
                      "succeeded_on_emulator": s.succeeded, "message": s.message,
                      "objective": s.history[-1] if s.history else None, "history": s.history},
        "emulator_errors": result.emulator_errors,
        "open_loop": replay_summary(result.open_loop),
        "closed_loop": None if result.closed_loop is None else {**replay_summary(result.closed_loop),
                                                                 "replan_every": result.replan_every},
        "corrected": None if result.corrected is None else replay_summary(result.corrected),
    }


def write_outputs(result: TaskResult, problem, out: Path, *, fps: float, video: bool, progress: bool,
                  metadata: dict, gltf: bool = False) -> dict:
    """controller.npz, convergence.png, control.mp4 (physical replay left, emulated plan
    right, with the goal's markers and the task's top-down view), with `gltf` the same
    animation as control.glb, and summary.json under `out`."""
    task, model = result.task, problem.model
    # The controller written: the corrected one where asked for, else the re-planned one.
    final = result.corrected or result.closed_loop or result.open_loop
    out.mkdir(parents=True, exist_ok=True)
    variables = result.synthesis.variables if final.variables is None else final.variables
    save_controller(out / "controller.npz", controls=final.controls, variables=variables,
                    initial_state=result.initial_state,
                    metadata={**metadata, "task": task.name, "goal": result.goal.tolist(), "n": task.n,
                              "closed_loop": final is result.closed_loop,
                              "corrected_replays": final.replays if final is result.corrected else 0,
                              "emulator_member": final.member})
    files = {"controller": str(out / "controller.npz")}
    markers = task.markers(model, result.goal)
    files["convergence"] = str(plot_convergence(
        {result.synthesis.message: result.synthesis.history}, out / "convergence.png",
        title=f"{task.name}: objective on the emulator per iteration"))
    if video or gltf:
        physical = np.concatenate([result.initial_state[None], final.fine])
        physical_frames = unit_quaternions(model.layout, resample(physical, model.dt, fps))
        # the plan the controller came from: another emulator's where a member's was kept
        plan = result.corrected_plan if final is result.corrected and result.corrected_plan is not None \
            else result.synthesis.states
        emulated_frames = unit_quaternions(model.layout, resample(plan, task.n * model.dt, fps))
        frame_steps = np.minimum((np.arange(len(physical_frames)) / fps / (task.n * model.dt) + 1e-9).astype(int),
                                 task.steps - 1)
    if video:
        files["video"] = render_animation(model, physical_frames, emulated_frames, out / "control.mp4", fps=fps,
                                          progress=progress, controls=final.controls[frame_steps], markers=markers,
                                          top_down=task.top_down)
    if gltf:
        files["gltf"] = str(write_glb(model, physical_frames, emulated_frames, out / "control.glb", fps=fps, n=task.n,
                                      extras={"task": task.name, "goal": result.goal.tolist()}, markers=markers))
    summary = {**result_summary(result), "markers": [m.to_json() for m in markers], **metadata, "files": files}
    _io.atomic_write_bytes(out / "summary.json", json.dumps(summary, indent=2).encode())
    return summary
