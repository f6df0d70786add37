"""A new structure's first run: the reference engine runs it while a forked process traces the
structure, keeps its program on disk and compiles its library for the next run.

Tracing and compiling a structure the cache has never seen costs more than a short run on the
reference engine (the 16-link chain: 4.4 s of trace and graph before a VM that is slower than
the reference at that size). ``engine="fast"`` therefore runs a new structure's first run on the
reference engine, and meanwhile a child process (:class:`BackgroundTrace`, forked, niced) does
the rest:

1. it traces the structure through the fast engine on a short run of the same scenario, which
   keeps the program on disk (:mod:`~mobman_pin.sim.engine.program_cache`) and starts its
   compile, and says what the whole run would cost on the VM: loading the kept program, the
   setup, and the measured steps scaled to the run's;
2. it waits for the compile and says what the whole run would cost compiled, measured the same way.

The run polls these reports between steps (:meth:`BackgroundTrace.check`). When one says the
whole run, from its start, on the faster engine would end before the reference's remaining
steps by a margin (:data:`RESTART_MARGIN`), it starts over there (:class:`RestartRun`). So a
first run takes at most about the reference's time, and a long one is not held to it. The
second run loads the program and the library.

The child is forked only from a single-threaded process (a thread holding a lock at the fork
would hang the child; a sweep worker, a Dask client or a background compile make the run trace
in the foreground instead, as before). It dies with its parent (``PR_SET_PDEATHSIG``), writes
files whole or not at all (:func:`~mobman_pin.sim.engine.compiler.install`), and is waited for at
exit as a background compile is (:func:`~mobman_pin.sim.engine.compiler.pending_compiles`).
"""

from __future__ import annotations

import atexit
import ctypes
import json
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any

from ...errors import EngineFallbackWarning
from .compiler import register_background

__all__ = [
    "POLL_EVERY",
    "RESTART_MARGIN",
    "BackgroundTrace",
    "RestartRun",
    "aside",
    "can_fork",
    "tracing",
]

#: A run starts over on a faster engine when that engine's whole run is estimated to take less
#: than this fraction of the reference's remaining time (the estimate's noise and the restart's
#: own cost).
RESTART_MARGIN = 0.75
#: Steps between two looks at the child's reports (0.05 to 0.1 s of reference steps).
POLL_EVERY = 100

_TRACES: dict[tuple, BackgroundTrace] = {}
_CHILD = False
_PR_SET_PDEATHSIG = 1


class RestartRun(Exception):  # noqa: N818 - a control-flow signal, not an error
    """Raised by :meth:`BackgroundTrace.check`: the run starts over on ``backend``."""

    def __init__(self, backend: str) -> None:
        super().__init__(backend)
        self.backend = backend


def can_fork() -> bool:
    """Whether a child can be forked here: POSIX, not a child already, and no other thread."""
    return hasattr(os, "fork") and not _CHILD and threading.active_count() == 1


def tracing(key: tuple) -> BackgroundTrace | None:
    """The child tracing the structure ``key``, if one is still running."""
    job = None if _CHILD else _TRACES.get(key)
    return job if job is not None and job.is_alive() else None


def aside(key: tuple, job: Callable[[], Callable[[Callable[..., None]], None]]) -> BackgroundTrace | None:
    """The child for the new structure ``key``, to watch while this run is on the reference:
    the one running for it, or the one that found a part it cannot trace, or a new one forked
    to run ``job()``; ``None`` where none can be (the run traces in the foreground)."""
    known = None if _CHILD else _TRACES.get(key)
    if known is not None and (known.is_alive() or known.untraceable is not None):
        known.begin_run()
        return known
    if known is None and can_fork():
        return BackgroundTrace(key, job())
    return None


class BackgroundTrace:
    """A child process running ``job(send)``: the trace, store and compile of one structure.

    ``send(kind=..., **fields)`` reports to this process; :meth:`check` reads the reports.

    Attributes:
        estimates: The whole run's estimated wall time [s] on each backend the child reported.
        untraceable: The text of the fallback warning if a part could not be traced, else ``None``.
        error: What the child ended with (a failed compile), or ``None``.
    """

    def __init__(self, key: tuple, job: Callable[[Callable[..., None]], None]) -> None:
        read, write = os.pipe()
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the child (its work is checked through its reports)
            os.close(read)
            _run_child(job, write)
        os.close(write)
        os.set_blocking(read, False)
        self.key, self.pid, self._fd, self._buffer = key, pid, read, b""
        self.estimates: dict[str, float] = {}
        self.untraceable: str | None = None
        self.error: BaseException | None = None
        self.reported = False  # the error told (compiler.failed_compiles)
        self._warned = False
        self._status: int | None = None
        _TRACES[key] = self
        register_background(f"trace-{pid}", self)

    # ---- the reports -------------------------------------------------------------------------
    def poll(self) -> None:
        """Read the reports the child has written so far (never blocks)."""
        if self._fd < 0:
            return
        while True:
            try:
                chunk = os.read(self._fd, 65536)
            except BlockingIOError:
                return
            if not chunk:  # the child closed its end: it has ended
                os.close(self._fd)
                self._fd = -1
                return
            self._buffer += chunk
            *lines, self._buffer = self._buffer.split(b"\n")
            for line in lines:
                self._take(json.loads(line))

    def _take(self, report: dict) -> None:
        kind = report.pop("kind")
        if kind == "ready":
            self.estimates[report["backend"]] = float(report["cost"])
        elif kind == "untraceable":
            self.untraceable = report["text"]
        else:  # "failed": the compile (the VM estimate stands)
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
        if self._status is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # not ours (a child's copy of its parent's table)
                pid, status = self.pid, -1
            if pid == 0:
                return True
            self._status = status
        return False

    def join(self, timeout: float | None = None) -> None:
        """Wait for the child to end (at most ``timeout`` seconds if given, as a thread's
        ``join``), and read its reports."""
        if timeout is not None:
            end = time.monotonic() + timeout
            while self.is_alive() and time.monotonic() < end:
                time.sleep(0.02)
            self.poll()
            return
        if self._status is None:
            try:
                _, self._status = os.waitpid(self.pid, 0)
            except ChildProcessError:
                self._status = -1
        if self._fd >= 0:
            os.set_blocking(self._fd, True)
            self.poll()

    def __repr__(self) -> str:
        return f"BackgroundTrace(pid={self.pid}, estimates={self.estimates})"


def _run_child(job: Callable[[Callable[..., None]], None], fd: int) -> None:  # pragma: no cover
    """The child's whole life: quiet, niced, ended with its parent; ``os._exit`` (never the
    parent's exit handlers)."""
    global _CHILD
    _CHILD = True
    _TRACES.clear()
    code = 0
    try:
        _die_with_parent()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, _exit_on_signal)
        os.nice(10)
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.dup2(null, 2)
        warnings.simplefilter("ignore")

        def send(**report: Any) -> None:
            os.write(fd, json.dumps(report, allow_nan=True).encode() + b"\n")

        job(send)
        for thread in threading.enumerate():  # a compile the job left running: whole, or not at all
            if thread is not threading.current_thread() and not thread.daemon:
                thread.join()
    except BaseException:
        code = 1
    finally:
        os._exit(code)


def _exit_on_signal(signum: int, frame: Any) -> None:  # pragma: no cover - the child
    raise SystemExit(128 + signum)  # unwinds: a file being written is removed (compiler.install)


def _die_with_parent() -> None:  # pragma: no cover - the child
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() == 1:  # the parent died before the call
        raise SystemExit(1)


@atexit.register
def _wait_for_children() -> None:  # no process left behind (before the compiler reports failures)
    for job in list(_TRACES.values()):
        if not _CHILD:
            job.join()
