"""Running a scenario on the fast engine: the program for a controller (memoized per process and
compiled once per structure), the rolled loop, and the Python loop around a numeric limiter."""

from __future__ import annotations

import math
import os
import time
import warnings
from enum import Enum
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from ...control.controller import Command, Controller, ControlOutput, apply_limiter
from ...control.limits import LimiterInput
from ...control.task_space import LawTerms
from ...errors import ConfigError, MobmanWarning, SimulationError
from ...model.robot import MobileManipulator
from ...model.symbolic import structure_key
from ...validation import parse_enum
from . import first_run, program_cache
from .compiler import (
    CompileError,
    UntrustedCacheError,
    compile_in_background,
    compiled_functions,
    find_compiler,
    is_cached,
)
from .limited import SOURCES, LimitedRoll
from .program import COMMAND_INPUT, TRACED_PARTS, NotStoredError, Program, UntraceableError, build_program

__all__ = [
    "CHUNK",
    "ENGINES",
    "Engine",
    "EngineFallbackWarning",
    "FastController",
    "FastPlant",
    "Loaded",
    "default_engine",
    "fallback_warning",
    "floor_wrenches",
    "load_program",
    "load_seconds",
    "new_structure",
    "program_key",
    "roll",
]

#: Steps per call of the rolled loop (the progress bar and the divergence check run between calls).
CHUNK = 1000


class Engine(str, Enum):
    """How :func:`mobman_pin.simulate` runs the closed loop."""

    #: compiled C if a C compiler is found, else the CasADi VM (the default); a new structure's
    #: first run on the reference while a child traces and compiles it (first_run)
    FAST = "fast"
    COMPILED = "compiled"  #: generated C, compiled once per robot and controller structure, cached
    VM = "vm"  #: the same symbolic step on CasADi's virtual machine (no compiler needed)
    REFERENCE = "reference"  #: Pinocchio and NumPy, part by part: the oracle


#: Names of the engines.
ENGINES: tuple[str, ...] = tuple(e.value for e in Engine)


def default_engine() -> Engine:
    """The engine of a run that names none: ``$MOBMAN_PIN_ENGINE`` if set, else ``fast``.

    Raises:
        ConfigError: If the variable names no engine.
    """
    name = os.environ.get("MOBMAN_PIN_ENGINE")
    return Engine.FAST if not name else parse_enum(Engine, name, "MOBMAN_PIN_ENGINE")


class EngineFallbackWarning(MobmanWarning):
    """``engine="fast"`` fell back: to the reference engine (a part it cannot trace), or to the VM
    (the C compiler failed)."""


class Loaded(NamedTuple):
    """A program ready to run: its functions on one backend, that backend's name, and the
    compiled limited loop (:class:`~mobman_pin.sim.engine.limited.LimitedRoll`) if the run has one."""

    program: Program
    step: ca.Function
    command: ca.Function
    plant: ca.Function
    ground: ca.Function | None
    backend: Engine
    roll: LimitedRoll | None = None


_PROGRAMS: dict[Any, Program] = {}
#: What each program held when it was last kept on disk (by its id; programs live in _PROGRAMS).
_STORED: dict[int, tuple] = {}
_LOADED: dict[tuple, tuple[Program, tuple[ca.Function, ...]]] = {}
_ROLLS: dict[tuple, Any] = {}


def program_key(controller: Controller, substeps: int) -> tuple | None:
    """The memo key of a controller's program: what the traced graph bakes in — the robot's
    structure (:func:`~mobman_pin.model.symbolic.structure_key`), the task's dimension, the arm's
    null-space damping, the RK4 substeps and each traced part's own ``structure()`` (its
    parameters are inputs of the graph, not in the key). ``None`` (not memoized: traced again)
    if a part does not declare its structure (a part of the user's)."""
    parts = []
    for name in TRACED_PARTS:
        declare = getattr(getattr(controller, name), "structure", None)
        if not callable(declare):
            return None
        parts.append(declare())
    return (structure_key(controller.robot), controller.task_dim, controller.arm_damping, substeps, *parts)


def load_program(
    controller: Controller,
    substeps: int,
    engine: Engine,
    limited: bool,
    memo: bool = True,
    compile_limiter: bool = False,
    plant_own: bool = False,
) -> Loaded:
    """The program of ``controller`` on the backend ``engine`` asks for (compiled if it can).

    Args:
        controller: The assembled numeric controller (its parts are traced).
        substeps: RK4 steps per control period.
        engine: ``fast``, ``compiled`` or ``vm``.
        limited: Whether the run needs ``command`` and ``plant`` (NumPy between them: a limiter,
            an observer, a perturbed or another plant) rather than ``step``: only those are built
            and compiled.
        memo: Reuse a program traced before in this process for the same :func:`program_key`
            (``False``: trace again).
        compile_limiter: Compile the controller's limiter into the loop (the run is on the
            ideal plant with nothing else between command and plant, and
            :func:`~mobman_pin.sim.engine.limited.not_compiled_because` says it can): the
            library then also holds ``mobman_limited`` and the C loop, :attr:`Loaded.roll`.
        plant_own: With ``compile_limiter``: the plant is not the controller's model (the library
            then holds the plant with its own first stage; give the loop the plant's parameters,
            :meth:`~mobman_pin.sim.engine.limited.LimitedRoll.set_plant`).

    Raises:
        UntraceableError: If a part cannot be traced.
        ConfigError: For ``engine="compiled"`` without a C compiler.
        CompileError: If the compiler fails with ``engine="compiled"`` (``"fast"`` then warns
            and runs on the VM).
    """
    compiler = find_compiler() if engine is not Engine.VM else None
    if engine is Engine.COMPILED and compiler is None:
        raise ConfigError(
            "engine='compiled' needs a C compiler and none was found (set CC, or install gcc); "
            "engine='vm' or 'fast' run without one"
        )
    outline = compiler is not None
    key = program_key(controller, substeps) if memo else None
    key = None if key is None else (*key, outline)
    program = _PROGRAMS.get(key) if key is not None else None
    if program is None and key is not None:
        program = _from_disk(key)
    if program is None:
        program = build_program(controller, substeps, outline)
    if key is not None:
        _PROGRAMS[key] = program
    want_limited = limited and compile_limiter and compiler is not None
    try:
        names, fns, traced = _needed(program, controller, limited, want_limited, plant_own)
    except NotStoredError:  # kept on disk without what this run needs: traced again, with what it had
        kept = program.contents()[0]
        program = build_program(controller, substeps, outline)
        for name in kept:
            program.function(name)
        if key is not None:
            _PROGRAMS[key] = program
        names, fns, traced = _needed(program, controller, limited, want_limited, plant_own)
    if key is not None:
        _to_disk(key, program)
    vm = Loaded(program, fns["step"], fns["command"], fns["plant"], fns["ground"], Engine.VM)
    if compiler is None:
        return vm
    wanted = [fns[n] for n in names]
    sources = ()
    if traced is not None:
        sources = SOURCES
        wanted.append(traced.function)
        if plant_own:
            wanted.append(fns["plant_own"])
    lkey = (id(program), names, None if traced is None else id(traced), plant_own)
    hit = _LOADED.get(lkey)
    if hit is None or hit[0] is not program:
        try:
            if engine is Engine.FAST and not is_cached(wanted, compiler, sources):
                if first_run.tracing(key) is not None:  # the child tracing it compiles it
                    return vm
                job = compile_in_background(wanted, compiler, sources)  # for the next run: this one on the VM
                if job.error is None:
                    return vm
                job.reported = True
                raise job.error if isinstance(job.error, CompileError) else CompileError(str(job.error))
            loaded, path, _ = compiled_functions(wanted, compiler, sources)
            hit = _LOADED[lkey] = (program, tuple(loaded[: len(names)]), path)
        except CompileError as exc:
            if engine is not Engine.FAST:
                raise
            warnings.warn(
                f"{exc}; running the fast engine on CasADi's VM", EngineFallbackWarning, stacklevel=3
            )
            return vm
    fns.update(zip(names, hit[1], strict=True))
    roll = None
    if traced is not None:
        sizes = (program.nq, program.h, _state_size(program))
        roll = LimitedRoll(hit[2], traced, controller.limiter, *sizes, controller.robot.over_actuation)
    return Loaded(program, fns["step"], fns["command"], fns["plant"], fns["ground"], Engine.COMPILED, roll)


def new_structure(controller: Controller, substeps: int) -> tuple | None:
    """The memo key of ``controller``'s program on ``engine="fast"`` if its structure was never
    traced: not in this process, not kept on disk (:mod:`~mobman_pin.sim.engine.first_run`);
    ``None`` otherwise, for a part that declares no structure, or for a cache that is not
    private (the run then traces in the foreground, and says why where it compiles)."""
    key = program_key(controller, substeps)
    if key is None:
        return None
    key = (*key, find_compiler() is not None)
    if key in _PROGRAMS:
        return None
    try:
        return None if program_cache.is_kept(key) else key
    except UntrustedCacheError:
        return None


def load_seconds(key: tuple) -> float:
    """The wall time of loading the kept program of ``key`` from disk [s] (``inf``: none)."""
    start = time.perf_counter()
    try:
        program = program_cache.load(key, Program)
    except UntrustedCacheError:
        program = None
    return math.inf if program is None else time.perf_counter() - start


def _needed(program: Program, controller: Controller, limited: bool, with_limiter: bool, plant_own: bool):
    """The names of the functions a run needs, the program's functions (those it needs built),
    and its traced limited step (or ``None``).

    Raises:
        NotStoredError: If the program was loaded from disk without one of them.
    """
    names = ("command", "plant") if limited else ("step",)
    if limited and program.has_ground:
        names += ("ground",)
    built = (*names, "plant_own") if with_limiter and plant_own else names
    fns = {n: program.function(n) if n in built else None for n in Program.FUNCTIONS}
    traced = program.limited(controller.limiter, controller.observer) if with_limiter else None
    return names, fns, traced


def _from_disk(key: tuple) -> Program | None:
    """The program of ``key`` kept on disk (:mod:`~mobman_pin.sim.engine.program_cache`), or
    ``None`` (none, or a cache that is not private: the run traces, and says so where it compiles)."""
    try:
        program = program_cache.load(key, Program)
    except UntrustedCacheError:
        return None
    if program is not None:
        _STORED[id(program)] = program.contents()
    return program


def _to_disk(key: tuple, program: Program) -> None:
    """Keep ``program`` on disk if it has built something since it was last kept."""
    contents = program.contents()
    if _STORED.get(id(program)) == contents:
        return
    try:
        program_cache.store(key, program)
    except (UntrustedCacheError, OSError):  # not kept: the next process traces again
        return
    _STORED[id(program)] = contents


def _state_size(program: Program) -> int:
    """The size of ``x = [q, ż, k, p]``."""
    return program.nq + program.h + 1 + program.params.size


def fallback_warning(exc: UntraceableError) -> None:
    """Warn that ``engine="fast"`` runs the reference engine, and why."""
    warnings.warn(f"{exc}; running the reference engine", EngineFallbackWarning, stacklevel=3)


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
        li = LimiterInput(t=t, q=q, dz=dz, terms=self._terms, **{name: o[name] for name in COMMAND_INPUT})
        li = self._controller.observe(li)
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
