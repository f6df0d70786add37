"""Tracing the limiter for the compiled loop (:mod:`~mobman_pin.sim.engine.limited_loop`):
``mobman_limited(x, s)``, the data the C loop's limiter needs at a step, from the very parts the
reference runs — the law's torque, the QPs' metric, ``J M⁻¹``, the stack's normalized rows,
the joints' motions a loop kernel needs, ``scale``'s allocated parts, and the observer's update on
its carried state — and what can be traced (:func:`not_compiled_because`) and what its graph bakes
in (:func:`limiter_key`).

Every limit of the stack comes through one door, :func:`traced_rows`: its own ``rows(step)``
called on a symbolic :class:`~mobman_pin.control.limits.LimiterInput` (its fields CasADi ``SX``,
its ``model`` a :class:`~mobman_pin.model.step_model.SymbolicStepModel`); a limit written with
NumPy's operators and functions (``@``, ``np.vstack``, ``np.array``), which CasADi's matrices do not
mix with, is called again on the same step as NumPy arrays of ``SX`` scalars. A limit whose rows
the C loop computes itself declares its ``loop_kernel``
(:class:`~mobman_pin.control.constraint_stack.LoopKernel`); the engine knows kernels, never the
types of limits."""

from __future__ import annotations

import hashlib
import types
from enum import Enum
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from ...control.constraint_stack import LoopKernel, Rows, stack
from ...control.limits import LimiterInput, QPLimiter, QPSolver, ScaleLimiter
from ...control.observer import DisturbanceObserver, ObserverState
from ...control.redundancy import torque_metric
from ...control.task_space import LawTerms
from ...model.step_model import FrameMotion
from ...model.symbolic import SymbolicRobot, structure_key
from ..step_record import command_signals
from .tracing import Layout, UntraceableError, flat, no_numbers, refuse_state, state_of

__all__ = [
    "Traced",
    "carried_layout",
    "check_limit",
    "kernel_limit_of",
    "limiter_key",
    "not_compiled_because",
    "observer_layout",
    "symbolic_step",
    "trace_limited",
    "traced_rows",
]


def not_compiled_because(controller: Any) -> str | None:
    """Why ``controller``'s limiter (and observer) cannot run inside the compiled loop (``None``:
    they can; no limiter: the law's torque). Each limit of a ``qp`` stack is traced once on fresh
    symbols and its traced rows checked against its own numeric rows at a random state
    (:func:`check_limit`; the verdict is kept per limit and robot structure)."""
    limiter, observer = controller.limiter, controller.observer
    if observer is not None and type(observer) is not DisturbanceObserver:
        return f"the observer is a {type(observer).__name__}"
    if limiter is None or type(limiter) is ScaleLimiter:
        return None
    if not isinstance(limiter, QPLimiter):
        return f"the limiter is a {type(limiter).__name__}, not the qp or the scale mechanism"
    if limiter.solver is not QPSolver.QUADPROG:
        return f"qp_solver={limiter.solver.value!r} (the compiled loop solves quadprog's QPs)"
    kernels = [lim for lim in limiter.limits if _kernel(lim) is not None]
    if len(kernels) > 1:
        return f"the {kernels[1].name} limit needs a second loop kernel (the loop runs one)"
    for limit in limiter.limits:
        if _kernel(limit) is None:
            why = check_limit(limit, controller.robot, controller.task_dim, limiter.actuation)
            if why is not None:
                return why
    return None


_VERDICTS: dict[tuple, str | None] = {}


def _kernel(limit: Any) -> LoopKernel | None:
    """The loop kernel that computes ``limit``'s rows in C, or ``None`` (its rows are traced)."""
    return getattr(limit, "loop_kernel", None)


def check_limit(limit: Any, robot: Any, task_dim: int, actuation: Any = None) -> str | None:
    """Why ``limit`` cannot be compiled for ``robot`` (``None``: it can): its rows traced on fresh
    symbols (:func:`traced_rows`) must equal its numeric rows at a random state (``M`` random
    symmetric positive definite, ``M⁻¹`` its inverse, the rest random) to 1e-8 — a limit whose
    NumPy code means something else on CasADi's matrices is refused, never run wrong."""
    key = (limit_key(limit), structure_key(robot), task_dim)
    if key in _VERDICTS:
        return _VERDICTS[key]
    symbols = _fresh_symbols(robot, task_dim)
    li = symbolic_step(robot, task_dim, symbols)
    try:
        G, h = traced_rows(limit, li, actuation)
        verdict = _same_as_numeric(limit, robot, symbols, G, h)
    except UntraceableError as exc:
        verdict = str(exc)
    _VERDICTS[key] = verdict
    return verdict


def _fresh_symbols(robot: Any, m: int) -> dict[str, Any]:
    h, sym = robot.h, ca.SX.sym
    shapes = {
        "t": (1, 1), "q": (robot.nq, 1), "dz": (h, 1), "tau": (h, 1), "A_T": (h, m), "A_N": (h, h),
        "b": (h, 1), "ddx_d": (m, 1), "feedback": (m, 1), "u_N": (h, 1), "M": (h, h), "Minv": (h, h),
        "CG": (h, 1), "J": (m, h), "Jdot_dz": (m, 1), "tau_prev": (robot.n_act, 1),
    }  # fmt: skip
    return {k: sym(k, *shape) for k, shape in shapes.items()}


def symbolic_step(robot: Any, task_dim: int, symbols: dict[str, Any] | None = None) -> LimiterInput:
    """A :class:`~mobman_pin.control.limits.LimiterInput` of fresh ``SX`` symbols for ``robot``
    (its model the symbolic robot's): what a limit is traced on when the engine asks whether it
    can be."""
    s = _fresh_symbols(robot, task_dim) if symbols is None else symbols
    terms = LawTerms(s["A_T"], s["A_N"], s["b"])
    model = SymbolicRobot(robot).step_model(s["q"], s["dz"])
    fields = {k: v for k, v in s.items() if k not in LawTerms._fields}
    return LimiterInput(terms=terms, model=model, **fields)


def _same_as_numeric(limit: Any, robot: Any, symbols: dict[str, Any], G: Any, h: Any) -> str | None:
    """``None`` if the traced rows ``(G, h)`` equal ``limit.rows`` on the numeric robot at three
    random states (times in [0, 20] s), else what differs."""
    f = ca.Function("rows", list(symbols.values()), [G, h])
    name = getattr(limit, "name", type(limit).__name__)
    for seed in range(3):
        rng = np.random.default_rng(seed)
        values = {k: rng.uniform(-1.0, 1.0, v.shape) for k, v in symbols.items()}
        B = values["M"]
        values["M"] = B @ B.T + robot.h * np.eye(robot.h)
        values["Minv"] = np.linalg.inv(values["M"])
        values["t"] = rng.uniform(0.0, 20.0, (1, 1))
        G_sym, h_sym = (np.array(v) for v in f(*values.values()))
        given = {
            k: (float(v[0, 0]) if k == "t" else v[:, 0] if v.shape[1] == 1 else v) for k, v in values.items()
        }
        terms = LawTerms(given.pop("A_T"), given.pop("A_N"), given.pop("b"))
        step = LimiterInput(terms=terms, model=robot.step_model(given["q"], given["dz"]), **given)
        try:
            G_num, h_num = (np.asarray(x, dtype=float) for x in limit.rows(step))
        except Exception as exc:
            return f"the {name!r} limit's rows failed on a numeric step: {type(exc).__name__}: {exc}"
        h_num = h_num.ravel()
        if G_num.shape != G_sym.shape or h_num.shape != h_sym[:, 0].shape:
            return (
                f"the {name!r} limit's traced rows (G {G_sym.shape}) are not its numeric rows "
                f"(G {G_num.shape}): its code means something else on CasADi expressions"
            )
        scale = 1.0 + max(np.abs(G_num).max(initial=0.0), np.abs(h_num).max(initial=0.0))
        err = max(np.abs(G_num - G_sym).max(initial=0.0), np.abs(h_num - h_sym[:, 0]).max(initial=0.0))
        if not err <= 1e-8 * scale:
            return (
                f"the {name!r} limit's traced rows differ from its numeric rows by {err:.3g} at a "
                "random state: its code means something else on CasADi expressions"
            )
    return None


def _elements(x: Any) -> Any:
    """An ``SX`` matrix as a NumPy object array of its ``SX`` scalars ((n,) for a column)."""
    if not isinstance(x, (ca.SX, ca.DM)):
        return x
    x = ca.SX(x)
    r, c = x.shape
    out = np.empty((r,) if c == 1 else (r, c), dtype=object)
    for i in range(r):
        for j in range(c):
            out[(i,) if c == 1 else (i, j)] = x[i, j]
    return out


class _ElementModel:
    """A symbolic step model whose answers are object arrays (:func:`_elements`)."""

    def __init__(self, model: Any) -> None:
        self._model = model

    def frame(self, name: str) -> FrameMotion:
        return FrameMotion(*(_elements(v) for v in self._model.frame(name)))

    def floor_wrench(self) -> tuple[Any, Any]:
        return tuple(_elements(v) for v in self._model.floor_wrench())


def _element_step(li: LimiterInput) -> LimiterInput:
    fields = {k: _elements(v) for k, v in li._asdict().items() if k not in ("t", "terms", "model")}
    terms = LawTerms(*(_elements(v) for v in li.terms))
    return LimiterInput(t=li.t, terms=terms, model=_ElementModel(li.model), **fields)


def _as_sx(x: Any, what: str) -> Any:
    """A limit's ``G`` or ``h`` as an ``SX`` matrix (a column for a vector)."""
    if isinstance(x, ca.SX):
        return x
    if isinstance(x, ca.DM):
        return ca.SX(x)
    a = np.asarray(x)
    if a.ndim not in (1, 2):
        raise TypeError(f"its {what} has {a.ndim} dimensions")
    if a.dtype != object:
        return ca.SX(ca.DM(a.astype(float).reshape(a.shape[0], -1) if a.ndim == 2 else a.astype(float)))
    if a.ndim == 1:
        return ca.vertcat(*(ca.SX(e) for e in a)) if a.size else ca.SX(0, 1)
    if a.shape[0] == 0:
        return ca.SX(0, a.shape[1])
    return ca.vertcat(*(ca.horzcat(*(ca.SX(e) for e in row)) for row in a))


def traced_rows(limit: Any, li: LimiterInput, actuation: Any = None) -> Rows:
    """``limit.rows`` on the symbolic step ``li`` as ``SX`` rows ``(G (k, n), h (k, 1))``.

    Raises:
        UntraceableError: If its rows do not work on CasADi expressions (a branch on a number, a
            NumPy function with no symbolic form, LAPACK), are not of the step's shape, or it keeps
            state in ``self`` (the message names the limit).
    """
    name = getattr(limit, "name", type(limit).__name__)
    before = state_of(limit)
    try:
        with no_numbers():
            try:
                G, h = limit.rows(li)
                G, h = _as_sx(G, "G"), _as_sx(h, "h")
            except Exception:  # written with NumPy: its operators on arrays of SX scalars
                G, h = limit.rows(_element_step(li))
                G, h = _as_sx(G, "G"), _as_sx(h, "h")
    except UntraceableError:
        raise
    except Exception as exc:
        raise UntraceableError(
            f"the {name!r} limit ({type(limit).__name__}.rows) cannot be compiled: "
            f"{type(exc).__name__}: {str(exc).strip().splitlines()[-1] if str(exc).strip() else ''}"
        ) from exc
    refuse_state(f"{name!r} limit", limit, before)
    in_t = actuation is not None and getattr(limit, "in_actuators", False)
    n = actuation.matrix.shape[1] if in_t else li.tau.shape[0]
    if G.shape[1] != n or h.shape != (G.shape[0], 1):
        raise UntraceableError(
            f"the {name!r} limit's rows have shapes G {G.shape}, h {h.shape}; expected G (k, {n}) and h (k,)"
        )
    return Rows(G, h)


def _code_bytes(code: types.CodeType) -> bytes:
    """A code object's bytecode and constants, its nested code objects (comprehensions, lambdas)
    by their own: never their ``repr``, which holds a memory address that differs in every process."""
    parts = [code.co_code]
    for c in code.co_consts:
        parts.append(_code_bytes(c) if isinstance(c, types.CodeType) else repr(c).encode())
    return b"\0".join(parts)


def _code_key(obj: Any) -> tuple:
    """What a limit's class computes its rows with (so that a changed ``rows`` is a new graph)."""
    rows = getattr(type(obj), "rows", None)
    code = getattr(rows, "__code__", None)
    if code is None:
        return ()
    return (hashlib.sha256(_code_bytes(code)).hexdigest()[:16],)


def limit_key(obj: Any) -> tuple:
    """The numbers a limit bakes into a traced graph: its class, its ``rows``' code and its array,
    number and enum attributes."""
    out = []
    for k, v in sorted(vars(obj).items()):
        if isinstance(v, np.ndarray):
            out.append((k, v.shape, v.tobytes()))
        elif v is None or isinstance(v, (bool, int, float, str, Enum)):
            out.append((k, v))
        elif isinstance(v, tuple) and all(isinstance(x, (int, float, str)) for x in v):
            out.append((k, v))
    return (type(obj).__module__, type(obj).__qualname__, *_code_key(obj), tuple(out))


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
        tuple(limit_key(limit) for limit in limiter.limits),
    )


class _KernelRows:
    """A limit whose rows the C loop's kernel computes: no traced rows, its place in the stack kept."""

    def __init__(self, limit: Any) -> None:
        self.name, self.priority = limit.name, limit.priority

    @staticmethod
    def rows(step) -> tuple:
        return np.zeros((0, step.tau.shape[0])), np.zeros(0)


class _TracedLimit:
    """A limit's rows traced once (:func:`traced_rows`), for :func:`~mobman_pin.control.
    constraint_stack.stack`."""

    def __init__(self, limit: Any, rows: Rows) -> None:
        self.name, self.priority, self._rows = limit.name, limit.priority, rows
        self.in_actuators = getattr(limit, "in_actuators", False)

    def rows(self, step) -> Rows:
        return self._rows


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


def carried_layout(h: int, n: int, observer: bool) -> dict[str, slice]:
    """What the compiled loop carries from step to step, ``s = [observer's state | T_prev]``: the
    observer's (:func:`observer_layout`, empty without one), then the actuators' torques applied
    over the last period (n,), which the loop's C writes after each step."""
    n_obs = observer_layout(h)["t"].stop if observer else 0
    return {"observer": slice(0, n_obs), "T_prev": slice(n_obs, n_obs + n)}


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
    traced = tuple(
        _KernelRows(limit)
        if _kernel(limit) is not None
        else _TracedLimit(limit, traced_rows(limit, li, limiter.actuation))
        for limit in limiter.limits
    )
    rows = stack(traced, li, A)
    kernel = kernel_limit_of(limiter)
    joints = () if kernel is None else tuple(sorted({int(b.joint) for b in kernel.bodies}))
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
    observer: Any = None,
) -> Traced:
    """``mobman_limited(x, s)`` from the traced step's limiter input ``li`` (before any
    compensation) and command; ``s`` is what the loop carries (:func:`carried_layout`: the
    observer's state, then the last torque, the step's ``tau_prev``). Without a limiter: the law's
    torque and the loop's record only."""
    h, n = li.M.shape[0], sym_robot.n_act
    lay = carried_layout(h, n, observer is not None)
    s = ca.SX.sym("carried", lay["T_prev"].stop)
    n_obs = lay["observer"].stop
    CG_plant = li.CG
    li = li._replace(tau_prev=s[lay["T_prev"]])
    if observer is not None:
        li, d_new, s_next = _observe(observer, li, s[lay["observer"]])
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


def kernel_limit_of(limiter: QPLimiter) -> Any:
    """The limit of ``limiter``'s stack whose rows the loop's kernel computes
    (:class:`~mobman_pin.control.constraint_stack.LoopKernel`), or ``None``."""
    return next((lim for lim in limiter.limits if _kernel(lim) is LoopKernel.CONVEX_PAIRS), None)
