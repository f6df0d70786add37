"""Mamdani fuzzy task-space controller of the paper, Sec. 3.1 and Table 1.

The paper controls each task coordinate of the end effector (x and y) with a Mamdani fuzzy
controller whose two inputs are the position error ``e`` and the velocity error ``ė`` and whose
output drives the decoupled task-space dynamics ``u_T − Ẍ = 0`` of eq. (18).  Here the fuzzy
output is a task acceleration and the control law of one axis is::

    u_T = ẍ_d + fuzzy(e, ė),     e = x_d − x  [m],   ė = ẋ_d − ẋ  [m/s],   u_T [m/s²]

Paper facts reproduced here:

* two inputs, one output, five fuzzy sets each; "symmetric, trapezoid and triangle" membership
  functions (trapezoids at the two ends of a universe, triangles inside);
* position-error sets BN, SN, Z, SP, BP; velocity-error sets FL, ML, C, MR, FR; output sets
  LB, LS, Z, RS, RB (LB is the most negative output, RB the most positive);
* the 25 rules of Table 1, min for AND, max aggregation, centroid defuzzification.

**Reading of Table 1.**  The printed table has its two axis captions swapped: it labels the
columns "Position error e" and the rows "Velocity error ė", yet the column labels FL..FR are
the velocity-error sets and the row labels BN..BP the position-error sets.  This module reads
the table by its set names: rows are the position error ``e`` (BN..BP), columns the velocity
error ``ė`` (FL..FR), see :data:`PAPER_RULE_TABLE`.  Read this way the table is monotone
non-decreasing along both axes and antisymmetric, ``rule(−e, −ė) = −rule(e, ė)``.

**What the paper leaves open** (choices of this module):

* Universes are normalized to ``[-1, 1]``: the inputs are ``e / e_max`` and ``ė / ė_max``, clipped
  to ``[-1, 1]`` (so the end trapezoids saturate and at least one rule always fires), and the
  output is ``u / u_max``.  The scalings are the :class:`FuzzyScaling` ``(e_max, de_max, u_max)``.
* Membership breakpoints (:data:`MEMBERSHIP_PARAMS`, the same for the two inputs and the
  output): a uniform partition of unity with nodes at multiples of 1/3 — the end trapezoids
  are flat on ``[2/3, 1]`` and fall to 0 at 1/3 (mirrored on the negative side), the inner
  triangles peak at ``−1/3, 0, 1/3`` with feet one third away.
* The universes of the scikit-fuzzy reference are sampled every 1/150, so that every
  breakpoint and every crossing of two sets is a sample (scikit-fuzzy fuzzifies by linear
  interpolation of the sampled sets and integrates the aggregated set piecewise-linearly).

Three evaluators are offered, all computing the same Mamdani inference:

* :meth:`FuzzyController.evaluate_reference` — the scikit-fuzzy ``ControlSystemSimulation``
  of :func:`build_control_system`, 10-20 ms per scalar call, ~0.3 ms per point for arrays;
* :meth:`FuzzyController.evaluate_exact` — an exact vectorized NumPy inference (~2 µs per
  point in bulk): the aggregated set is piecewise linear and its kinks are computed, so its
  centroid is exact; scikit-fuzzy's differs from it by its sampling (≲ 2e-5 of the range);
* :meth:`FuzzyController.__call__` (scalars, < 1 µs, for the 1 kHz loop) and
  :meth:`FuzzyController.evaluate` (arrays) — piecewise-linear interpolation in a lookup
  table built once per process from the exact evaluator (:func:`lookup_table`).

**Properties of the surface** (Table 1 with :data:`MEMBERSHIP_PARAMS`):

* antisymmetric, ``fuzzy(−e, −ė) = −fuzzy(e, ė)``; saturated beyond ``e_max``, ``de_max``;
* along the axes ``e = 0`` and ``ė = 0`` it is non-decreasing, but *not everywhere*: where two
  neighbouring rows (or columns) of the table give the same output set, max aggregation of the
  two rules lets that set's firing dip to 0.5 between the two set peaks, so the output can
  fall by up to ≈ 0.046 ``u_max`` while ``e`` (or ``ė``) grows — a property of min-max
  Mamdani inference itself, which scikit-fuzzy reproduces;
* small-signal gains (:attr:`FuzzyController.small_signal_gains`): ``∂fuzzy/∂e = 1.5 u_max/e_max``
  [1/s²] and ``∂fuzzy/∂ė = 1.5 u_max/de_max`` [1/s] at the origin. It acts as the PD law
  ``k_p e + k_d ė`` when ``e·ė < 0`` and as ``max(k_p e, k_d ė)`` (``min`` for negative errors)
  when ``e·ė > 0``;
* centroid defuzzification never reaches ``±u_max``: the range is ±20/27 ``u_max`` ≈ ±0.741
  ``u_max`` (a lone end trapezoid, :attr:`FuzzyController.output_range`).
"""

from __future__ import annotations

import contextlib
import functools
import math
import numbers
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._validation import positive
from ..errors import ConfigError, InputError

if TYPE_CHECKING:  # scikit-fuzzy takes ~1 s to import: it is loaded only for the reference evaluator.
    from skfuzzy.control import ControlSystem, ControlSystemSimulation

__all__ = [
    "DEFAULT_DE_MAX",
    "DEFAULT_E_MAX",
    "DEFAULT_RESOLUTION",
    "DEFAULT_U_MAX",
    "MEMBERSHIP_PARAMS",
    "MF_BIG",
    "MF_SMALL",
    "OUTPUT_TERMS",
    "PAPER_RULE_TABLE",
    "POSITION_ERROR_TERMS",
    "UNIVERSE_DIVISIONS",
    "VELOCITY_ERROR_TERMS",
    "FuzzyController",
    "FuzzyScaling",
    "FuzzyTaskSpaceController",
    "RuleTable",
    "build_control_system",
    "lookup_table",
    "normalized_universe",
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

DEFAULT_RESOLUTION: int = 301
"""Default number of lookup-table nodes per axis on ``[-1, 1]`` (step 1/150, all breakpoints are
nodes)."""

_MIN_RESOLUTION = 2
_MAX_RESOLUTION = 4001
_CHUNK = 8192  # points per block in the exact evaluator (bounds the temporary arrays to a few MB)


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


# --------------------------------------------------------------------------------------------
# Reference definition with scikit-fuzzy
# --------------------------------------------------------------------------------------------


def normalized_universe() -> np.ndarray:
    """The universe shared by the three scikit-fuzzy variables.

    Returns:
        Array of shape ``(2·UNIVERSE_DIVISIONS + 1,)`` = ``(301,)``, values ``k/150`` on ``[-1, 1]``.
    """
    n = UNIVERSE_DIVISIONS
    return np.arange(-n, n + 1, dtype=float) / n


def _validate_rule_table(rule_table: Sequence[Sequence[str | None]]) -> RuleTable:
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


def _membership_array(universe: np.ndarray, params: tuple[float, ...]) -> np.ndarray:
    import skfuzzy

    if len(params) == 4:
        return skfuzzy.trapmf(universe, list(params))
    return skfuzzy.trimf(universe, list(params))


def build_control_system(rule_table: Sequence[Sequence[str | None]] = PAPER_RULE_TABLE) -> ControlSystem:
    """The reference scikit-fuzzy definition of the controller (Sec. 3.1, Table 1), normalized.

    Antecedents ``"e"`` (sets BN..BP) and ``"de"`` (sets FL..FR), consequent ``"u"`` (sets LB..RB,
    centroid defuzzification), all on :func:`normalized_universe` with
    :data:`MEMBERSHIP_PARAMS`; one rule ``e[row] & de[column] -> u[table entry]`` per table entry
    (min for AND, max aggregation: scikit-fuzzy's defaults).

    Args:
        rule_table: 5×5 table, rows position error, columns velocity error; an entry ``None``
            means "no rule". Defaults to Table 1 of the paper.

    Returns:
        A ``skfuzzy.control.ControlSystem`` working in normalized units: inputs ``e/e_max`` and
        ``ė/ė_max``, output ``u/u_max``.

    Raises:
        ConfigError: If the table is not 5×5 or names an unknown output set.
    """
    from skfuzzy import control as ctrl

    table = _validate_rule_table(rule_table)
    universe = normalized_universe()
    e = ctrl.Antecedent(universe, "e")
    de = ctrl.Antecedent(universe, "de")
    u = ctrl.Consequent(universe, "u", defuzzify_method="centroid")
    for var, names in ((e, POSITION_ERROR_TERMS), (de, VELOCITY_ERROR_TERMS), (u, OUTPUT_TERMS)):
        for name, params in zip(names, MEMBERSHIP_PARAMS, strict=True):
            var[name] = _membership_array(universe, params)
    rules = [
        ctrl.Rule(e[POSITION_ERROR_TERMS[i]] & de[VELOCITY_ERROR_TERMS[j]], u[label], label=f"R{i}{j}")
        for i, row in enumerate(table)
        for j, label in enumerate(row)
        if label is not None
    ]
    if not rules:
        raise ConfigError("rule_table must contain at least one rule (all entries are None)")
    return ctrl.ControlSystem(rules)


@contextlib.contextmanager
def _quiet_skfuzzy() -> Iterator[None]:
    """Silence scikit-fuzzy 0.5.0's NumPy 2 deprecation warning (``np.maximum(a, b, out)`` with
    ``out`` positional), emitted thousands of times per array evaluation."""
    with warnings.catch_warnings():
        warnings.filterwarnings(
            "ignore", message="Passing more than 2 positional arguments", category=DeprecationWarning
        )
        yield


# --------------------------------------------------------------------------------------------
# Exact vectorized Mamdani inference (NumPy)
# --------------------------------------------------------------------------------------------


def _knots(params: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Strictly increasing knots ``(xp, fp)`` of a trimf/trapmf, for ``np.interp`` on ``[-1, 1]``."""
    fvals = (0.0, 1.0, 1.0, 0.0) if len(params) == 4 else (0.0, 1.0, 0.0)
    xp: list[float] = []
    fp: list[float] = []
    for x, f in zip(params, fvals, strict=True):
        if xp and x == xp[-1]:
            fp[-1] = max(fp[-1], f)  # a vertical edge (a == b): keep the shoulder value
        else:
            xp.append(x)
            fp.append(f)
    return np.asarray(xp), np.asarray(fp)


_SETS = tuple(_knots(p) for p in MEMBERSHIP_PARAMS)


def _memberships(x: np.ndarray) -> list[np.ndarray]:
    """Memberships of the five sets at ``x`` (any shape), one array per set."""
    return [np.interp(x, xp, fp) for xp, fp in _SETS]


def _support(k: int) -> tuple[float, float]:
    xp, fp = _SETS[k]
    return (-1.0 if fp[0] > 0 else float(xp[0])), (1.0 if fp[-1] > 0 else float(xp[-1]))


def _cut_crossings() -> tuple[tuple[int, float, float, float], ...]:
    """``(cut set k, x0, f0, dx/df)`` for every sloped piece of an output set and every set ``k``
    whose support overlaps it: the piece reaches the clipping level of set ``k`` at
    ``x0 + (cut_k − f0)·dx/df`` (for its own set this is the clipping corner, for a neighbour
    the crossing with the neighbour's clipped plateau)."""
    out = []
    for xp, fp in _SETS:
        for m in range(len(xp) - 1):
            if fp[m + 1] == fp[m]:
                continue
            x0, x1 = float(xp[m]), float(xp[m + 1])
            slope = (x1 - x0) / float(fp[m + 1] - fp[m])
            for k in range(len(_SETS)):
                lo, hi = _support(k)
                if max(lo, x0) < min(hi, x1):
                    out.append((k, x0, float(fp[m]), slope))
    return tuple(out)


def _structural_nodes() -> np.ndarray:
    """Breakpoints of the output sets and crossings of any two of their linear pieces in [-1, 1].

    Between these nodes and the :func:`_cut_crossings` points, the aggregated output membership
    ``max_k min(cut_k, μ_k(u))`` is linear, so the trapezoid-exact centroid on those nodes is exact.
    """
    nodes = {-1.0, 1.0}
    pieces = []
    for xp, fp in _SETS:
        nodes.update(float(v) for v in xp)
        xs = np.concatenate([[-1.0], xp, [1.0]])
        fs = np.concatenate([[fp[0]], fp, [fp[-1]]])
        pieces += [(xs[m], fs[m], xs[m + 1], fs[m + 1]) for m in range(len(xs) - 1) if xs[m + 1] > xs[m]]
    for a in range(len(pieces)):
        for b in range(a + 1, len(pieces)):
            xa0, fa0, xa1, fa1 = pieces[a]
            xb0, fb0, xb1, fb1 = pieces[b]
            lo, hi = max(xa0, xb0), min(xa1, xb1)
            if hi <= lo:
                continue
            sa, sb = (fa1 - fa0) / (xa1 - xa0), (fb1 - fb0) / (xb1 - xb0)
            if sa == sb:
                continue
            # fa0 + sa (x − xa0) = fb0 + sb (x − xb0)
            x = (fb0 - fa0 + sa * xa0 - sb * xb0) / (sa - sb)
            if lo < x < hi:
                nodes.add(float(x))
    return np.asarray(sorted(nodes))


_NODES = _structural_nodes()
_CROSSINGS = _cut_crossings()


def _table_indices(table: RuleTable) -> np.ndarray:
    """The rule table as output-set indices, shape (5, 5), −1 for "no rule"."""
    return np.array([[-1 if lab is None else OUTPUT_TERMS.index(lab) for lab in row] for row in table])


def _mamdani_block(x: np.ndarray, y: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Normalized Mamdani inference for 1-D blocks of clipped normalized inputs ``x``, ``y``."""
    n = x.shape[0]
    mu_e = _memberships(x)
    mu_d = _memberships(y)
    cuts = [np.zeros(n) for _ in OUTPUT_TERMS]
    for (i, j), k in np.ndenumerate(idx):
        if k >= 0:  # AND = min, aggregation of the rules of one output set = max
            np.maximum(cuts[k], np.minimum(mu_e[i], mu_d[j]), out=cuts[k])
    # Nodes of the piecewise-linear aggregated membership: structural + clipping crossings.
    m0 = _NODES.size
    u = np.empty((n, m0 + len(_CROSSINGS)))
    u[:, :m0] = _NODES
    for c, (k, x0, f0, slope) in enumerate(_CROSSINGS):
        u[:, m0 + c] = x0 + (cuts[k] - f0) * slope
    u.sort(axis=1)
    mu = np.zeros_like(u)  # clipped output sets, aggregated with max
    for k, (xp, fp) in enumerate(_SETS):
        np.maximum(mu, np.minimum(np.interp(u, xp, fp), cuts[k][:, None]), out=mu)
    # Centroid of the piecewise-linear membership (the formula of skfuzzy.defuzzify.centroid).
    du = u[:, 1:] - u[:, :-1]
    ysum = mu[:, :-1] + mu[:, 1:]
    area = (du * ysum).sum(axis=1) * 0.5
    moment = (du * (u[:, :-1] * ysum * 0.5 + du * (mu[:, 1:] + ysum) * (1.0 / 6.0))).sum(axis=1)
    out = np.zeros(n)
    fired = area > 0.0
    out[fired] = moment[fired] / area[fired]  # no rule fired: no action, output 0
    return out


def _mamdani_normalized(x: np.ndarray, y: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Exact normalized inference for arrays of the same shape (inputs clipped here)."""
    xf = np.clip(np.asarray(x, dtype=float).ravel(), -1.0, 1.0)
    yf = np.clip(np.asarray(y, dtype=float).ravel(), -1.0, 1.0)
    out = np.empty(xf.size)
    for s in range(0, xf.size, _CHUNK):
        out[s : s + _CHUNK] = _mamdani_block(xf[s : s + _CHUNK], yf[s : s + _CHUNK], idx)
    return out.reshape(np.shape(x))


# --------------------------------------------------------------------------------------------
# Lookup table
# --------------------------------------------------------------------------------------------


def _validate_resolution(resolution: object) -> int:
    if (
        isinstance(resolution, bool)
        or not isinstance(resolution, numbers.Integral)
        or not _MIN_RESOLUTION <= int(resolution) <= _MAX_RESOLUTION
    ):
        raise ConfigError(
            f"resolution must be an integer in [{_MIN_RESOLUTION}, {_MAX_RESOLUTION}] "
            f"(lookup-table nodes per axis), got {resolution!r}"
        )
    return int(resolution)


def _grid(resolution: int) -> tuple[np.ndarray, np.ndarray]:
    """Lookup-table nodes on [-1, 1] and cell centres, exactly symmetric about 0.

    Returns:
        ``(nodes, centres)`` of shapes ``(R,)`` and ``(R−1,)``: ``(2i − (R−1))/(R−1)`` and the
        midpoints ``(2i + 1 − (R−1))/(R−1)``.
    """
    r1 = resolution - 1
    nodes = (2.0 * np.arange(resolution) - r1) / r1
    centres = (2.0 * np.arange(r1) + 1.0 - r1) / r1
    return nodes, centres


@dataclass(frozen=True)
class _Table:
    """Normalized output at the grid nodes ``(R, R)`` and the cell centres ``(R−1, R−1)``."""

    nodes: np.ndarray
    centres: np.ndarray
    flat_nodes: tuple[float, ...]
    flat_centres: tuple[float, ...]


@functools.lru_cache(maxsize=8)
def _cached_table(resolution: int, table: RuleTable) -> _Table:
    g, gc = _grid(resolution)
    idx = _table_indices(table)
    nodes = _mamdani_normalized(*np.meshgrid(g, g, indexing="ij"), idx)
    centres = _mamdani_normalized(*np.meshgrid(gc, gc, indexing="ij"), idx)
    nodes.setflags(write=False)
    centres.setflags(write=False)
    return _Table(nodes, centres, tuple(nodes.ravel().tolist()), tuple(centres.ravel().tolist()))


def lookup_table(
    resolution: int = DEFAULT_RESOLUTION, rule_table: Sequence[Sequence[str | None]] = PAPER_RULE_TABLE
) -> tuple[np.ndarray, np.ndarray]:
    """The normalized lookup table of the compiled evaluator (built once per process, cached).

    The compiled evaluator interpolates linearly on the four triangles that the two diagonals
    cut each cell into (the "union-jack" triangulation, a node at each cell centre). The kinks
    of the Mamdani surface lie on lines ``e = const``, ``ė = const`` and on diagonals
    ``e ± ė = k/3`` (normalized; where the ``min`` of two memberships switches); with ``R − 1``
    a multiple of 12 they all run along cell edges or cell diagonals, which this triangulation
    follows, so the error falls as the square of the cell size (bilinear interpolation smears
    the diagonal kinks: error proportional to the cell size, 1.7e-3 of the range at R = 301).

    Args:
        resolution: Nodes per axis ``R``; node ``i`` is at ``−1 + 2i/(R−1)`` of the normalized
            universe. With ``R − 1`` a multiple of 12 every breakpoint, set crossing and kink
            line passes through nodes.
        rule_table: 5×5 rule table (default: Table 1).

    Returns:
        Read-only arrays ``(nodes, centres)`` of shapes ``(R, R)`` and ``(R−1, R−1)``:
        ``nodes[i, j] = fuzzy(e_i, ė_j) / u_max`` at the grid nodes and ``centres[i, j]`` at the
        centre of cell ``(i, j)``, from the exact Mamdani inference; rows position error,
        columns velocity error.

    Raises:
        ConfigError: For an invalid resolution or table.
    """
    t = _cached_table(_validate_resolution(resolution), _validate_rule_table(rule_table))
    return t.nodes, t.centres


# --------------------------------------------------------------------------------------------
# Controller
# --------------------------------------------------------------------------------------------


def _raise_non_finite(e: float, de: float) -> None:
    raise InputError(f"fuzzy controller inputs must be finite numbers, got e={e!r}, de={de!r}")


class FuzzyController:
    """Mamdani fuzzy controller of one task axis (paper Sec. 3.1, Table 1).

    ``fuzzy(e, ė)`` is the Mamdani inference on ``clip(e/e_max)``, ``clip(ė/de_max)`` scaled by
    ``u_max``. The task acceleration of eq. (17)-(18) is ``u_T = ẍ_d + fuzzy(e, ė)``
    (:meth:`task_acceleration`). Use one instance per task axis (x and y); the lookup table is
    shared between instances with the same resolution and rule table.

    Args:
        e_max: Position-error scaling [m] (finite, > 0).
        de_max: Velocity-error scaling [m/s] (finite, > 0).
        u_max: Output scaling [m/s²] (finite, > 0).
        resolution: Lookup-table nodes per axis (see :func:`lookup_table`); the default 301
            stays within ≈2e-4 of the output range ``2·u_max`` of the exact inference.
        rule_table: 5×5 rule table, rows position error, columns velocity error (default:
            Table 1 of the paper, :data:`PAPER_RULE_TABLE`).

    Raises:
        ConfigError: For an invalid scaling, resolution or rule table.
    """

    def __init__(
        self,
        e_max: float = DEFAULT_E_MAX,
        de_max: float = DEFAULT_DE_MAX,
        u_max: float = DEFAULT_U_MAX,
        *,
        resolution: int = DEFAULT_RESOLUTION,
        rule_table: Sequence[Sequence[str | None]] = PAPER_RULE_TABLE,
    ) -> None:
        self._scaling = FuzzyScaling(e_max, de_max, u_max)
        self._resolution = _validate_resolution(resolution)
        self._rule_table = _validate_rule_table(rule_table)
        self._rule_idx = _table_indices(self._rule_table)
        self._table = _cached_table(self._resolution, self._rule_table)
        self._flat_nodes = self._table.flat_nodes
        self._flat_centres = self._table.flat_centres
        # Hot-path constants as plain Python floats.
        self._inv_e = 1.0 / self._scaling.e_max
        self._inv_de = 1.0 / self._scaling.de_max
        self._u_max = self._scaling.u_max
        self._half_cells = 0.5 * (self._resolution - 1)
        self._last_cell = self._resolution - 2
        self._sim: ControlSystemSimulation | None = None
        self._system: ControlSystem | None = None

    @classmethod
    def from_scaling(
        cls,
        scaling: FuzzyScaling,
        *,
        resolution: int = DEFAULT_RESOLUTION,
        rule_table: Sequence[Sequence[str | None]] = PAPER_RULE_TABLE,
    ) -> FuzzyController:
        """Build a controller from a :class:`FuzzyScaling` (other arguments as the constructor)."""
        if not isinstance(scaling, FuzzyScaling):
            raise ConfigError(f"scaling must be a FuzzyScaling, got {type(scaling).__name__}")
        return cls(scaling.e_max, scaling.de_max, scaling.u_max, resolution=resolution, rule_table=rule_table)

    # ---- properties ----------------------------------------------------------------------

    @property
    def scaling(self) -> FuzzyScaling:
        """The scalings ``(e_max [m], de_max [m/s], u_max [m/s²])``."""
        return self._scaling

    @property
    def resolution(self) -> int:
        """Lookup-table nodes per axis."""
        return self._resolution

    @property
    def rule_table(self) -> RuleTable:
        """The 5×5 rule table in use (rows position error, columns velocity error)."""
        return self._rule_table

    @property
    def small_signal_gains(self) -> tuple[float, float]:
        """Equivalent PD gains at the origin, ``(k_p [1/s²], k_d [1/s])``.

        ``k_p = ∂fuzzy/∂e`` at ``(0, 0)`` along the ``e`` axis and ``k_d = ∂fuzzy/∂ė`` along the
        ``ė`` axis, from central differences (steps 1e-6 and 2e-6 of the universe, Richardson
        extrapolated) of the exact inference. For Table 1 and :data:`MEMBERSHIP_PARAMS` they
        are 1.5 ``u_max/e_max`` and 1.5 ``u_max/de_max``.

        The surface is not differentiable at the origin: where ``e`` and ``ė`` have opposite
        signs (the error is shrinking) ``fuzzy ≈ k_p e + k_d ė``, a PD law; where they have the
        same sign, max aggregation of the three rules that share the output set RS (or LS)
        gives ``fuzzy ≈ max(k_p e, k_d ė)`` (or ``min``) instead of the sum.
        """
        h = 1e-6
        x = np.array([h, -h, 2 * h, -2 * h, 0.0, 0.0, 0.0, 0.0])
        y = np.array([0.0, 0.0, 0.0, 0.0, h, -h, 2 * h, -2 * h])
        v = _mamdani_normalized(x, y, self._rule_idx)
        d1 = (v[0::2] - v[1::2]) / np.array([2 * h, 4 * h, 2 * h, 4 * h])
        g_e = 2.0 * d1[0] - d1[1]  # Richardson: removes the O(h) term of the one-sided curvature
        g_de = 2.0 * d1[2] - d1[3]
        s = self._scaling
        return float(g_e * s.u_max / s.e_max), float(g_de * s.u_max / s.de_max)

    @property
    def output_range(self) -> tuple[float, float]:
        """The reachable output ``(min, max)`` [m/s²] of the compiled evaluator.

        With end trapezoids, centroid defuzzification never reaches ``±u_max``: the extreme
        is the centroid of a lone end trapezoid, 20/27 ≈ 0.741 ``u_max`` for the default sets.
        """
        t = self._table
        lo = min(float(t.nodes.min()), float(t.centres.min()))
        hi = max(float(t.nodes.max()), float(t.centres.max()))
        return lo * self._u_max, hi * self._u_max

    # ---- compiled evaluators ---------------------------------------------------------------

    def __call__(self, e: float, de: float) -> float:
        """Fuzzy output for scalars, interpolated in the lookup table (the 1 kHz hot path).

        Plain Python floats, no NumPy per call: the inputs are normalized and clipped to
        ``[-1, 1]``, then the value is linear on the triangle of the union-jack triangulation
        of the table cell (see :func:`lookup_table`).

        Args:
            e: Position error ``x_d − x`` [m].
            de: Velocity error ``ẋ_d − ẋ`` [m/s].

        Returns:
            ``fuzzy(e, ė)`` [m/s²] as a Python float.

        Raises:
            InputError: If ``e`` or ``de`` is not finite.
        """
        if not (math.isfinite(e) and math.isfinite(de)):
            _raise_non_finite(e, de)
        x = float(e) * self._inv_e
        y = float(de) * self._inv_de
        if x > 1.0:
            x = 1.0
        elif x < -1.0:
            x = -1.0
        if y > 1.0:
            y = 1.0
        elif y < -1.0:
            y = -1.0
        tx = (x + 1.0) * self._half_cells
        ty = (y + 1.0) * self._half_cells
        i = int(tx)
        j = int(ty)
        if i > self._last_cell:
            i = self._last_cell
        if j > self._last_cell:
            j = self._last_cell
        p = tx - i - 0.5  # position in the cell, relative to its centre, in [-1/2, 1/2]
        q = ty - j - 0.5
        r = self._resolution
        k = i * r + j
        t = self._flat_nodes
        m = self._flat_centres[k - i]  # centre of cell (i, j): index i·(R−1) + j
        if p >= q:
            if p >= -q:  # triangle towards node row i+1
                c = t[k + r]
                d = t[k + r + 1]
                v = m + (c + d - 2.0 * m) * p + (d - c) * q
            else:  # triangle towards node column j
                a = t[k]
                c = t[k + r]
                v = m + (c - a) * p + (2.0 * m - a - c) * q
        elif p >= -q:  # triangle towards node column j+1
            b = t[k + 1]
            d = t[k + r + 1]
            v = m + (d - b) * p + (b + d - 2.0 * m) * q
        else:  # triangle towards node row i
            a = t[k]
            b = t[k + 1]
            v = m + (2.0 * m - a - b) * p + (b - a) * q
        return v * self._u_max

    def evaluate(self, e: np.ndarray | float, de: np.ndarray | float) -> np.ndarray:
        """Vectorized compiled evaluator (the same interpolation as :meth:`__call__`).

        Args:
            e: Position errors [m], any shape broadcastable with ``de``.
            de: Velocity errors [m/s].

        Returns:
            ``fuzzy(e, ė)`` [m/s²], array of the broadcast shape.

        Raises:
            InputError: If an entry is not finite or the shapes do not broadcast.
        """
        x, y = self._normalized_arrays(e, de)
        tx = (x + 1.0) * self._half_cells
        ty = (y + 1.0) * self._half_cells
        i = np.minimum(tx.astype(np.intp), self._last_cell)
        j = np.minimum(ty.astype(np.intp), self._last_cell)
        p = tx - i - 0.5
        q = ty - j - 0.5
        t = self._table.nodes
        a, b, c, d = t[i, j], t[i, j + 1], t[i + 1, j], t[i + 1, j + 1]
        m = self._table.centres[i, j]
        upper = p >= q
        right = p >= -q
        v = np.where(
            upper,
            np.where(
                right,
                m + (c + d - 2.0 * m) * p + (d - c) * q,
                m + (c - a) * p + (2.0 * m - a - c) * q,
            ),
            np.where(
                right,
                m + (d - b) * p + (b + d - 2.0 * m) * q,
                m + (2.0 * m - a - b) * p + (b - a) * q,
            ),
        )
        return v * self._u_max

    def task_acceleration(self, ddx_d: float, e: float, de: float) -> float:
        """Task-space control law of one axis, ``u_T = ẍ_d + fuzzy(e, ė)`` [m/s²] (eq. 18).

        Args:
            ddx_d: Desired acceleration ``ẍ_d`` [m/s²].
            e: Position error ``x_d − x`` [m].
            de: Velocity error ``ẋ_d − ẋ`` [m/s].

        Raises:
            InputError: If an argument is not finite.
        """
        if not math.isfinite(ddx_d):
            raise InputError(f"desired acceleration must be finite, got {ddx_d!r}")
        return float(ddx_d) + self(e, de)

    # ---- exact and reference evaluators ----------------------------------------------------

    def evaluate_exact(self, e: np.ndarray | float, de: np.ndarray | float) -> np.ndarray:
        """Exact vectorized Mamdani inference in NumPy (no lookup table), ~1 µs per point in bulk.

        min for AND, max aggregation, clipped output sets and the exact centroid of the
        aggregated piecewise-linear membership (it equals scikit-fuzzy's to rounding).

        Args:
            e: Position errors [m], any shape broadcastable with ``de``.
            de: Velocity errors [m/s].

        Returns:
            ``fuzzy(e, ė)`` [m/s²], array of the broadcast shape; 0 where no rule fires.

        Raises:
            InputError: If an entry is not finite or the shapes do not broadcast.
        """
        x, y = self._normalized_arrays(e, de)
        return _mamdani_normalized(x, y, self._rule_idx) * self._u_max

    def control_system(self) -> ControlSystem:
        """The scikit-fuzzy system of this controller's rule table (built on first use)."""
        if self._system is None:
            self._system = build_control_system(self._rule_table)
        return self._system

    def evaluate_reference(self, e: np.ndarray | float, de: np.ndarray | float) -> np.ndarray | float:
        """Reference evaluation with scikit-fuzzy's ``ControlSystemSimulation`` (slow).

        About 10 ms per scalar call; arrays go through scikit-fuzzy's array mode (~0.3 ms per
        point). Inputs are normalized and clipped to ``[-1, 1]`` as in the compiled evaluator.
        scikit-fuzzy leaves the output out when no rule fires; that case returns 0 (no action),
        like the other evaluators, so it never surfaces as a ``KeyError``.

        Args:
            e: Position error(s) [m], scalar or array.
            de: Velocity error(s) [m/s], broadcastable with ``e``.

        Returns:
            ``fuzzy(e, ė)`` [m/s²]: a float for scalar inputs, else an array of the broadcast shape.

        Raises:
            InputError: If an entry is not finite or the shapes do not broadcast.
        """
        scalar = np.ndim(e) == 0 and np.ndim(de) == 0
        x, y = self._normalized_arrays(e, de)
        if scalar:
            return self._reference_scalar(float(x), float(y)) * self._u_max
        if x.size == 0:
            return np.zeros(x.shape)
        out = None
        if all(any(lab == k for row in self._rule_table for lab in row) for k in OUTPUT_TERMS):
            out = self._reference_array(x, y)  # array mode needs every output set in some rule
        if out is None:
            out = np.array(
                [self._reference_scalar(float(a), float(b)) for a, b in zip(x.flat, y.flat, strict=True)]
            )
        return out.reshape(x.shape) * self._u_max

    def _reference_scalar(self, x: float, y: float) -> float:
        from skfuzzy import control as ctrl

        if self._sim is None:
            # cache=False: scikit-fuzzy's result cache is shared through the ControlSystem and can
            # return stale outputs after an array run; without it every call recomputes.
            self._sim = ctrl.ControlSystemSimulation(self.control_system(), cache=False)
        sim = self._sim
        sim.input["e"] = x
        sim.input["de"] = y
        with _quiet_skfuzzy():
            sim.compute()
        return float(sim.output.get("u", 0.0))  # key missing <=> no rule fired

    def _reference_array(self, x: np.ndarray, y: np.ndarray) -> np.ndarray | None:
        from skfuzzy import control as ctrl
        from skfuzzy.defuzzify import EmptyMembershipError

        sim = ctrl.ControlSystemSimulation(self.control_system(), cache=False)
        sim.input["e"] = np.ascontiguousarray(x, dtype=float)
        sim.input["de"] = np.ascontiguousarray(y, dtype=float)
        try:
            with _quiet_skfuzzy():
                sim.compute()
        except EmptyMembershipError:  # some point fires no rule: caller falls back to scalars
            return None
        return np.asarray(sim.output["u"], dtype=float)

    # ---- helpers ---------------------------------------------------------------------------

    def _normalized_arrays(self, e: object, de: object) -> tuple[np.ndarray, np.ndarray]:
        try:
            ea = np.asarray(e, dtype=float)
            dea = np.asarray(de, dtype=float)
            ea, dea = np.broadcast_arrays(ea, dea)
        except (TypeError, ValueError) as exc:
            raise InputError(f"e and de must be broadcastable arrays of numbers: {exc}") from exc
        if not (np.all(np.isfinite(ea)) and np.all(np.isfinite(dea))):
            raise InputError("fuzzy controller inputs must be finite (found NaN or inf in e or de)")
        x = np.clip(ea * self._inv_e, -1.0, 1.0)
        y = np.clip(dea * self._inv_de, -1.0, 1.0)
        return x, y

    def __repr__(self) -> str:
        s = self._scaling
        return (
            f"FuzzyController(e_max={s.e_max!r}, de_max={s.de_max!r}, u_max={s.u_max!r}, "
            f"resolution={self._resolution})"
        )


class FuzzyTaskSpaceController:
    """The task-space law of Sec. 3.1 for the end-effector position: one fuzzy controller per axis.

    ``u_T = Ẍ_d + [fuzzy_x(e_x, ė_x), fuzzy_y(e_y, ė_y)]`` with ``e = X_d − X``, ``ė = Ẋ_d − Ẋ``.

    Args:
        scaling_x: Scalings of the x axis (default :class:`FuzzyScaling` defaults).
        scaling_y: Scalings of the y axis (default: same as x).
        resolution: Lookup-table nodes per axis (shared table).

    Raises:
        ConfigError: For an invalid scaling or resolution.
    """

    def __init__(
        self,
        scaling_x: FuzzyScaling | None = None,
        scaling_y: FuzzyScaling | None = None,
        *,
        resolution: int = DEFAULT_RESOLUTION,
    ) -> None:
        sx = FuzzyScaling() if scaling_x is None else scaling_x
        sy = sx if scaling_y is None else scaling_y
        self.x = FuzzyController.from_scaling(sx, resolution=resolution)
        self.y = FuzzyController.from_scaling(sy, resolution=resolution)

    def __call__(
        self, X_d: np.ndarray, dX_d: np.ndarray, ddX_d: np.ndarray, X: np.ndarray, dX: np.ndarray
    ) -> np.ndarray:
        """Task acceleration ``u_T`` [m/s²], shape ``(2,)``.

        Args:
            X_d: Desired end-effector position ``(x_d, y_d)`` [m], shape ``(2,)``.
            dX_d: Desired velocity [m/s], shape ``(2,)``.
            ddX_d: Desired acceleration [m/s²], shape ``(2,)``.
            X: Actual position [m], shape ``(2,)``.
            dX: Actual velocity [m/s], shape ``(2,)``.

        Raises:
            InputError: If an argument is not a finite vector of shape ``(2,)``.
        """
        vals = []
        for name, v in (("X_d", X_d), ("dX_d", dX_d), ("ddX_d", ddX_d), ("X", X), ("dX", dX)):
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError) as exc:
                raise InputError(f"{name} must be an array of 2 numbers") from exc
            if a.shape != (2,):
                raise InputError(f"{name} must have shape (2,) [x, y], got shape {a.shape}")
            if not np.all(np.isfinite(a)):
                raise InputError(f"{name} must be finite, got {a.tolist()}")
            vals.append(a.tolist())
        (xd, yd), (vxd, vyd), (axd, ayd), (x, y), (vx, vy) = vals
        return np.array([axd + self.x(xd - x, vxd - vx), ayd + self.y(yd - y, vyd - vy)])
