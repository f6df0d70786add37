"""The fuzzy controller of one task axis, and the task controller of one per axis (the part the
assembled controller uses, :class:`FuzzyTaskController`)."""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np

from ...errors import ConfigError, InputError
from ...ops import ops_of
from ...validation import qualified_name
from .inference import mamdani_normalized
from .lookup import DEFAULT_RESOLUTION, compiled_table, validate_resolution
from .reference import ReferenceEvaluator
from .rules import (
    DEFAULT_DE_MAX,
    DEFAULT_E_MAX,
    DEFAULT_U_MAX,
    PAPER_RULE_TABLE,
    FuzzyScaling,
    RuleTable,
    table_indices,
    validate_rule_table,
)

__all__ = ["FuzzyController", "FuzzyTaskController"]


def _union_jack(select, p, q, m, a, b, c, d):
    """The lookup table's interpolant on one cell: linear on the triangle of ``(p, q)``.

    ``(p, q)`` is the position relative to the cell's centre (in cells, ``[-1/2, 1/2]``), ``m`` the
    value at the centre and ``a, b, c, d`` the values at the nodes ``(i, j), (i, j+1), (i+1, j),
    (i+1, j+1)``; ``select(cond, x, y)`` picks a triangle (``np.where``, a Python conditional, or
    ``casadi.if_else``).
    """
    upper = p >= q
    right = p >= -q
    return select(
        upper,
        select(right, m + (c + d - 2.0 * m) * p + (d - c) * q, m + (c - a) * p + (2.0 * m - a - c) * q),
        select(right, m + (d - b) * p + (b + d - 2.0 * m) * q, m + (2.0 * m - a - b) * p + (b - a) * q),
    )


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
        self._resolution = validate_resolution(resolution)
        self._rule_table = validate_rule_table(rule_table)
        self._rule_idx = table_indices(self._rule_table)
        self._table = compiled_table(self._resolution, self._rule_table)
        self._flat_nodes = self._table.flat_nodes
        self._flat_centres = self._table.flat_centres
        # Hot-path constants as plain Python floats.
        self._inv_e = 1.0 / self._scaling.e_max
        self._inv_de = 1.0 / self._scaling.de_max
        self._u_max = self._scaling.u_max
        self._half_cells = 0.5 * (self._resolution - 1)
        self._last_cell = self._resolution - 2
        self._reference = ReferenceEvaluator(self._rule_table)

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
        v = mamdani_normalized(x, y, self._rule_idx)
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

    def structure(self) -> tuple:
        """What the compiled step bakes in: the lookup table's resolution and rule table (the
        scaling is a parameter)."""
        return (qualified_name(self), self._resolution, tuple(map(tuple, self._rule_table)))

    def with_parameters(self, values: dict) -> FuzzyController:
        """A copy whose scaling is ``values["scaling"] = (e_max, de_max, u_max)`` (e.g. CasADi
        symbols: the fast engine's parameters), without validation; the table is shared."""
        e_max, de_max, u_max = (values["scaling"][i] for i in range(3))
        new = copy.copy(self)
        vars(new).update(_inv_e=1.0 / e_max, _inv_de=1.0 / de_max, _u_max=u_max)  # the hot path's constants
        return new

    # ---- compiled evaluators ---------------------------------------------------------------

    def __call__(self, e: float, de: float) -> float:
        """Fuzzy output for scalars, interpolated in the lookup table (the 1 kHz hot path).

        Plain Python floats, no NumPy per call: the inputs are normalized and clipped to
        ``[-1, 1]``, then the value is linear on the triangle of the union-jack triangulation
        of the table cell (see :func:`lookup_table`). Called with CasADi expressions it builds
        the same evaluation symbolically (the fast engine's; the table is read by a parametric
        index).

        Args:
            e: Position error ``x_d − x`` [m].
            de: Velocity error ``ẋ_d − ẋ`` [m/s].

        Returns:
            ``fuzzy(e, ė)`` [m/s²] as a Python float.

        Raises:
            InputError: If ``e`` or ``de`` is not finite.
        """
        o = ops_of(e, de, self._inv_e)
        if not o.symbolic:
            if not (math.isfinite(e) and math.isfinite(de)):
                _raise_non_finite(e, de)
            e, de = float(e), float(de)
        x = o.fmin(o.fmax(e * self._inv_e, -1.0), 1.0)
        y = o.fmin(o.fmax(de * self._inv_de, -1.0), 1.0)
        tx = (x + 1.0) * self._half_cells
        ty = (y + 1.0) * self._half_cells
        i = o.fmin(o.floor(tx), self._last_cell)
        j = o.fmin(o.floor(ty), self._last_cell)
        p = tx - i - 0.5  # position in the cell, relative to its centre, in [-1/2, 1/2]
        q = ty - j - 0.5
        r = self._resolution
        k = i * r + j
        a, b, c, d = o.gather(self._flat_nodes, (k, k + 1, k + r, k + r + 1))
        (m,) = o.gather(self._flat_centres, (k - i,))  # centre of cell (i, j): index i·(R−1) + j
        u = _union_jack(o.select, p, q, m, a, b, c, d) * self._u_max
        if o.symbolic:  # where the numeric path refuses a non-finite input: NaN, which stops the run
            u = o.select(o.fabs(e) + o.fabs(de) < math.inf, u, math.nan)
        return u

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
        return _union_jack(np.where, p, q, m, a, b, c, d) * self._u_max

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
        return mamdani_normalized(x, y, self._rule_idx) * self._u_max

    def control_system(self):
        """The scikit-fuzzy ``ControlSystem`` of this controller's rule table (built on first use)."""
        return self._reference.control_system()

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
        return self._reference(x, y, scalar) * self._u_max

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


class FuzzyTaskController:
    """The task controller of Sec. 3.1: one :class:`FuzzyController` per task axis.

    It implements the task-controller protocol of :mod:`mobman_pin.control.parts`: the feedback
    part of ``u_T = ẍ_d + feedback(e, ė)``, per axis ``feedback_k = fuzzy_k(e_k, ė_k)``.

    Args:
        scalings: One :class:`FuzzyScaling` per task axis (m of them); a single scaling is used
            for ``m`` axes.
        m: Task dimension when one scaling is given (2: the planar end-effector position).
        resolution: Lookup-table nodes per axis (one table shared by the axes).
        rule_table: 5×5 rule table (default: Table 1).

    Raises:
        ConfigError: For an invalid scaling, dimension, resolution or table.
    """

    def __init__(
        self,
        scalings: FuzzyScaling | Sequence[FuzzyScaling] | None = None,
        *,
        m: int = 2,
        resolution: int = DEFAULT_RESOLUTION,
        rule_table: Sequence[Sequence[str | None]] = PAPER_RULE_TABLE,
    ) -> None:
        if scalings is None or isinstance(scalings, FuzzyScaling):
            if isinstance(m, bool) or not isinstance(m, int) or m < 1:
                raise ConfigError(f"m must be a positive integer task dimension, got {m!r}")
            scalings = [scalings or FuzzyScaling()] * m
        self.axes = tuple(
            FuzzyController.from_scaling(s, resolution=resolution, rule_table=rule_table) for s in scalings
        )
        self.m = len(self.axes)

    def feedback(self, e: np.ndarray, de: np.ndarray) -> np.ndarray:
        """``[fuzzy_k(e_k, ė_k)]`` (m,) [m/s²] for the errors ``e = x_d − x`` [m], ``ė`` [m/s].

        Raises:
            InputError: If ``e`` or ``de`` does not have m entries, or one is not finite.
        """
        o = ops_of(e, de)
        if o.symbolic:
            return o.vector([f(e[k], de[k]) for k, f in enumerate(self.axes)])
        try:
            ev = e.tolist() if isinstance(e, np.ndarray) else list(e)
            dv = de.tolist() if isinstance(de, np.ndarray) else list(de)
        except TypeError:
            ev = dv = []
        if len(ev) != self.m or len(dv) != self.m or isinstance(ev[0], list) or isinstance(dv[0], list):
            raise InputError(
                f"e and de must each have {self.m} entries (one per task axis), got {e!r}, {de!r}"
            )
        return np.array([f(a, b) for f, a, b in zip(self.axes, ev, dv, strict=True)])

    # ---- the fast engine's parameter protocol (docs/performance.md) ----------------------------
    def parameters(self) -> dict[str, np.ndarray]:
        """The scalings ``(e_max, de_max, u_max)`` of each axis, (m, 3): run-time parameters of the
        compiled step. The lookup table (resolution and rule table) is structure."""
        return {
            "scalings": np.array([[a.scaling.e_max, a.scaling.de_max, a.scaling.u_max] for a in self.axes])
        }

    def structure(self) -> tuple:
        """What the compiled step bakes in: each axis's table (the scalings are parameters)."""
        return (qualified_name(self), tuple(a.structure() for a in self.axes))

    def with_parameters(self, values: dict) -> FuzzyTaskController:
        """A copy whose scalings are ``values["scalings"]`` (m, 3) (e.g. CasADi symbols)."""
        S = values["scalings"]
        new = copy.copy(self)
        new.axes = tuple(a.with_parameters({"scaling": S[k, :]}) for k, a in enumerate(self.axes))
        return new

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def __repr__(self) -> str:
        return f"FuzzyTaskController({', '.join(map(repr, self.axes))})"
