"""Argument checks for every layer of the project: one error type, one wording.

A bad argument raises :class:`ParameterError` (a ValueError) that names the argument, the value
and the allowed range: ``"n must be an integer >= 1, got 0"``. The command-line jobs catch it and
print it as one line; the analysis functions raise it for bad calls.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["ParameterError", "integer", "number", "positive_finite", "nonnegative", "finite",
           "choice", "describe_range"]


class ParameterError(ValueError):
    """An argument outside its allowed range; the message names both (name, value, allowed)."""

    def __init__(self, name: str, value, allowed: str, detail: str = ""):
        self.name, self.value, self.allowed, self.detail = name, value, allowed, detail
        super().__init__(f"{name} must be {allowed}, got {value!r}" + (f" ({detail})" if detail else ""))


def describe_range(lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
                   hi_open: bool = False, what: str = "a finite number") -> str:
    """'a finite number > 0', 'a finite number in [1, 3]', ... for the bounds of `number`."""
    if math.isinf(lo) and math.isinf(hi):
        return what
    if math.isinf(hi):
        return f"{what} {'>' if lo_open else '>='} {lo:g}"
    if math.isinf(lo):
        return f"{what} {'<' if hi_open else '<='} {hi:g}"
    return f"{what} in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def integer(name: str, value, lo: int | None = None, hi: int | None = None) -> int:
    """An int (bool refused; numpy integers accepted) with lo <= value <= hi."""
    allowed = ("an integer" + (f" >= {lo}" if lo is not None and hi is None else "")
               + (f" in [{lo}, {hi}]" if lo is not None and hi is not None else "")
               + (f" <= {hi}" if lo is None and hi is not None else ""))
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Integral, np.integer)):
        raise ParameterError(name, value, allowed)
    value = int(value)
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ParameterError(name, value, allowed)
    return value


def number(name: str, value, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
           hi_open: bool = False, unit: str = "") -> float:
    """A finite float within the bounds (text and bool refused: a number is required)."""
    allowed = describe_range(lo, hi, lo_open=lo_open, hi_open=hi_open) + (f" {unit}" if unit else "")
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ParameterError(name, value, allowed, "a number is required")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, allowed, "not a number") from None
    if not math.isfinite(x) or x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
        raise ParameterError(name, value, allowed)
    return x


def positive_finite(name: str, value) -> float:
    return number(name, value, 0.0, lo_open=True)


def nonnegative(name: str, value) -> float:
    return number(name, value, 0.0)


def finite(name: str, value) -> float:
    return number(name, value)


def choice(name: str, value, allowed) -> object:
    """value if it is one of `allowed`."""
    if value not in allowed:
        raise ParameterError(name, value, "one of " + ", ".join(str(a) for a in allowed))
    return value
