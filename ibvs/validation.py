"""Bad input as `FieldError`: the field it is about and what is wrong with it, in the terms of
whoever raised it. A component names its own parameters (``fx``, ``gain``); whoever configured
it from a file says where they live there (``fields_of("camera")`` makes ``fx`` ``camera.fx``),
so that a message reads ``<field>: <what is wrong> (got <value>)`` with the file's field."""

from __future__ import annotations

import contextlib
import math


class FieldError(ValueError):
    """Bad input: ``field``, a dotted path relative to whoever raised it (empty: that object as
    a whole), and ``problem``, what is wrong with it. Reads ``<field>: <problem>``."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field}: {problem}" if field else problem)
        self.field, self.problem = field, problem

    def within(self, prefix: str, renames: dict | None = None) -> FieldError:
        """The error as its owner ``prefix`` names it: ``camera`` + ``fx`` is ``camera.fx``;
        ``renames`` maps a field's first part to the owner's own path for it. An environment
        variable (``XDG_CACHE_HOME``) is nobody's field: it stays as it is."""
        if self.field.isupper():
            return self
        head, dot, rest = self.field.partition(".")
        bracket = head.find("[")
        name, index = (head, "") if bracket < 0 else (head[:bracket], head[bracket:])
        if renames and name in renames:
            return FieldError(renames[name] + index + dot + rest, self.problem)
        if not prefix:
            return self
        if not self.field:
            return FieldError(prefix, self.problem)
        return FieldError(f"{prefix}{'' if self.field.startswith('[') else '.'}{self.field}",
                          self.problem)


@contextlib.contextmanager
def fields_of(prefix: str, **renames: str):
    """Names every FieldError raised inside as a field of ``prefix`` (``renames``: a parameter
    whose path is not ``prefix.<name>``, given by its full path)."""
    try:
        yield
    except FieldError as error:
        raise error.within(prefix, renames) from None


def shown(value) -> str:
    """A value as a message shows it: plain numbers (``-5.0``, not ``np.float64(-5.0)``)."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, float):
        return f"{value:g}" if math.isfinite(value) and abs(value) >= 1e15 else repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(shown(item) for item in value) + "]"
    return str(value)


def require_finite(name: str, value: float) -> float:
    """Returns ``value`` as a float, or raises a FieldError naming the field."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise FieldError(name, f"must be a number (got {shown(value)})") from None
    if not math.isfinite(value):
        raise FieldError(name, f"must be a finite number (got {value})")
    return value


def require_positive(name: str, value: float) -> float:
    """Returns ``value`` as a float if it is finite and > 0."""
    value = require_finite(name, value)
    if value <= 0:
        raise FieldError(name, f"must be > 0 (got {value})")
    return value


def require_non_negative(name: str, value: float) -> float:
    """Returns ``value`` as a float if it is finite and >= 0."""
    value = require_finite(name, value)
    if value < 0:
        raise FieldError(name, f"must be >= 0 (got {value})")
    return value


def require_choice(name: str, value: str, choices) -> str:
    """Returns ``value`` if it is one of ``choices``."""
    if value not in choices:
        raise FieldError(name, f"must be one of {', '.join(choices)} (got {value!r})")
    return value


def require_at_most(name: str, value: float, limit: float, unit: str = "") -> float:
    """Returns ``value`` if it is finite and <= ``limit`` (a sanity limit, said in the message)."""
    value = require_finite(name, value)
    if value > limit:
        raise FieldError(name, f"must be at most {limit:g}{unit} (got {value:g})")
    return value


def require_count(name: str, value: int, least: int, most: int) -> int:
    """Returns the count ``value`` if it is in [``least``, ``most``] (``most``: a sanity
    limit), each bound said in the message."""
    if value < least:
        raise FieldError(name, f"must be at least {least} (got {value})")
    if value > most:
        raise FieldError(name, f"must be at most {most} (got {value})")
    return value
