"""Redundancy resolution: pseudo-inverses, weightings and null-space projectors (eqs. 7-16).

For a task Jacobian ``J`` (m, h) with m < h and a weight ``Q`` (h, h), the weighted
pseudo-inverse and its null-space projector are (eq. 13)

.. code-block:: text

    J̄ = J_Q# = Q⁻¹ Jᵀ (J Q⁻¹ Jᵀ)⁻¹,      N̄ = I − J̄ J.

``J J̄ = I`` and ``J N̄ = 0`` for every invertible ``Q``. The paper's weightings, by name:

============  ==================  ============================================================
name          Q                   meaning
============  ==================  ============================================================
``identity``  I                   J# of eq. 7, minimum-norm accelerations
``inertia``   M                   J_M# of eq. 8 (Khatib's dynamically consistent inverse)
``paper``     M L⁻²               exactly eq. 13 (L = diag of the torque limits, eq. 10)
``torque``    M L⁻² M             minimizes the normalized torque ‖L⁻¹ M z̈‖ = ‖L⁻¹(τ − C − G)‖
============  ==================  ============================================================

Facts this module makes measurable (see ``docs/reproduction.md``):

- with the paper's uniform limits (every ``τ_lim = 10 N·m``), ``L = 10 I`` and ``Q = M L⁻²``
  is a scalar multiple of ``M``; the pseudo-inverse does not change when ``Q`` is scaled, so
  ``paper`` gives *exactly* ``J_M#``: eq. 13 cannot change the torques of eq. 8;
- only ``Q ∝ M`` is dynamically consistent (eq. 16: ``J̄ᵀ M N̄ = 0``); :func:`coupling`
  measures the residual for the others. The weighting that really minimizes the normalized
  torque of eq. 12 is ``torque`` (Q = M L⁻² M), which is not dynamically consistent.

Near a singular task (arm stretched or folded) ``J Q⁻¹ Jᵀ`` loses rank. Its inverse is then
damped: with ``σ_min ≤ σ_max`` the singular values of ``W = J Q⁻¹ Jᵀ`` and ``ε`` the
``damping_threshold`` (default 1e-6), no damping is applied while ``σ_min ≥ ε σ_max``;
below it, ``(W + λ² I)⁻¹`` with ``λ² = ε σ_max − σ_min`` replaces ``W⁻¹`` (Nakamura and
Hanafusa's damped least squares, switched on only near the singularity). The result is always
finite; ``Resolution.damping`` reports ``λ²``.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..ops import ops_of
from ..validation import parse_enum

__all__ = [
    "WEIGHTINGS",
    "Resolution",
    "Weighting",
    "as_weighting",
    "coupling",
    "damped_inverse",
    "limits_squared",
    "pseudo_inverse",
    "resolve",
    "torque_metric",
    "torque_normalization",
    "weight_inverse",
    "weight_inverse_of",
    "weighted_pseudo_inverse",
]

#: Default relative threshold on σ_min/σ_max of J Q⁻¹ Jᵀ below which the inverse is damped.
DEFAULT_DAMPING_THRESHOLD = 1e-6


class Weighting(str, Enum):
    """The weight ``Q`` of the pseudo-inverse ``J_Q#`` (eq. 13)."""

    IDENTITY = "identity"  #: Q = I (eq. 7)
    INERTIA = "inertia"  #: Q = M (eq. 8)
    PAPER = "paper"  #: Q = M L⁻² (eq. 13 as printed)
    TORQUE = "torque"  #: Q = M L⁻² M (minimum normalized torque, eq. 12)

    @property
    def symmetric(self) -> bool:
        """``Q`` (so ``Q⁻¹`` and ``J Q⁻¹ Jᵀ``) is symmetric: every weighting but eq. 13's ``M L⁻²``."""
        return self is not Weighting.PAPER


#: Names of the weightings, in the order of the paper.
WEIGHTINGS: tuple[str, ...] = tuple(w.value for w in Weighting)


class Resolution(NamedTuple):
    """A weighted pseudo-inverse and its null-space projector.

    Attributes:
        Jbar: ``J̄ = Q⁻¹ Jᵀ (J Q⁻¹ Jᵀ)⁻¹``, (h, m).
        Nbar: ``N̄ = I − J̄ J``, (h, h).
        Qinv: ``Q⁻¹``, (h, h).
        Lambda: ``(J Q⁻¹ Jᵀ)⁻¹`` (damped if needed), (m, m).
        damping: ``λ²`` added to ``J Q⁻¹ Jᵀ`` (0 away from singularities).
    """

    Jbar: np.ndarray
    Nbar: np.ndarray
    Qinv: np.ndarray
    Lambda: np.ndarray
    damping: float


def as_weighting(weighting: Weighting | str) -> Weighting:
    """The :class:`Weighting` of a name; :class:`ConfigError` listing the valid names otherwise."""
    return parse_enum(Weighting, weighting, "weighting")


def limits_squared(tau_limits) -> np.ndarray:
    """``diag(L)²`` divided by a power of two near ``max(L)²``, (h,).

    The weighted pseudo-inverse does not change when ``Q`` is scaled, and a power-of-two factor is
    exact in floating point: the results are bit for bit those of ``L²`` itself, but ``L²`` never
    overflows (torque limits of 1e300 N·m) or underflows.
    """
    lim = np.asarray(tau_limits, dtype=float)
    _, e = math.frexp(float(lim.max()))
    return np.ldexp(lim, -e) ** 2


def torque_normalization(tau_limits) -> np.ndarray:
    """``L = diag(τ_lim)`` of eq. 10, (h, h) [N·m]; ``τ̃ = L⁻¹ τ`` is the normalized torque."""
    lim = np.asarray(tau_limits, dtype=float)
    if lim.ndim != 1 or not np.all(np.isfinite(lim)) or np.any(lim <= 0):
        raise InputError(
            f"torque limits must be a vector of positive finite numbers [N·m], got {lim.tolist()}"
        )
    return np.diag(lim)


def damped_inverse(
    W: np.ndarray, threshold: float = DEFAULT_DAMPING_THRESHOLD, symmetric: bool = False
) -> tuple[np.ndarray, float]:
    """``W⁻¹``, or ``(W + λ² I)⁻¹`` near a singularity (module docstring); returns it and ``λ²``.

    Numeric or symbolic (:mod:`mobman_pin.ops`): a symbolic ``W`` gives the same formula as
    CasADi expressions, the damping switched by ``if_else`` (the fast engine). ``symmetric``:
    ``W`` is symmetric positive semi-definite (``J Q⁻¹ Jᵀ`` of a symmetric ``Q``), so its
    singular values are its eigenvalues (fewer operations on the symbolic path).
    """
    o = ops_of(W)
    if W.shape == (2, 2):  # closed form (the planar task): σ² are the eigenvalues of WᵀW
        a, b, c, d = W[0, 0], W[0, 1], W[1, 0], W[1, 1]
        if not o.symbolic:
            a, b, c, d = float(a), float(b), float(c), float(d)
        s1 = a * a + b * b + c * c + d * d
        det = o.fabs(a * d - b * c)
        smax = o.sqrt(0.5 * (s1 + o.sqrt(o.fmax(s1 * s1 - 4.0 * det * det, 0.0))))
        smin = o.select(smax > 0.0, det / o.select(smax > 0.0, smax, 1.0), 0.0)
    else:
        sv = o.symmetric_singular_values(W) if symmetric else o.singular_values(W)
        smax, smin = o.vmax(sv), o.vmin(sv)
    if not o.symbolic and not (math.isfinite(smax) and smax > 0.0):
        raise InputError("J Q⁻¹ Jᵀ is zero or not finite: the task Jacobian has no rank")
    lam2 = threshold * smax - smin
    lam2 = o.select(lam2 <= 0.0, 0.0, lam2)
    if W.shape == (2, 2):
        a, d = a + lam2, d + lam2
        det = a * d - b * c
        return o.matrix([[d / det, -b / det], [-c / det, a / det]]), lam2
    if not o.symbolic and lam2 == 0.0:
        return np.linalg.inv(W), 0.0
    return o.inv(W + lam2 * o.eye(W.shape[0])), lam2


def weighted_pseudo_inverse(
    J: np.ndarray,
    Qinv: np.ndarray,
    damping_threshold: float = DEFAULT_DAMPING_THRESHOLD,
    symmetric: bool = False,
) -> Resolution:
    """``J_Q# = Q⁻¹ Jᵀ (J Q⁻¹ Jᵀ)⁻¹`` and ``N̄ = I − J_Q# J`` (eqs. 8, 13), damped near singularities.

    Args:
        J: Task Jacobian (m, h).
        Qinv: Inverse of the weight matrix (h, h).
        damping_threshold: ``ε`` of the module docstring.
        symmetric: ``Qinv`` is symmetric (every weighting but ``paper``'s).
    """
    QJt = Qinv @ J.T
    Lam, lam2 = damped_inverse(J @ QJt, damping_threshold, symmetric)
    Jbar = QJt @ Lam
    o = ops_of(J)
    Nbar = o.eye(J.shape[1]) - Jbar @ J
    return Resolution(Jbar=Jbar, Nbar=Nbar, Qinv=Qinv, Lambda=Lam, damping=lam2)


def pseudo_inverse(J: np.ndarray, damping_threshold: float = DEFAULT_DAMPING_THRESHOLD) -> Resolution:
    """Moore-Penrose pseudo-inverse ``J# = Jᵀ (J Jᵀ)⁻¹`` and ``N = I − J# J`` (eq. 7)."""
    return weighted_pseudo_inverse(J, np.eye(J.shape[1]), damping_threshold, symmetric=True)


def weight_inverse(
    weighting: Weighting | str, Minv: np.ndarray, tau_limits: np.ndarray | None, L2: np.ndarray | None = None
) -> np.ndarray:
    """``Q⁻¹`` of a weighting from ``M⁻¹`` and the torque limits, without inverting ``Q``.

    ``I``; ``M⁻¹``; ``(M L⁻²)⁻¹ = L² M⁻¹``; ``(M L⁻² M)⁻¹ = M⁻¹ L² M⁻¹``.

    Args:
        weighting: One of :data:`WEIGHTINGS`.
        Minv: ``M⁻¹`` (h, h).
        tau_limits: Diagonal of ``L`` (h,) [N·m].
        L2: :func:`limits_squared` of ``tau_limits`` if already known (it is then not needed).
    """
    return weight_inverse_of(as_weighting(weighting), Minv, tau_limits, L2)


def weight_inverse_of(
    w: Weighting, Minv: np.ndarray, tau_limits: np.ndarray | None, L2: np.ndarray | None = None
) -> np.ndarray:
    """:func:`weight_inverse` of a parsed :class:`Weighting` (the per-step call: nothing is parsed)."""
    o = ops_of(Minv)
    if w is Weighting.IDENTITY:
        return o.eye(Minv.shape[0])
    if w is Weighting.INERTIA:
        return Minv
    L2 = limits_squared(tau_limits) if L2 is None else L2
    if w is Weighting.PAPER:
        return o.scale_rows(L2, Minv)
    return Minv @ o.scale_rows(L2, Minv)


def weight_matrix(weighting: Weighting | str, M: np.ndarray, tau_limits: np.ndarray) -> np.ndarray:
    """``Q`` itself (for reports, tests and the QP limits): ``I``, ``M``, ``M L⁻²`` or ``M L⁻² M``."""
    w = as_weighting(weighting)
    o = ops_of(M)
    if w is Weighting.IDENTITY:
        return o.eye(M.shape[0])
    if w is Weighting.INERTIA:
        return M
    ML = o.scale_cols(M, 1.0 / limits_squared(tau_limits))
    return ML if w is Weighting.PAPER else ML @ M


def torque_metric(weighting: Weighting | str, Minv: np.ndarray, tau_limits: np.ndarray | None) -> np.ndarray:
    """``P = M⁻ᵀ sym(Q) M⁻¹`` (h, h): the metric in which ``‖τ − τ_law‖²_P = ‖z̈ − z̈*‖²_Q`` for
    ``z̈ = M⁻¹ (τ − C − G)`` (the QP limiter's objective), in closed form from ``M⁻ᵀ M = I``:
    ``M⁻ᵀ M⁻¹``, ``M⁻¹``, ``sym(L⁻² M⁻¹)`` and ``L⁻²`` for the four weightings (no product with
    ``Q``, whose ``M L⁻² M`` would square ``M``'s condition number)."""
    w = as_weighting(weighting)
    o = ops_of(Minv)
    if w is Weighting.IDENTITY:
        return Minv.T @ Minv
    if w is Weighting.INERTIA:
        return 0.5 * (Minv + Minv.T)
    inv_L2 = 1.0 / limits_squared(tau_limits)
    if w is Weighting.PAPER:
        X = o.scale_rows(inv_L2, Minv)
        return 0.5 * (X + X.T)
    return o.scale_rows(inv_L2, o.eye(Minv.shape[0]))


def resolve(
    weighting: Weighting | str,
    J: np.ndarray,
    Minv: np.ndarray,
    tau_limits: np.ndarray | None,
    damping_threshold: float = DEFAULT_DAMPING_THRESHOLD,
    L2: np.ndarray | None = None,
) -> Resolution:
    """The weighted pseudo-inverse ``J̄`` and projector ``N̄`` of a named weighting (eq. 13).

    Args:
        weighting: ``"identity"``, ``"inertia"``, ``"paper"`` or ``"torque"``.
        J: Task Jacobian (m, h) [m/rad].
        Minv: Inverse of the reduced inertia matrix ``M⁻¹`` (h, h).
        tau_limits: Torque limits, the diagonal of ``L`` (h,) [N·m].
        damping_threshold: Relative singular-value threshold of the damped inverse.
        L2: :func:`limits_squared` of ``tau_limits`` if already known.
    """
    w = as_weighting(weighting)
    Qinv = weight_inverse_of(w, Minv, tau_limits, L2)
    return weighted_pseudo_inverse(J, Qinv, damping_threshold, symmetric=w.symmetric)


def coupling(res: Resolution, M: np.ndarray) -> float:
    """Dynamic-consistency residual of eq. 16, ``‖J̄ᵀ M N̄‖ / (‖J̄‖ ‖M‖ ‖N̄‖)`` (spectral norms).

    Zero (to rounding) exactly when the weighting is dynamically consistent (``Q ∝ M``); the
    coupling term ``C_F`` of eq. 15 is then zero for every task and null-space command.
    """
    Jb, Nb = res.Jbar, res.Nbar
    num = np.linalg.norm(Jb.T @ M @ Nb, 2)
    den = np.linalg.norm(Jb, 2) * np.linalg.norm(M, 2) * max(np.linalg.norm(Nb, 2), 1e-300)
    return float(num / den)
