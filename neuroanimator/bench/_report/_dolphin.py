"""The dolphin section: its emulators' training, fidelity, shape and speed."""

from __future__ import annotations

import numpy as np

from .. import _paper
from ._format import _fmt, _prose, _source, _table


def _selection(windows: dict) -> str:
    select = windows.get("select")
    if select == "swim":
        return ("keeps the epoch (0: before rollout training) whose distance swum over the free validation runs is "
                "nearest the physical one")
    if select == "targets":
        return ("keeps the epoch (0: before rollout training) whose distance swum and shape over the free "
                "validation runs are nearest both targets: the score is the worse as a fraction of its allowance, "
                f"max(|emulated / physical - 1| / {_paper.DOLPHIN_FORWARD_TOLERANCE:g}, shape error / "
                f"{_paper.DOLPHIN_SHAPE_BOUND:g} m), below 1 where both are met")
    return "keeps the epoch of its lowest validation loss on the windows"


def _seeds_sentence(result: dict) -> str:
    seeded = [k for k in result["fidelity"] if "-step" in k and k.startswith("hierarchical")
              and k.endswith("+regularisation")]
    if len(seeded) < 2:
        return ""
    f = [result["fidelity"][k] for k in seeded]
    return _prose(
        f"The rollout-trained hierarchy with regularisation, trained with {len(seeded)} seeds: forward ratio "
        + ", ".join(_fmt(x["forward_ratio"]) for x in f) + "; shape error "
        + ", ".join(_fmt(x["shape_error"]) for x in f) + " m; state error "
        + ", ".join(_fmt(x["mean_abs_error"]) for x in f) + ".")


def _dolphin_section(result: dict, relative) -> str:
    p = _paper
    plain, regularised = p.paper_speedup("dolphin", 50), p.paper_speedup("dolphin", "50+regularisation")
    time_rows, fid_rows, train_rows = [], [], []
    for name, t in result["timing"].items():
        paper = regularised if name.endswith("+regularisation") else plain
        assert paper is not None  # the paper has both dolphin rows
        target = p.TARGET_FACTOR * paper
        time_rows.append([name, t["physical_seconds"] * 1e3, t["emulator_seconds"] * 1e3, t["compile_seconds"],
                          t["speedup"], paper, target, t["speedup"] >= target])
    for name, f in result["fidelity"].items():
        fid_rows.append([name, f["mean_abs_error"], f["shape_error"], f["shape_error"] <= result["shape_bound"],
                         float(np.mean(f["forward_physical"])), float(np.mean(f["forward_emulated"])),
                         f["forward_ratio"], abs(f["forward_ratio"] - 1) <= p.DOLPHIN_FORWARD_TOLERANCE,
                         *([f["start_heading_ratio"], float(np.median(f["heading_error_degrees"]))]
                           if "start_heading_ratio" in f else [None, None])])
    for name, t in result["training"].items():
        r = t.get("rollout")
        train_rows.append([name, "earlier run" if t.get("cached") else "this run", t["train_seconds"], t["epochs"],
                           t["validation_loss"],
                           *([r["epochs"], r["initial_validation_loss"], r["validation_loss"], r["best_epoch"],
                              r["scores"][r["best_epoch"]] if r.get("scores") else None,
                              f"{_fmt(min(r['scores']))}-{_fmt(max(r['scores']))}" if r.get("scores") else None]
                             if r else [None] * 6)])
    windows = result["data"]["windows"]
    tuned = [t["rollout"] for t in result["training"].values() if "rollout" in t]
    seeds = _seeds_sentence(result)
    video = result.get("files", {}).get("video")
    rollout = [] if not tuned else [_prose(
        f"The {tuned[0]['rollout_steps']}-step emulators spent {1 - result['rollout_share']:.0%} of their time on "
        f"one-step training with noise injection, then {result['rollout_share']:.0%} on rollout training through "
        f"their regularisation steps, on {windows['count']:,} windows of {windows['runs']} swimming runs of "
        f"{windows['seconds']:g} s. Each {_selection(windows)}; {windows.get('validation_runs', '-')} validation "
        f"runs of {windows.get('validation_seconds', 0):g} s, a stream of their own, not the trials."), ""]
    return "\n".join([
        "## The dolphin (paper sec. 3.3, 5.3)",
        "",
        _source(result),
        "",
        _prose(
            f"Physical model: our JAX mass-spring dolphin, {result['physical_us_per_step']:.0f} us a step. The "
            f"emulators are all `N^{result['n']}`, trained on the same {result['examples']:,} examples for "
            f"{result['train_seconds']:g} s of wall time each; a hierarchical one's validation loss is the mean "
            "over its 7 networks. Emulators trained in an earlier run of this command come from its cache, "
            "with the training figures of that run. `+regularisation`: with the regularisation steps after every "
            "emulation step."),
        "",
        _table(["emulator", "trained in", "training s", "epochs (all)", "one-step validation loss", "rollout epochs",
                "rollout loss before", "rollout loss kept", "epoch kept", "score kept", "scores"], train_rows),
        "",
        *rollout,
        _prose("Table 2 (20,000 physical steps, one trajectory; paper: 63.00 s physical, 0.95 s `N^50`, 2.48 s "
               f"with regularisation). Target: {p.TARGET_FACTOR:g}x the paper's speed-up."),
        "",
        _table(["emulator", "physical ms", "emulator ms", "compile s", "speed-up", "paper speed-up", "target",
                "met"], time_rows),
        "",
        _prose(
            f"Fidelity over {result['seconds']:g} s of swimming with typical strokes from rest ({result['trials']} "
            "trials): state error (m, m/s, world frame), shape error (bound "
            f"{result['shape_bound']:g} m), and the forward distance, the centre of mass's travel along the body's "
            f"own forward axis summed over the super steps (target: within "
            f"{p.DOLPHIN_FORWARD_TOLERANCE:.0%} of the physical model's). The trials turn, so two measures of "
            "turning are beside it: the ratio of the displacements along the start heading, and the median "
            "angle between the emulated and physical forward axes at the end."),
        "",
        _table(["emulator", "state error", "shape error m", f"<= {result['shape_bound']:g}", "forward physical m",
                "forward emulated m", "ratio", f"within {p.DOLPHIN_FORWARD_TOLERANCE:.0%}", "start-heading ratio",
                "heading error deg"], fid_rows),
        "",
        *([seeds, ""] if seeds else []),
        *([(f"Video: [physical left, {result['files'].get('video_emulator', 'an emulator')} right]"
            f"({relative(video)})"), ""] if video else []),
    ])
