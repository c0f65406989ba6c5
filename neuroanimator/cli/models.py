"""`neuroanimator models`: the registered physical models."""

from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("models", help="list the registered physical models")
    p.set_defaults(func=run)


def run(args):
    from ..physics import load_model, model_names

    rows = []
    for name in model_names():
        m = load_model(name)
        rows.append((name, m.layout.state.size, m.layout.control.size, m.layout.force.size, m.dt))
    print(f"{'model':<20}{'state':>7}{'control':>9}{'force':>7}{'dt (s)':>9}")
    for r in rows:
        print(f"{r[0]:<20}{r[1]:>7}{r[2]:>9}{r[3]:>7}{r[4]:>9.4g}")
