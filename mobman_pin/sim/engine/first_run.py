"""A new structure's first run: the reference engine runs it while a forked process traces the
structure, keeps its program on disk and compiles its library for the next run.

Tracing and compiling a structure the cache has never seen costs more than a short run on the
reference engine (the 16-link chain: 4.4 s of trace and graph before a VM that is slower than
the reference at that size). ``engine="fast"`` therefore runs a new structure's first run on the
reference engine, and meanwhile a child process (:class:`BackgroundTrace`, forked, niced) does
the rest:

1. it traces the structure through the fast engine on a short run of the same scenario, which
   keeps the program on disk (:mod:`~mobman_pin.sim.engine.program_cache`) and starts its
   compile: the quick library first (:class:`~mobman_pin.sim.engine.compiler.Optimization`);
2. it waits for that library and says what the whole run would cost compiled: loading the kept
   program, the setup, and the measured steps scaled to the run's (the VM is not offered while
   a compiler works: TIAGo's step there is no faster than the reference's, and a run moved to
   it could not move again; it is where the compile failed);
3. it then builds the optimized library, which the process stops if it ends first.

The run polls these reports between steps (:meth:`BackgroundTrace.check`). When one says the
whole run, from its start, compiled would end before the reference's remaining steps by a
margin (:data:`RESTART_MARGIN`), it starts over there (:class:`RestartRun`). So a first run
takes at most about the reference's time, and a long one is not held to it (TIAGo's every-limit
20 s run: 8.6 s, against 38 s on the reference). A run of a structure whose child is still at
work watches the same child; once its quick library exists every run loads it.

A batch that knows its runs compiles their structures ahead instead
(:func:`mobman_pin.sim.prepare.prepare`: the reproduction, a sweep), and a run waits for its
structure there (:func:`wait_prepared`).

The child (:class:`mobman_pin.forked.Child`) is forked only from a single-threaded process (a
thread holding a lock at the fork would hang the child; a Dask client or a background compile
make the run trace in the foreground instead, as before). It dies with its parent
(``PR_SET_PDEATHSIG``), writes files whole or not at all
(:func:`~mobman_pin.sim.engine.compiler.install`), and at exit is waited for until its quick
library is in the cache, then stopped (:func:`~mobman_pin.sim.engine.compiler.finish_compiles`).
"""

from __future__ import annotations

import atexit
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca

from ... import forked
from ...errors import EngineFallbackWarning
from .compiler import Optimization, compile_in_background, ensure_library, library_key, register_background

__all__ = [
    "POLL_EVERY",
    "RESTART_MARGIN",
    "BackgroundTrace",
    "RestartRun",
    "aside",
    "can_fork",
    "optimize_behind",
    "register_prepared",
    "tracing",
    "unregister_prepared",
    "wait_prepared",
]

#: A run starts over on a faster engine when that engine's whole run is estimated to take less
#: than this fraction of the reference's remaining time (the estimate's noise and the restart's
#: own cost).
RESTART_MARGIN = 0.75
#: Steps between two looks at the child's reports (0.05 to 0.1 s of reference steps).
POLL_EVERY = 100

_TRACES: dict[tuple, BackgroundTrace] = {}


class RestartRun(Exception):  # noqa: N818 - a control-flow signal, not an error
    """Raised by :meth:`BackgroundTrace.check`: the run starts over on ``backend``."""

    def __init__(self, backend: str) -> None:
        super().__init__(backend)
        self.backend = backend


def can_fork() -> bool:
    """Whether a child can be forked here (:func:`mobman_pin.forked.can_fork`)."""
    return forked.can_fork()


def tracing(key: tuple) -> BackgroundTrace | None:
    """The child tracing the structure ``key``, if one is still running."""
    job = None if forked.in_child() else _TRACES.get(key)
    return job if job is not None and job.is_alive() and not job.optional else None


def aside(key: tuple, job: Callable[[], Callable[[Callable[..., None]], None]]) -> BackgroundTrace | None:
    """The child for the new structure ``key``, to watch while this run is on the reference:
    the one running for it, or the one that found a part it cannot trace, or a new one forked
    to run ``job()``; ``None`` where none can be (the run traces in the foreground)."""
    known = None if forked.in_child() else _TRACES.get(key)
    if known is not None and (known.is_alive() or known.untraceable is not None):
        known.begin_run()
        return known
    if known is None and can_fork():
        return BackgroundTrace(key, job())
    return None


def optimize_behind(
    functions: list[ca.Function], compiler: list[str], sources: tuple[Path, ...] = ()
) -> None:
    """Build the optimized library of ``functions`` (their quick one is loaded) behind the run:
    an optional task of this process's :func:`~mobman_pin.forked.pool` (one at a time, only
    while the pool has nothing else to do, and not during a batch compiled ahead; stopped at
    exit), or where no child can be forked, a thread (given up at exit). Once per library and
    process."""
    key = library_key(functions, compiler, sources, Optimization.FULL)
    if key in _BEHIND or _PREPARED:  # a batch compiled ahead: its cores are for its runs and files
        return
    if can_fork():
        if forked.pool().busy():  # no core to spare now: a later run of it asks again
            return

        def job(send: Callable[..., None]) -> None:
            ensure_library(functions, compiler, sources, Optimization.FULL)

        _BEHIND[key] = forked.pool().submit(job, f"optimized library {key[:12]}", priority=9, optional=True)
    elif not forked.in_child():
        _BEHIND[key] = compile_in_background(functions, compiler, sources, (Optimization.FULL,), behind=True)


_BEHIND: dict[str, Any] = {}
_PREPARED: dict[tuple, forked.Task] = {}


def register_prepared(key: tuple, task: forked.Task) -> None:
    """Record that a child of the pool compiles the structure ``key`` ahead of its run
    (:func:`mobman_pin.sim.prepare.prepare`)."""
    _PREPARED[key] = task


def unregister_prepared(tasks: list[forked.Task]) -> None:
    """Forget the ``tasks`` of a batch compiled ahead (it has ended)."""
    for key in [k for k, t in _PREPARED.items() if t in tasks]:
        del _PREPARED[key]


def wait_prepared(key: tuple | None) -> None:
    """Wait for the child compiling the structure ``key`` ahead of its run, if there is one."""
    task = None if key is None or forked.in_child() else _PREPARED.get(key)
    if task is not None:
        forked.pool().wait(task)


class BackgroundTrace:
    """A child process running ``job(send)``: the trace, store and compile of one structure.

    ``send(kind=..., **fields)`` reports to this process; :meth:`check` reads the reports.

    Attributes:
        estimates: The whole run's estimated wall time [s] on each backend the child reported.
        untraceable: The text of the fallback warning if a part could not be traced, else ``None``.
        error: What the child ended with (a failed compile), or ``None``.
    """

    def __init__(self, key: tuple, job: Callable[[Callable[..., None]], None]) -> None:
        self.key = key
        self._child = forked.Child(job)
        self.pid = self._child.pid
        self.estimates: dict[str, float] = {}
        self.untraceable: str | None = None
        self.error: BaseException | None = None
        self.reported = False  # the error told (compiler.failed_compiles)
        self._optional = False
        self._warned = False
        _TRACES[key] = self
        register_background(f"trace-{self.pid}", self)

    # ---- the reports -------------------------------------------------------------------------
    def poll(self) -> None:
        """Read the reports the child has written so far (never blocks)."""
        for report in self._child.poll():
            self._take(report)

    def _take(self, report: dict) -> None:
        kind = report.pop("kind")
        if kind == "ready":
            self.estimates[report["backend"]] = float(report["cost"])
        elif kind == "optional":
            self._optional = True
        elif kind == "untraceable":
            self.untraceable = report["text"]
        elif kind == "failed":  # the compile (the VM estimate follows)
            from .compiler import CompileError

            self.error = CompileError(report["text"])

    def check(self, done: int, total: int, elapsed: float) -> None:
        """Between two reference steps: read the reports, warn of an untraceable part, and start
        the run over where it would end sooner.

        Args:
            done: Steps run so far (> 0).
            total: The run's steps.
            elapsed: Wall time of those steps [s].

        Raises:
            RestartRun: If a backend's whole run is estimated under :data:`RESTART_MARGIN` × the
                reference's remaining time.
        """
        self.poll()
        self.warn_untraceable()
        if not self.estimates or done <= 0:
            return
        remaining = elapsed / done * (total - done)
        backend, cost = min(self.estimates.items(), key=lambda item: item[1])
        if cost < RESTART_MARGIN * remaining:
            raise RestartRun(backend)

    def begin_run(self) -> None:
        """A new run watches this child: read its reports, and warn of an untraceable part again."""
        self._warned = False
        self.poll()
        self.warn_untraceable()

    def warn_untraceable(self) -> None:
        """Say (once) that ``fast`` runs this structure on the reference, if the child found a
        part it cannot trace."""
        if self.untraceable is not None and not self._warned:
            self._warned = True
            warnings.warn(f"{self.untraceable}", EngineFallbackWarning, stacklevel=4)

    # ---- the process ---------------------------------------------------------------------------
    def is_alive(self) -> bool:
        """Whether the child is still running."""
        return self._child.is_alive()

    @property
    def optional(self) -> bool:
        """Whether the child's quick library is in the cache: what it does now is only an optimization."""
        self.poll()
        return self._optional

    def abandon(self) -> None:
        """Stop the child if all it does is an optimization (the process ends)."""
        if self.optional:
            self._child.terminate()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the child to end (at most ``timeout`` seconds if given, as a thread's
        ``join``), and read its reports."""
        for report in self._child.join(timeout):
            self._take(report)

    def __repr__(self) -> str:
        return f"BackgroundTrace(pid={self.pid}, estimates={self.estimates})"


@atexit.register
def _wait_for_children() -> None:  # no process left behind (before the compiler reports failures)
    for job in list(_TRACES.values()):
        if not forked.in_child():
            while job.is_alive() and not job.optional:
                time.sleep(0.02)
            job.abandon()
            job.join()
