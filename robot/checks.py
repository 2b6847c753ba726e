"""Checks of user-given numbers that name the field they reject."""

from __future__ import annotations

import math
import numbers

import numpy as np


def number(name: str, value) -> float:
    """``value`` as a finite float; bools and strings are refused rather than converted."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def positive(name: str, value) -> float:
    value = number(name, value)
    if value <= 0:
        raise ValueError(f"{name} must be positive, got {value:g}")
    return value


def non_negative(name: str, value) -> float:
    value = number(name, value)
    if value < 0:
        raise ValueError(f"{name} must be non-negative, got {value:g}")
    return value


def integer(name: str, value, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be at least {minimum}, got {value}")
    return int(value)


def vector(name: str, values, size: int | None = None) -> tuple[float, ...]:
    """A tuple of finite floats, optionally of a given length."""
    try:
        items = tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if size is not None and len(items) != size:
        raise ValueError(f"{name} has {len(items)} entries, expected {size}")
    return tuple(number(f"{name}[{k}]", v) for k, v in enumerate(items))
