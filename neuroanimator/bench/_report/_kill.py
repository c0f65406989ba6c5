"""The kill-proof training section."""

from __future__ import annotations

from ._format import _fmt, _prose, _run_header, _table


def _kill_training_section(result: dict, relative) -> str:
    s, ref, killed = result["settings"], result["reference"], result["killed_run"]
    rows = [
        ["kills (before the first checkpoint)", f"{result['kills']} ({result['kills_before_first_checkpoint']})"],
        ["checkpoint versions loaded while running", result["checkpoint_versions_loaded"]],
        ["corrupt files", result["corrupt_files"]],
        ["completed epochs lost", result["lost_epochs"]],
        ["epochs redone (cut off by a kill before their checkpoint)", result["redone_epochs"]],
        ["temporary files left at the end", len(result["temp_files_at_end"])],
        ["final arrays equal to the unkilled run's", (f"{_fmt(result['arrays_equal'])} (largest difference "
                                                      f"{_fmt(result['max_abs_difference'])})")],
        ["loss history equal", result["history_equal"]],
        ["wall time, unkilled / killed (s)", (f"{_fmt(ref['wall_s'])} / {_fmt(killed['wall_s'])} "
                                              f"in {killed['processes']} processes")],
    ]
    return "\n".join([
        "## Kill-proof training",
        "",
        _run_header(result["command"], result.get("machine")),
        "",
        _prose(f"A {s['model']} N^{s['n']} emulator ({s['examples']:,} examples, {s['hidden']} hidden units, "
               f"{s['method']}, {ref['epochs']} epochs) trained with `neuroanimator train`, killed with SIGKILL "
               "at random moments (inside epochs and inside checkpoint writes) and resumed with `--resume` each "
               "time, against an unkilled run of the same seed. The checkpoint is written atomically after "
               "every epoch."),
        "",
        _table(["measure", "value"], rows),
        "",
    ])
