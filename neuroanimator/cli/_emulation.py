"""The emulate job shared by `neuroanimator emulate` and `neuroanimator demo`."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from .. import _io
from .._checks import check_memory
from .._errors import NeuroAnimatorError
from ..data import smooth_random_inputs, typical_controls
from ..emulate import compare, resample, time_against_physics
from ..emulator import Emulator
from ..physics import MujocoModel
from ..render import plot_state_error, render_animation, unit_quaternions


def fresh_inputs(model: MujocoModel, emulator: Emulator, super_steps: int, rng: np.random.Generator):
    """A fresh initial state (a hinge model at rest, a free body from its own sampler) and
    fresh smooth random controls and forces."""
    s0 = model.sample_release_states(rng, 1)
    layout = emulator.layout
    u = typical_controls(model, rng, 1, super_steps, emulator.dt, knot_seconds=(1.0, 3.0))
    f = smooth_random_inputs(rng, layout.force, 1, super_steps, emulator.dt, knot_seconds=(1.0, 3.0))
    return s0, u, f


def read_array(path: str, what: str) -> np.ndarray:
    """A `.npy` or `.csv` array from the user, or a one-line error."""
    p = Path(path)
    if not p.is_file():
        raise NeuroAnimatorError(f"{what} file not found: {path}")
    try:
        with warnings.catch_warnings():  # an empty file: refused below, in one line
            warnings.simplefilter("ignore", UserWarning)
            array = np.load(p, allow_pickle=False) if p.suffix == ".npy" else np.loadtxt(p, delimiter=",", ndmin=2)
    except (ValueError, OSError) as e:
        raise NeuroAnimatorError(f"cannot read {what} from {path}: {e}") from e
    if array.size == 0:
        raise NeuroAnimatorError(f"{what} file {path} holds no numbers")
    return array


def parse_state(text: str, size: int) -> np.ndarray:
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError as e:
        raise NeuroAnimatorError(f"--initial-state must be {size} comma-separated numbers, got {text!r}") from e
    if values.shape != (size,):
        raise NeuroAnimatorError(f"--initial-state must have {size} values, got {values.size}")
    return values[None]


def run_emulation(
    model: MujocoModel,
    emulator: Emulator,
    out: Path,
    *,
    seconds: float,
    seed: int,
    fps: float,
    video: bool = True,
    gltf: bool = False,
    initial_state: np.ndarray | None = None,
    controls: np.ndarray | None = None,
    forces: np.ndarray | None = None,
    progress: bool = True,
    extra_summary: dict | None = None,
) -> dict:
    """Emulate `seconds` next to the physical model; write the video, the plot and summary.json
    (and with `gltf` the animation as emulation.glb)."""
    super_steps = round(seconds / emulator.dt)
    if super_steps < 1:
        raise NeuroAnimatorError(f"--seconds must cover at least one super timestep ({emulator.dt} s)")
    layout = emulator.layout
    row = 2 * layout.state.size + layout.control.size + layout.force.size
    # The physical run at every simulator step, the two animations' frames, and their copies.
    check_memory(8 * 4 * (super_steps * emulator.n * row + seconds * fps * 2 * layout.state.size),
                 f"an emulation of {seconds:g} s at {fps:g} fps", "ask for fewer --seconds")
    rng = np.random.default_rng(seed)
    s0, u, f = fresh_inputs(model, emulator, super_steps, rng)
    if initial_state is not None:
        s0 = initial_state
    for name, given, default in (("controls", controls, u), ("forces", forces, f)):
        if given is not None and given.shape != default.shape[1:]:
            raise NeuroAnimatorError(
                f"{name} must have shape ({super_steps}, {default.shape[2]}) for {seconds} s of N^{emulator.n}, "
                f"got {given.shape}"
            )
    u = u if controls is None else controls[None]
    f = f if forces is None else forces[None]
    result = compare(model, emulator, s0, u, f)
    timing = time_against_physics(model, emulator, s0, u, f)
    out.mkdir(parents=True, exist_ok=True)
    times = np.arange(super_steps + 1) * emulator.dt
    plot = plot_state_error(
        times, result.error, emulator.layout.change_names, out / "error.png",
        title=f"{model.name}: N^{emulator.n} emulator vs MuJoCo, |error| per state variable",
    )
    physical_frames = unit_quaternions(emulator.layout, resample(result.physical[0], emulator.dt, fps))
    emulated_frames = unit_quaternions(emulator.layout, resample(result.emulated[0], emulator.dt, fps))
    # The control in force at each frame (held over its super step), for firing indicators.
    frame_steps = np.minimum((np.arange(len(physical_frames)) / fps / emulator.dt + 1e-9).astype(int), super_steps - 1)
    frame_controls = u[0][frame_steps]
    _io.save(
        out / "trajectories.npz", "trajectories",
        {"physical": result.physical[0], "emulated": result.emulated[0], "controls": u[0], "forces": f[0],
         "physical_frames": physical_frames, "emulated_frames": emulated_frames},
        {"model": model.name, "model_hash": model.content_hash, "n": emulator.n, "dt": model.dt, "fps": fps,
         "seed": seed},
    )
    paths = {"plot": str(plot), "trajectories": str(out / "trajectories.npz")}
    if video:
        paths["video"] = render_animation(model, physical_frames, emulated_frames, out / "emulation.mp4", fps=fps,
                                          progress=progress, controls=frame_controls)
    if gltf:
        from ..gltf import write_glb

        paths["gltf"] = str(write_glb(model, physical_frames, emulated_frames, out / "emulation.glb", fps=fps,
                                      n=emulator.n, extras={"seed": seed}))
    summary = {
        "model": model.name,
        "n": emulator.n,
        "seconds": super_steps * emulator.dt,
        "seed": seed,
        "mean_abs_error": float(result.error.mean()),
        "mean_abs_error_per_variable": dict(zip(emulator.layout.change_names, result.error.mean(axis=(0, 1)).tolist())),
        "final_abs_error": float(result.error[:, -1].mean()),
        "speedup": timing["speedup"],
        "timing": timing,
        **(extra_summary or {}),
        "files": paths,
    }
    _io.atomic_write_bytes(out / "summary.json", json.dumps(summary, indent=2).encode())
    return summary


def print_summary(summary: dict, out: Path) -> None:
    """An emulation's summary on the terminal."""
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
