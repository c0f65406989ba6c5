"""The zoo section: MuJoCo models no one here wrote, trained and measured as a user would."""

from __future__ import annotations

import numpy as np

from .._zoo_settings import (
    HORIZON_TARGET_SECONDS,
    JOINT_LIMIT_RAD,
    ROOT_LIMIT_M,
    SPEEDUP_TARGET,
    TRAIN_TARGET_SECONDS,
    TRAVEL_BASELINE_FACTOR,
    TRAVEL_CORRECT,
    TRAVEL_MORE_STARTS,
    ZOO_SETTINGS,
    kept_share,
)
from ._format import _prose, _run_header, _runs, _table


def _group(row: dict, key: str, *labels: str):
    return next((row[key][g] for g in labels if g in row[key]), None)


def _zoo_section(result: dict, relative) -> str:
    text = [
        "## Any MuJoCo model: the zoo",
        "",
        _prose(
            "MJCF files no one here wrote, by default gymnasium's half_cheetah, hopper and swimmer, each "
            "loaded, sampled and trained with one set of settings (now " + ", ".join(
                f"{k} {v}" for k, v in ZOO_SETTINGS.items()) + "; each row names its examples and hidden "
            "units). Sampling and training start from an empty cache (target: within "
            f"{TRAIN_TARGET_SECONDS:g} s on 2 cores). Fidelity: trials under fresh random controls from the "
            "model's own starts, the mean error per state group, and the valid horizon, the median over "
            f"the trials of the time until the root's position error exceeds {ROOT_LIMIT_M:g} m or any "
            f"joint angle's {JOINT_LIMIT_RAD:g} rad (target: at least {HORIZON_TARGET_SECONDS:g} s), beside "
            "the physics' own with its start perturbed by 1e-6. Speed-up: one trajectory (target: "
            f"{SPEEDUP_TARGET:g}x), and a batch against MuJoCo on every core."),
        "",
    ]
    for command, machine, rows in _runs(result, result["rows"]):
        text += [_run_header(command, machine), ""]
        text += [_table(
            ["model", "N", "DT s", "examples", "hidden", "sampling s", "training s", "within target", "one-step loss",
             "root position error m", "joint angle error rad", "valid horizon s", "physics' own s", "met",
             "speed-up", "met", "batched speed-up", "video"],
            [[r["model"], r["n"], r["n"] * r["dt"], r["examples"], r.get("hidden"), r["data_seconds"],
              r["train_seconds"],
              r["data_seconds"] + r["train_seconds"] <= TRAIN_TARGET_SECONDS, r["validation_loss"],
              _group(r, "groups", "position (m)", "positions (m)"), _group(r, "groups", "joint positions (rad)"),
              r["valid_horizon"], r["floor_valid_horizon"], r["valid_horizon"] >= HORIZON_TARGET_SECONDS,
              r["speedup"], r["speedup"] >= SPEEDUP_TARGET, r["batched_speedup"],
              f"[mp4]({relative(r['video'])})" if r.get("video") else None] for r in rows]), ""]
        first = rows[0]
        text += [(f"{first['trials']} trials of {first['seconds']:g} s; speed-up over {first['physical_steps']:,} "
                 f"simulator steps, batched: {first['batch']} trajectories."), ""]
    if result.get("travel"):
        text += _travel_section(result, relative)
    return "\n".join(text)


def _percent(share: float | None) -> str | None:
    return None if share is None else f"{share:.0%}"


def _travel_section(result: dict, relative) -> list[str]:
    text = [
        "### `travel` on the zoo's models",
        "",
        _prose(
            "`neuroanimator control travel --model FILE.xml` with its defaults (goal heading 0, 5 s): the task "
            "emulator trained and refined on first use (its seconds from an empty cache), the distance BPTT's "
            "plan promised on it, what physics travelled replaying the plan open loop (target: at least 80% "
            "of the promise) and re-planned every super step, and the farthest that a gradient-free baseline "
            f"on physics (simulated annealing, Nelder-Mead, CMA-ES) travelled in {TRAVEL_BASELINE_FACTOR:g}x "
            "BPTT's synthesis time (target: BPTT's open-loop replay goes farther). The video shows the "
            "open-loop replay (left) beside the plan. Plans start from the number of starts side by side "
            "chosen for the task emulator (`starts`: one or six, whichever planned better on physics for six "
            "headings of its own, replayed open loop; `travel.STARTS`)."),
        "",
    ]
    for command, machine, rows in _runs(result, result["travel"]):
        text += [_run_header(command, machine), ""]
        text += [_table(
            ["model", "N", "emulator s", "starts", "BPTT s", "planned m", "physics open loop m", "kept", "met",
             "re-planned m", "baseline s", "best baseline", "its distance m", "farther", "video"],
            [[r["model"], r["n"], r["emulator_seconds"], r.get("starts", 1), r["synthesis_seconds"], r["planned"], r["open_loop"],
              _percent(kept_share(r)), r["met"], r["closed_loop"], r["baseline_seconds"],
              r["best_baseline"], r["best_baseline_distance"],
              None if r["best_baseline_distance"] is None else r["open_loop"] > r["best_baseline_distance"],
              f"[mp4]({relative(r['video'])})" if r.get("video") else None] for r in rows]), ""]
        with_headings = [r for r in rows if r.get("headings")]
        if with_headings:
            count = len(next(iter(with_headings[0]["headings"].values())))
            text += [_prose(
                f"The same over {count} more headings (the task's own random goals, from a seed stream of their "
                "own, not those the starts were chosen on), each planned from one start and from "
                f"{TRAVEL_MORE_STARTS} side by side (`--starts {TRAVEL_MORE_STARTS}`), each replayed open loop: "
                "the headings whose replay kept at least 80% of its promise, what physics travelled over what "
                "the plans promised (all headings together), and the means; `chosen`: the task's own starts. "
                "One heading's figures move with float32 rounding anywhere before them (the refinement's own "
                "plans); these move less."), "",
                _table(["model", "starts", "chosen", "headings met", "physics / plan", "planned m (mean)",
                        "physics open loop m (mean)", "fewest m", "BPTT s (median)"],
                       [[r["model"], starts, int(starts) == r.get("starts", 1), f"{sum(h['met'] for h in hs)} / {len(hs)}",
                         _percent(sum(h["open_loop"] for h in hs) / sum(h["planned"] for h in hs))
                         if sum(h["planned"] for h in hs) > 0 else None,
                         float(np.mean([h["planned"] for h in hs])), float(np.mean([h["open_loop"] for h in hs])),
                         min(h["open_loop"] for h in hs), float(np.median([h["synthesis_seconds"] for h in hs]))]
                        for r in with_headings for starts, hs in r["headings"].items()]), ""]
        corrected = [r for r in rows if r.get("corrected")]
        if corrected:
            from ...control import REFUSALS

            text += [_prose(
                f"Corrected with physical replays (`--correct {TRAVEL_CORRECT['correct']} --correct-iterations "
                f"{TRAVEL_CORRECT['correct_iterations']}`; `travel` has no goal state, so it spends them while they "
                f"improve, stopping after {REFUSALS} refused in a row, and keeps the best on physics): the plan the "
                "corrected emulator promised, what physics travelled replaying it "
                f"open loop, and the farthest baseline in {TRAVEL_BASELINE_FACTOR:g}x the corrected synthesis' time "
                "(first synthesis and every replay)."), "", _table(
                ["model", "replays", "seconds", "planned m", "physics open loop m", "kept", "met", "baseline s",
                 "best baseline", "its distance m", "farther"],
                [[r["model"], c["replays"], c["seconds"], c["planned"], c["distance"],
                  _percent(kept_share(c)), c["met"],
                  c["baseline_seconds"], c["best_baseline"], c["best_baseline_distance"],
                  None if c["best_baseline_distance"] is None else c["distance"] > c["best_baseline_distance"]]
                 for r in corrected for c in [r["corrected"]]]), ""]
    return text
