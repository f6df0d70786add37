"""The constraint stack of the ``qp`` mechanism: each limit a small object that gives affine rows
in the torques for the current state, ``G τ ≤ h``, and a priority.

With the reduced model's ``z̈ = M⁻¹ (τ − C − G)`` every limit on the accelerations of the next
control period is a row in ``τ``, as mink's ``Limit.compute_qp_inequalities`` gives rows in the
velocity. The torque box ``|τ| ≤ τ^lim`` is physical: it is the QP's bounds and always holds.
Every other limit has a :class:`Priority`; when the rows cannot all hold with the torques there
are, the :class:`~mobman_pin.control.limits.QPLimiter` relaxes the lowest priorities first
(:func:`relax`), so that a run never stops for want of an admissible torque.

The limits here:

- :class:`JointPositionLimit` — the URDF's joint ranges as *discrete-time viability* bounds on the
  acceleration (Del Prete, "Joint position and velocity bounds in discrete-time
  acceleration/torque control of robot manipulators", RA-L 2018): the next state is within the
  range, and from it the joint can still stop inside the range with the deceleration
  ``a_stop`` it can count on. ``a_stop`` is the joint's own: a share (:data:`STOP_SHARE`) of
  the torque its limit leaves beyond the bias forces, over its inertia,
  ``(τ^lim − |C + G|) / (10 M_kk)`` (at least :data:`MIN_STOP_ACCELERATION`), at each step.
- :class:`JointVelocityLimit` — ``|ż_k + dt z̈_k| ≤ v^lim_k`` (a :data:`VELOCITY_MARGIN` below
  the URDF's limit, for the RK4 step's own curvature).
- :class:`TorqueRateLimit` — ``|T_k − T_k^prev| ≤ dt · Ṫ^lim_k``: how fast a drive can change its
  torque (Franka's 1000 N·m/s), from the torque applied over the last period
  (:attr:`~mobman_pin.control.limits.LimiterInput.tau_prev`, which the controller carries).
- traction (:class:`~mobman_pin.control.limits.TractionConstraint`) and self-collision
  (:class:`~mobman_pin.control.self_collision.SelfCollisionLimit`) keep the same protocol.
"""

from __future__ import annotations

import math
from enum import Enum, IntEnum
from typing import NamedTuple, Protocol

import numpy as np

from ..errors import ConfigError
from ..ops import ops_of

__all__ = [
    "MIN_STOP_ACCELERATION",
    "STOP_SHARE",
    "VELOCITY_MARGIN",
    "JointPositionLimit",
    "JointVelocityLimit",
    "Limit",
    "LoopKernel",
    "Priority",
    "Rows",
    "TorqueRateLimit",
    "relax",
    "stack",
    "viable_acceleration_bounds",
]

#: The share of a joint's spare torque (its limit less the bias forces) it counts on to stop at
#: its range: the others may need the rest (a joint's coupling with them is not in ``M_kk``).
STOP_SHARE = 0.1
#: The least deceleration a joint is assumed to have for its position limit [rad/s²].
MIN_STOP_ACCELERATION = 0.5
#: Velocity limits are held at this fraction of the URDF's: the rows bound the first-order
#: prediction ``ż + dt z̈``, and the RK4 step curves within a period. Measured on TIAGo's
#: out-of-reach target (bang-bang wrists, the disturbance observer on): the step ends up to 2.5 %
#: of the limit beyond its prediction (0.98 let the wrist reach 1.011× its limit; 0.95: 0.975×).
VELOCITY_MARGIN = 0.95


class Priority(IntEnum):
    """The order in which limits give way when they cannot all hold (lowest value: last to go).

    The torque box is not in it: it is physical and always holds (the QP's bounds).
    """

    SAFETY = 1  #: joint ranges and self-collision
    VELOCITY = 2  #: joint velocities
    TRACTION = 3  #: the floor's friction and loads
    #: how fast the drives change their torques: the first to give way, when a joint could only be
    #: kept in its range, off itself or under its speed by a faster change (held first, a rate of
    #: 300 N·m/s on TIAGo let its ranges and velocities give way and the wrists run to 290× their
    #: velocity limits)
    TORQUE_RATE = 4


class LoopKernel(str, Enum):
    """Rows that the compiled loop computes in its own C, for a limit whose rows need more than
    expressions (a distance between convex bodies): a limit names its kernel as ``loop_kernel``
    and gives the kernel's data through the kernel's protocol."""

    #: Distances between convex hulls carried by the robot's joints, with barrier rows for the
    #: pairs within reach (csrc/collision.c). The limit gives ``bodies`` (each with its
    #: ``joint``), ``pairs``, ``hull_vertices()``, ``hull_neighbours()``, ``spheres``, ``boxes``,
    #: ``pair_table`` and ``activation``
    #: (:class:`~mobman_pin.control.self_collision.SelfCollisionLimit`).
    CONVEX_PAIRS = "convex pairs"


class Rows(NamedTuple):
    """Affine rows ``G τ ≤ h`` of one limit at one step.

    Attributes:
        G: (k, h) [1/(N·m) times the row's unit].
        h: (k,) in the row's unit.
    """

    G: np.ndarray
    h: np.ndarray


class Limit(Protocol):
    """The limit protocol: a name, a priority and the rows at a step (a
    :class:`~mobman_pin.control.limits.LimiterInput`)."""

    name: str
    priority: Priority

    def rows(self, step) -> Rows:
        """``(G, h)`` with ``G τ ≤ h`` at the step's state."""
        ...


def viable_acceleration_bounds(
    q: np.ndarray,
    v: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    a_stop: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The accelerations ``(lo, hi)`` over the next period ``dt`` that keep each joint viable.

    Upper side (the lower is its mirror): the next position ``q + dt v + ½ dt² a`` is at most
    ``q_max``, and the next velocity ``v' = v + dt a`` can still be stopped before ``q_max`` with
    the deceleration ``a_stop``: ``v'² ≤ 2 a_stop (q_max − q')`` — a quadratic in ``a`` whose
    larger root is the bound (Del Prete 2018). Where no acceleration is viable (the joint is
    already past the point of no return), the bound is the full stop ``−a_stop``.

    Args:
        q: Positions (k,).
        v: Velocities (k,).
        q_min: Lower bounds of the range (k,) (finite).
        q_max: Upper bounds of the range (k,) (finite).
        a_stop: The deceleration each joint can count on (k,), > 0.
        dt: The control period [s].
    """
    o = ops_of(q, v, a_stop)
    q_min, q_max = o.const(q_min), o.const(q_max)
    hi = _upper_bound(o, q, v, q_max, a_stop, dt)
    lo = -_upper_bound(o, -q, -v, -q_min, a_stop, dt)
    return lo, hi


def _upper_bound(o, q, v, q_max, a_stop, dt):
    a_pos = 2.0 * (q_max - q - dt * v) / dt**2
    qa = dt * dt
    qb = dt * (2.0 * v + a_stop * dt)
    qc = v * v - 2.0 * a_stop * (q_max - q - dt * v)
    disc = qb * qb - 4.0 * qa * qc
    root = (-qb + o.vsqrt(o.maximum(disc, 0.0))) / (2.0 * qa)
    a_viab = o.where(disc >= 0.0, root, -a_stop)
    return o.minimum(a_pos, a_viab)


def _joint_rows(step, idx: np.ndarray, lo: np.ndarray, hi: np.ndarray, rate_map=None) -> Rows:
    """Rows for ``lo ≤ z̈_idx ≤ hi`` with ``z̈ = M⁻¹ (τ − C − G)`` (or ``lo ≤ (V z̈)_idx ≤ hi`` with
    the joints' rate map ``V``)."""
    o = ops_of(step.Minv)
    Mi = o.take(step.Minv, idx) if rate_map is None else o.const(rate_map[idx]) @ step.Minv
    bias = Mi @ step.CG
    return Rows(o.vstack([Mi, -Mi]), o.concat([hi + bias, -(lo + bias)]))


class JointPositionLimit:
    """The URDF's joint ranges as discrete-time viability bounds (module docstring).

    Args:
        lower: Lower bounds of the feasible coordinates (h,) [rad or m]; joints with an infinite
            bound (continuous joints) are left out.
        upper: Upper bounds (h,) [rad or m].
        tau_limits: ``τ^lim`` (h,) [N·m], for each joint's stopping deceleration (the generalized
            forces' bounds on an over-actuated base).
        dt: The control period [s].
        names: Names of the h joints (for reports).
        q_index: Each entry of ``ż``'s coordinate in ``q`` (h,) (default ``3 + k``; −1 for a
            holonomic base's twist, whose bounds must be infinite).
    """

    name = "joint ranges"
    priority = Priority.SAFETY

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        tau_limits: np.ndarray,
        dt: float,
        names: tuple[str, ...] = (),
        q_index: np.ndarray | None = None,
    ) -> None:
        lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
        self.idx = np.flatnonzero(np.isfinite(lower) & np.isfinite(upper))
        if np.any(lower[self.idx] >= upper[self.idx]):
            raise ConfigError("joint ranges must have lower < upper")
        self.lower, self.upper = lower[self.idx], upper[self.idx]
        self.tau_limits = np.asarray(tau_limits, dtype=float)[self.idx]
        self.dt = float(dt)
        self.names = tuple(names[k] for k in self.idx) if names else ()
        # positions of these joints in q = [x, y, φ, …]
        self._qi = 3 + self.idx if q_index is None else np.asarray(q_index, dtype=int)[self.idx]
        if np.any(self._qi < 3):
            raise ConfigError("a bounded entry of ż must be the rate of a joint coordinate of q")

    def stopping_accelerations(self, step) -> np.ndarray:
        """``STOP_SHARE · (τ^lim − |C + G|) / M_kk`` per joint, at least :data:`MIN_STOP_ACCELERATION`."""
        k, o = self.idx, ops_of(step.M)
        spare = o.maximum(o.const(self.tau_limits) - o.vabs(o.take(step.CG, k)), 0.0)
        return o.maximum(STOP_SHARE * spare / o.take(o.diag(step.M), k), MIN_STOP_ACCELERATION)

    def rows(self, step) -> Rows:
        if self.idx.size == 0:
            return Rows(np.zeros((0, step.tau.shape[0])), np.zeros(0))
        o = ops_of(step.M)
        lo, hi = viable_acceleration_bounds(
            o.take(step.q, self._qi),
            o.take(step.dz, self.idx),
            self.lower,
            self.upper,
            self.stopping_accelerations(step),
            self.dt,
        )
        return _joint_rows(step, self.idx, lo, hi)


class JointVelocityLimit:
    """``|v_k + dt v̇_k| ≤ VELOCITY_MARGIN · v^lim_k`` for the joints with a finite limit, with the
    joints' rates ``v = ż`` (or ``v = V ż``: a holonomic base's wheel rates follow from its twist).

    Args:
        limits: The URDF's velocity limits (k,) [rad/s] (``inf``: none).
        dt: The control period [s].
        rate_map: ``V`` (k, h), the joints' rates from ``ż`` (``None``: the identity, k = h).
    """

    name = "joint velocities"
    priority = Priority.VELOCITY

    def __init__(self, limits: np.ndarray, dt: float, rate_map: np.ndarray | None = None) -> None:
        limits = np.asarray(limits, dtype=float)
        self.idx = np.flatnonzero(np.isfinite(limits))
        self.vmax = VELOCITY_MARGIN * limits[self.idx]
        self.dt = float(dt)
        self.rate_map = None if rate_map is None else np.asarray(rate_map, dtype=float)

    def rows(self, step) -> Rows:
        if self.idx.size == 0:
            return Rows(np.zeros((0, step.tau.shape[0])), np.zeros(0))
        o = ops_of(step.dz)
        v = o.take(step.dz, self.idx) if self.rate_map is None else o.const(self.rate_map[self.idx]) @ step.dz
        vmax = o.const(self.vmax)
        lo, hi = (-vmax - v) / self.dt, (vmax - v) / self.dt
        return _joint_rows(step, self.idx, lo, hi, self.rate_map)


class TorqueRateLimit:
    """``|T_k − T_k^prev| ≤ dt · Ṫ^lim_k`` for the actuators with a finite rate limit (rows in the
    actuators' torques ``T``, :attr:`in_actuators`).

    ``T^prev`` is the step's :attr:`~mobman_pin.control.limits.LimiterInput.tau_prev`, clipped to
    the torque box (before the first step the controller gives the torque that holds the robot
    against its bias forces, which may lie outside it): the band around it then always meets the
    box. Its priority is the lowest (:attr:`Priority.TORQUE_RATE`): a step whose ranges,
    self-collision or velocities need a faster change takes it.

    Args:
        rates: ``Ṫ^lim`` (n_act,) [N·m/s] (``inf``: none).
        tau_limits: The actuators' box ``T^lim`` (n_act,) [N·m].
        dt: The control period [s].
        names: Names of the actuated joints (for reports).
    """

    name = "torque rates"
    priority = Priority.TORQUE_RATE
    #: The rows are in the actuators' torques (an over-actuated base's wheels, not its twist).
    in_actuators = True

    def __init__(
        self, rates: np.ndarray, tau_limits: np.ndarray, dt: float, names: tuple[str, ...] = ()
    ) -> None:
        rates = np.asarray(rates, dtype=float)
        if rates.ndim != 1 or np.any(~(rates > 0.0)):
            raise ConfigError(
                f"torque rate limits must be positive (inf: none) [N·m/s], got {rates.tolist()}"
            )
        self.idx = np.flatnonzero(np.isfinite(rates))
        self.n = rates.size
        self.step_bound = float(dt) * rates[self.idx]
        self.tau_limits = np.asarray(tau_limits, dtype=float)[self.idx]
        self.names = tuple(names[k] for k in self.idx) if names else ()
        E = np.eye(self.n)[self.idx]
        #: The rows' ``G``, ``[E; −E]`` with ``E`` the limited actuators' selection (the same at every step).
        self.G = np.vstack([E, -E])

    def rows(self, step) -> Rows:
        if self.idx.size == 0:
            return Rows(self.G, np.zeros(0))
        o = ops_of(step.tau_prev)
        lim = o.const(self.tau_limits)
        prev = o.maximum(o.minimum(o.take(step.tau_prev, self.idx), lim), -lim)
        band = o.const(self.step_bound)
        return Rows(self.G, o.concat([prev + band, band - prev]))


class Stacked(NamedTuple):
    """The rows of every limit at one step, stacked.

    Attributes:
        G: (k, h).
        h: (k,).
        priority: The priority of each row (k,).
        owner: The index of each row's limit in the stack (k,).
    """

    G: np.ndarray
    h: np.ndarray
    priority: np.ndarray
    owner: np.ndarray


def stack(limits, step, actuation: np.ndarray | None = None) -> Stacked:
    """The rows of ``limits`` at ``step``, each row normalized (``‖G_i‖ = 1``, so that one slack
    unit means the same torque for every row). With ``actuation`` (``Sᵀ E`` (h, n_act) of an
    over-actuated base) the rows are in the actuators' torques ``T``: those of the limits whose
    rows are in ``τ`` composed with it, those of a limit with ``in_actuators`` as they are."""
    Gs, hs, ps, os_ = [], [], [], []
    for i, limit in enumerate(limits):
        G, h = limit.rows(step)
        if h.shape[0] == 0:
            continue
        o = ops_of(G)
        if actuation is not None and not getattr(limit, "in_actuators", False):
            G = G @ o.const(actuation)
        norm = o.row_norms(G)
        norm = o.where(norm > 0.0, norm, 1.0)
        Gs.append(o.div_rows(G, norm))
        hs.append(h / norm)
        ps.append(np.full(h.shape[0], int(limit.priority)))
        os_.append(np.full(h.shape[0], i))
    if not Gs:
        n = step.tau.shape[0] if actuation is None else actuation.shape[1]
        return Stacked(np.zeros((0, n)), np.zeros(0), np.zeros(0, dtype=int), np.zeros(0, dtype=int))
    o = ops_of(*Gs)
    return Stacked(o.vstack(Gs), o.concat(hs), np.concatenate(ps), np.concatenate(os_))


def relax(rows: Stacked, solve_slack) -> tuple[np.ndarray, int]:
    """Bounds ``h'`` ≥ ``h`` that the torques can meet, relaxing the lowest priorities first.

    Priority by priority, from the highest: the rows of the higher priorities keep their
    (already relaxed) bounds; the rows of this priority get the least squared slack ``s`` with
    which ``G τ ≤ h + s`` has a solution in the torque box (``solve_slack(G_hard, h_hard, G_soft,
    h_soft)`` returns that ``s``, or ``None`` if it cannot be computed); the lower priorities are
    ignored until their turn.

    Returns:
        The relaxed bounds, and the highest priority that needed a slack (0: none did).
    """
    h = rows.h.copy()
    relaxed = 0
    for p in sorted(set(rows.priority.tolist())):
        hard, soft = rows.priority < p, rows.priority == p
        s = solve_slack(rows.G[hard], h[hard], rows.G[soft], h[soft])
        if s is None:  # cannot tell: give this priority up for the step
            s = np.full(int(soft.sum()), math.inf)
        s = np.maximum(s, 0.0)
        if np.any(s > 1e-9):
            relaxed = relaxed or p
        h[soft] = h[soft] + np.where(s > 1e-9, s + 1e-9 * (1.0 + np.abs(h[soft])), 0.0)
    return h, relaxed
