"""`bench train`'s table: the wall time to sample data and train each benchmark emulator."""

from __future__ import annotations


def train_summary(result: dict) -> str:
    """`bench train`'s table on the terminal (`run_train`'s result)."""
    lines = [f"{'model':<18}{'N':>5}{'sampling s':>12}{'training s':>12}{'validation':>12}"]
    for r in result["rows"]:
        lines.append(f"{r['model']:<18}{r['n']:>5}{r['data_seconds']:>12.1f}{r['train_seconds']:>12.1f}"
                     f"{r['validation_loss']:>12.2e}")
    return "\n".join(lines)
