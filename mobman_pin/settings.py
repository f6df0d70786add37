"""Settings: each parameter of a scenario declared once, as field metadata on its config.

A config is a frozen dataclass whose fields are declared with :func:`setting`: the flat name
(``weighting``, ``k1``, ``mujoco_timestep``), the check that validates and normalizes a value, a
one-line description and, for the ``simulate`` command's own options, a flag. Everything else is
derived from these declarations: the flat names of :class:`~mobman_pin.sim.scenario.Scenario`,
``--set`` and the command-line flags, the JSON form, the validation messages (they name the flat
name and the unit) and the docs' settings table (:func:`mobman_pin.sim.scenario.settings_table`).

The checks are small callables ``check(value, name) -> value`` that raise
:class:`~mobman_pin.errors.ConfigError` in one line. Each knows how to describe what it accepts,
so that a table and a command-line option can say it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from enum import Enum
from typing import Any

from .errors import ConfigError
from .validation import as_bool, finite, integer, non_negative, parse_enum, positive

__all__ = [
    "Angles",
    "Boolean",
    "Check",
    "Choice",
    "Finite",
    "Fraction",
    "Integer",
    "Limits",
    "NonNegative",
    "Number",
    "Optional",
    "Positive",
    "Setting",
    "Settings",
    "Text",
    "default_text",
    "setting",
    "settings_of",
]


class Check:
    """A value's check: ``check(value, name)`` returns the valid value or raises ConfigError."""

    #: What the check accepts, in words (for the settings table and ``--help``).
    what: str = "a value"
    #: The argparse ``type`` of a command-line flag (``None``: the text itself).
    cli_type: Callable[[str], Any] | None = None

    def __call__(self, value: Any, name: str) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def choices(self) -> tuple[str, ...] | None:
        """The valid words, for a command-line flag with choices (``None``: any value)."""
        return None


@dataclass(frozen=True)
class Number(Check):
    """A real number, checked by ``validate(value, name, unit)`` (one of :mod:`mobman_pin.validation`'s)."""

    unit: str = ""
    validate: Callable[[Any, str, str], float] = finite
    describe: str = "number"
    cli_type = float

    @property
    def what(self) -> str:  # type: ignore[override]
        return self.describe

    def __call__(self, value, name):
        return self.validate(value, name, self.unit)


def _fraction(value, name: str, unit: str = "") -> float:
    v = non_negative(value, name, unit)
    if v >= 1.0:
        raise ConfigError(f"{name} must be a fraction in [0, 1), got {value!r}")
    return v


def Positive(unit: str = "") -> Number:
    """A finite real number > 0."""
    return Number(unit, positive, "number > 0")


def NonNegative(unit: str = "") -> Number:
    """A finite real number ≥ 0."""
    return Number(unit, non_negative, "number ≥ 0")


def Finite(unit: str = "") -> Number:
    """A finite real number."""
    return Number(unit, finite, "number")


def Fraction(unit: str = "") -> Number:
    """A real number in ``[0, 1)``."""
    return Number(unit, _fraction, "fraction in [0, 1)")


@dataclass(frozen=True)
class Integer(Check):
    """An integer in ``[low, high]``."""

    low: int = 0
    high: int | None = None
    unit: str = ""
    cli_type = int

    @property
    def what(self) -> str:  # type: ignore[override]
        return f"integer in [{self.low}, {self.high}]" if self.high is not None else f"integer ≥ {self.low}"

    def __call__(self, value, name):
        return integer(value, name, self.low, self.high)


@dataclass(frozen=True)
class Boolean(Check):
    """A boolean (``true``/``false``, ``yes``/``no``, ``1``/``0``)."""

    unit: str = ""
    what = "boolean"

    def __call__(self, value, name):
        return as_bool(value, name)

    def choices(self):
        return ("true", "false")


@dataclass(frozen=True)
class Choice(Check):
    """A member of an enum, or its value (parsed once, here)."""

    enum: type[Enum] = Enum
    unit: str = ""

    @property
    def what(self) -> str:  # type: ignore[override]
        return "one of " + ", ".join(f"`{m.value}`" for m in self.enum)

    def __call__(self, value, name):
        return parse_enum(self.enum, value, name)

    def choices(self):
        return tuple(m.value for m in self.enum)


@dataclass(frozen=True)
class Text(Check):
    """A non-empty string, checked by ``valid(value)`` (e.g. a registry look-up)."""

    valid: Callable[[str], Any] | None = None
    options: Callable[[], tuple[str, ...]] | None = None
    unit: str = ""
    what = "name"

    def choices(self):
        return None if self.options is None else tuple(self.options())

    def __call__(self, value, name):
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{name} must be a name, got {value!r}")
        if self.valid is not None:
            self.valid(value)
        return value


@dataclass(frozen=True)
class Angles(Check):
    """A tuple of finite numbers: ``n`` of them, or any number with ``n=None``."""

    n: int | None = None
    describe: str = "a sequence of finite numbers"
    unit: str = ""

    @property
    def what(self) -> str:  # type: ignore[override]
        return self.describe

    def __call__(self, value, name):
        what = self.describe + (f" [{self.unit}]" if self.unit and self.n is None else "")
        if isinstance(value, (str, bytes)):
            raise ConfigError(f"{name} must be {what}, got {value!r}")
        try:
            items = tuple(value)
        except TypeError:
            raise ConfigError(f"{name} must be {what}, got {value!r}") from None
        if self.n is not None and len(items) != self.n:
            raise ConfigError(f"{name} must be {what}, got {value!r}")
        return tuple(finite(v, name, self.unit if self.n is None else "") for v in items)


@dataclass(frozen=True)
class Limits(Check):
    """One positive number for every joint, or a non-empty tuple of them (one per joint);
    ``unbounded``: ``inf`` is accepted too (no limit on that joint)."""

    unit: str = ""
    unbounded: bool = False
    what = "number > 0, or one per joint"
    cli_type = float

    def _one(self, value, name):
        if self.unbounded and not isinstance(value, (bool, str, bytes)):
            try:
                if float(value) == math.inf:
                    return math.inf
            except (TypeError, ValueError):
                pass
        return positive(value, name, self.unit)

    def __call__(self, value, name):
        if (
            isinstance(value, (str, bytes))
            or not hasattr(value, "__iter__")
            or getattr(value, "ndim", 1) == 0
        ):
            return self._one(value, name)
        lim = tuple(self._one(v, name) for v in value)
        if not lim:
            raise ConfigError(f"{name} must be one positive number or one per joint [{self.unit}], got ()")
        return lim


@dataclass(frozen=True)
class Optional(Check):
    """``None`` (or ``"none"``), or what ``inner`` accepts."""

    inner: Check = dataclasses.field(default_factory=Number)

    @property
    def unit(self) -> str:
        return self.inner.unit

    @property
    def what(self) -> str:  # type: ignore[override]
        return f"{self.inner.what}, or none"

    @property
    def cli_type(self):  # type: ignore[override]
        return self.inner.cli_type

    def __call__(self, value, name):
        if value is None or (isinstance(value, str) and value.strip().lower() == "none"):
            return None
        if isinstance(self.inner, Choice):
            valid = self.inner.choices()
            if not any(value is m or (isinstance(value, str) and value == m.value) for m in self.inner.enum):
                raise ConfigError(
                    f"unknown {name} {value!r}; valid choices: None, {', '.join(map(repr, valid))}"
                )
        return self.inner(value, name)

    def choices(self):
        inner = self.inner.choices()
        return None if inner is None else ("none", *inner)


@dataclass(frozen=True)
class Setting:
    """The declaration of one setting (the metadata of its config field).

    Attributes:
        name: The flat name (``weighting``, ``k1``, ``mujoco_timestep``): a public contract.
        check: Validates and normalizes a value (:class:`Check`).
        doc: One line: what it is.
        flag: The ``simulate`` command's own option for it (``"--law"``), or ``None``: ``--set`` only.
        only: ``(flat name, value)``: the setting has an effect only where that setting has that
            value (``("plant", PlantKind.MUJOCO)``); the command line refuses it elsewhere.
    """

    name: str
    check: Check
    doc: str
    flag: str | None = None
    only: tuple[str, Any] | None = None

    @property
    def unit(self) -> str:
        return getattr(self.check, "unit", "")


def setting(
    default: Any, name: str, check: Check, doc: str, *, flag: str | None = None, only: tuple | None = None
) -> Any:
    """A dataclass field declared as a setting (see the module docstring)."""
    return dataclasses.field(default=default, metadata={"setting": Setting(name, check, doc, flag, only)})


def settings_of(config: type | object) -> Iterator[tuple[str, Setting]]:
    """``(attribute, Setting)`` of each field of a config declared with :func:`setting`, in order."""
    for f in dataclasses.fields(config):  # type: ignore[arg-type]
        s = f.metadata.get("setting")
        if s is not None:
            yield f.name, s


class Settings:
    """Base of the frozen configs: every declared field is checked once, when the config is made,
    then :meth:`check` runs the rules between fields."""

    def __post_init__(self) -> None:
        for attr, s in settings_of(self):
            object.__setattr__(self, attr, s.check(getattr(self, attr), s.name))
        self.check()

    def check(self) -> None:
        """Rules between fields (ConfigError); the fields themselves are valid by now."""


def default_text(value: Any) -> str:
    """A default as the settings table shows it."""
    if isinstance(value, Enum):
        return f"`{value.value}`"
    if value is None:
        return "none"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{v:.4g}" for v in value) + ")"
    return f"`{value}`" if isinstance(value, (str, bool)) else str(value)
