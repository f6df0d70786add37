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
initial acceleration of each period: on TIAGo's exact 10 s run at 1 kHz the estimate stays below
1.6e-3 N·m (median 4e-4 N·m on the most loaded joint) and moves the hand by at most 0.03 mm.
Its state is explicit (:class:`ObserverState`) and held by the controller, not by the part; it
runs in NumPy between the law and the limiter, on every engine.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..ops import ops_of
from ..validation import positive
from .limits import LimiterInput

__all__ = ["DisturbanceObserver", "ObserverState"]


class ObserverState(NamedTuple):
    """What the observer carries from one control period to the next.

    Attributes:
        d: The estimate ``d̂`` (h,) [N·m].
        t: The last measurement's time [s] (``None`` before the first).
        dz: Its ``ż`` (h,).
        M: The model's inertia there (h, h).
        CG: The model's ``C + G`` there (h,).
        tau: The torque applied from there on (h,); ``None`` until :meth:`DisturbanceObserver.remember`.
    """

    d: np.ndarray
    t: float | None = None
    dz: np.ndarray | None = None
    M: np.ndarray | None = None
    CG: np.ndarray | None = None
    tau: np.ndarray | None = None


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
        o = ops_of(step.M)
        dt = step.t - state.t
        M, CG = 0.5 * (state.M + step.M), 0.5 * (state.CG + step.CG)
        observed = M @ ((step.dz - state.dz) / dt) - state.tau + CG
        return state.d + -o.expm1(-self.bandwidth * dt) * (observed - state.d)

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
