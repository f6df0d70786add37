"""Prioritized task/null-space control laws (paper eqs. 14-19).

Two forms are provided, selected by :class:`ControlLaw`:

``eq17`` — the paper's law as printed (with ``J̇ ż`` for the misprinted ``J̇ z̈``):

.. code-block:: text

    τ = Jᵀ W (u_T − J̇ ż) + N̄ᵀ M (u_N + J̄̇ Ẋ) + C + G,      W = (J M⁻¹ Jᵀ)⁻¹        (eq. 17)

``W`` is the inertia-weighted task-space inertia whatever the weighting, so the weighting
of eq. 13 enters only through ``N̄`` and ``J̄̇``. The task part ``Jᵀ W (·)`` equals
``M J_M# (·)``; the task acceleration is exactly ``u_T`` (eq. 18) only when ``J̄ = J_M#``.

``acceleration`` — the acceleration-resolved form, exact for every weighting:

.. code-block:: text

    z̈* = J̄ (u_T − J̇ ż) + N̄ u_N,     τ = M z̈* + C + G

so that ``J z̈ + J̇ ż = u_T`` (``J J̄ = I``, ``J N̄ = 0``) for any ``Q``, and the null-space
command never moves the task. For ``Q = M`` it equals eq. 17 without the ``J̄̇ Ẋ`` term
(``N̄ᵀ M = M N̄`` and ``Jᵀ W = M J̄`` then); pass ``Jbar_dot_X`` to add it.
"""

from __future__ import annotations

import copy
from enum import Enum
from typing import NamedTuple

import numpy as np

from ..errors import ConfigError
from ..model.robot import MobileManipulator
from ..model.terms import ControlTerms, DynamicsRates
from ..validation import parse_enum, qualified_name
from .redundancy import (
    DEFAULT_DAMPING_THRESHOLD,
    Resolution,
    Weighting,
    as_weighting,
    damped_inverse,
    limits_squared,
    weight_inverse_of,
    weighted_pseudo_inverse,
)

__all__ = [
    "CONTROL_LAWS",
    "ControlLaw",
    "LawStep",
    "LawTerms",
    "PrioritizedLaw",
    "jbar_dot",
    "jbar_dot_of",
    "jbar_dot_times",
    "law_terms",
    "law_terms_of",
    "torque_acceleration",
]


class ControlLaw(str, Enum):
    """Which form of the prioritized control law computes the torques."""

    EQ17 = "eq17"  #: the paper's eq. 17 as printed
    ACCELERATION = "acceleration"  #: τ = M [J̄ (u_T − J̇ż) + N̄ u_N] + C + G


#: Names of the control laws.
CONTROL_LAWS: tuple[str, ...] = tuple(c.value for c in ControlLaw)


def jbar_dot(
    weighting: Weighting,
    res: Resolution,
    J: np.ndarray,
    Jdot: np.ndarray,
    Minv: np.ndarray,
    Mdot: np.ndarray,
    tau_limits: np.ndarray | None,
    L2: np.ndarray | None = None,
) -> np.ndarray:
    """Time derivative of ``J̄ = Q⁻¹ Jᵀ Λ``, ``Λ = (J Q⁻¹ Jᵀ)⁻¹``, (h, m).

    ``d(Q⁻¹) = −Q⁻¹ Q̇ Q⁻¹`` with ``Q̇ = 0, Ṁ, Ṁ L⁻², Ṁ L⁻² M + M L⁻² Ṁ`` for the four
    weightings, and ``dΛ = −Λ (J̇ Q⁻¹ Jᵀ + J d(Q⁻¹) Jᵀ + J Q⁻¹ J̇ᵀ) Λ``. The damping
    of a near-singular ``Λ`` is held constant (its derivative is not included).

    Args:
        weighting: The weighting of ``res``.
        res: The resolution at the current state.
        J: Task Jacobian (m, h).
        Jdot: ``J̇`` (m, h).
        Minv: ``M⁻¹`` (h, h).
        Mdot: ``Ṁ`` (h, h).
        tau_limits: Diagonal of ``L`` (h,) [N·m].
        L2: :func:`~mobman_pin.control.redundancy.limits_squared` of ``tau_limits`` if known.
    """
    return jbar_dot_of(as_weighting(weighting), res, J, Jdot, Minv, Mdot, tau_limits, L2)


def jbar_dot_of(
    w: Weighting,
    res: Resolution,
    J: np.ndarray,
    Jdot: np.ndarray,
    Minv: np.ndarray,
    Mdot: np.ndarray,
    tau_limits: np.ndarray | None,
    L2: np.ndarray | None = None,
) -> np.ndarray:
    """:func:`jbar_dot` of a parsed :class:`Weighting`: :func:`jbar_dot_times`' columns (numeric)."""
    if w in (Weighting.PAPER, Weighting.TORQUE) and L2 is None:
        L2 = limits_squared(tau_limits)
    rates = DynamicsRates(Mdot, Jdot)
    return np.column_stack([jbar_dot_times(w, res, J, rates, Minv, L2, e) for e in np.eye(J.shape[0])])


def jbar_dot_times(
    w: Weighting,
    res: Resolution,
    J: np.ndarray,
    rates: DynamicsRates,
    Minv: np.ndarray,
    L2: np.ndarray | None,
    X: np.ndarray,
) -> np.ndarray:
    """``J̄̇ X`` (h,) for a vector ``X`` (m,), by products with vectors only (no h × h product:
    about 4 300 operations fewer on TIAGo's traced step than the matrix times ``X``). Numeric
    or symbolic.

    ``J̄ = Q⁻¹ Jᵀ Λ`` with ``d(Q⁻¹) = −Q⁻¹ Q̇ Q⁻¹`` (``d(M⁻¹) = −M⁻¹ Ṁ M⁻¹``) and
    ``dΛ = −Λ (J̇ Q⁻¹ Jᵀ + J d(Q⁻¹) Jᵀ + J Q⁻¹ J̇ᵀ) Λ``; the damping of a near-singular ``Λ`` is
    held constant.

    Args:
        w: The weighting of ``res``.
        res: The resolution at the current state.
        J: Task Jacobian (m, h).
        rates: ``Ṁ`` and ``J̇``.
        Minv: ``M⁻¹`` (h, h).
        L2: :func:`~mobman_pin.control.redundancy.limits_squared` of the torque limits (the
            ``paper`` and ``torque`` weightings; otherwise unused).
        X: The vector (m,).
    """
    Qi, Lam, Mdot, Jdot = res.Qinv, res.Lambda, rates.Mdot, rates.Jdot

    def dMi(u):
        return -(Minv @ (Mdot @ (Minv @ u)))

    def dQi(v):  # d(Q⁻¹) v
        if w is Weighting.IDENTITY:
            return 0.0 * v
        if w is Weighting.INERTIA:
            return dMi(v)
        if w is Weighting.PAPER:
            return L2 * dMi(v)  # Q⁻¹ = L² M⁻¹
        return dMi(L2 * (Minv @ v)) + Minv @ (L2 * dMi(v))  # Q⁻¹ = M⁻¹ L² M⁻¹

    y = Lam @ X
    u = J.T @ y
    a, b = dQi(u), Qi @ (Jdot.T @ y)  # d(Q⁻¹) Jᵀ Λ X, Q⁻¹ J̇ᵀ Λ X
    dLam_X = -(Lam @ (Jdot @ (Qi @ u) + J @ a + J @ b))
    return a + b + Qi @ (J.T @ dLam_X)


class LawTerms(NamedTuple):
    """The control law as an affine map: ``τ = b + A_T u_T + A_N u_N``.

    Every law here is affine in the task and null-space commands; the limit mechanisms
    (:mod:`mobman_pin.limits`) scale its parts.

    Attributes:
        A_T: Map of the task command (h, m): ``Jᵀ W`` (eq. 17) or ``M J̄``.
        A_N: Map of the null-space command (h, h): ``N̄ᵀ M`` (eq. 17) or ``M N̄``.
        b: Bias (h,) [N·m]: ``C + G − A_T J̇ż + A_N J̄̇Ẋ``.
    """

    A_T: np.ndarray
    A_N: np.ndarray
    b: np.ndarray

    def torque(self, u_T: np.ndarray, u_N: np.ndarray) -> np.ndarray:
        """``τ = b + A_T u_T + A_N u_N`` [N·m]."""
        return self.b + self.A_T @ u_T + self.A_N @ u_N


def law_terms(
    law: ControlLaw | str,
    M: np.ndarray,
    CG: np.ndarray,
    J: np.ndarray,
    Jdot_dz: np.ndarray,
    Minv: np.ndarray,
    res: Resolution,
    Jbar_dot_X: np.ndarray | None = None,
    W: np.ndarray | None = None,
) -> LawTerms:
    """The affine terms of a control law (see :class:`LawTerms`).

    Args:
        law: ``"eq17"`` or ``"acceleration"``.
        M: Reduced inertia (h, h).
        CG: ``C + G`` (h,) [N·m].
        J: Task Jacobian (m, h).
        Jdot_dz: ``J̇ ż`` (m,) [m/s²].
        Minv: ``M⁻¹`` (h, h).
        res: Weighted pseudo-inverse ``J̄`` and projector ``N̄`` (eq. 13).
        Jbar_dot_X: ``J̄̇ Ẋ`` (h,) [rad/s²] added to the null-space command, or ``None``.
        W: ``(J M⁻¹ Jᵀ)⁻¹`` for eq. 17 if already known (``res.Lambda`` of the inertia
            weighting); otherwise computed, damped near singularities like the pseudo-inverses.
    """
    return law_terms_of(
        parse_enum(ControlLaw, law, "control_law"), M, CG, J, Jdot_dz, Minv, res, Jbar_dot_X, W
    )


def law_terms_of(
    law: ControlLaw,
    M: np.ndarray,
    CG: np.ndarray,
    J: np.ndarray,
    Jdot_dz: np.ndarray,
    Minv: np.ndarray,
    res: Resolution,
    Jbar_dot_X: np.ndarray | None = None,
    W: np.ndarray | None = None,
) -> LawTerms:
    """:func:`law_terms` of a parsed :class:`ControlLaw` (the per-step call: nothing is parsed)."""
    if law is ControlLaw.EQ17:
        if W is None:
            W = damped_inverse(J @ Minv @ J.T)[0]
        A_T, A_N = J.T @ W, res.Nbar.T @ M
    else:
        A_T, A_N = M @ res.Jbar, M @ res.Nbar
    b = CG - A_T @ Jdot_dz
    if Jbar_dot_X is not None:
        b = b + A_N @ Jbar_dot_X
    return LawTerms(A_T, A_N, b)


def torque_acceleration(
    M: np.ndarray,
    CG: np.ndarray,
    Jdot_dz: np.ndarray,
    res: Resolution,
    u_T: np.ndarray,
    u_N: np.ndarray,
    Jbar_dot_X: np.ndarray | None = None,
) -> np.ndarray:
    """Torques of the acceleration-resolved law ``M [J̄ (u_T − J̇ż) + N̄ u_N] + C + G``, (h,) [N·m].

    Args as :func:`law_terms`; ``Jbar_dot_X`` is added inside the null-space term when given.
    """
    uN = u_N if Jbar_dot_X is None else u_N + Jbar_dot_X
    return M @ (res.Jbar @ (u_T - Jdot_dz) + res.Nbar @ uN) + CG


class LawStep(NamedTuple):
    """What a law part gives at one step.

    Attributes:
        terms: The affine law ``τ = b + A_T u_T + A_N u_N``.
        resolution: The weighted pseudo-inverse and projector it used (its ``damping`` is recorded).
    """

    terms: LawTerms
    resolution: Resolution


class PrioritizedLaw:
    """The law part of the assembled controller: redundancy resolution (eq. 13) and a control law.

    It implements the law protocol of :mod:`mobman_pin.control.parts`,
    ``terms(robot, q, dz, ct, Minv) -> LawStep``.

    Args:
        law: :class:`ControlLaw` (or its name): ``eq17`` or ``acceleration``.
        weighting: :class:`~mobman_pin.control.redundancy.Weighting` (or its name).
        tau_limits: The diagonal of ``L`` (h,) [N·m] (eq. 10).
        jbar_dot: Include eq. 17's ``J̄̇ Ẋ`` term, computed exactly (eq17 only).
        damping_threshold: Relative singular-value threshold of the damped pseudo-inverse.
    """

    def __init__(
        self,
        law: ControlLaw | str = ControlLaw.EQ17,
        weighting: Weighting | str = Weighting.INERTIA,
        tau_limits: np.ndarray | None = None,
        *,
        jbar_dot: bool = True,
        damping_threshold: float = DEFAULT_DAMPING_THRESHOLD,
    ) -> None:
        self.law = parse_enum(ControlLaw, law, "control_law")
        self.weighting = as_weighting(weighting)
        self.tau_limits = None if tau_limits is None else np.asarray(tau_limits, dtype=float)
        if self.tau_limits is None and self.weighting in (Weighting.PAPER, Weighting.TORQUE):
            raise ConfigError(f"the {self.weighting.value!r} weighting needs tau_limits (L of eq. 10)")
        self.jbar_dot = bool(jbar_dot) and self.law is ControlLaw.EQ17
        self.damping_threshold = float(damping_threshold)
        #: ``limits_squared(tau_limits)`` (the weights of eq. 10), or ``None``.
        self.L2 = None if self.tau_limits is None else limits_squared(self.tau_limits)

    def terms(
        self, robot: MobileManipulator, q: np.ndarray, dz: np.ndarray, ct: ControlTerms, Minv: np.ndarray
    ) -> LawStep:
        """The law's terms at the state ``(q, ż)`` with the controller's terms ``ct`` and ``M⁻¹``."""
        M, CG, J, Jdot_dz = ct.M, ct.CG, ct.J, ct.Jdot_dz
        lim, L2 = self.tau_limits, self.L2
        w = self.weighting
        res = weighted_pseudo_inverse(
            J, weight_inverse_of(w, Minv, lim, L2), self.damping_threshold, symmetric=w.symmetric
        )
        Jbd_X = None
        if self.jbar_dot:
            rates = robot.control_rates(q, dz, J.shape[0])
            Jbd_X = jbar_dot_times(w, res, J, rates, Minv, L2, J @ dz)
        W = res.Lambda if w is Weighting.INERTIA else None
        return LawStep(law_terms_of(self.law, M, CG, J, Jdot_dz, Minv, res, Jbd_X, W), res)

    # ---- the fast engine's parameter protocol (docs/performance.md) ----------------------------
    def parameters(self) -> dict[str, np.ndarray]:
        """``L2`` (the squared, power-of-two scaled torque limits of eq. 10) when the weighting
        uses them: a run-time parameter of the compiled step. The law, the weighting and the
        damping threshold are structure."""
        return {} if self.L2 is None else {"L2": self.L2}

    def structure(self) -> tuple:
        """What the compiled step bakes in: the law, the weighting, ``J̄̇Ẋ``, the damping threshold
        and whether the weighting uses the torque limits (their values are a parameter)."""
        return (
            qualified_name(self),
            self.law.value,
            self.weighting.value,
            self.jbar_dot,
            self.damping_threshold,
            self.L2 is None,
        )

    def with_parameters(self, values: dict) -> PrioritizedLaw:
        """A copy whose ``L2`` is ``values["L2"]`` (e.g. a CasADi symbol)."""
        new = copy.copy(self)
        if "L2" in values:
            new.L2 = values["L2"]
        return new

    def __repr__(self) -> str:
        return f"PrioritizedLaw({self.law.value!r}, {self.weighting.value!r}, jbar_dot={self.jbar_dot})"
