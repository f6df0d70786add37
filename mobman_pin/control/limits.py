"""Hard actuator limits on top of the prioritized control law: ``|τ_i| ≤ τ_i^lim``, always.

A weighted pseudo-inverse (eq. 13) can only make large torques less likely; these mechanisms
guarantee the bound and report what it cost in tracking. Each is a part of the assembled
controller with the limiter protocol: ``limit(step: LimiterInput) -> LimitResult``
(:class:`ScaleLimiter`, :class:`QPLimiter`; :func:`make_limiter` builds one by name). Both
work with every weighting and both control laws, because every law is affine in its commands
(:class:`LawTerms`):

.. code-block:: text

    τ = b + A_T (ẍ_d + f) + A_N u_N          f: feedback part of the task command (fuzzy)

``scale`` — closed form, no solver. When the law's torque is admissible it is applied as is.
Otherwise the null-space command is scaled first, ``τ = τ_ff + τ_fb + s_N τ_N`` with the
largest ``s_N ∈ [0, 1]`` that keeps every bound; if ``s_N = 0`` is not enough, the task
feedback is scaled, ``τ = τ_ff + s_T τ_fb`` with the largest admissible ``s_T ∈ [0, 1]``; if
even ``τ_ff = b + A_T ẍ_d`` violates a bound, the whole acceleration part is scaled,
``τ = C + G + s (τ_ff − C − G)``. If ``C + G`` alone violates a bound the limits are too small
to hold the bias forces: the fallback ``"raise"`` (default) stops with
:class:`~mobman_pin.errors.InfeasibleError`; ``"clip"`` saturates each torque at its bound
(and counts the step as limited).

``qp`` — two small QPs per limited step, strict priority. The reduced system is fully
actuated (``z̈ = M⁻¹ (τ − C − G)``), so the QPs are written in the torques, where the limits
are a box and every admissible torque is reachable (the QPs are always feasible):

.. code-block:: text

    level 1:  τ₁ = argmin ‖J z̈(τ) + J̇ż − u_T‖² + ε ‖τ − τ_law‖²_P     s.t. |τ| ≤ τ^lim
    level 2:  τ  = argmin ‖τ − τ_law‖²_P                               s.t. |τ| ≤ τ^lim, J z̈(τ) = J z̈(τ₁)

``‖τ − τ_law‖²_P = ‖z̈ − z̈*‖²_Q`` is the distance to the law's own acceleration in the
weighting's metric ``Q`` (symmetric part, scaled, made positive definite for eq. 13's
non-symmetric ``Q``); ``ε = 1e-9`` (relative) only makes level 1 strictly convex. Level 2 keeps
the best achievable task acceleration and, among the torques that achieve it, takes the one
closest to the law's null-space behaviour.

Both levels also hold the constraint stack (:mod:`mobman_pin.control.constraint_stack`): the
URDF's joint ranges and velocities, self-collision and traction, as rows ``G τ ≤ h``. The torque
box alone is always feasible; with the stack the rows may not all hold, and the fallback
``relax`` (the default) relaxes them by priority (:func:`~mobman_pin.control.constraint_stack.relax`).

**Over-actuated bases** (mecanum wheels, :mod:`mobman_pin.model.mecanum`): the law's torque is a
generalized force ``τ`` (h,) on ``ż`` and the actuators' torques ``T`` (n_act,) give it through
``τ = Sᵀ E T`` (``actuation``). Both mechanisms then work in ``T``: the box is ``|T| ≤ T^lim``, every
row and objective above is composed with ``Sᵀ E``, and the torques that give one ``τ`` differ by
internal forces among the wheels: both levels add ``δ ‖(I − (Sᵀ E)⁺ Sᵀ E) T‖²``, which weighs
only the internal forces, with ``δ`` = :data:`INTERNAL_FORCE_WEIGHT` × the smallest non-zero
eigenvalue of ``(Sᵀ E)ᵀ P Sᵀ E``: of the torques that are equally good it takes the least, and
the box or a row moves load from one wheel to the others when it must, at a cost of that order
to ``‖τ − τ_law‖²_P`` (9e-6 of the generalized force, measured with one wheel's box binding:
tests/test_mecanum.py). Traction rows come in ``T`` already (each mecanum wheel's floor force
depends on its own torque, :mod:`mobman_pin.control.traction`). ``scale`` scales the least-norm
allocation ``(Sᵀ E)⁺ τ``.

Solver (``qp_solver``): ``quadprog`` (Goldfarb-Idnani dual active set, exact, the default) or
``proxsuite`` (ProxQP dense, warm-started from the previous step, at most 2000 iterations).
Measured on the paper scenario: both agree where both converge; ProxQP, warm-started, is
about 2× faster per QP on well-conditioned steps, but on the ill-conditioned steps of the
diverging ``torque`` weighting it failed to converge and spent 4-11 s per step, where quadprog
stays at tens of µs — hence the default. A QP that fails falls back to the closed form of
``scale`` for that step (counted in ``QPLimiter.fallbacks``). The applied torque is
finally clipped to the box, which removes
the solver's tolerance (< 1e-9 relative). When the law's torque is admissible no QP is solved
and it is applied unchanged.
"""

from __future__ import annotations

from enum import Enum
from typing import NamedTuple, Protocol

import numpy as np

from ..errors import ConfigError, InfeasibleError
from ..model.mecanum import OverActuation
from ..model.step_model import StepModel
from ..validation import parse_enum
from .constraint_stack import Stacked, relax, stack
from .redundancy import Weighting, as_weighting, torque_metric
from .task_space import LawTerms
from .traction import TractionConstraint

__all__ = [
    "INTERNAL_FORCE_WEIGHT",
    "Fallback",
    "LimitMechanism",
    "LimitResult",
    "Limiter",
    "LimiterInput",
    "QPLimiter",
    "QPSolver",
    "ScaleLimiter",
    "TractionConstraint",
    "default_fallback",
    "largest_admissible_scale",
    "make_limiter",
    "require_qp",
]


#: The weight of the internal forces of an over-actuated base in the QPs, relative to the smallest
#: curvature of the metric along the generalized forces: small, so that it hardly bends a
#: generalized force the limits allow, not so small that the QPs' Hessians become ill-conditioned
#: (1e-6 left TIAGo Pro's wheels at their limits with internal forces, and a joint 1e-4 rad past
#: its range: the solver's error on a Hessian of condition 1e11).
INTERNAL_FORCE_WEIGHT = 1e-4


class LimitMechanism(str, Enum):
    """Hard torque-limit mechanisms."""

    QP = "qp"
    SCALE = "scale"


class Fallback(str, Enum):
    """What a limiter does when no torque meets every limit."""

    RELAX = "relax"  #: (qp) relax the lowest priorities first, never stop (the default under qp)
    RAISE = "raise"  #: stop with InfeasibleError (the default under scale)
    CLIP = "clip"  #: saturate each torque at its bound (qp: drop the limits beyond the torque box)


class QPSolver(str, Enum):
    """QP solvers of the ``qp`` mechanism (docs/performance.md compares them)."""

    QUADPROG = "quadprog"  #: Goldfarb-Idnani dual active set, exact (default)
    PROXSUITE = "proxsuite"  #: ProxQP dense, warm-started


class LimiterInput(NamedTuple):
    """One control step as a limit mechanism sees it.

    Attributes:
        t: Time [s] (for error messages).
        q: Configuration (5 + n,).
        dz: Feasible velocity (h,) [rad/s].
        tau: The law's torque (h,) [N·m].
        terms: The law's affine terms, ``τ = b + A_T u_T + A_N u_N``.
        ddx_d: Feedforward part of the task command ``ẍ_d`` (m,) [m/s²].
        feedback: Feedback part of the task command (m,) [m/s²]; ``u_T = ddx_d + feedback``.
        u_N: Null-space command (h,) [rad/s²].
        M: Reduced inertia matrix (h, h).
        Minv: ``M⁻¹`` (h, h).
        CG: ``C + G`` (h,) [N·m].
        J: Task Jacobian (m, h).
        Jdot_dz: ``J̇ ż`` (m,) [m/s²].
        model: The robot at this step, for what the fields above do not hold: any frame's pose,
            Jacobian and drift, the floor's wrench (:class:`~mobman_pin.model.step_model.StepModel`;
            numeric on the reference path, symbolic when the compiled loop traces a limit).
        tau_prev: The actuators' torques applied over the last period (n_act,) [N·m] (the
            controller carries them, :meth:`~mobman_pin.control.controller.Controller.
            previous_torque`; ``None`` for a step taken out of a run).
    """

    t: float
    q: np.ndarray
    dz: np.ndarray
    tau: np.ndarray
    terms: LawTerms
    ddx_d: np.ndarray
    feedback: np.ndarray
    u_N: np.ndarray
    M: np.ndarray
    Minv: np.ndarray
    CG: np.ndarray
    J: np.ndarray
    Jdot_dz: np.ndarray
    model: StepModel | None = None
    tau_prev: np.ndarray | None = None


class LimitResult(NamedTuple):
    """Output of a limiter at one step.

    Attributes:
        tau: Admissible torque (h,) [N·m].
        active: Whether the mechanism changed the law's torque.
    """

    tau: np.ndarray
    active: bool


class Limiter(Protocol):
    """The limiter protocol: an admissible torque for one step (the law's own when it already is)."""

    def limit(self, step: LimiterInput) -> LimitResult:
        """The torque to apply, and whether it differs from ``step.tau``."""
        ...


def largest_admissible_scale(a: np.ndarray, d: np.ndarray, lim: np.ndarray) -> float:
    """Largest ``s ∈ [0, 1]`` with ``|a + s d| ≤ lim`` componentwise, given ``|a| ≤ lim``."""
    s = 1.0
    a_, d_, l_ = np.asarray(a).tolist(), np.asarray(d).tolist(), np.asarray(lim).tolist()
    for ai, di, li in zip(a_, d_, l_, strict=True):
        if di > 0.0:
            s = min(s, (li - ai) / di)
        elif di < 0.0:
            s = min(s, (-li - ai) / di)
    return max(0.0, s)


def _new_qp(proxsuite, n: int, n_eq: int, n_in: int):
    qp = proxsuite.proxqp.dense.QP(n, n_eq, n_in)
    qp.settings.eps_abs = 1e-9
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 2000
    qp.settings.max_iter_in = 200
    qp.settings.verbose = False
    qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    return qp


def _positive_definite(P: np.ndarray) -> np.ndarray:
    """``P`` itself if it is positive definite (the symmetric weightings: bit for bit), else ``P``
    shifted to be: ``Q = M L⁻²`` of eq. 13 is not symmetric, and its symmetric part can be
    indefinite with unequal limits (TIAGo's), where the QP would have no minimum."""
    lam = float(np.linalg.eigvalsh(P)[0])
    floor = 1e-9 * float(np.trace(P)) / P.shape[0]
    return P if lam > floor else P + (floor - lam) * np.eye(P.shape[0])


def _admissible(tau: np.ndarray, lim: np.ndarray) -> bool:
    return bool((np.abs(tau) <= lim).all())


def _clip(x: np.ndarray, lim: np.ndarray, nlim: np.ndarray) -> np.ndarray:
    """``clip(x, −lim, lim)``, without np.clip's overhead on tiny arrays."""
    return np.minimum(np.maximum(x, nlim), lim)


class ScaleLimiter:
    """The closed-form mechanism ``scale`` (module docstring).

    Args:
        tau_limits: ``τ^lim`` (h,) [N·m].
        fallback: When ``C + G`` alone is not admissible: :class:`Fallback` (or its name).
        joint_names: Names of the joints, for error messages.
        actuation: An over-actuated base's :class:`~mobman_pin.model.mecanum.OverActuation`: the
            law's generalized forces are scaled in their least-norm allocation (``None``: ``T = τ``).
    """

    def __init__(
        self,
        tau_limits: np.ndarray,
        fallback: Fallback | str = Fallback.RAISE,
        joint_names: tuple[str, ...] | None = None,
        actuation: OverActuation | None = None,
    ) -> None:
        #: The over-actuated base's maps, or ``None``.
        self.actuation = actuation
        self.allocation = None if actuation is None else actuation.allocation
        self.lim = np.asarray(tau_limits, dtype=float)
        self._nlim = -self.lim
        self.fallback = parse_enum(Fallback, fallback, "limits_fallback")
        if self.fallback is Fallback.RELAX:  # scale has no limits to relax
            require_qp("limits_fallback='relax'", LimitMechanism.SCALE)
        self.joint_names = joint_names or tuple(f"joint {k}" for k in range(self.lim.size))
        #: What the infeasibility error advises.
        self.advice = "use limits='qp', larger tau_limits, or limits_fallback='clip'"

    def _alloc(self, tau: np.ndarray) -> np.ndarray:
        return tau if self.allocation is None else self.allocation @ tau

    def limit(self, step: LimiterInput) -> LimitResult:
        """An admissible torque; the law's own torque when it already is admissible."""
        tau = self._alloc(step.tau)
        if _admissible(tau, self.lim):
            return LimitResult(tau, False)
        return self.scaled(step)

    def scaled(self, step: LimiterInput) -> LimitResult:
        """The closed form for a step whose law torque is not admissible."""
        lim, terms, al = self.lim, step.terms, self._alloc
        CG = al(step.CG)
        tau_ff = al(terms.b + terms.A_T @ step.ddx_d)
        tau_fb = al(terms.A_T @ step.feedback)
        tau_N = al(terms.A_N @ step.u_N)
        base = tau_ff + tau_fb
        if _admissible(base, lim):
            s = largest_admissible_scale(base, tau_N, lim)
            return LimitResult(_clip(base + s * tau_N, lim, self._nlim), True)
        if _admissible(tau_ff, lim):
            s = largest_admissible_scale(tau_ff, tau_fb, lim)
            return LimitResult(_clip(tau_ff + s * tau_fb, lim, self._nlim), True)
        if _admissible(CG, lim):
            s = largest_admissible_scale(CG, tau_ff - CG, lim)
            return LimitResult(_clip(CG + s * (tau_ff - CG), lim, self._nlim), True)
        if self.fallback is Fallback.CLIP:
            return LimitResult(_clip(CG, lim, self._nlim), True)
        k = int(np.argmax(np.abs(CG) / lim))
        raise InfeasibleError(
            f"torque limits too small to hold the bias forces at t = {step.t:.4f} s: "
            f"|C + G| = {abs(CG[k]):.4g} N·m on {self.joint_names[k]} exceeds its limit {lim[k]:.4g} N·m "
            f"({self.advice})"
        )


class QPLimiter:
    """The two strict-priority QPs of the mechanism ``qp`` (module docstring), under the torque
    box and a constraint stack (:mod:`mobman_pin.control.constraint_stack`).

    Args:
        tau_limits: ``τ^lim`` (h,) [N·m].
        weighting: The weighting whose metric ``Q`` the secondary objective uses.
        solver: :class:`QPSolver` (or its name).
        fallback: When the stack's rows cannot all hold in the torque box: ``relax`` (the
            default; the lowest priorities give way first, :func:`~mobman_pin.control.
            constraint_stack.relax`), ``raise`` (:class:`~mobman_pin.errors.InfeasibleError`) or
            ``clip`` (that step keeps the torque box only; :attr:`traction_fallbacks` counts
            them). A step whose QP fails numerically falls back to the closed form of
            :class:`ScaleLimiter` (``raise`` there unless ``clip``).
        joint_names: Names of the joints, for error messages.
        traction: The floor's limits (:class:`TractionConstraint`), or ``None``.
        limits: The other limits of the stack (joint ranges, velocities, self-collision).
        actuation: An over-actuated base's :class:`~mobman_pin.model.mecanum.OverActuation`
            (module docstring): the QPs are then in the actuators' torques ``T``, ``τ = Sᵀ E T``
            (``None``: ``T = τ``).
    """

    def __init__(
        self,
        tau_limits: np.ndarray,
        weighting: Weighting | str = Weighting.INERTIA,
        solver: QPSolver | str = QPSolver.QUADPROG,
        fallback: Fallback | str = Fallback.RELAX,
        joint_names: tuple[str, ...] | None = None,
        traction: TractionConstraint | None = None,
        limits: tuple = (),
        actuation: OverActuation | None = None,
    ) -> None:
        self.lim = np.asarray(tau_limits, dtype=float)
        self._nlim = -self.lim
        self.weighting = as_weighting(weighting)
        self.solver = parse_enum(QPSolver, solver, "qp_solver")
        self.fallback = parse_enum(Fallback, fallback, "limits_fallback")
        self.actuation = actuation
        #: The generalized forces' bounds ``|Sᵀ E| T^lim`` (h,), the weighting's limits.
        self.generalized_limits = self.lim if actuation is None else actuation.limits(self.lim)
        closed_form = Fallback.RAISE if self.fallback is Fallback.RAISE else Fallback.CLIP
        self._scale = ScaleLimiter(self.lim, closed_form, joint_names, actuation)
        self._scale.advice = "larger tau_limits, or limits_fallback='clip'"
        self._qps: dict = {}
        self._eye = np.eye(self.lim.size)
        #: Steps at which a QP did not converge and the closed form (or level 1) was used.
        self.fallbacks = 0
        self.traction = traction
        #: The constraint stack: every limit beyond the torque box, in order.
        self.limits: tuple = (*limits, *((traction,) if traction is not None else ()))
        #: Steps at which the stack's limits could not be met and were dropped (fallback ``clip``).
        self.traction_fallbacks = 0
        self._last = (0, np.zeros(len(self.limits), dtype=bool))

    def diagnostics(self) -> dict[str, np.ndarray]:
        """The last step's ``limit_relaxed`` (the highest :class:`~mobman_pin.control.
        constraint_stack.Priority` that gave way, 0: none), ``limit_rows_active`` (whether
        each limit of :attr:`limits` had a row at its bound) and the limits' own diagnostics
        (``min_self_distance``)."""
        relaxed, active = self._last
        out = {"limit_relaxed": np.array(float(relaxed)), "limit_rows_active": active.astype(float)}
        for limit in self.limits:
            own = getattr(limit, "diagnostics", None)
            if callable(own):
                out.update(own())
        return out

    def limit(self, step: LimiterInput) -> LimitResult:
        """An admissible torque; the law's own torque when it already is admissible."""
        tau_law = step.tau
        lim, oa = self.lim, self.actuation
        A = None if oa is None else oa.matrix
        rows = stack(self.limits, step, A) if self.limits else None
        T_law = tau_law if oa is None else oa.allocation @ tau_law
        if _admissible(T_law, lim) and (rows is None or bool((rows.G @ T_law <= rows.h).all())):
            self._record(rows, rows.h if rows is not None else None, T_law, 0)
            return LimitResult(T_law, False)
        M, Minv, J = step.M, step.Minv, step.J
        h = M.shape[0]
        u_T = step.ddx_d + step.feedback
        # In torque coordinates: z̈ = M⁻¹ (τ − C − G); the bounds are a box on τ.
        JMi = J @ Minv
        b = u_T - step.Jdot_dz + JMi @ step.CG  # J z̈ + J̇ż = u_T  ⇔  J M⁻¹ τ = b
        P = torque_metric(self.weighting, Minv, self.generalized_limits)  # ‖z̈ − z̈*‖²_Q = ‖τ − τ_law‖²_P
        P = _positive_definite(P * (h / np.trace(P)))
        Pf = P @ tau_law
        if A is not None:  # in the actuators' torques T, τ = A T (module docstring)
            JMi, Pf = JMi @ A, A.T @ Pf
            P = A.T @ P @ A  # singular along the internal forces: weigh them by δ
            delta = INTERNAL_FORCE_WEIGHT * float(np.linalg.eigvalsh(P)[A.shape[1] - A.shape[0]])
            P = P + delta * oa.internal
        H1 = JMi.T @ JMi
        eps = 1e-9 * np.trace(H1) / h
        H1, f1 = H1 + eps * P, JMi.T @ b + eps * Pf
        bounds = None if rows is None else rows.h
        tau1 = self._solve(1, H1, f1, None, None, self._rows(rows, bounds))
        relaxed = 0
        if tau1 is None and rows is not None:
            if self.fallback is Fallback.RAISE:
                names = ", ".join(sorted({self.limits[i].name for i in set(rows.owner.tolist())}))
                detail = f"the limits ({names}) cannot all be met"
                if self.traction is not None:
                    detail += f" (traction limit μ = {self.traction.mu:g})"
                raise InfeasibleError(
                    f"{detail} at t = {step.t:.4f} s: no admissible torque keeps them "
                    "(limits_fallback='relax' lets the lowest priorities give way; or raise the limits)"
                )
            if self.fallback is Fallback.RELAX:
                bounds, relaxed = relax(rows, self._slack)
            else:
                self.traction_fallbacks += 1
                rows = bounds = None
            tau1 = self._solve(1, H1, f1, None, None, self._rows(rows, bounds))
        if tau1 is None:
            self.fallbacks += 1
            try:
                out = self._scale.scaled(step)
            except InfeasibleError as exc:
                raise InfeasibleError(
                    f"the QP failed at t = {step.t:.4f} s (the state is ill-conditioned) and its closed-form "
                    f"fallback cannot help: {exc}"
                ) from None
            self._record(rows, bounds, out.tau, relaxed)
            return out
        tau1 = _clip(tau1, lim, self._nlim)  # the solver's tolerance, so that level 2 is exactly feasible
        # level 2 keeps level 1's task acceleration; the rows get the solver's tolerance, which
        # level 1's solution may use (else the two together are inconsistent at a vertex)
        loose = None if bounds is None else bounds + 1e-7 * (1.0 + np.abs(bounds))
        tau2 = self._solve(2, P, Pf, JMi, JMi @ tau1, self._rows(rows, loose))
        if tau2 is None:
            self.fallbacks += 1
            tau2 = tau1
        tau = _clip(tau2, lim, self._nlim)
        self._record(rows, bounds, tau, relaxed)
        return LimitResult(tau, True)

    @staticmethod
    def _rows(rows: Stacked | None, bounds: np.ndarray | None):
        """``(G, h)`` of the rows with a finite bound, or ``None``."""
        if rows is None or not len(bounds):
            return None
        keep = np.isfinite(bounds)
        return rows.G[keep], bounds[keep]

    def _record(self, rows: Stacked | None, bounds, tau: np.ndarray, relaxed: int) -> None:
        active = np.zeros(len(self.limits), dtype=bool)
        if rows is not None and len(bounds):
            at = rows.G @ tau >= bounds - 1e-9 * (1.0 + np.abs(bounds))
            active[np.unique(rows.owner[at])] = True
        self._last = (relaxed, active)

    def _slack(self, G_hard, h_hard, G_soft, h_soft) -> np.ndarray | None:
        """The least squared slack ``s`` with ``G_soft τ ≤ h_soft + s``, ``G_hard τ ≤ h_hard`` and
        ``|τ| ≤ τ^lim`` (quadprog on ``[τ, s]``; ``None`` if it fails)."""
        import quadprog

        n, k = self.lim.size, len(h_soft)
        keep = np.isfinite(h_hard)
        G_hard, h_hard = G_hard[keep], h_hard[keep]
        H = np.diag(np.concatenate([np.full(n, 1e-9), np.ones(k)]))
        zk = np.zeros((k, n))
        C = np.hstack(
            [
                np.vstack([self._eye, zk]),
                np.vstack([-self._eye, zk]),
                np.vstack([-G_hard.T, np.zeros((k, len(h_hard)))]),
                np.vstack([-G_soft.T, np.eye(k)]),
            ]
        )
        bb = np.concatenate([-self.lim, -self.lim, -h_hard, -h_soft])
        try:
            x = quadprog.solve_qp(H, np.zeros(n + k), C, bb, 0)[0]
        except ValueError:
            return None
        return x[n:] if np.all(np.isfinite(x)) else None

    def _solve(self, level, H, f, A, a, rows=None):
        """argmin ½ τᵀHτ − fᵀτ s.t. A τ = a (if given), |τ| ≤ τ^lim, C τ ≤ d (``rows``, if given);
        None if the solver fails or the constraints are inconsistent."""
        lim = self.lim
        if self.solver is QPSolver.QUADPROG:
            import quadprog

            eye = self._eye
            if A is None:
                C, bb, meq = np.hstack([eye, -eye]), np.concatenate([-lim, -lim]), 0
            else:
                C, bb, meq = np.hstack([A.T, eye, -eye]), np.concatenate([a, -lim, -lim]), A.shape[0]
            if rows is not None:
                C, bb = np.hstack([C, -rows[0].T]), np.concatenate([bb, -rows[1]])
            try:
                x = quadprog.solve_qp(0.5 * (H + H.T), f, C, bb, meq)[0]
            except ValueError:  # "constraints are inconsistent", "not positive definite"
                return None
        else:
            import proxsuite

            n_eq = 0 if A is None else A.shape[0]
            Cin, lo, up = self._eye, -lim, lim
            if rows is not None:
                Cin = np.vstack([self._eye, rows[0]])
                lo = np.concatenate([-lim, np.full(len(rows[1]), -1e20)])
                up = np.concatenate([lim, rows[1]])
            key = (level, Cin.shape[0])
            qp = self._qps.get(key)
            if qp is None:
                qp = self._qps[key] = _new_qp(proxsuite, lim.size, n_eq, Cin.shape[0])
                qp.init(H, -f, A, a, Cin, lo, up)
            else:
                qp.update(H=H, g=-f, A=A, b=a, C=Cin, l=lo, u=up)
            qp.solve()
            if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
                return None
            x = qp.results.x
        return x if np.all(np.isfinite(x)) else None


def require_qp(what: str, mechanism: LimitMechanism | None) -> None:
    """ConfigError unless ``mechanism`` is ``qp``, the one mechanism with a constraint stack:
    ``what`` (traction limits, the stack's other limits, ``relax``) needs it."""
    if mechanism is not LimitMechanism.QP:
        raise ConfigError(
            f"{what} needs the qp mechanism (limits='qp'; on the command line --limits qp), "
            f"got limits={mechanism and mechanism.value!r}"
        )


def make_limiter(
    mechanism: LimitMechanism | str | None,
    tau_limits: np.ndarray,
    *,
    weighting: Weighting | str = Weighting.INERTIA,
    fallback: Fallback | str | None = None,
    qp_solver: QPSolver | str = QPSolver.QUADPROG,
    joint_names: tuple[str, ...] | None = None,
    traction: TractionConstraint | None = None,
    limits: tuple = (),
    actuation: OverActuation | None = None,
) -> ScaleLimiter | QPLimiter | None:
    """The limiter of a mechanism (``None`` for none: the paper's unbounded torques).

    Args:
        fallback: ``None``: the mechanism's default (:func:`default_fallback`).
        limits: The constraint stack beyond the torque box and traction (``qp`` only).
        actuation: An over-actuated base's :class:`~mobman_pin.model.mecanum.OverActuation`
            (``None``: ``T = τ``).

    Raises:
        ConfigError: For traction limits or a constraint stack with another mechanism than ``qp``.
    """
    mech = None if mechanism is None else parse_enum(LimitMechanism, mechanism, "limits")
    if traction is not None:
        require_qp("traction_limit", mech)
    if limits:
        require_qp("joint, velocity and collision limits", mech)
    if mech is None:
        return None
    fallback = default_fallback(mech) if fallback is None else fallback
    if mech is LimitMechanism.SCALE:
        return ScaleLimiter(tau_limits, fallback, joint_names, actuation)
    return QPLimiter(
        tau_limits, weighting, qp_solver, fallback, joint_names, traction, tuple(limits), actuation
    )


def default_fallback(mechanism: LimitMechanism) -> Fallback:
    """``relax`` under ``qp`` (a run never stops for want of a torque), ``raise`` under ``scale``."""
    return Fallback.RELAX if mechanism is LimitMechanism.QP else Fallback.RAISE
