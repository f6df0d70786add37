"""The reference definition of the fuzzy controller with scikit-fuzzy (slow; for checks).

:func:`build_control_system` is the controller as scikit-fuzzy's ``ControlSystem``;
:class:`ReferenceEvaluator` evaluates it on normalized inputs (10-20 ms per scalar call).
scikit-fuzzy takes ~1 s to import: it is loaded only here, on first use.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING

import numpy as np

from ...errors import ConfigError
from .rules import (
    MEMBERSHIP_PARAMS,
    OUTPUT_TERMS,
    PAPER_RULE_TABLE,
    POSITION_ERROR_TERMS,
    VELOCITY_ERROR_TERMS,
    RuleTable,
    normalized_universe,
    validate_rule_table,
)

if TYPE_CHECKING:
    from skfuzzy.control import ControlSystem, ControlSystemSimulation

__all__ = ["ReferenceEvaluator", "build_control_system"]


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

    table = validate_rule_table(rule_table)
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


class ReferenceEvaluator:
    """scikit-fuzzy's ``ControlSystemSimulation`` of a rule table, on normalized inputs.

    Args:
        rule_table: 5×5 rule table (default: Table 1).
    """

    def __init__(self, rule_table: Sequence[Sequence[str | None]] = PAPER_RULE_TABLE) -> None:
        self.rule_table: RuleTable = validate_rule_table(rule_table)
        self._system: ControlSystem | None = None
        self._sim: ControlSystemSimulation | None = None

    def control_system(self) -> ControlSystem:
        """The scikit-fuzzy system (built on first use)."""
        if self._system is None:
            self._system = build_control_system(self.rule_table)
        return self._system

    def __call__(self, x: np.ndarray, y: np.ndarray, scalar: bool) -> np.ndarray | float:
        """Normalized output at clipped normalized inputs ``x``, ``y`` (same shape); 0 where no rule fires."""
        if scalar:
            return self._reference_scalar(float(x), float(y))
        if x.size == 0:
            return np.zeros(x.shape)
        out = None
        if all(any(lab == k for row in self.rule_table for lab in row) for k in OUTPUT_TERMS):
            out = self._reference_array(x, y)  # array mode needs every output set in some rule
        if out is None:
            out = np.array(
                [self._reference_scalar(float(a), float(b)) for a, b in zip(x.flat, y.flat, strict=True)]
            )
        return out.reshape(x.shape)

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
