"""The paper's fuzzy rule base (Sec. 3.1, Table 1) and this package's choices of sets and scalings.

Term names, the 5×5 rule table, the membership functions in normalized units and the
:class:`FuzzyScaling` between physical signals and the normalized universes. The package
docstring (:mod:`mobman_pin.control.fuzzy`) states the reading of Table 1 and the choices.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...errors import ConfigError
from ...validation import positive

__all__ = [
    "DEFAULT_DE_MAX",
    "DEFAULT_E_MAX",
    "DEFAULT_U_MAX",
    "MEMBERSHIP_PARAMS",
    "MF_BIG",
    "MF_SMALL",
    "OUTPUT_TERMS",
    "PAPER_RULE_TABLE",
    "POSITION_ERROR_TERMS",
    "UNIVERSE_DIVISIONS",
    "VELOCITY_ERROR_TERMS",
    "FuzzyScaling",
    "RuleTable",
    "normalized_universe",
    "table_indices",
    "validate_rule_table",
]

# --------------------------------------------------------------------------------------------
# Paper definitions (Sec. 3.1, Table 1)
# --------------------------------------------------------------------------------------------

POSITION_ERROR_TERMS: tuple[str, ...] = ("BN", "SN", "Z", "SP", "BP")
"""Fuzzy sets of the position error ``e``, most negative first (Big/Small Negative, Zero, ...)."""

VELOCITY_ERROR_TERMS: tuple[str, ...] = ("FL", "ML", "C", "MR", "FR")
"""Fuzzy sets of the velocity error ``ė``, most negative first (Far/Medium Left, Centre, ...)."""

OUTPUT_TERMS: tuple[str, ...] = ("LB", "LS", "Z", "RS", "RB")
"""Fuzzy sets of the output, most negative first (Left Big/Small, Zero, Right Small/Big)."""

RuleTable = tuple[tuple[str | None, ...], ...]
"""A 5×5 rule table: ``table[i][j]`` is the output set (or ``None``: no rule) for position-error
set ``POSITION_ERROR_TERMS[i]`` AND velocity-error set ``VELOCITY_ERROR_TERMS[j]``."""

PAPER_RULE_TABLE: RuleTable = (
    # FL    ML    C     MR    FR      <- velocity error ė
    ("LB", "LB", "LB", "Z", "RS"),  # BN   rows: position error e
    ("LB", "LS", "LS", "Z", "RS"),  # SN
    ("LB", "LS", "Z", "RS", "RB"),  # Z
    ("LS", "Z", "RS", "RS", "RB"),  # SP
    ("LS", "Z", "RB", "RB", "RB"),  # BP
)
"""Table 1 of the paper, rows = position error ``e``, columns = velocity error ``ė`` (the printed
captions are swapped; the set names decide)."""

# --------------------------------------------------------------------------------------------
# Choices of this module: membership functions, universes, scalings
# --------------------------------------------------------------------------------------------

MF_SMALL: float = 1.0 / 3.0
"""Normalized peak of the "small" triangles (SN/SP, ML/MR, LS/RS) and foot of Z and of the end
trapezoids."""

MF_BIG: float = 2.0 / 3.0
"""Normalized start of the flat top of the end trapezoids (BN/BP, FL/FR, LB/RB) and foot of the
"small" triangles."""

MEMBERSHIP_PARAMS: tuple[tuple[float, ...], ...] = (
    (-1.0, -1.0, -MF_BIG, -MF_SMALL),  # trapezoid  BN / FL / LB
    (-MF_BIG, -MF_SMALL, 0.0),  # triangle   SN / ML / LS
    (-MF_SMALL, 0.0, MF_SMALL),  # triangle   Z  / C  / Z
    (0.0, MF_SMALL, MF_BIG),  # triangle   SP / MR / RS
    (MF_SMALL, MF_BIG, 1.0, 1.0),  # trapezoid  BP / FR / RB
)
"""Membership functions in normalized units, the same for both inputs and the output, most
negative set first: 4-tuples are ``skfuzzy.trapmf`` parameters ``(a, b, c, d)``, 3-tuples
``skfuzzy.trimf`` parameters ``(a, b, c)``.  Symmetric about 0 and a partition of unity on
``[-1, 1]`` (the memberships of any point sum to 1, at most two are non-zero)."""

UNIVERSE_DIVISIONS: int = 150
"""The scikit-fuzzy universes are ``k / UNIVERSE_DIVISIONS`` for ``k = −150..150`` (301 points,
exactly symmetric); every breakpoint and set crossing (multiples of 1/6) is a sample."""

DEFAULT_E_MAX: float = 0.1
"""Default position-error scaling [m]: errors beyond ±0.1 m saturate the fuzzy input."""

DEFAULT_DE_MAX: float = 0.25
"""Default velocity-error scaling [m/s]: velocity errors beyond ±0.25 m/s saturate."""

DEFAULT_U_MAX: float = 2.0
"""Default output scaling [m/s²] (the output universe is ``[-u_max, u_max]``; the reachable range
is ≈ ±0.741 ``u_max``).  With the defaults ``k_p ≈ 30 1/s²``, ``k_d ≈ 12 1/s`` near the origin
(ω_n ≈ 5.5 rad/s, damping ratio ≈ 1.1), and at most ≈ 1.48 m/s² of feedback acceleration, modest
enough for the 10 N·m torque limits of the paper's robot (Table 2)."""

# --------------------------------------------------------------------------------------------
# Scalings
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FuzzyScaling:
    """Scalings between the physical signals and the normalized fuzzy universes ``[-1, 1]``.

    The paper (Sec. 3.1) gives no numbers; the defaults are :data:`DEFAULT_E_MAX`,
    :data:`DEFAULT_DE_MAX` and :data:`DEFAULT_U_MAX`.

    Attributes:
        e_max: Position error [m] mapped to the edge of the input universe (``e/e_max`` is
            clipped to ``[-1, 1]``).
        de_max: Velocity error [m/s] mapped to the edge of the input universe.
        u_max: Task acceleration [m/s²] at the edge of the output universe.

    Raises:
        ConfigError: If a field is not a finite real number > 0 (the message names the field).
    """

    e_max: float = DEFAULT_E_MAX
    de_max: float = DEFAULT_DE_MAX
    u_max: float = DEFAULT_U_MAX

    def __post_init__(self) -> None:
        for name, unit in (("e_max", "m"), ("de_max", "m/s"), ("u_max", "m/s²")):
            object.__setattr__(self, name, positive(getattr(self, name), f"FuzzyScaling.{name}", unit))


def normalized_universe() -> np.ndarray:
    """The universe shared by the three scikit-fuzzy variables.

    Returns:
        Array of shape ``(2·UNIVERSE_DIVISIONS + 1,)`` = ``(301,)``, values ``k/150`` on ``[-1, 1]``.
    """
    n = UNIVERSE_DIVISIONS
    return np.arange(-n, n + 1, dtype=float) / n


def validate_rule_table(rule_table: Sequence[Sequence[str | None]]) -> RuleTable:
    """The table as a tuple of tuples; :class:`ConfigError` unless it is 5×5 of output-set names or None."""
    try:
        rows = tuple(tuple(row) for row in rule_table)
    except TypeError as exc:
        raise ConfigError(
            f"rule_table must be a 5×5 nested sequence of set names, got {rule_table!r}"
        ) from exc
    if len(rows) != len(POSITION_ERROR_TERMS) or any(len(r) != len(VELOCITY_ERROR_TERMS) for r in rows):
        raise ConfigError(
            f"rule_table must be {len(POSITION_ERROR_TERMS)}×{len(VELOCITY_ERROR_TERMS)} "
            f"(rows {POSITION_ERROR_TERMS}, columns {VELOCITY_ERROR_TERMS}), "
            f"got row lengths {[len(r) for r in rows]}"
        )
    for i, row in enumerate(rows):
        for j, label in enumerate(row):
            if label is not None and label not in OUTPUT_TERMS:
                raise ConfigError(
                    f"rule_table[{i}][{j}] must be one of {OUTPUT_TERMS} or None, got {label!r}"
                )
    return rows


def table_indices(table: RuleTable) -> np.ndarray:
    """The rule table as output-set indices, shape (5, 5), −1 for "no rule"."""
    return np.array([[-1 if lab is None else OUTPUT_TERMS.index(lab) for lab in row] for row in table])
