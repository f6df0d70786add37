"""The limited step compiled: the ``qp`` mechanism, its whole constraint stack and the
disturbance observer inside the generated C.

A run on the ideal plant (the controller's model, or one with other inertias) whose limiter is a
:class:`~mobman_pin.control.limits.QPLimiter` (solver ``quadprog``) with the joint ranges, the
joint velocities, self-collision and a differential drive's traction, or a
:class:`~mobman_pin.control.limits.ScaleLimiter`, with or without a
:class:`~mobman_pin.control.observer.DisturbanceObserver`, runs as one C loop over the control
steps (``csrc/limited.c``; ``scale``'s closed form in place of 2 and 3 below):

1. ``mobman_limited(x, s)``, traced from the very parts the reference runs: the law's torque,
   the QPs' metric ``P`` (before its positive-definite floor), ``J M⁻¹`` and the task's
   right-hand side, the stack's normalized rows ``G T ≤ h`` (:func:`~mobman_pin.control.
   constraint_stack.stack`, whose limits' ``rows`` work on CasADi expressions), and for
   self-collision each of its joints' pose, motion and Jacobian
   (:meth:`~mobman_pin.model.symbolic.SymbolicRobot.joint_motions`). With an observer, its state
   ``s`` is an input and a part of the output: the loop carries it (:func:`observer_vector`);
2. self-collision's rows (``csrc/collision.c``): the limit's broad phase, GJK between the same
   convex hulls coal holds (to 1e-12, as :data:`~mobman_pin.control.self_collision.GJK_TOLERANCE`
   asks of coal), and :meth:`SelfCollisionLimit.rows <mobman_pin.control.self_collision.
   SelfCollisionLimit.rows>`'s barrier rows;
3. :meth:`QPLimiter.limit <mobman_pin.control.limits.QPLimiter.limit>` in C, step for step: the
   admissibility test, level 1, the relaxation by priority (``relax``) or the fallback ``clip``,
   level 2; the QPs solved by a dense Goldfarb-Idnani dual active set (``csrc/qp.c``, the method
   quadprog implements: both are exact, and agree to 1e-10 relative on random QPs, see
   tests/test_limited.py);
4. ``mobman_plant(x, T, z̈)``, the ideal plant.

What the Python limiter does off that path — a QP that fails, limits that cannot hold under the
fallback ``raise``, a slack it cannot compute, hulls that overlap — ends the C loop at that
step: the runner does the step with the Python limiter (so it raises, or falls back, exactly as
the reference) and goes on in C. A mecanum base's traction (rows from its unreduced dynamics),
``proxsuite``, a perturbed plant or MuJoCo keep the Python limiter between the compiled command
and plant.
"""

from __future__ import annotations

import ctypes
from enum import Enum
from pathlib import Path
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from ...control.constraint_stack import JointPositionLimit, JointVelocityLimit, stack
from ...control.limits import INTERNAL_FORCE_WEIGHT, Fallback, QPLimiter, QPSolver, ScaleLimiter
from ...control.observer import DisturbanceObserver, ObserverState
from ...control.redundancy import weight_matrix
from ...control.self_collision import ACTIVATION_DISTANCE, BARRIER_TIME, SelfCollisionLimit
from ...control.traction import TractionConstraint
from ...errors import MobmanError
from ...model.ground import GroundModel
from ...model.mecanum import OverActuation

__all__ = ["SOURCES", "LimitedRoll", "RollStatus", "limiter_key", "not_compiled_because", "trace_limited"]

#: The C sources compiled with the generated functions (their text is part of the library's key).
SOURCES: tuple[Path, ...] = tuple(
    Path(__file__).with_name("csrc") / f for f in ("qp.c", "collision.c", "limited.c")
)

_FALLBACK_CODE = {Fallback.RELAX: 0, Fallback.RAISE: 1, Fallback.CLIP: 2}


class RollStatus(int, Enum):
    """Why the C loop returned (``csrc/limited.c``)."""

    DONE = 0  #: every step asked for
    DEFER = 1  #: the next step is the Python limiter's
    BAD_TORQUE = 2  #: the next step's torque is not finite
    BAD_STATE = 3  #: the state after the last recorded step is not finite


def not_compiled_because(limiter: Any, robot: Any, observer: Any = None) -> str | None:
    """Why ``limiter`` (and ``observer``) cannot run inside the compiled loop (``None``: they can)."""
    if observer is not None and type(observer) is not DisturbanceObserver:
        return f"the observer is a {type(observer).__name__}"
    if type(limiter) is ScaleLimiter:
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


def limiter_key(limiter: QPLimiter | ScaleLimiter) -> tuple:
    """What the traced ``mobman_limited`` of ``limiter`` depends on besides the program: the
    weighting, the generalized limits and each limit's constants (``scale``: its allocation)."""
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


def observer_vector(state: ObserverState, h: int, dt: float) -> np.ndarray:
    """The compiled loop's observer state ``[d̂, ż, M, C + G, τ, has τ, t]`` of ``state`` (before
    the first measurement: its time ``−dt``, so that the unused estimate stays finite)."""
    if state.t is None:
        return np.concatenate([state.d, np.zeros(h + h * h + 2 * h), [0.0, -dt]])
    tau = np.zeros(h) if state.tau is None else state.tau
    has = 0.0 if state.tau is None else 1.0
    return np.concatenate([state.d, state.dz, state.M.ravel(order="F"), state.CG, tau, [has, state.t]])


def observer_state(s: np.ndarray, h: int) -> ObserverState:
    """The :class:`~mobman_pin.control.observer.ObserverState` of the loop's vector ``s``."""
    d, dz, M = s[:h], s[h : 2 * h], s[2 * h : 2 * h + h * h].reshape(h, h, order="F")
    CG, tau = s[2 * h + h * h : 3 * h + h * h], s[3 * h + h * h : 4 * h + h * h]
    return ObserverState(
        d.copy(), float(s[-1]), dz.copy(), M.copy(), CG.copy(), tau.copy() if s[-2] else None
    )


def _observe(observer: DisturbanceObserver, li: Any, s: Any) -> tuple[Any, Any, Any]:
    """The observer's update on the traced step (its state ``s`` an input of the loop's function):
    the compensated limiter input, the estimate and the next state (its torque the loop's)."""
    h = li.M.shape[0]
    d, dz, M = s[:h], s[h : 2 * h], ca.reshape(s[2 * h : 2 * h + h * h], h, h)
    CG, tau = s[2 * h + h * h : 3 * h + h * h], s[3 * h + h * h : 4 * h + h * h]
    state = ObserverState(d, s[-1], dz, M, CG, tau)
    d_new = ca.if_else(s[-2] > 0.5, observer.estimate(state, li), d)
    nxt = ca.vertcat(d_new, li.dz, ca.vec(li.M), li.CG, ca.SX.zeros(h), 1.0, li.t)
    return observer.compensate(li, d_new), d_new, nxt


def _qp_items(limiter: QPLimiter, li: Any, command: Any, sym_robot: Any) -> tuple[dict, Any, tuple]:
    """The QPs' data (``P`` before its floor, ``J M⁻¹``, the task's right-hand side, the stack's
    rows, self-collision's joints' slots), the stack and self-collision's joints."""
    h = li.M.shape[0]
    A = None if limiter.actuation is None else limiter.actuation.matrix
    Q = weight_matrix(limiter.weighting, li.M, limiter.generalized_limits)
    P = li.Minv.T @ (0.5 * (Q + Q.T)) @ li.Minv
    JMi = li.J @ li.Minv
    rows = stack(tuple(_traced_limit(limit, sym_robot) for limit in limiter.limits), li, A)
    collision = _self_collision(limiter)
    joints = () if collision is None else tuple(sorted({int(b.joint) for b in collision.bodies}))
    slots = []
    if joints:  # each joint's pose, motion and Jacobian (csrc/collision.c's slot layout)
        motions = sym_robot.joint_motions(li.q, li.dz, joints)
        for j in joints:
            R, p, v, w, a, al = motions[j]
            J = ca.jacobian(ca.vertcat(v, w), li.dz)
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
    limiter: QPLimiter | ScaleLimiter,
    x: Any,
    li: Any,
    command: Any,
    sym_robot: Any,
    flat: Any,
    observer: Any = None,
) -> Traced:
    """``mobman_limited(x, s)`` from the traced step's limiter input ``li`` (before any
    compensation) and command; ``s`` is the observer's state (empty without one)."""
    from .program import Layout

    h = li.M.shape[0]
    n_obs = 0 if observer is None else 4 * h + h * h + 2
    s = ca.SX.sym("observer", n_obs)
    CG_plant = li.CG
    if observer is not None:
        li, d_new, s_next = _observe(observer, li, s)
    T_law = sym_robot.allocate(li.tau)
    if isinstance(limiter, QPLimiter):
        own, rows, joints = _qp_items(limiter, li, command, sym_robot)
        priority, owner = rows.priority, rows.owner
    else:
        own, joints = _scale_items(limiter, li), ()
        priority, owner = np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    extras = {
        "ee": command.ee,
        "ee_error": command.ee_error,
        "u_T": command.u_T,
        "heading_error": command.platform_e[2],
        "damping": command.damping,
    }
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


def _self_collision(limiter: QPLimiter) -> SelfCollisionLimit | None:
    return next((lim for lim in limiter.limits if isinstance(lim, SelfCollisionLimit)), None)


#: The integer fields of ``Spec`` before its pointers, and its offsets and sizes after them.
_SIZES = ("nx", "nqh", "n", "h", "m", "k", "nlim", "fallback")
_OFFSETS = (
    "o_Tlaw", "o_P", "o_tau", "o_JMi", "o_b", "o_G", "o_hb", "o_Minv", "o_CG", "o_J", "o_Jdz", "o_uT",
    "o_extra", "n_extra", "n_out", "n_row", "n_obs", "o_obs", "o_CGp",
    "scale", "o_CGa", "o_ff", "o_fb", "o_N",
)  # fmt: skip
_INT_P, _DOUBLE_P = ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_double)


class _Collision(ctypes.Structure):
    """``Collision`` of csrc/collision.c (the same fields, in order)."""

    _fields_ = [
        ("n_bodies", ctypes.c_int),
        ("n_pairs", ctypes.c_int),
        *((name, _INT_P) for name in ("slot", "npts", "offset")),
        *((name, _DOUBLE_P) for name in ("points", "centre", "radius")),
        ("pair_a", _INT_P),
        ("pair_b", _INT_P),
        ("dmin", _DOUBLE_P),
        ("activation", ctypes.c_double),
        ("alpha", ctypes.c_double),
        ("warm", _INT_P),
    ]


class _Spec(ctypes.Structure):
    """``Spec`` of csrc/limited.c (the same fields, in order)."""

    _fields_ = [
        *((name, ctypes.c_int) for name in _SIZES),
        ("priority", ctypes.POINTER(ctypes.c_int)),
        ("owner", ctypes.POINTER(ctypes.c_int)),
        ("lim", ctypes.POINTER(ctypes.c_double)),
        ("A", ctypes.POINTER(ctypes.c_double)),
        ("internal", ctypes.POINTER(ctypes.c_double)),
        ("internal_weight", ctypes.c_double),
        *((name, ctypes.c_int) for name in _OFFSETS),
        ("collision", ctypes.POINTER(_Collision)),
        *((name, ctypes.c_int) for name in ("o_slots", "n_pairs", "collision_owner", "collision_priority")),
        ("p_plant", ctypes.POINTER(ctypes.c_double)),
        ("n_p", ctypes.c_int),
    ]


def _pointer(a: np.ndarray | None, kind: Any) -> Any:
    return None if a is None else a.ctypes.data_as(ctypes.POINTER(kind))


class LimitedRoll:
    """The compiled loop of one program and limiter: :meth:`run` fills a record of the steps.

    Record row: ``[q ż | T | T_law | active, task_error, relaxed | limit rows active (nlim) | extras]``.

    Args:
        library: The compiled library (its ``mobman_limited_roll``).
        traced: The traced ``mobman_limited``.
        limiter: The numeric limiter (its box, fallback, actuation).
        nq, h: Sizes of ``q`` and ``ż``.
        nx: Size of ``x = [q, ż, k, p]``.
    """

    def __init__(
        self,
        library: Path,
        traced: Traced,
        limiter: QPLimiter,
        nq: int,
        h: int,
        nx: int,
    ) -> None:
        self._lib = ctypes.CDLL(str(library))
        fn = self._lib.mobman_limited_roll
        fn.restype = ctypes.c_int
        fn.argtypes = [
            ctypes.POINTER(_Spec),
            ctypes.POINTER(ctypes.c_double),
            ctypes.POINTER(ctypes.c_double),
            ctypes.c_int,
            ctypes.c_int,
            ctypes.POINTER(ctypes.c_double),
            ctypes.POINTER(ctypes.c_int),
            ctypes.POINTER(ctypes.c_int),
        ]
        self._fn = fn
        #: The numeric limiter (its counters take the loop's).
        self.limiter = limiter
        oa: OverActuation | None = limiter.actuation
        n = limiter.lim.size
        s = traced.slots
        m = s["u_T"][1][0]
        #: Whether the mechanism is ``scale`` (else ``qp``, whose diagnostics the record holds).
        self.scale = isinstance(limiter, ScaleLimiter)
        limits = () if self.scale else limiter.limits
        self.n, self.nqh, self.nlim = n, nq + h, len(limits)
        self.extras = traced.extras
        n_extra = sum(k for _, k in traced.extras)
        collision = None if self.scale else _self_collision(limiter)
        self.has_collision = collision is not None
        self.n_row = self.nqh + 2 * n + 3 + self.nlim + n_extra + self.has_collision
        # the arrays the Spec points to, kept alive with it
        self._keep = {
            "priority": np.ascontiguousarray(traced.priority, dtype=np.int32),
            "owner": np.ascontiguousarray(traced.owner, dtype=np.int32),
            "lim": np.ascontiguousarray(limiter.lim, dtype=float),
            "A": None if oa is None else np.asfortranarray(oa.matrix, dtype=float),
            "internal": None if oa is None else np.asfortranarray(oa.internal, dtype=float),
        }
        k = self._keep

        at = {name: s[name][0] if name in s else 0 for name in ("P", "tau", "JMi", "b", "G", "hb")}
        at.update({name: s[name][0] if name in s else 0 for name in ("CG_a", "tau_ff", "tau_fb", "tau_N")})
        self.spec = _Spec(
            nx, self.nqh, n, h, m, len(traced.priority), self.nlim, _FALLBACK_CODE[limiter.fallback],
            _pointer(k["priority"], ctypes.c_int), _pointer(k["owner"], ctypes.c_int),
            _pointer(k["lim"], ctypes.c_double), _pointer(k["A"], ctypes.c_double),
            _pointer(k["internal"], ctypes.c_double), INTERNAL_FORCE_WEIGHT,
            s["T_law"][0], at["P"], at["tau"], at["JMi"], at["b"], at["G"], at["hb"],
            s["Minv"][0], s["CG"][0], s["J"][0], s["Jdot_dz"][0], s["u_T"][0], s["extra.ee"][0],
            n_extra, traced.size, self.n_row, traced.n_obs, s["observer_next"][0], s["CG_plant"][0],
            int(self.scale), at["CG_a"], at["tau_ff"], at["tau_fb"], at["tau_N"],
        )  # fmt: skip
        if collision is not None:
            self._collision = self._collision_struct(collision, traced.joints)
            self.spec.collision = ctypes.pointer(self._collision)
            self.spec.o_slots = s["slots"][0]
            self.spec.n_pairs = len(collision.pairs)
            self.spec.collision_owner = limits.index(collision)
            self.spec.collision_priority = int(collision.priority)
        self._status = ctypes.c_int(0)
        self._clipped = ctypes.c_int(0)

    def set_plant(self, p_plant: np.ndarray) -> None:
        """Step a plant that is not the controller's model: its parameter vector (its inertias);
        the library must hold ``mobman_plant_own`` (``load_program(..., plant_own=True)``)."""
        self._keep["p_plant"] = np.ascontiguousarray(p_plant, dtype=float)
        self.spec.p_plant = _pointer(self._keep["p_plant"], ctypes.c_double)
        self.spec.n_p = self._keep["p_plant"].size

    def _collision_struct(self, limit: SelfCollisionLimit, joints: tuple[int, ...]) -> _Collision:
        bodies, hulls = limit.bodies, limit.hull_vertices()
        (centre, radius), (pa, pb, dmin) = limit.spheres, limit.pair_table
        npts = np.array([len(v) for v in hulls], dtype=np.int32)
        arrays = {
            "slot": np.array([joints.index(int(b.joint)) for b in bodies], dtype=np.int32),
            "npts": npts,
            "offset": np.concatenate([[0], np.cumsum(npts)[:-1]]).astype(np.int32),
            "points": np.ascontiguousarray(np.vstack(hulls), dtype=float),
            "centre": np.ascontiguousarray(centre, dtype=float),
            "radius": np.ascontiguousarray(radius, dtype=float),
            "pair_a": np.ascontiguousarray(pa, dtype=np.int32),
            "pair_b": np.ascontiguousarray(pb, dtype=np.int32),
            "dmin": np.ascontiguousarray(dmin, dtype=float),
            "warm": np.zeros(2 * len(limit.pairs), dtype=np.int32),
        }
        self._keep["collision"] = arrays
        ptr = {
            k: _pointer(v, ctypes.c_int if v.dtype == np.int32 else ctypes.c_double)
            for k, v in arrays.items()
        }
        return _Collision(
            len(bodies), len(limit.pairs), **ptr, activation=ACTIVATION_DISTANCE, alpha=1.0 / BARRIER_TIME
        )

    def run(
        self, x: np.ndarray, obs: np.ndarray, steps: int, plant_last: bool
    ) -> tuple[np.ndarray, RollStatus, int]:
        """Up to ``steps`` steps from ``x`` and the observer's state ``obs`` (both updated in place
        to the state reached).

        Returns:
            The record (recorded steps × row), why it stopped, and the steps whose stack the
            fallback ``clip`` dropped.
        """
        for a in (x, obs):
            if not (a.flags.c_contiguous and a.dtype == float):
                raise MobmanError("the state of the compiled loop must be a contiguous float array")
        record = np.empty((steps, self.n_row))
        self._clipped.value = 0
        done = self._fn(
            ctypes.byref(self.spec),
            _pointer(x, ctypes.c_double),
            _pointer(obs, ctypes.c_double),
            int(steps),
            int(bool(plant_last)),
            _pointer(record, ctypes.c_double),
            ctypes.byref(self._status),
            ctypes.byref(self._clipped),
        )
        return record[:done], RollStatus(self._status.value), self._clipped.value

    def columns(self) -> dict[str, slice]:
        """The record's columns by name."""
        n, c = self.n, self.nqh
        out = {"state": slice(0, c), "T": slice(c, c + n), "T_law": slice(c + n, c + 2 * n)}
        c += 2 * n
        out.update(active=slice(c, c + 1), task_error=slice(c + 1, c + 2), relaxed=slice(c + 2, c + 3))
        c += 3
        out["rows_active"] = slice(c, c + self.nlim)
        c += self.nlim
        for name, size in self.extras:
            out[name] = slice(c, c + size)
            c += size
        if self.has_collision:
            out["min_self_distance"] = slice(c, c + 1)
        return out
