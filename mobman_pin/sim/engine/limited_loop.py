"""The limited step compiled: the ``qp`` mechanism, its whole constraint stack and the
disturbance observer inside the generated C.

A run on the ideal plant (the controller's model, or one with other inertias) or on MuJoCo whose
limiter is a :class:`~mobman_pin.control.limits.QPLimiter` (solver ``quadprog``) with the joint
ranges, the joint velocities, self-collision, traction (either base's) and any limit of a user's
that traces, a :class:`~mobman_pin.control.limits.ScaleLimiter`, or none (:class:`Mechanism`),
with or without a
:class:`~mobman_pin.control.observer.DisturbanceObserver`, runs as one C loop over the control
steps (``csrc/limited.c``; ``scale``'s closed form in place of 2 and 3 below):

1. ``mobman_limited(x, s)``, traced from the very parts the reference runs: the law's torque,
   the QPs' metric ``P`` (before its positive-definite floor), ``J M⁻¹`` and the task's
   right-hand side, the stack's normalized rows ``G T ≤ h`` (:func:`~mobman_pin.control.
   constraint_stack.stack`, whose limits' ``rows`` work on CasADi expressions), and for
   self-collision each of its joints' pose, motion and Jacobian
   (:meth:`~mobman_pin.model.symbolic.SymbolicRobot.joint_motions`). With an observer, its state
   ``s`` is an input and a part of the output; the loop carries it, and the torque applied over
   the last period, for a torque-rate limit (:func:`carried_vector`);
2. self-collision's rows (``csrc/collision.c``): the limit's bounds (spheres, then oriented
   boxes), GJK between the same convex hulls coal holds (to 1e-12, as
   :data:`~mobman_pin.control.self_collision.GJK_TOLERANCE` asks of coal), and
   :meth:`SelfCollisionLimit.rows <mobman_pin.control.self_collision.SelfCollisionLimit.rows>`'s
   barrier rows for the pairs within reach;
3. :meth:`QPLimiter.limit <mobman_pin.control.limits.QPLimiter.limit>` in C, step for step: the
   admissibility test, level 1, the relaxation by priority (``relax``) or the fallback ``clip``,
   level 2; the QPs solved by a dense Goldfarb-Idnani dual active set (``csrc/qp.c``, the method
   quadprog implements: both are exact, and agree to 1e-10 relative on random QPs, see
   tests/test_limited.py);
4. ``mobman_plant(x, T, z̈)``, the ideal plant; or another plant's C step
   (:meth:`LimitedRoll.set_plant_step`): MuJoCo's, :mod:`mobman_pin.sim.mujoco_loop`.

What the Python limiter does off that path — a QP that fails, limits that cannot hold under the
fallback ``raise``, a slack it cannot compute, hulls that overlap — ends the C loop at that
step: the runner does the step with the Python limiter (so it raises, or falls back, exactly as
the reference) and goes on in C. ``proxsuite``, a perturbed plant or a limit that cannot be
traced (:func:`~mobman_pin.sim.engine.limit_tracing.not_compiled_because`; warned) keep the
Python limiter between the compiled command and plant.
"""

from __future__ import annotations

import ctypes
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from ...control.limits import INTERNAL_FORCE_WEIGHT, Fallback, QPLimiter, ScaleLimiter
from ...control.observer import ObserverState
from ...control.self_collision import BARRIER_TIME
from ...errors import MobmanError, SimulationError
from ...model.mecanum import OverActuation
from ..step_record import STEP_SIGNALS
from .c_layout import HEADER, MAX_COLLISION_GROUPS, CollisionStruct, SpecStruct
from .limit_tracing import (
    Traced,
    carried_layout,
    kernel_limit_of,
    limiter_key,
    not_compiled_because,
    observer_layout,
    trace_limited,
)

__all__ = [
    "CHUNK",
    "SOURCES",
    "LimitedRoll",
    "Mechanism",
    "RollStatus",
    "carried_vector",
    "limiter_key",
    "not_compiled_because",
    "observer_state",
    "observer_vector",
    "restore_carried",
    "roll_limited",
    "trace_limited",
]

#: The C sources compiled with the generated functions (their text is part of the library's key):
#: the interface's header generated from its tables (:mod:`~mobman_pin.sim.engine.c_layout`), and
#: the hand-written C.
SOURCES: tuple[Any, ...] = (
    HEADER,
    *(Path(__file__).with_name("csrc") / f for f in ("qp.c", "collision.c", "limited.c")),
)

#: Steps per compiled call of a loop, the rolled step's and the limited loop's (the progress bar
#: and the divergence check run between calls).
CHUNK = 1000

_FALLBACK_CODE = {Fallback.RELAX: 0, Fallback.RAISE: 1, Fallback.CLIP: 2}


class Mechanism(int, Enum):
    """What limits the torque in the C loop (``csrc/limited.c``)."""

    QP = 0  #: :class:`~mobman_pin.control.limits.QPLimiter`
    SCALE = 1  #: :class:`~mobman_pin.control.limits.ScaleLimiter`
    NONE = 2  #: no limiter: the law's torque (an observer, or a plant in C, is why the loop runs)

    @classmethod
    def of(cls, limiter: Any) -> Mechanism:
        if limiter is None:
            return cls.NONE
        return cls.SCALE if isinstance(limiter, ScaleLimiter) else cls.QP


class RollStatus(int, Enum):
    """Why the C loop returned (``csrc/limited.c``)."""

    DONE = 0  #: every step asked for
    DEFER = 1  #: the next step is the Python limiter's
    BAD_TORQUE = 2  #: the next step's torque (or the law's, before the limiter) is not finite
    BAD_STATE = 3  #: the state after the last recorded step is not finite
    PLANT_FAILED = 4  #: the plant in place of the ideal one failed after the last recorded step


def observer_vector(state: ObserverState, h: int, dt: float) -> np.ndarray:
    """The compiled loop's observer state (:func:`~mobman_pin.sim.engine.limit_tracing.
    observer_layout`) of ``state`` (before the first measurement: its time ``−dt``, so that the
    unused estimate stays finite)."""
    lay = observer_layout(h)
    s = np.zeros(lay["t"].stop)
    s[lay["d"]], s[lay["t"]] = state.d, -dt if state.t is None else state.t
    if state.t is not None:
        s[lay["dz"]], s[lay["M"]], s[lay["CG"]] = state.dz, state.M.ravel(order="F"), state.CG
    if state.tau is not None:
        s[lay["tau"]], s[lay["has_tau"]] = state.tau, 1.0
    return s


def observer_state(s: np.ndarray, h: int) -> ObserverState:
    """The :class:`~mobman_pin.control.observer.ObserverState` of the loop's vector ``s``."""
    f = {name: s[sl].copy() for name, sl in observer_layout(h).items()}
    M = f["M"].reshape(h, h, order="F")
    return ObserverState(f["d"], float(f["t"][0]), f["dz"], M, f["CG"], f["tau"] if f["has_tau"][0] else None)


def carried_vector(controller: Any, q: np.ndarray, dz: np.ndarray, dt: float) -> np.ndarray:
    """What the compiled loop carries (:func:`~mobman_pin.sim.engine.limit_tracing.carried_layout`)
    for ``controller`` at ``(q, ż)``: its observer's state and the torque applied over the last
    period (:meth:`~mobman_pin.control.controller.Controller.previous_torque`)."""
    h = controller.robot.h
    obs = np.zeros(0) if controller.observer is None else observer_vector(controller.observer_state, h, dt)
    return np.concatenate([obs, controller.previous_torque(q, dz)])


def restore_carried(controller: Any, s: np.ndarray) -> None:
    """``controller``'s observer state and applied torque from the loop's carried vector ``s``."""
    robot = controller.robot
    lay = carried_layout(robot.h, robot.n_act, controller.observer is not None)
    if controller.observer is not None:
        controller.observer_state = observer_state(s[lay["observer"]], robot.h)
    controller.applied = s[lay["T_prev"]].copy()


def _pointer(a: np.ndarray | None, kind: Any) -> Any:
    return None if a is None else a.ctypes.data_as(ctypes.POINTER(kind))


class LimitedRoll:
    """The compiled loop of one program and limiter: :meth:`run` fills a record of the steps.

    Record row: ``[q ż | T | T_law | active, task_error, relaxed | limit rows active (nlim) | extras]``,
    its columns named by the recorded signals (:meth:`columns`).

    Args:
        library: The compiled library (its ``mobman_limited_roll``).
        traced: The traced ``mobman_limited``.
        limiter: The numeric limiter (its box, fallback, actuation), or ``None`` (the law's torque).
        nq: Size of ``q``.
        h: Size of ``ż``.
        nx: Size of ``x = [q, ż, k, p]``.
        actuation: Without a limiter: the robot's over-actuation (``T → τ``), if it has one.
    """

    def __init__(
        self,
        library: Path,
        traced: Traced,
        limiter: QPLimiter | ScaleLimiter | None,
        nq: int,
        h: int,
        nx: int,
        actuation: OverActuation | None = None,
    ) -> None:
        self._library = library
        self._fn = self._roll_function(ctypes.CDLL(str(library)))
        #: The numeric limiter (its counters take the loop's).
        self.limiter = limiter
        oa = actuation if limiter is None else limiter.actuation
        s = traced.slots
        n, m = s["T_law"][1][0], s["u_T"][1][0]
        #: What limits the torque (``qp``'s diagnostics are in the record).
        self.mechanism = Mechanism.of(limiter)
        qp = self.mechanism is Mechanism.QP
        limits = limiter.limits if qp else ()
        self.n, self.h, self.nqh, self.nlim = n, h, nq + h, len(limits)
        self.extras = traced.extras
        n_extra = sum(k for _, k in traced.extras)
        collision = kernel_limit_of(limiter) if qp else None
        self.has_collision = collision is not None
        #: The collision limit's groups: each one's smallest distance is a column of the record.
        self.distance_names = () if collision is None else tuple(collision.groups)
        if len(self.distance_names) > MAX_COLLISION_GROUPS:
            raise ValueError(f"a collision limit has at most {MAX_COLLISION_GROUPS} groups")
        self.n_row = self.nqh + 2 * n + 3 + self.nlim + n_extra + len(self.distance_names)
        # the arrays the Spec points to, kept alive with it
        self._keep = {
            "priority": np.ascontiguousarray(traced.priority, dtype=np.int32),
            "owner": np.ascontiguousarray(traced.owner, dtype=np.int32),
            "lim": np.full(n, np.inf) if limiter is None else np.ascontiguousarray(limiter.lim, dtype=float),
            "A": None if oa is None else np.asfortranarray(oa.matrix, dtype=float),
            "internal": None if oa is None else np.asfortranarray(oa.internal, dtype=float),
        }
        k = self._keep

        at = {name: s[name][0] if name in s else 0 for name in ("P", "tau", "JMi", "b", "G", "hb")}
        first_extra = s[f"extra.{traced.extras[0][0]}"][0]  # the extras are contiguous
        at.update({name: s[name][0] if name in s else 0 for name in ("CG_a", "tau_ff", "tau_fb", "tau_N")})
        self.spec = SpecStruct(
            nx=nx, nqh=self.nqh, n=n, h=h, m=m, k=len(traced.priority), nlim=self.nlim,
            fallback=0 if limiter is None else _FALLBACK_CODE[limiter.fallback],
            priority=_pointer(k["priority"], ctypes.c_int), owner=_pointer(k["owner"], ctypes.c_int),
            lim=_pointer(k["lim"], ctypes.c_double), A=_pointer(k["A"], ctypes.c_double),
            internal=_pointer(k["internal"], ctypes.c_double), internal_weight=INTERNAL_FORCE_WEIGHT,
            o_Tlaw=s["T_law"][0], o_P=at["P"], o_tau=at["tau"], o_JMi=at["JMi"], o_b=at["b"], o_G=at["G"],
            o_hb=at["hb"], o_Minv=s["Minv"][0], o_CG=s["CG"][0], o_J=s["J"][0], o_Jdz=s["Jdot_dz"][0],
            o_uT=s["u_T"][0], o_extra=first_extra, n_extra=n_extra, n_out=traced.size, n_row=self.n_row,
            n_obs=traced.n_obs, o_obs=s["observer_next"][0], o_CGp=s["CG_plant"][0],
            mechanism=self.mechanism.value, o_CGa=at["CG_a"], o_ff=at["tau_ff"], o_fb=at["tau_fb"],
            o_N=at["tau_N"], o_obs_tau=observer_layout(h)["tau"].start,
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

    @staticmethod
    def _roll_function(lib: ctypes.CDLL) -> Any:
        fn = lib.mobman_limited_roll
        fn.restype = ctypes.c_int
        fn.argtypes = [
            ctypes.POINTER(SpecStruct),
            ctypes.POINTER(ctypes.c_double),
            ctypes.POINTER(ctypes.c_double),
            ctypes.c_int,
            ctypes.c_int,
            ctypes.POINTER(ctypes.c_double),
            ctypes.POINTER(ctypes.c_int),
            ctypes.POINTER(ctypes.c_int),
        ]
        return fn

    def set_plant_step(self, address: int | None, context: int | None) -> None:
        """Step another plant in place of the ideal one: a C function ``int step(void *context,
        const double *T, double *x)`` that updates ``x``'s ``(q, ż)`` under the actuators'
        torques and returns 0, or not 0 if it failed (:attr:`RollStatus.PLANT_FAILED`); ``None``:
        the ideal plant again. The loop then holds Python's lock (the plant may call back into
        Python: MuJoCo's warning handler)."""
        self.spec.plant_step, self.spec.plant_ctx = address, context
        self._fn = self._roll_function((ctypes.CDLL if address is None else ctypes.PyDLL)(str(self._library)))

    def set_plant(self, p_plant: np.ndarray) -> None:
        """Step a plant that is not the controller's model: its parameter vector (its inertias);
        the library must hold ``mobman_plant_own`` (``load_program(..., plant_own=True)``)."""
        self._keep["p_plant"] = np.ascontiguousarray(p_plant, dtype=float)
        self.spec.p_plant = _pointer(self._keep["p_plant"], ctypes.c_double)
        self.spec.n_p = self._keep["p_plant"].size

    def _collision_struct(self, limit: Any, joints: tuple[int, ...]) -> CollisionStruct:
        bodies, hulls = limit.bodies, limit.hull_vertices()
        (centre, radius), (pa, pb, dmin) = limit.spheres, limit.pair_table
        box_centre, box_axes, box_half = limit.boxes
        npts = np.array([len(v) for v in hulls], dtype=np.int32)
        # each body's vertices' neighbours: a block of n + 1 starts into one list, body after body
        neighbours = [nbrs for body in limit.hull_neighbours() for nbrs in (*body, None)]
        starts = np.cumsum([0] + [len(n or ()) for n in neighbours])[:-1]
        arrays = {
            "slot": np.array([joints.index(int(b.joint)) for b in bodies], dtype=np.int32),
            "offset": np.concatenate([[0], np.cumsum(npts)[:-1]]).astype(np.int32),
            "points": np.ascontiguousarray(np.vstack(hulls), dtype=float),
            "nb_start": np.ascontiguousarray(starts, dtype=np.int32),
            "nb": np.array([j for n in neighbours for j in (n or ())], dtype=np.int32),
            "centre": np.ascontiguousarray(centre, dtype=float),
            "radius": np.ascontiguousarray(radius, dtype=float),
            "box_centre": np.ascontiguousarray(box_centre, dtype=float),
            "box_axes": np.ascontiguousarray(
                box_axes.transpose(0, 2, 1), dtype=float
            ),  # each axis contiguous
            "box_half": np.ascontiguousarray(box_half, dtype=float),
            "pair_a": np.ascontiguousarray(pa, dtype=np.int32),
            "pair_b": np.ascontiguousarray(pb, dtype=np.int32),
            "dmin": np.ascontiguousarray(dmin, dtype=float),
            "pair_group": np.ascontiguousarray(limit.pair_groups, dtype=np.int32),
            "warm": np.zeros(7 * len(limit.pairs), dtype=np.int32),  # csrc/collision.c's WARM
            "dir": np.zeros(3 * len(limit.pairs)),
            "centre_w": np.zeros(3 * len(bodies)),
        }
        self._keep["collision"] = arrays
        ptr = {
            k: _pointer(v, ctypes.c_int if v.dtype == np.int32 else ctypes.c_double)
            for k, v in arrays.items()
        }
        return CollisionStruct(
            len(bodies), len(limit.pairs), **ptr, activation=limit.activation, alpha=1.0 / BARRIER_TIME,
            n_groups=len(limit.groups),
        )  # fmt: skip

    def run(
        self, x: np.ndarray, obs: np.ndarray, steps: int, plant_last: bool
    ) -> tuple[np.ndarray, RollStatus, int]:
        """Up to ``steps`` steps from ``x`` and the carried state ``obs`` (:func:`carried_vector`;
        both updated in place to the state reached).

        Returns:
            The record (recorded steps × row), why it stopped, and the steps whose stack the
            fallback ``clip`` dropped.
        """
        for a in (x, obs):
            if not (a.flags.c_contiguous and a.dtype == float):
                raise MobmanError("the state of the compiled loop must be a contiguous float array")
        if obs.size != self.spec.n_obs + self.n:
            raise MobmanError(
                f"the compiled loop carries {self.spec.n_obs + self.n} numbers (the observer's state and "
                f"the last torque), got {obs.size}"
            )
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
        """The record's columns by name: the recorded signals'
        (:data:`~mobman_pin.sim.step_record.STEP_SIGNALS`), then the diagnostics'."""
        n, c, nq = self.n, self.nqh, self.nqh - self.h
        out = {"q": slice(0, nq), "dz": slice(nq, c), "tau": slice(c, c + n)}
        out["tau_unlimited"] = slice(c + n, c + 2 * n)
        c += 2 * n
        out.update(limit_active=slice(c, c + 1), task_error=slice(c + 1, c + 2), relaxed=slice(c + 2, c + 3))
        c += 3
        out["rows_active"] = slice(c, c + self.nlim)
        c += self.nlim
        for name, size in self.extras:
            out[name] = slice(c, c + size)
            c += size
        for name in self.distance_names:  # the collision groups' smallest distances
            out[name] = slice(c, c + 1)
            c += 1
        return out


def roll_limited(
    loaded: Any,
    x0: np.ndarray,
    obs0: np.ndarray,
    n: int,
    dt: float,
    record: Any,
    tick: Any,
    python_step: Any,
    plant_error: Any = None,
    bad_torque: Any = None,
) -> np.ndarray:
    """Run ``n`` control steps of the compiled limited loop (``loaded.roll``, a
    :class:`~mobman_pin.sim.engine.loading.Loaded`) from ``x0 = [q, ż, 0, p]`` and the carried
    state ``obs0`` (:func:`carried_vector`), :data:`CHUNK` steps per
    call, filling ``record`` (``record.n`` counts the rows filled) and calling ``tick(steps)``. A
    step the loop defers is run by ``python_step(i, x, obs)`` (the Python limiter between the
    compiled command and plant), which records it and returns the state and carried state
    after it. Returns the last carried state.

    Raises:
        SimulationError: If the torque or the state becomes non-finite (with its time), or
            ``plant_error()`` if the loop's plant (:meth:`LimitedRoll.set_plant_step`) failed;
            the rows before it are recorded. A non-finite torque's is
            ``bad_torque(t, q, ż, obs)`` if given.
    """

    r = loaded.roll
    cols = r.columns()
    x = np.array(x0, dtype=float)
    obs = np.ascontiguousarray(obs0, dtype=float).copy()
    i = 0
    qp = r.mechanism is Mechanism.QP
    mechanism = (("limit_relaxed", "relaxed", True), ("limit_rows_active", "rows_active", False))
    diagnostics = {  # the record's diagnostics of the loop's columns
        name: cols[col].start if scalar else cols[col]
        for name, col, scalar in (
            *(mechanism if qp else ()),  # the qp mechanism's
            *((name, name, True) for name in r.distance_names),
            ("disturbance", "disturbance", False),
        )
        if col in cols
    }
    for name in ("limit_relaxed", "limit_rows_active") if qp else ():  # (recorded even for no step)
        record.diagnostics.setdefault(name, [])
    while i < n:
        c = min(CHUNK, n - i)
        rows, status, clipped = r.run(x, obs, c, plant_last=i + c < n)
        k = len(rows)
        s = slice(i, i + k)
        values = {sig.name: rows[:, cols[sig.name]] for sig in STEP_SIGNALS}
        values["limit_active"] = values["limit_active"] != 0.0
        record.fill(s, values)
        record.fill_diagnostics(rows, diagnostics)
        if clipped:
            r.limiter.traction_fallbacks += clipped
        record.n = i = i + k
        tick(k)
        if status is RollStatus.DEFER:
            x, obs = python_step(i, x, obs)
            record.n = i = i + 1
            tick(1)
        elif status is RollStatus.BAD_TORQUE:
            if bad_torque is None:
                raise SimulationError.non_finite_torque(i * dt)
            nq = r.nqh - r.h
            raise bad_torque(i * dt, x[:nq], x[nq : r.nqh], obs)
        elif status is RollStatus.BAD_STATE:
            raise SimulationError.non_finite_state(i * dt, i, n - 1)
        elif status is RollStatus.PLANT_FAILED:
            raise plant_error()
    return obs
