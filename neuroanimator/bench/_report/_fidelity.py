"""The fidelity section: Fig. 12, and what the free bodies' local frame `T_0` buys."""

from __future__ import annotations

import re

from .. import _paper
from ._format import _fmt, _prose, _run_header, _runs, _table


def _short(group: str) -> str:
    """A group label without its unit: "angular velocity (rad/s)" -> "angular velocity"."""
    return re.sub(r"\s*\([^()]*\)\s*$", "", group)


def _horizon_prose(result: dict, seconds: float) -> str:
    thresholds = result.get("valid_thresholds", {})
    stated = ", ".join(f"{v:g} {unit}" for unit, v in thresholds.items())
    perturbation = result.get("floor_perturbation", 1e-6)
    return _prose(
        "Per emulator variant and state group. Standard error: the standard deviation of the per-trial means "
        "over the square root of the trials, how far the mean could move on another draw of trials. "
        "Valid horizon: the median over the trials of the time until the "
        f"group's largest |error| first exceeds its threshold ({stated}, by the group's unit); a trial that never "
        f"does counts the full {seconds:g} s. The physics floor is the physical model against itself started "
        f"{perturbation:g} away (Gaussian on every state variable), measured the same way: what no emulator can "
        "beat. The error over time per group is in the second figure above.")


def _variant_rows(entries: list[dict], floor: dict | None, seconds: float) -> tuple[list[str], list[list]]:
    """Header and rows of one model's variants table (`entries`: its per-`n` results that
    have variants), the floor's row last."""
    first = next(iter(entries[0]["variants"].values()))
    groups = list(first["valid_horizon"])
    floor_mean = floor["mean_abs_error"] if floor else None
    rows = [[f"{label} N^{v['n']}", r["mean_abs_error"], r.get("standard_error"), floor_mean,
             *[r["valid_horizon"].get(g) for g in groups]]
            for v in entries for label, r in v["variants"].items()]
    if floor:
        rows.append([f"physics, {_fmt(floor['perturbation'])} apart", floor["mean_abs_error"],
                     floor.get("standard_error"), None, *[floor["valid_horizon"].get(g) for g in groups]])
    return ["emulator", f"mean abs error (0-{seconds:g} s)", "standard error", "physics floor",
            *[f"{_short(g)} s" for g in groups]], rows


def _with_error(r: dict) -> str:
    """A mean abs error and its standard error over the trials, "0.151 +- 0.034"."""
    se = r.get("standard_error")
    return _fmt(r["mean_abs_error"]) + (f" +- {_fmt(se, 2)}" if se is not None else "")


def _beyond_section(result: dict) -> list[str]:
    """Every variant under the input families no data or trial uses, beside its error on the
    release trials and the physics' floor under each family."""
    items = [{"model": m, "n": n, **v} for m, by_n in result["models"].items() for n, v in by_n.items()
             if v.get("beyond")]
    if not items:
        return []
    families = list(dict.fromkeys(f for v in items for f in v["beyond"]))  # every run's, in order
    starts = [f for f in families if any(v["beyond"].get(f, {}).get("beyond") == "starts" for v in items)]
    controls = [f for f in families if f not in starts]
    sentences = [
        ("The same starts as the release trials above, under control families that neither the one-step data "
        "nor those trials use (only the active pendulum's multi-step windows do), over the whole control range: "
        f"{' and '.join(controls)} (`bang-bang` holds each control at an end of its range, the end drawn anew every "
        "0.25-2 s, a spacing per trial; `periodic` is a sinusoid per control with a period of 0.5-4 s), each from "
        "a seed stream of its own.")]
    if starts:
        sentences.append(
            f"And `{' and '.join(starts)}`: from starts beyond the data, under the release trials' controls, where "
            "the model has them: a hinge model released at rest with each joint anywhere within a whole turn (its data "
            "and releases start up to horizontal), the lander tilted 0.25-0.6 rad, drifting at 1-3 m/s and turning "
            "at 0.3-1 rad/s (its data up to 0.25 rad, 1 m/s, 0.3 rad/s), the truck rolling at 5-7 m/s (its data -2 "
            "to 5 m/s).")
    sentences.append(
        "Each cell is the mean abs error over the trials, variables and super steps, +- its standard error over "
        "the trials (how far the mean could move on another draw of trials), beside the physics' own floor under "
        "the same inputs (started 1e-06 apart).")
    text = ["### Beyond the data", "", _prose(*sentences), ""]
    for command, machine, group in _runs(result, items):
        rows = []
        for v in group:
            beyond = v["beyond"]
            for label, r in v["variants"].items():
                rows.append([v["model"], f"{label} N^{v['n']}", _with_error(r),
                             *[_with_error(beyond[f]["variants"][label])
                               if label in beyond.get(f, {}).get("variants", {}) else "-" for f in families]])
            floor = result.get("floor", {}).get(v["model"])
            rows.append([v["model"], f"physics, {_fmt(result.get('floor_perturbation', 1e-6))} apart",
                         _with_error(floor) if floor else "-",
                         *[_with_error(beyond[f]["floor"]) if f in beyond else "-" for f in families]])
        text += [_run_header(command, machine), "",
                 _table(["model", "emulator", "release trials (as above)", *families], rows), ""]
    return text


def _flight_section(result: dict) -> list[str]:
    flight = result.get("lander_flight")
    if not flight:
        return []
    variants = flight["variants"]
    header, rows = _variant_rows([{"n": flight["n"], "variants": variants}], flight["floor"], flight["seconds"])
    (command, machine, _), = _runs(result, [flight])
    return ["### The lander in flight", "",
            _prose(f"The lander's release trials above end in tumbles and bounces on the ground. Here it flies: "
                   f"{flight['trials']} trials of {flight['seconds']:g} s {flight['protocol']}, measured as above "
                   "(seed streams of their own)."), "",
            _run_header(command, machine), "", _table(header, rows), ""]


def _fig12_section(result: dict, relative) -> str:
    text = [
        "## Fig. 12: fidelity over 60 s",
        "",
        _prose(
            f"{result['trials']} trials. Pendulum joints start at rest, each angle uniform in [-pi/2, pi/2]; "
            "active models get fresh smooth random torques (never the training controls), held over each super "
            "timestep on both sides. The error is |emulated - physical| (hinge angles wrapped), averaged over "
            "the trials and all state variables. The paper's errors stay small and nearly flat across super "
            f"timesteps; the targets are a mean of at most {_paper.FIG12_MAX_MEAN_ERROR} and a largest/smallest "
            f"ratio across super timesteps of at most {_paper.FIG12_MAX_SPREAD}."),
        "",
        _prose(
            "The dolphin swims from rest with fresh typical strokes; its error is in world coordinates (m, m/s, "
            "so it grows as the bodies drift apart), its shape error the mean |spring length| deviation from the "
            f"physical model's (bound {_paper.DOLPHIN_SHAPE_BOUND:g} m). The lander and truck trials run again "
            f"{result.get('far_distance', 100):g} m away, turned by a random heading: with `T_0` the emulator's "
            "far animation, moved back, is its near one (`far vs near`: the largest difference of any entry), "
            "and an emulator of the same size trained in world coordinates (without `T_0`) is beside it. "
            "MuJoCo's own far motion differs from its near one where float64 rounding grows through contacts."),
        "",
        f"![Fig. 12]({relative(result['plot'])})",
        "",
    ]
    if "groups_plot" in result:
        text += [f"![Fig. 12 per state group]({relative(result['groups_plot'])})", ""]
    items = [{"model": m, "n": n, **v} for m, by_n in result["models"].items() for n, v in by_n.items()]
    explained = False  # the valid horizon and floor, said before the first table of them
    for command, machine, group in _runs(result, items):
        rows, shape_rows, frame_rows, group_rows = [], [], [], []
        variant_tables = []
        by_model: dict[str, list[dict]] = {}
        for v in group:
            by_model.setdefault(v["model"], []).append(v)
        for model, vs in by_model.items():
            vs = sorted(vs, key=lambda v: int(v["n"]))
            errors = [v["mean_abs_error"] for v in vs]
            spread = max(errors) / min(errors) if len(errors) > 1 else None
            targeted = model in _paper.FIG12_TARGET_MODELS
            measured = [v for v in vs if v.get("variants")]
            if measured:
                variant_tables.append((model, measured))
            for v in vs:
                rows.append([model, f"N^{v['n']}", v["mean_abs_error"], v["curve"][-1],
                             v["mean_abs_error"] <= _paper.FIG12_MAX_MEAN_ERROR if targeted else None, spread,
                             None if (spread is None or not targeted) else spread <= _paper.FIG12_MAX_SPREAD])
                if "shape_error" in v:
                    for label, r in ((f"N^{v['n']}", v), (f"N^{v['n']} + regularisation", v.get("regularised"))):
                        if r is not None:
                            shape_rows.append([model, label, r["mean_abs_error"], r["curve"][-1], r["shape_error"],
                                               r["shape_error"] <= _paper.DOLPHIN_SHAPE_BOUND])
                if "far" in v:
                    world = v["world_frame"]
                    frame_rows.append([model, f"N^{v['n']}", v["mean_abs_error"], v["far"]["mean_abs_error"],
                                       v["far"]["emulator_far_vs_near"], v["far"].get("physics_far_vs_near"),
                                       world["near"]["mean_abs_error"], world["far"]["mean_abs_error"],
                                       world["far"]["emulator_far_vs_near"]])
                    group_rows += [[model, f"N^{v['n']}", g, e] for g, e in v.get("groups", {}).items()]
        seconds = group[0]["times"][-1] if group[0].get("times") else result["seconds"]
        text += [_run_header(command, machine), "", f"Trials of {seconds:g} s.", "",
                 _table(["model", "emulator", "mean abs error (0-60 s)", "error at 60 s",
                         f"<= {_paper.FIG12_MAX_MEAN_ERROR}", "largest / smallest", f"<= {_paper.FIG12_MAX_SPREAD}"],
                        rows), ""]
        if shape_rows:
            text += ["The dolphin's shape:", "",
                     _table(["model", "emulator", "mean abs error (0-60 s)", "error at 60 s", "shape error m",
                             f"<= {_paper.DOLPHIN_SHAPE_BOUND:g}"], shape_rows), ""]
        if frame_rows:
            text += ["### Free bodies: what the local frame `T_0` buys", "",
                     _table(["model", "emulator", "with T_0: error near", "error far", "emulator far vs near",
                             "MuJoCo far vs near", "without T_0: error near", "error far", "emulator far vs near"],
                            frame_rows), ""]
        if group_rows:
            text += [("Per state group, with `T_0`, near, in each group's unit (orientation: the angle between "
                      "emulated and physical):"), "",
                     _table(["model", "emulator", "group", "mean abs error"], group_rows), ""]
        if variant_tables and not explained:
            text += [_horizon_prose(result, seconds), ""]
            explained = True
        if variant_tables:
            for model, measured in variant_tables:
                header, table_rows = _variant_rows(measured, result.get("floor", {}).get(model), seconds)
                text += [f"{model}, valid horizon per state group:", "", _table(header, table_rows), ""]
    text += _beyond_section(result)
    text += _flight_section(result)
    return "\n".join(text)
