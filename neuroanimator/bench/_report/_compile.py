"""The compilation section: what a plan costs before its first iteration."""

from __future__ import annotations

from ._format import _fmt, _prose, _run_header, _runs, _table


def _row(r: dict) -> list:
    e, f = r["emitters"]["elemental"], r["emitters"]["fusion"]
    emulator = (f"mean of {r['members']}" if r["ensemble"] else f"each of {r['members']}" if r.get("each") else
                f"1 (of {r['members']})" if r["members"] > 1 else "1")
    return [r["task"], emulator, r["hidden"], r["method"], r["variables"], f"{r['operations']:,}",
            r["first_compile_seconds"], e["compile_seconds"], f["compile_seconds"], e["iteration_seconds"] * 1e3,
            f["iteration_seconds"] * 1e3, r["budget_iterations"], r["with_budget_seconds"], r["met"]]


def _compile_section(result: dict, relative) -> str:
    header = ["task", "emulator", "hidden", "method", "variables", "operations", "first compile s", "compile s",
              "compile s, fusion emitters", "iteration ms", "iteration ms, fusion emitters", "budget",
              "with budget s", f"<= {_fmt(result['target_seconds'])} s"]
    tables = []
    for command, machine, rows in _runs(result, result["rows"]):  # rows kept from earlier runs, each under its own
        tables += [_run_header(command, machine), "", _table(header, [_row(r) for r in rows]), ""]
    return "\n".join([
        "## Compiling a plan",
        "",
        _prose(
            "What a plan costs before its first iteration, per control task, on untrained emulators of the "
            "shapes its task emulators have (members, hidden units, the mean of an ensemble, calibration "
            "offsets, regularisation steps; the compiled function is the same whatever the weights): the "
            "seconds to trace, compile and first call the synthesis function (`control.compile_synthesis`), "
            "with XLA:CPU's elemental emitters (what synthesis uses, `control.SYNTHESIS_COMPILER_OPTIONS`) and "
            "with its fusion emitters (XLA's default, which batched emulation and training keep), one "
            f"iteration's time with each, medians of {result['repeats']} alternating compilations and "
            f"{result['calls']} iterations after each; first compile: the task's first compilation in the run "
            "(a `TaskProblem`'s, as `bench control` times it). Operations: the equations traced, loop bodies "
            "included. "
            "With budget: compilation plus the task's whole iteration budget at that rate, against the "
            f"target of {_fmt(result['target_seconds'])} s for cold compilation plus synthesis (a synthesis "
            "that meets its goal stops sooner)."),
        "",
        *tables,
    ])
