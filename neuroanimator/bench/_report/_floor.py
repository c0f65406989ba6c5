"""The physics-floor section: the physics against itself from starts a little apart."""

from __future__ import annotations

from ._format import _prose, _run_header, _runs, _table

_TRIALS = {"release": "Fig. 12 releases", "flight": "in flight", "zoo": "zoo trials"}


def _offset(scale: float | None) -> str:
    return "-" if scale is None else f"{scale:g}"


def _floor_table(rows: list[dict], scales: list[float], key: str) -> str:
    body = []
    for r in rows:
        values = {p["scale"]: p[key] for p in r["points"]}
        target = r.get("target", {}).get(key)
        limit = ("none of these" if target is not None and r.get("largest_meeting") is None
                 else _offset(r.get("largest_meeting")))
        body.append([r["model"], f"{_TRIALS[r['protocol']]}, {r['seconds']:g} s", f"N^{r['n']}", *(values.get(s) for s in scales),
                     "-" if target is None else (f"<= {target:g}" if key == "mean_abs_error" else f">= {target:g} s"),
                     limit if target is not None else "-"])
    return _table(["model", "trials", "super step", *(f"{_offset(s)} apart" for s in scales), "target",
                   "largest offset meeting it"], body)


def _floor_section(result: dict, relative) -> str:
    scales = result["scales"]
    parts = [
        "## How far the physics drifts from nearby starts",
        "",
        _prose("Every fidelity figure above starts the emulator exactly on the physical state, and the emulator then "
               "errs a little at every step. The physical model started a little apart, under the same inputs, shows "
               "what the motion's own sensitivity makes of a small error: Fig. 12's and the zoo's physics floor are "
               "this at 1e-6. Here the offset is swept: a Gaussian of that standard deviation on every state "
               "variable, in its own unit (m, rad, m/s, rad/s; quaternions renormalised), the same draw scaled, on each "
               "model's own trials and super step (Fig. 12's releases at its first super timestep, the lander in "
               "flight, the zoo's trials of gymnasium's models). Fig. 12's trials give the mean abs error over the "
               "trials, variables and super steps, the zoo's the valid horizon (median time until the root's "
               "position errs by 0.1 m or a joint angle by 0.2 rad). Beside them: the target an emulator is held to, "
               "and the largest offset at which the physics itself still meets it, every smaller one meeting it too. "
               "An emulator errs by its one-step error at every step, not once at the start; where that error is "
               "larger than the offset the physics can take, its target asks for more than the motion allows."),
        "",
    ]
    if result.get("plot"):
        parts += [f"![The physics from nearby starts]({relative(result['plot'])})", ""]
    for command, machine, rows in _runs(result, result["rows"]):
        parts += [_run_header(command, machine), ""]
        released = [r for r in rows if r["protocol"] != "zoo"]
        zoo = [r for r in rows if r["protocol"] == "zoo"]
        if released:
            parts += ["Mean abs error:", "", _floor_table(released, scales, "mean_abs_error"), ""]
        if zoo:
            parts += ["Valid horizon, seconds:", "", _floor_table(zoo, scales, "valid_horizon"), ""]
    return "\n".join(parts)

