"""Input validation, in one place for the whole package: shapes, finiteness, numbers, choices.

Every check raises the package's own error with one line that names the value, what was
expected and, where it helps, the unit: :class:`~mobman_pin.errors.InputError` for arrays,
:class:`~mobman_pin.errors.ConfigError` for options.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable
from enum import Enum
from typing import TypeVar

import numpy as np

from .errors import ConfigError, InputError

__all__ = [
    "as_bool",
    "as_vector",
    "choice",
    "finite",
    "integer",
    "non_negative",
    "parse_enum",
    "positive",
    "qualified_name",
    "require_methods",
]

E = TypeVar("E", bound=Enum)


def as_vector(x: object, size: int, name: str, layout: str = "") -> np.ndarray:
    """Return ``x`` as a finite float vector of shape ``(size,)`` or raise :class:`InputError`.

    Integer and float arrays are accepted; booleans, complex numbers, strings and objects are not.

    Args:
        x: Array-like input.
        size: Expected length.
        name: Argument name used in the error message.
        layout: Optional description of the entries, e.g. ``"[x, y, φ, θ_R, θ_L, θ_1, θ_2]"``.
    """
    try:
        raw = None if isinstance(x, (str, bytes)) else np.asarray(x)
    except (TypeError, ValueError):
        raw = None
    if raw is None or raw.dtype.kind not in "iuf":
        kind = type(x).__name__ if raw is None else f"an array of dtype {raw.dtype}"
        raise InputError(f"{name} must be an array of {size} real numbers, got {kind}")
    v = raw.astype(float, copy=False)
    if v.shape != (size,):
        what = f" {layout}" if layout else ""
        raise InputError(f"{name} must have shape ({size},){what}, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        bad = np.flatnonzero(~np.isfinite(v)).tolist()
        raise InputError(f"{name} must be finite, entries {bad} are {v[bad].tolist()}")
    return v


def _unit(unit: str) -> str:
    return f" [{unit}]" if unit else ""


def _real(value, name: str, what: str, unit: str) -> float:
    """``value`` as a float if it is a real number (NumPy scalars included; not a bool or a string)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{name} must be {what}{_unit(unit)}, got {value!r}")
    return float(value)


def finite(value, name: str, unit: str = "") -> float:
    """``value`` as a float if it is a finite real number, else :class:`ConfigError`."""
    v = _real(value, name, "a finite number", unit)
    if not math.isfinite(v):
        raise ConfigError(f"{name} must be a finite number{_unit(unit)}, got {value!r}")
    return v


def positive(value, name: str, unit: str = "") -> float:
    """``value`` as a float if it is a finite real number > 0, else :class:`ConfigError`.

    Booleans and strings are rejected (``True`` or ``"0.1"`` as a duration is a mistake).
    """
    v = _real(value, name, "a positive number", unit)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a positive finite number{_unit(unit)}, got {value!r}")
    return v


def non_negative(value, name: str, unit: str = "") -> float:
    """``value`` as a float if it is a finite real number ≥ 0, else :class:`ConfigError`."""
    v = _real(value, name, "a finite number ≥ 0", unit)
    if not (math.isfinite(v) and v >= 0):
        raise ConfigError(f"{name} must be a finite number ≥ 0{_unit(unit)}, got {value!r}")
    return v


def integer(value, name: str, minimum: int = 0, maximum: int | None = None) -> int:
    """``value`` as an int if it is an integer in ``[minimum, maximum]``, else :class:`ConfigError`."""
    ok = not isinstance(value, (bool, np.bool_)) and isinstance(value, numbers.Integral)
    if ok:
        value = int(value)
        ok = value >= minimum and (maximum is None or value <= maximum)
    if not ok:
        rng = f"≥ {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
        raise ConfigError(f"{name} must be an integer {rng}, got {value!r}")
    return value


_TRUE = ("true", "yes", "on", "1")
_FALSE = ("false", "no", "off", "0")


def as_bool(value, name: str) -> bool:
    """``value`` as a bool: a bool, 0/1, or one of true/false, yes/no, on/off, 1/0 (any case)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, numbers.Integral) and int(value) in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in _TRUE + _FALSE:
        return value.strip().lower() in _TRUE
    raise ConfigError(f"{name} must be a boolean (true/false, yes/no, 1/0), got {value!r}")


def choice(value, valid: Iterable[str], name: str) -> str:
    """Return ``value`` if it is one of ``valid``, else raise :class:`ConfigError` listing them."""
    valid = tuple(valid)
    try:
        ok = value in valid
    except TypeError:  # unhashable or incomparable
        ok = False
    if not ok:
        raise ConfigError(f"unknown {name} {value!r}; valid choices: {', '.join(map(repr, valid))}")
    return value


def parse_enum(enum: type[E], value, name: str) -> E:
    """The member of ``enum`` that ``value`` is or names (its value); :class:`ConfigError` listing them."""
    if isinstance(value, enum):
        return value
    for member in enum:
        if isinstance(value, str) and value == member.value:
            return member
    valid = ", ".join(repr(m.value) for m in enum)
    raise ConfigError(f"unknown {name} {value!r}; valid choices: {valid}")


def require_methods(obj: object, methods: Iterable[str], what: str, protocol: str) -> None:
    """:class:`ConfigError` naming the missing methods unless ``obj`` has every one of ``methods``.

    Args:
        obj: The object given for a part.
        methods: The protocol's method names.
        what: What the object is for (``"plant"``, ``"task_controller"``), for the message.
        protocol: The protocol's signature, for the message (``"feedback(e, de)"``).
    """
    missing = [m for m in methods if not callable(getattr(obj, m, None))]
    if missing:
        raise ConfigError(
            f"{what} must implement {protocol}; {type(obj).__name__} lacks {', '.join(missing)}"
        )


def qualified_name(obj: object) -> str:
    """``module.QualName`` of ``obj``'s class (a part's identity in a structure key: a subclass,
    or a class of the same name elsewhere, is another part)."""
    cls = type(obj)
    return f"{cls.__module__}.{cls.__qualname__}"
