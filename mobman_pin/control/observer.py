"""A disturbance observer: the torques the model leaves out — an unknown payload, masses that are
off, joint friction — estimated from the motion and compensated in the law.

In the reduced coordinates the plant is ``M z̈ = τ − (C + G) + d``, with ``d`` (h,) every torque the
controller's model does not know. Over one control period the torque ``τ_k`` is held, so the
momentum balance ``M z̈ = τ − (C + G) + d``, integrated by the trapezoidal rule between the two
measurements (``M`` and ``C + G`` at both ends, ``τ`` exact), gives the disturbance the period
shows; the observer moves its estimate the share ``γ = 1 − exp(−K_O dt)`` of the way to it:

.. code-block:: text

    d_k  = M̄ (ż_k − ż_{k−1}) / dt − τ_{k−1} + (C + G)‾        M̄ = ½ (M_{k−1} + M_k), likewise C + G
    d̂_k = d̂_{k−1} + γ (d_k − d̂_{k−1})

the discrete form of the first-order disturbance observer (Ohnishi's; in momentum form De Luca and
Mattone's): a constant ``d`` is found with the time constant ``1/K_O``, and the estimate is the
observed disturbance low-passed at ``K_O``. The trapezoid makes the exact model's own residual
second order in ``dt`` (a rectangle rule leaves ``½ dt M z⃛``, which a bang-bang limiter makes
large). The estimate joins the bias forces — ``C + G − d̂`` — everywhere downstream: the law's
torque, and the model the limiter holds its limits on (the torque box holds the *compensated*
torque). It is computed from the torque actually applied, so a limit that binds winds nothing
up: the estimate stays what the motion shows.

**Choice.** Of the three ways to reject an unknown load (integral action on the task error, an
adaptive payload estimate, a disturbance observer) this one acts on every joint at once (the
platform too), needs no model of what the disturbance is (payload, mass error, friction alike),
and stays near zero on an exact model — what is left is the difference between the mean and the
initial acceleration of each period, second order in ``dt``: on TIAGo's exact 10 s run at 1 kHz
the estimate stays below 1.9e-6 N·m and moves the hand by at most 2e-5 mm.
Its state is explicit (:class:`ObserverState`) and held by the controller, not by the part; it
runs in NumPy between the law and the limiter, on every engine.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..ops import ops_of
from ..validation import positive
from .limits import LimiterInput

__all__ = ["FRICTION_EPSILON", "DisturbanceObserver", "FrictionObserver", "ObserverState"]

#: The regularization of :class:`FrictionObserver`'s normalized update: a high-passed sign below
#: about its square root barely moves the estimate.
FRICTION_EPSILON = 0.05


class ObserverState(NamedTuple):
    """What the observer carries from one control period to the next.

    Attributes:
        d: The estimate ``d̂`` (h,) [N·m].
        t: The last measurement's time [s] (``None`` before the first).
        dz: Its ``ż`` (h,).
        M: The model's inertia there (h, h).
        CG: The model's ``C + G`` there (h,).
        tau: The torque applied from there on (h,); ``None`` until :meth:`DisturbanceObserver.remember`.
        friction: :class:`FrictionObserver`'s ``[d̂_s, ĉ, σ_lp, σ]`` (4, h): the smooth part, the
            Coulomb friction [N·m], the low-passed sign and the sign of this step's compensation
            (``None``: the plain observer).
    """

    d: np.ndarray
    t: float | None = None
    dz: np.ndarray | None = None
    M: np.ndarray | None = None
    CG: np.ndarray | None = None
    tau: np.ndarray | None = None
    friction: np.ndarray | None = None


class DisturbanceObserver:
    """The disturbance observer of the module docstring.

    Args:
        bandwidth: ``K_O`` [1/s]: the estimate's time constant is ``1/K_O``.
    """

    def __init__(self, bandwidth: float) -> None:
        self.bandwidth = positive(bandwidth, "disturbance_observer", "1/s")

    def initial_state(self, h: int) -> ObserverState:
        """No disturbance known yet."""
        return ObserverState(np.zeros(h))

    def update(self, state: ObserverState, step: LimiterInput) -> ObserverState:
        """The estimate after the measurement of ``step`` (its time, ``ż`` and the model's ``M``,
        ``C + G`` there, before any compensation). A second call for the same time changes nothing."""
        if state.t is not None and step.t <= state.t:
            return state
        d = state.d
        if state.tau is not None:
            d = self.estimate(state, step)
        dz = np.array(step.dz, dtype=float)
        return ObserverState(d, float(step.t), dz, np.array(step.M), np.array(step.CG))

    def estimate(self, state: ObserverState, step: LimiterInput):
        """``d̂_k`` from the last measurement's state (with its torque) and this one's (numeric or
        symbolic: the fast engine's compiled loop carries the state)."""
        return state.d + self.gain(step.t - state.t, step) * (self.observed(state, step) - state.d)

    @staticmethod
    def observed(state: ObserverState, step: LimiterInput):
        """``d_k``: the disturbance the period between the two measurements shows (trapezoid)."""
        dt = step.t - state.t
        M, CG = 0.5 * (state.M + step.M), 0.5 * (state.CG + step.CG)
        return M @ ((step.dz - state.dz) / dt) - state.tau + CG

    def gain(self, dt, step: LimiterInput):
        """``γ = 1 − exp(−K_O dt)``."""
        return -ops_of(step.M).expm1(-self.bandwidth * dt)

    @staticmethod
    def compensate(step: LimiterInput, d: np.ndarray) -> LimiterInput:
        """``step`` with the estimate among the bias forces: ``C + G − d̂`` in the law's torque,
        its bias and the limiter's model."""
        terms = step.terms._replace(b=step.terms.b - d)
        return step._replace(tau=step.tau - d, terms=terms, CG=step.CG - d)

    @staticmethod
    def remember(state: ObserverState, tau: np.ndarray) -> ObserverState:
        """The torque applied until the next measurement."""
        return state._replace(tau=np.array(tau, dtype=float))

    def __repr__(self) -> str:
        return f"DisturbanceObserver(bandwidth={self.bandwidth:g} 1/s)"


class FrictionObserver(DisturbanceObserver):
    """The disturbance observer with each joint's Coulomb friction identified online and
    compensated in the direction the joint is about to move, so that its sign change at a reversal
    is compensated at once instead of followed with the lag ``1/K_O``.

    The disturbance is modelled as ``d = d_s + ĉ ⊙ σ(ż⁺)``, ``σ(v) = v / max(|v|, v_ε)`` (the
    plant's own shape), with ``ż⁺ = ż + dt z̈*`` the velocity the law's acceleration ``z̈* = M⁻¹(τ −
    C − G)`` (before compensation, which leaves it unchanged) leads to over the next period. That
    sign is the classic choice of friction feedforward (Armstrong-Hélouvry): at a reversal the
    measured velocity lingers near zero, where a compensation on its sign lets the joint stick
    (one joint with 1 N·m friction, ``K_O`` = 50: the plain observer 9.8 mm off, on the measured
    sign 5.0 mm with ``ĉ`` stalled at 0.61 N·m, on the commanded sign 0.52 mm and ``ĉ`` = 1.02).

    Each period's observed disturbance ``d_k`` (as the plain observer's) gives the innovation
    ``r = d_k − ĉ ⊙ σ_k − d̂_s``, with ``σ_k`` the sign the compensation used over the period. The
    smooth part low-passes it as the plain observer does, ``d̂_s += γ r``. The friction is found
    from what the smooth part cannot follow: ``r`` regressed (normalized least mean squares) on
    the *high-passed* sign ``σ̃ = σ_k − σ_lp`` (``σ_lp`` low-passed at the same ``K_O``):
    ``ĉ += μ σ̃ r / (σ̃² + ε)`` with ``μ = 1 − exp(−K_C dt)``, ``ε`` = :data:`FRICTION_EPSILON`.
    While a joint keeps its direction ``σ̃`` is zero and ``ĉ`` stays; at a reversal ``σ̃`` jumps by
    up to 2, and the jump the innovation makes there is the friction the estimate lacks. Friction
    only dissipates, so ``ĉ`` is projected onto ``[−c_max, 0]`` (the projection of robust adaptive
    control).

    Args:
        bandwidth: ``K_O`` [1/s] of the smooth part.
        coulomb_rate: ``K_C`` [1/s], how fast ``ĉ`` learns at a reversal.
        velocity_scale: ``v_ε`` [rad/s] of the sign.
        joints: Which entries of ``ż`` are joint rates (h,) bool (a holonomic base's twist is
            not; ``None``: all), the others get no Coulomb term.
        max_coulomb: ``c_max`` (h,) or one number [N·m], the largest friction it may find.
    """

    def __init__(
        self,
        bandwidth: float,
        coulomb_rate: float,
        velocity_scale: float = 1e-3,
        joints: np.ndarray | None = None,
        max_coulomb: float | np.ndarray = np.inf,
    ) -> None:
        super().__init__(bandwidth)
        self.coulomb_rate = positive(coulomb_rate, "friction_observer", "1/s")
        self.velocity_scale = positive(velocity_scale, "friction_velocity", "rad/s")
        self.joints = None if joints is None else np.asarray(joints, dtype=float)
        self.max_coulomb = np.asarray(max_coulomb, dtype=float)

    def initial_state(self, h: int) -> ObserverState:
        return ObserverState(np.zeros(h), friction=np.zeros((4, h)))

    def sign(self, v: np.ndarray) -> np.ndarray:
        """``σ(v)``, zero on the entries that are not joint rates."""
        v = np.asarray(v, dtype=float)
        s = v / np.maximum(np.abs(v), self.velocity_scale)
        return s if self.joints is None else s * self.joints

    def update(self, state: ObserverState, step: LimiterInput) -> ObserverState:
        if state.t is not None and step.t <= state.t:
            return state
        smooth, c, sig_lp, used = state.friction
        dt = 0.0 if state.t is None else step.t - state.t
        if state.tau is not None:
            r = self.observed(state, step) - c * used - smooth
            hp = used - sig_lp
            c_new = c - np.expm1(-self.coulomb_rate * dt) * hp * r / (hp * hp + FRICTION_EPSILON)
            c_new = np.clip(c_new, -self.max_coulomb, 0.0)
            g = self.gain(dt, step)
            smooth = smooth + g * (r + (c - c_new) * used)  # (less the friction just found)
            sig_lp = sig_lp + g * hp
            c = c_new
        dz = np.array(step.dz, dtype=float)
        ahead = self.sign(dz + dt * (step.Minv @ (step.tau - step.CG)))
        friction = np.array([smooth, c, sig_lp, ahead])
        return ObserverState(
            smooth + c * ahead, float(step.t), dz, np.array(step.M), np.array(step.CG), None, friction
        )

    def __repr__(self) -> str:
        return (
            f"FrictionObserver(bandwidth={self.bandwidth:g} 1/s, coulomb_rate={self.coulomb_rate:g} 1/s, "
            f"velocity_scale={self.velocity_scale:g} rad/s)"
        )
