"""The fast engine's engines and programs: which engine runs (:class:`Engine`), and the program
for a controller, memoized per process, kept on disk and compiled once per structure
(:func:`load_program`). Its running parts are in :mod:`~mobman_pin.sim.engine.rolled`."""

from __future__ import annotations

import math
import os
import time
import warnings
from enum import Enum
from typing import Any, NamedTuple

import casadi as ca

from ...control.controller import Controller
from ...errors import ConfigError, EngineFallbackWarning
from ...model.symbolic import structure_key
from ...validation import parse_enum, qualified_name
from . import first_run, program_cache
from .compiler import (
    CompileError,
    Optimization,
    UntrustedCacheError,
    best_cached,
    compile_in_background,
    compiled_functions,
    find_compiler,
)
from .limit_tracing import limiter_key
from .limited_loop import SOURCES, LimitedRoll
from .program import TRACED_PARTS, NotStoredError, Program, UntraceableError, build_program

__all__ = [
    "ENGINES",
    "Engine",
    "EngineFallbackWarning",
    "Loaded",
    "default_engine",
    "fallback_warning",
    "load_program",
    "load_seconds",
    "new_structure",
    "program_key",
    "structure_of",
    "vm_fallback_warning",
]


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


class Loaded(NamedTuple):
    """A program ready to run: its functions on one backend, that backend's name, and the
    compiled limited loop (:class:`~mobman_pin.sim.engine.limited_loop.LimitedRoll`) if the run has one."""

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
_LOADED: dict[tuple, tuple[Program, tuple[ca.Function, ...], Any, Optimization]] = {}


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


def _memo_key(controller: Controller, substeps: int, outline: bool) -> tuple | None:
    """The key of ``controller``'s program in this process and on disk: its :func:`program_key`,
    whether the acceleration is outlined (a C compiler is found), and the limiter and observer
    the program's limited step is traced for (so that a program kept on disk is one structure's
    whole, and a structure with another limiter is a new one: first_run); ``None`` if not memoized."""
    key = program_key(controller, substeps)
    if key is None:
        return None
    return (*key, outline, _limited_part(controller))


def _limited_part(controller: Controller) -> tuple:
    """What the limited step of ``controller`` is traced from: its limiter's key and its
    observer's bandwidth (a limiter the loop does not compile: its type)."""
    observer = None if controller.observer is None else controller.observer.bandwidth
    try:
        return (limiter_key(controller.limiter), observer)
    except Exception:  # not a limiter the loop compiles: a Python call
        return (qualified_name(controller.limiter), observer)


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
            :func:`~mobman_pin.sim.engine.limited_loop.not_compiled_because` says it can): the
            library then also holds ``mobman_limited`` and the C loop, :attr:`Loaded.roll`.
        plant_own: With ``compile_limiter``: the plant is not the controller's model (the library
            then holds the plant with its own first stage; give the loop the plant's parameters,
            :meth:`~mobman_pin.sim.engine.limited_loop.LimitedRoll.set_plant`).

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
    key = _memo_key(controller, substeps, outline) if memo else None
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
    try:
        level = hit[3] if hit is not None and hit[0] is program else None
        if level is not Optimization.FULL:
            level = best_cached(wanted, compiler, sources)
        if engine is Engine.FAST and level is None:
            if first_run.tracing(key) is not None:  # the child tracing it compiles it
                return vm
            job = compile_in_background(wanted, compiler, sources)  # for the next run: this one on the VM
            if job.error is None:
                return vm
            job.reported = True
            raise job.error if isinstance(job.error, CompileError) else CompileError(str(job.error))
        if (
            engine is Engine.COMPILED or level is None
        ):  # compiled: the optimized library, built now if need be
            level = Optimization.FULL
        elif level is Optimization.QUICK:  # fast: the quick library now, the optimized one behind it
            first_run.optimize_behind(wanted, compiler, sources)
        if hit is None or hit[0] is not program or hit[3] is not level:
            loaded, path, _ = compiled_functions(wanted, compiler, sources, level)
            hit = _LOADED[lkey] = (program, tuple(loaded[: len(names)]), path, level)
    except CompileError as exc:
        if engine is not Engine.FAST:
            raise
        vm_fallback_warning(exc, stacklevel=4)
        return vm
    fns.update(zip(names, hit[1], strict=True))
    roll = None
    if traced is not None:
        sizes = (program.nq, program.h, _state_size(program))
        roll = LimitedRoll(hit[2], traced, controller.limiter, *sizes, controller.robot.over_actuation)
    return Loaded(program, fns["step"], fns["command"], fns["plant"], fns["ground"], Engine.COMPILED, roll)


def structure_of(controller: Controller, substeps: int) -> tuple | None:
    """The key of ``controller``'s structure on ``engine="fast"`` here (``None``: a part that
    declares no structure)."""
    return _memo_key(controller, substeps, find_compiler() is not None)


def new_structure(controller: Controller, substeps: int) -> tuple | None:
    """The memo key of ``controller``'s program on ``engine="fast"`` if its structure was never
    traced: not in this process, not kept on disk (:mod:`~mobman_pin.sim.engine.first_run`);
    ``None`` otherwise, for a part that declares no structure, or for a cache that is not
    private (the run then traces in the foreground, and says why where it compiles)."""
    key = structure_of(controller, substeps)
    if key is not None and first_run.tracing(key) is not None:  # its child still compiles it
        return key
    if key is None or key in _PROGRAMS:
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


def vm_fallback_warning(error: BaseException, stacklevel: int = 2) -> None:
    """Warn that ``engine="fast"`` runs on CasADi's VM because the C compiler failed (``error``):
    the one message, from a run or from a background compile that failed."""
    warnings.warn(
        f"{error}; running the fast engine on CasADi's VM", EngineFallbackWarning, stacklevel=stacklevel
    )


def fallback_warning(exc: UntraceableError) -> None:
    """Warn that ``engine="fast"`` runs the reference engine, and why."""
    warnings.warn(f"{exc}; running the reference engine", EngineFallbackWarning, stacklevel=3)
