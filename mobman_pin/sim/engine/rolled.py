"""The fast engine's loaded program as the simulator's parts: the rolled loop (the whole closed
loop in compiled calls, :data:`CHUNK` steps each), the ideal model's floor wrenches, and the
controller and plant on the compiled ``command`` and ``plant`` (the Python loop around a numeric
limiter)."""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from ...control.controller import Command, Controller, ControlOutput, apply_limiter
from ...control.limits import LimiterInput
from ...control.task_space import LawTerms
from ...errors import ConfigError, SimulationError
from ...model.robot import MobileManipulator
from .limited_loop import CHUNK
from .loading import Loaded
from .program import COMMAND_INPUT

__all__ = ["CHUNK", "FastController", "FastPlant", "floor_wrenches", "roll"]

_ROLLS: dict[tuple, Any] = {}


def _first_bad(tau: np.ndarray, states: np.ndarray) -> tuple[int, str] | None:
    """The first step whose torque (``"tau"``) or following state (``"state"``) is not finite."""
    bad_tau = ~np.isfinite(tau).all(axis=0)
    bad_x = ~np.isfinite(states).all(axis=0)
    if not (bad_tau.any() or bad_x.any()):
        return None
    jt = int(np.argmax(bad_tau)) if bad_tau.any() else math.inf
    jx = int(np.argmax(bad_x)) if bad_x.any() else math.inf
    return (int(jt), "tau") if jt <= jx else (int(jx), "state")


def roll(
    loaded: Loaded, x0: np.ndarray, n: int, dt: float, record: Any, tick: Any, bad_torque: Any = None
) -> None:
    """Run ``n`` control steps of ``loaded.step`` from ``x0 = [q, ż, 0, p]`` in calls of
    :data:`CHUNK` steps, filling ``record`` (the simulator's recorder; ``record.n`` counts the rows
    filled) and calling ``tick(steps)``.

    Raises:
        SimulationError: If the torque or the state becomes non-finite (with its time); the rows
            before it are recorded. A non-finite torque's is ``bad_torque(t, q, ż)`` if given.
    """
    prog = loaded.program
    nq, h = prog.nq, prog.h
    lay = prog.row.slots
    x = np.asarray(x0, dtype=float)
    i = 0
    while i < n:
        c = min(CHUNK, n - i)
        key = (id(loaded.step), c)
        r = _ROLLS.get(key)
        if r is None or r.step is not loaded.step:  # (an id is reused once its function is gone)
            r = _ROLLS[key] = _Roll(loaded.step, c)
        r.x[:] = x
        r.run()
        X, rows = r.X.T, r.rows.T  # (nx, c) and (nrow, c) views of the column-major outputs
        before = np.column_stack([x[: nq + h], X[: nq + h, : c - 1]])
        tau = rows[lay["tau"][0] : lay["tau"][0] + lay["tau"][1][0]]
        after = X[: nq + h]
        bad = _first_bad(tau, after if i + c < n else after[:, : c - 1])
        good = c if bad is None else bad[0] + (bad[1] == "state")  # rows whose state and torque are finite
        values = {"q": before[:nq, :good].T, "dz": before[nq:, :good].T}
        for name, (off, shape) in lay.items():  # the row's signals, by name (a limiter's: none)
            values[name] = rows[off : off + math.prod(shape), :good].T
        values["tau_unlimited"] = values["tau"]
        if record.floor_wrench is None:
            values.pop("floor_wrench", None)
        record.fill(slice(i, i + good), values)
        record.n = i + good
        if bad is not None:
            j, what = bad
            t = (i + j) * dt
            if what == "tau":
                if bad_torque is None:
                    raise SimulationError.non_finite_torque(t)
                raise bad_torque(t, before[:nq, j], before[nq:, j])
            raise SimulationError.non_finite_state(t + dt, i + j + 1, n - 1)
        x = X[:, c - 1].copy()
        i += c
        tick(c)


def floor_wrenches(
    loaded: Loaded, q: np.ndarray, dz: np.ndarray, tau: np.ndarray, p: np.ndarray
) -> np.ndarray:
    """The ideal model's floor wrench (N, 6) at each recorded ``(q, ż, τ)``, :data:`CHUNK` steps
    per buffered call of the mapped ``ground`` function."""
    n, nz = len(q), q.shape[1] + dz.shape[1]
    key = (id(loaded.ground), "ground")
    hit = _ROLLS.get(key)
    if hit is None or hit[0] is not loaded.ground:
        f = loaded.ground.map(CHUNK)
        X, T, W = np.zeros((CHUNK, f.size1_in(0))), np.zeros((CHUNK, f.size1_in(1))), np.zeros((CHUNK, 6))
        buf, run = f.buffer()
        for i, a in enumerate((X, T)):
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(W))
        hit = _ROLLS[key] = (loaded.ground, (buf, run, X, T, W))
    _, (_, run, X, T, W) = hit
    X[:, nz + 1 :] = p
    out = np.empty((n, 6))
    for i in range(0, n, CHUNK):
        c = min(CHUNK, n - i)
        X[:c, : q.shape[1]], X[:c, q.shape[1] : nz], T[:c] = q[i : i + c], dz[i : i + c], tau[i : i + c]
        run()
        out[i : i + c] = W[:c]
    return out


class _Roll:
    """``c`` steps in one buffered call: the input ``x`` and the outputs, preallocated."""

    def __init__(self, step: ca.Function, c: int) -> None:
        self.step = step
        f = self.f = step.mapaccum(f"roll{c}", c)
        self.x = np.zeros(f.nnz_in(0))
        self.X = np.zeros((c, f.size1_out(0)))  # row k: column k of the (nx, c) output
        self.rows = np.zeros((c, f.size1_out(1)))
        self.buf, self.run = f.buffer()
        self.buf.set_arg(0, memoryview(self.x))
        self.buf.set_res(0, memoryview(self.X))
        self.buf.set_res(1, memoryview(self.rows))


class FastController:
    """The fast engine's ``command`` in the simulator's loop, with the controller's own limiter
    (a Python call) between it and the plant. It has the controller's ``step``, ``reset``,
    ``reference`` and ``robot``.

    Args:
        controller: The numeric controller (its limiter and :meth:`Controller.output` are used).
        loaded: Its loaded program.
        p: The parameter vector.
    """

    def __init__(self, controller: Controller, loaded: Loaded, p: np.ndarray) -> None:
        prog = loaded.program
        self._controller = controller
        #: The numeric controller whose command this runs (its limiter, observer and output).
        self.numeric = controller
        self.robot: MobileManipulator = controller.robot
        self.reference = controller.reference
        self.limiter = controller.limiter
        self.observer = controller.observer
        self._nq, self._h = prog.nq, prog.h
        self._dt = float(prog.params.unpack(p)["dt"])
        self._x = np.concatenate([np.zeros(prog.nq + prog.h + 1), p])
        self._out = np.zeros(prog.outputs.size)
        self._layout = prog.outputs
        self._buf, self._run = loaded.command.buffer()
        self._buf.set_arg(0, memoryview(self._x))
        self._buf.set_res(0, memoryview(self._out))
        # Views of the output buffer, made once: each call of the command refreshes them.
        self._views = self._layout.unpack(self._out)
        self._terms = LawTerms(**{name: self._views[name] for name in LawTerms._fields})
        self._damping = self._layout.slots["damping"][0]

    def reset(self) -> None:
        self._controller.reset()

    @property
    def observer_state(self):
        """The numeric controller's observer state (``None`` without an observer)."""
        return self._controller.observer_state

    def step(self, t: float, q: np.ndarray, dz: np.ndarray) -> ControlOutput:
        """The controller's step; its arrays are views of one buffer, valid until the next step
        (the simulator records them at once)."""
        nq, h, x = self._nq, self._h, self._x
        x[:nq], x[nq : nq + h], x[nq + h] = q, dz, round(t / self._dt)
        self._run()
        o, e = self._views, self._views["platform_e"]
        li = LimiterInput(
            t=t,
            q=q,
            dz=dz,
            terms=self._terms,
            model=self._controller.robot.step_model(q, dz),
            **{name: o[name] for name in COMMAND_INPUT},
        )
        li = self._controller.with_previous_torque(self._controller.observe(li))
        c = Command(
            li,
            o["u_T"],
            o["ee"],
            o["ee_error"],
            o["ee_rate_error"],
            (e[0], e[1], e[2]),
            self._out[self._damping],
        )
        tau, active = apply_limiter(self.limiter, li, self.robot)
        out = self._controller.output(c, tau, active)
        self._controller.remember(out)
        return out


class FastPlant:
    """The ideal plant (RK4 on the reduced dynamics) as the fast engine's ``plant`` function.

    Args:
        robot: The robot (for :meth:`step` without a prediction).
        loaded: The loaded program.
        p: The parameter vector (its ``dt`` is the step length).
    """

    def __init__(self, robot: MobileManipulator, loaded: Loaded, p: np.ndarray) -> None:
        prog = loaded.program
        self.robot = robot
        self._nq, self._h = prog.nq, prog.h
        self._dt = float(prog.params.unpack(p)["dt"])
        self._x = np.concatenate([np.zeros(prog.nq + prog.h + 1), p])
        self._tau, self._ddz = np.zeros(robot.n_act), np.zeros(prog.h)
        self._next = np.zeros(prog.nq + prog.h)
        self._buf, self._run = loaded.plant.buffer()
        for i, a in enumerate((self._x, self._tau, self._ddz)):
            self._buf.set_arg(i, memoryview(a))
        self._buf.set_res(0, memoryview(self._next))

    def reset(self, q: np.ndarray, dz: np.ndarray) -> None:
        self._x[: self._nq] = q
        self._x[self._nq : self._nq + self._h] = dz

    def step(self, tau: np.ndarray, dt: float) -> None:
        q, dz = self.state()
        M, CG = self.robot.mass_and_bias(q, dz)
        self.step_predicted(tau, dt, np.linalg.solve(M, self.robot.generalized_force(tau) - CG))

    def step_predicted(self, tau: np.ndarray, dt: float, ddz: np.ndarray) -> None:
        if dt != self._dt:
            raise ConfigError(f"this plant was compiled for dt = {self._dt} s, got dt = {dt} s")
        self._tau[:], self._ddz[:] = tau, ddz
        self._run()
        self._x[: self._nq + self._h] = self._next

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        nq, h = self._nq, self._h
        return self._x[:nq].copy(), self._x[nq : nq + h].copy()
