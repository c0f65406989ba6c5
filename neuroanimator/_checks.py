"""The ranges of numeric settings, declared once beside each setting and checked by the same
helper whether the value comes from the Python API or from the command line, so that both
say the same thing; and the memory a request would need, refused before any work starts when
the machine does not have it.

A `Range` is declared where its setting is: in a dataclass field's metadata
(`field(default=..., metadata=Range(1, integer=True).field())`, checked by `check_fields` in
the class's `__post_init__`), or in a function's table of arguments (`check(name, value)` at
its start). The command line turns the same `Range` into its option's `type=`
(`Range.argument()`), so that `--hidden 0` and `TrainConfig(hidden=0)` are refused with the
same words.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import numbers
import os
from collections.abc import Callable
from typing import Any

from ._errors import NeuroAnimatorError

_KEY = "neuroanimator.range"
INT_MAX = 2**31 - 1  # the largest integer setting: counts and seeds pass through int32 arrays


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"


class InvalidValue(NeuroAnimatorError, ValueError):
    """A setting outside its range: a `NeuroAnimatorError` that is also a `ValueError`."""


@dataclasses.dataclass(frozen=True)
class Range:
    """The values a numeric setting accepts: an integer or a finite real number, at least
    `low` (above it with `above=True`) and at most `high` (below it with `below=True`);
    `None` too when `optional`."""

    low: float | None = None
    high: float | None = None
    integer: bool = False
    above: bool = False
    below: bool = False
    optional: bool = False

    def describe(self) -> str:
        kind = "an integer" if self.integer else "a number"
        low = None if self.low is None else f"{'>' if self.above else '>='} {_number(self.low)}"
        high = None if self.high is None else f"{'<' if self.below else '<='} {_number(self.high)}"
        bounds = " and ".join(b for b in (low, high) if b)
        return f"{kind} {bounds}".strip() if bounds else f"{kind}" + ("" if self.integer else " (finite)")

    def problem(self, value: Any) -> str | None:
        """Why `value` is outside the range, or None when it is inside."""
        if value is None and self.optional:
            return None
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"must be {self.describe()}, got {value!r}"
        if self.integer and not isinstance(value, numbers.Integral):
            return f"must be {self.describe()}, got {value!r}"
        x = float(value)
        if not math.isfinite(x):
            return f"must be {self.describe()}, got {value!r}"
        below = self.low is not None and (x <= self.low if self.above else x < self.low)
        above = self.high is not None and (x >= self.high if self.below else x > self.high)
        if below or above:
            return f"must be {self.describe()}, got {value!r}"
        if self.integer and self.high is None and x > INT_MAX:  # counts pass through int32 arrays
            return f"must be {self.describe()} and at most {INT_MAX}, got {value!r}"
        return None

    def check(self, name: str, value: Any) -> Any:
        """`value`, or an `InvalidValue` naming `name`."""
        problem = self.problem(value)
        if problem is not None:
            raise InvalidValue(f"{name} {problem}")
        return value

    def argument(self) -> Callable[[str], Any]:
        """An argparse `type=` that parses an option's text and checks it against the range."""

        def parse(text: str) -> Any:
            if self.optional and text.strip().lower() == "none":
                return None
            try:
                value = int(text) if self.integer else float(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"must be {self.describe()}, got {text!r}") from None
            problem = self.problem(value)
            if problem is not None:
                raise argparse.ArgumentTypeError(problem)
            return value

        parse.__name__ = "integer" if self.integer else "number"
        return parse

    def field(self) -> dict:
        """Dataclass field metadata declaring this range (see `check_fields`)."""
        return {_KEY: self}


# Ranges that several settings share.
COUNT = Range(1, integer=True)  # a number of things: at least one
SEED = Range(0, INT_MAX - 10**6, integer=True)  # room for the offsets that derive seeds from it
SECONDS = Range(0, above=True)  # a positive duration
OPTIONAL_SECONDS = Range(0, above=True, optional=True)
FPS = Range(1, 1000)  # a video's frame rate
NON_NEGATIVE = Range(0)
POSITIVE = Range(0, above=True)


def field_range(cls: type, name: str) -> Range:
    """The `Range` declared for the dataclass field `name` of `cls`."""
    return {f.name: f for f in dataclasses.fields(cls)}[name].metadata[_KEY]


def declared_range(cls: type, name: str) -> Range | None:
    """The `Range` declared for the dataclass field `name` of `cls`, or None where it has none."""
    return {f.name: f for f in dataclasses.fields(cls)}[name].metadata.get(_KEY)


def field_argument(cls: type, name: str, *, optional: bool = False) -> Callable[[str], Any]:
    """The argparse `type=` of an option for the dataclass field `name` of `cls`: its declared
    `Range` (with `optional`, an option whose default None leaves the field's own default)."""
    bounds = field_range(cls, name)
    return (dataclasses.replace(bounds, optional=True) if optional else bounds).argument()


def check_fields(instance: Any) -> None:
    """Check every field of a dataclass instance that declares a `Range`."""
    for f in dataclasses.fields(instance):
        bounds = f.metadata.get(_KEY)
        if bounds is not None:
            bounds.check(f.name, getattr(instance, f.name))


def check(ranges: dict[str, Range], **values: Any) -> None:
    """Check named arguments against a function's table of ranges."""
    for name, value in values.items():
        ranges[name].check(name, value)


def available_memory() -> int:
    """Bytes of memory this process may still use: the machine's available memory (Linux
    `MemAvailable`), or its physical memory where that is not reported."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_memory(needed: float, what: str, hint: str = "") -> None:
    """Refuse a request that would need more memory than the machine has available, before
    any work starts: a one-line estimate of what it needs against what there is."""
    have = available_memory()
    if needed > have:
        raise NeuroAnimatorError(
            f"{what} would need about {_gib(needed)} of memory; this machine has {_gib(have)} available"
            + (f": {hint}" if hint else "")
        )
