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

from . import controller, inference, lookup, reference, rules
from .controller import FuzzyController, FuzzyTaskController
from .inference import mamdani_normalized
from .lookup import DEFAULT_RESOLUTION, LookupTable, compiled_table, lookup_table, validate_resolution
from .reference import ReferenceEvaluator, build_control_system
from .rules import (
    DEFAULT_DE_MAX,
    DEFAULT_E_MAX,
    DEFAULT_U_MAX,
    MEMBERSHIP_PARAMS,
    MF_BIG,
    MF_SMALL,
    OUTPUT_TERMS,
    PAPER_RULE_TABLE,
    POSITION_ERROR_TERMS,
    UNIVERSE_DIVISIONS,
    VELOCITY_ERROR_TERMS,
    FuzzyScaling,
    RuleTable,
    normalized_universe,
    table_indices,
    validate_rule_table,
)

__all__ = [*rules.__all__, *inference.__all__, *lookup.__all__, *reference.__all__, *controller.__all__]
