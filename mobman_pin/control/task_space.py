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

from enum import Enum

import numpy as np

from ..redundancy import Resolution, Weighting

__all__ = ["CONTROL_LAWS", "ControlLaw", "jbar_dot", "torque_acceleration", "torque_eq17"]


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
    tau_limits: np.ndarray,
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
    """
    Qi, Lam = res.Qinv, res.Lambda
    w = Weighting(weighting)
    if w is Weighting.IDENTITY:
        dQi = np.zeros_like(Qi)
    elif w is Weighting.INERTIA:
        dQi = -Minv @ Mdot @ Minv
    elif w is Weighting.PAPER:
        L2 = np.asarray(tau_limits, dtype=float) ** 2
        dQi = L2[:, None] * (-Minv @ Mdot @ Minv)  # Q⁻¹ = L² M⁻¹
    else:
        L2 = np.asarray(tau_limits, dtype=float) ** 2
        dMi = -Minv @ Mdot @ Minv  # Q⁻¹ = M⁻¹ L² M⁻¹
        dQi = dMi @ (L2[:, None] * Minv) + Minv @ (L2[:, None] * dMi)
    dLam = -Lam @ (Jdot @ Qi @ J.T + J @ dQi @ J.T + J @ Qi @ Jdot.T) @ Lam
    return dQi @ J.T @ Lam + Qi @ Jdot.T @ Lam + Qi @ J.T @ dLam


def torque_eq17(
    M: np.ndarray,
    CG: np.ndarray,
    J: np.ndarray,
    Jdot_dz: np.ndarray,
    Minv: np.ndarray,
    res: Resolution,
    u_T: np.ndarray,
    u_N: np.ndarray,
    Jbar_dot_X: np.ndarray | None = None,
) -> np.ndarray:
    """Torques of eq. 17, (h,) [N·m].

    Args:
        M: Reduced inertia (h, h).
        CG: ``C + G`` (h,) [N·m].
        J: Task Jacobian (m, h).
        Jdot_dz: ``J̇ ż`` (m,) [m/s²].
        Minv: ``M⁻¹`` (h, h).
        res: Weighted pseudo-inverse ``J̄`` and projector ``N̄`` (eq. 13).
        u_T: Task acceleration command (m,) [m/s²].
        u_N: Null-space acceleration command (h,) [rad/s²].
        Jbar_dot_X: ``J̄̇ Ẋ`` (h,) [rad/s²], or ``None`` for zero.
    """
    W = np.linalg.inv(J @ Minv @ J.T)
    uN = u_N if Jbar_dot_X is None else u_N + Jbar_dot_X
    return J.T @ (W @ (u_T - Jdot_dz)) + res.Nbar.T @ (M @ uN) + CG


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

    Args as :func:`torque_eq17`; ``Jbar_dot_X`` is added inside the null-space term when given.
    """
    uN = u_N if Jbar_dot_X is None else u_N + Jbar_dot_X
    return M @ (res.Jbar @ (u_T - Jdot_dz) + res.Nbar @ uN) + CG
