"""Input validation shared by the package: shapes, finiteness, positive numbers."""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable

import numpy as np

from .errors import ConfigError, InputError


def as_vector(x, size: int, name: str, layout: str = "") -> np.ndarray:
    """Return ``x`` as a finite float vector of shape ``(size,)`` or raise :class:`InputError`.

    Args:
        x: Array-like input.
        size: Expected length.
        name: Argument name used in the error message.
        layout: Optional description of the entries, e.g. ``"[x, y, φ, θ_R, θ_L, θ_1, θ_2]"``.
    """
    try:
        v = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an array of {size} numbers, got {type(x).__name__}") from exc
    if v.shape != (size,):
        what = f" {layout}" if layout else ""
        raise InputError(f"{name} must have shape ({size},){what}, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        bad = np.flatnonzero(~np.isfinite(v)).tolist()
        raise InputError(f"{name} must be finite, entries {bad} are {v[bad].tolist()}")
    return v


def positive(value, name: str, unit: str = "") -> float:
    """Return ``value`` as a float if it is a finite real number > 0, else raise :class:`ConfigError`.

    Booleans and strings are rejected (``True`` or ``"0.1"`` as a duration is a mistake).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be a positive number{unit and ' [' + unit + ']'}, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(
            f"{name} must be a positive finite number{unit and ' [' + unit + ']'}, got {value!r}"
        )
    return v


def choice(value, valid: Iterable[str], name: str) -> str:
    """Return ``value`` if it is one of ``valid``, else raise :class:`ConfigError` listing them."""
    valid = tuple(valid)
    if value not in valid:
        raise ConfigError(f"unknown {name} {value!r}; valid choices: {', '.join(map(repr, valid))}")
    return value
