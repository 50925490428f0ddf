"""Options objects and their keyword sugar: a function takes `options=` (a frozen,
validated dataclass) and the same fields as keywords, which override it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np


class _Unset:
    """The default of an option keyword: take the value from `options`."""

    def __repr__(self) -> str:
        return "<from options>"


UNSET = _Unset()


def merge(cls, options, base=None, **given):
    """`options` (or `base`, or `cls()`) with the keywords that were given replacing its
    fields; the result is validated by `cls.__post_init__`."""
    if options is None:
        options = cls() if base is None else base
    elif not isinstance(options, cls):
        raise ValueError(f"options must be a {cls.__name__}, got {type(options).__name__}")
    changes = {k: v for k, v in given.items() if v is not UNSET}
    return dataclasses.replace(options, **changes) if changes else options


def positive(name, v) -> None:
    if (
        isinstance(v, bool)
        or not isinstance(v, int | float | np.floating)
        or not math.isfinite(v)
        or v <= 0
    ):
        raise ValueError(f"{name} must be a positive finite number, got {v!r}")


def positive_int(name, v, least: int = 1) -> None:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < least:
        raise ValueError(f"{name} must be an integer >= {least}, got {v!r}")
