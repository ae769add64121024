"""Range checks for the frozen configuration dataclasses: one message style everywhere."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, TypeGuard

import numpy as np

from ._errors import ConfigError


def is_number(v: object) -> bool:
    """A finite real number (not a bool)."""
    return (
        isinstance(v, int | float | np.integer | np.floating)
        and not isinstance(v, bool)
        and math.isfinite(v)
    )


def is_integer(v: object) -> TypeGuard[int | np.integer[Any]]:
    """A Python or numpy integer (not a bool)."""
    return isinstance(v, int | np.integer) and not isinstance(v, bool)


def require(
    obj: object,
    *,
    positive: tuple[str, ...] = (),
    nonnegative: tuple[str, ...] = (),
    finite: tuple[str, ...] = (),
    integers: tuple[tuple[str, int], ...] = (),
) -> None:
    """Raise ``ConfigError`` naming the first field of ``obj`` out of its range."""
    owner = type(obj).__name__
    for names, rule, ok in (
        (positive, "a number > 0", lambda v: is_number(v) and v > 0),
        (nonnegative, "a number >= 0", lambda v: is_number(v) and v >= 0),
        (finite, "a finite number", is_number),
    ):
        for name in names:
            if not ok(getattr(obj, name)):
                raise ConfigError(f"{owner}.{name} must be {rule}, got {getattr(obj, name)!r}")
    for name, least in integers:
        v = getattr(obj, name)
        if not is_integer(v) or v < least:
            raise ConfigError(f"{owner}.{name} must be an integer >= {least}, got {v!r}")


def require_float_fields(obj: Any, positive: tuple[str, ...]) -> None:
    """``ConfigError`` unless float fields are finite, ``positive`` > 0, non-``*_z_m`` >= 0."""
    names = [f.name for f in fields(obj) if f.type == "float" and f.name not in positive]
    signed = tuple(n for n in names if n.endswith("_z_m"))
    rest = tuple(n for n in names if n not in signed)
    require(obj, positive=positive, nonnegative=rest, finite=signed)
