"""Tracing the limiter for the compiled loop (:mod:`~mobman_pin.sim.engine.limited`):
``mobman_limited(x, s)``, the data the C loop's limiter needs at a step, from the very parts the
reference runs — the law's torque, the QPs' metric, ``J M⁻¹``, the stack's normalized rows,
self-collision's joints, ``scale``'s allocated parts, and the observer's update on its carried
state — and what can be traced (:func:`not_compiled_because`) and what its graph bakes in
(:func:`limiter_key`)."""

from __future__ import annotations

from enum import Enum
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from ...control.constraint_stack import JointPositionLimit, JointVelocityLimit, stack
from ...control.limits import QPLimiter, QPSolver, ScaleLimiter
from ...control.observer import DisturbanceObserver, ObserverState
from ...control.redundancy import torque_metric
from ...control.self_collision import SelfCollisionLimit
from ...control.traction import TractionConstraint
from ...model.ground import GroundModel
from ..record import command_signals

__all__ = [
    "Traced",
    "limiter_key",
    "not_compiled_because",
    "observer_layout",
    "self_collision_of",
    "trace_limited",
]


def not_compiled_because(limiter: Any, robot: Any, observer: Any = None) -> str | None:
    """Why ``limiter`` (and ``observer``) cannot run inside the compiled loop (``None``: they can;
    no limiter: the law's torque)."""
    if observer is not None and type(observer) is not DisturbanceObserver:
        return f"the observer is a {type(observer).__name__}"
    if limiter is None or type(limiter) is ScaleLimiter:
        return None
    if not isinstance(limiter, QPLimiter):
        return f"the limiter is a {type(limiter).__name__}, not the qp or the scale mechanism"
    if limiter.solver is not QPSolver.QUADPROG:
        return f"qp_solver={limiter.solver.value!r} (the compiled loop solves quadprog's QPs)"
    for limit in limiter.limits:
        if isinstance(limit, (JointPositionLimit, JointVelocityLimit)):
            continue
        if isinstance(limit, TractionConstraint) and isinstance(limit.ground, GroundModel):
            continue
        if isinstance(limit, SelfCollisionLimit):
            continue
        return f"the {getattr(limit, 'name', type(limit).__name__)} limit is not traced"
    return None


def _constants(obj: Any) -> tuple:
    """The numbers an object bakes into a traced graph: its array, number and enum attributes."""
    out = []
    for k, v in sorted(vars(obj).items()):
        if isinstance(v, np.ndarray):
            out.append((k, v.shape, v.tobytes()))
        elif v is None or isinstance(v, (bool, int, float, str, Enum)):
            out.append((k, v))
        elif isinstance(v, tuple) and all(isinstance(x, (int, float, str)) for x in v):
            out.append((k, v))
    return (type(obj).__qualname__, tuple(out))


def limiter_key(limiter: QPLimiter | ScaleLimiter | None) -> tuple:
    """What the traced ``mobman_limited`` of ``limiter`` depends on besides the program: the
    weighting, the generalized limits and each limit's constants (``scale``: its allocation)."""
    if limiter is None:
        return ("none",)
    if isinstance(limiter, ScaleLimiter):
        return ("scale", None if limiter.allocation is None else limiter.allocation.tobytes())
    return (
        limiter.weighting,
        limiter.generalized_limits.tobytes(),
        tuple(_constants(limit) for limit in limiter.limits),
        *(_constants(limit.ground)[1] for limit in limiter.limits if isinstance(limit, TractionConstraint)),
    )


class _TracedFloor:
    """A :class:`~mobman_pin.model.ground.GroundModel`'s ``affine`` on the symbolic robot: the floor
    wrench's affine form from the traced Newton-Euler pass, split into the same outputs."""

    def __init__(self, ground: GroundModel, sym_robot: Any) -> None:
        self._split = ca.DM(ground.split_matrix)
        self._robot = sym_robot

    def affine(self, q, dz, M, CG, Minv):
        a = ca.SX.sym("ddz", dz.shape[0])
        W = self._robot.floor_wrench(q, dz, a)
        Wa = ca.jacobian(W, a)  # W is affine in z̈
        W0 = ca.substitute(W, a, ca.DM.zeros(a.shape[0]))
        return self._split @ (W0 - Wa @ (Minv @ CG)), self._split @ (Wa @ Minv)


class _InTheLoop:
    """A limit whose rows the C loop computes (self-collision): no traced rows, its place kept."""

    def __init__(self, limit: Any) -> None:
        self.name, self.priority = limit.name, limit.priority

    @staticmethod
    def rows(step) -> tuple:
        return np.zeros((0, step.tau.shape[0])), np.zeros(0)


def _traced_limit(limit: Any, sym_robot: Any) -> Any:
    if isinstance(limit, SelfCollisionLimit):
        return _InTheLoop(limit)
    if not isinstance(limit, TractionConstraint):
        return limit
    twin = object.__new__(type(limit))
    twin.__dict__.update(vars(limit))
    twin.ground = _TracedFloor(limit.ground, sym_robot)
    return twin


class Traced(NamedTuple):
    """The traced ``mobman_limited`` and what the loop needs to read its output."""

    function: ca.Function
    slots: dict[str, tuple[int, tuple[int, ...]]]
    size: int
    priority: np.ndarray
    owner: np.ndarray
    extras: tuple[tuple[str, int], ...]
    n_obs: int
    joints: tuple[int, ...]  #: self-collision's joints, in the order of the output's slots


def observer_layout(h: int) -> dict[str, slice]:
    """The compiled loop's observer state vector ``[d̂, ż, M, C + G, τ, has τ, t]`` (``M``
    column-major), by field: the one declaration of its layout (the loop's C reads ``τ``'s
    offset from it)."""
    sizes = {"d": h, "dz": h, "M": h * h, "CG": h, "tau": h, "has_tau": 1, "t": 1}
    out, at = {}, 0
    for name, size in sizes.items():
        out[name] = slice(at, at + size)
        at += size
    return out


def _observe(observer: DisturbanceObserver, li: Any, s: Any) -> tuple[Any, Any, Any]:
    """The observer's update on the traced step (its state ``s`` an input of the loop's function):
    the compensated limiter input, the estimate and the next state (its torque the loop's)."""
    h = li.M.shape[0]
    f = {name: s[sl] for name, sl in observer_layout(h).items()}
    state = ObserverState(f["d"], f["t"], f["dz"], ca.reshape(f["M"], h, h), f["CG"], f["tau"])
    d_new = ca.if_else(f["has_tau"] > 0.5, observer.estimate(state, li), f["d"])
    nxt = ca.vertcat(d_new, li.dz, ca.vec(li.M), li.CG, ca.SX.zeros(h), 1.0, li.t)
    return observer.compensate(li, d_new), d_new, nxt


def _qp_items(limiter: QPLimiter, li: Any, command: Any, sym_robot: Any) -> tuple[dict, Any, tuple]:
    """The QPs' data (``P`` before its floor, ``J M⁻¹``, the task's right-hand side, the stack's
    rows, self-collision's joints' slots), the stack and self-collision's joints."""
    h = li.M.shape[0]
    A = None if limiter.actuation is None else limiter.actuation.matrix
    P = torque_metric(limiter.weighting, li.Minv, limiter.generalized_limits)
    JMi = li.J @ li.Minv
    rows = stack(tuple(_traced_limit(limit, sym_robot) for limit in limiter.limits), li, A)
    collision = self_collision_of(limiter)
    joints = () if collision is None else tuple(sorted({int(b.joint) for b in collision.bodies}))
    slots = []
    if joints:  # each joint's pose, motion and Jacobian (csrc/collision.c's slot layout)
        motions = sym_robot.joint_motions(li.q, li.dz, joints)
        for j in joints:
            R, p, v, w, a, al, J = motions[j]
            slots.append(ca.vertcat(ca.vec(R), p, v, w, a, al, ca.vec(J)))
    items = {
        "P": P * (h / ca.trace(P)),
        "tau": li.tau,
        "JMi": JMi,
        "b": command.u_T - li.Jdot_dz + JMi @ li.CG,
        "G": rows.G,
        "hb": rows.h,
        "slots": ca.vertcat(*slots) if slots else ca.SX.zeros(0, 1),
    }
    return items, rows, joints


def _scale_items(limiter: ScaleLimiter, li: Any) -> dict:
    """ScaleLimiter.scaled's allocated parts: ``C + G``, ``τ_ff``, ``τ_fb``, ``τ_N``."""
    al = (lambda v: v) if limiter.allocation is None else (lambda v: ca.DM(limiter.allocation) @ v)
    terms = li.terms
    return {
        "CG_a": al(li.CG),
        "tau_ff": al(terms.b + terms.A_T @ li.ddx_d),
        "tau_fb": al(terms.A_T @ li.feedback),
        "tau_N": al(terms.A_N @ li.u_N),
    }


def trace_limited(
    limiter: QPLimiter | ScaleLimiter | None,
    x: Any,
    li: Any,
    command: Any,
    sym_robot: Any,
    flat: Any,
    observer: Any = None,
) -> Traced:
    """``mobman_limited(x, s)`` from the traced step's limiter input ``li`` (before any
    compensation) and command; ``s`` is the observer's state (empty without one). Without a
    limiter: the law's torque and the loop's record only."""
    from .program import Layout

    h = li.M.shape[0]
    n_obs = 0 if observer is None else observer_layout(h)["t"].stop
    s = ca.SX.sym("observer", n_obs)
    CG_plant = li.CG
    if observer is not None:
        li, d_new, s_next = _observe(observer, li, s)
    T_law = sym_robot.allocate(li.tau)
    if isinstance(limiter, QPLimiter):
        own, rows, joints = _qp_items(limiter, li, command, sym_robot)
        priority, owner = rows.priority, rows.owner
    else:  # scale's parts, or nothing (no limiter)
        own, joints = (_scale_items(limiter, li) if limiter is not None else {}), ()
        priority, owner = np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    extras = command_signals(command)
    if observer is not None:
        extras["disturbance"] = d_new
    items = {
        "T_law": T_law,
        **own,
        "Minv": li.Minv,
        "CG": li.CG,
        "CG_plant": CG_plant,
        "J": li.J,
        "Jdot_dz": li.Jdot_dz,
        "u_T": command.u_T,
        **{f"extra.{k}": v for k, v in extras.items()},
        "observer_next": s_next if observer is not None else ca.SX.zeros(0, 1),
    }
    layout = Layout()
    out = flat(layout, items)
    fn = ca.Function("mobman_limited", [x, s], [out])
    sizes = tuple((k, int(ca.SX(v).numel())) for k, v in extras.items())
    return Traced(fn, dict(layout.slots), layout.size, priority, owner, sizes, n_obs, joints)


def self_collision_of(limiter: QPLimiter) -> SelfCollisionLimit | None:
    return next((lim for lim in limiter.limits if isinstance(lim, SelfCollisionLimit)), None)
