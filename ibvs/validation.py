"""Checks of user input that raise a ValueError naming the field and the allowed values."""

from __future__ import annotations

import math


def require_finite(name: str, value: float) -> float:
    """Returns ``value`` as a float, or raises a ValueError naming the field."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number (got {value})")
    return value


def require_positive(name: str, value: float) -> float:
    """Returns ``value`` as a float if it is finite and > 0."""
    value = require_finite(name, value)
    if value <= 0:
        raise ValueError(f"{name} must be > 0 (got {value})")
    return value


def require_non_negative(name: str, value: float) -> float:
    """Returns ``value`` as a float if it is finite and >= 0."""
    value = require_finite(name, value)
    if value < 0:
        raise ValueError(f"{name} must be >= 0 (got {value})")
    return value


def require_choice(name: str, value: str, choices) -> str:
    """Returns ``value`` if it is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)} (got {value!r})")
    return value


def require_at_most(name: str, value: float, limit: float, unit: str = "") -> float:
    """Returns ``value`` if it is finite and <= ``limit`` (a sanity limit, said in the message)."""
    value = require_finite(name, value)
    if value > limit:
        raise ValueError(f"{name} must be at most {limit:g}{unit} (got {value:g})")
    return value
