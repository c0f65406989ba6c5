"""The report's formatting: numbers, tables, wrapped prose, and the header naming the
run (command and machine) that produced a table."""

from __future__ import annotations

import textwrap


def _fmt(x, digits=3):
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    if isinstance(x, float):
        if x == 0:
            return "0"
        if abs(x) >= 100:
            return f"{x:,.0f}"
        return f"{x:.{digits}g}"
    return str(x)


def _table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _prose(*sentences: str) -> str:
    """One paragraph, wrapped so that the report reads as plain text too."""
    return textwrap.fill(" ".join(sentences), width=100, break_long_words=False, break_on_hyphens=False)


def _machine_line(machine: dict) -> str:
    libs = ", ".join(f"{k} {v}" for k, v in machine["libraries"].items() if v)
    return (f"{machine['cores']} cores, {machine['cpu']}, {machine['platform']}, Python {machine['python']}, "
            f"JAX device {machine['jax_device']}; {libs}; run {machine['date']}.")


def _runs(result: dict, items: list[dict]) -> list[tuple[str, dict | None, list[dict]]]:
    """`items` (rows of one result file) grouped by the run that produced them, in order of
    first appearance: `(command, machine, items)`. A row names its command where rows of
    several runs were merged, and its machine where it was recorded; rows of the file's own
    command without one ran on the file's machine, those of another command on one that was
    not recorded (None)."""
    groups: dict[tuple, tuple[str, dict | None, list[dict]]] = {}
    for item in items:
        command = item.get("command") or result["command"]
        machine = item.get("machine") or (result["machine"] if command == result["command"] else None)
        key = (command, None if machine is None else machine["date"])
        groups.setdefault(key, (command, machine, []))[2].append(item)
    return list(groups.values())


def _run_header(command: str, machine: dict | None) -> str:
    where = (_machine_line(machine) if machine is not None else
             "not recorded with these rows, which an earlier run wrote.")
    return f"Command: `{command}`  \nMachine: {where}"


def _source(result: dict) -> str:
    return _run_header(result["command"], result["machine"])
