"""Work in forked child processes: one child (:class:`Child`), and a pool that keeps the machine's
cores busy with them (:class:`Pool`, :func:`pool`).

A child is forked, so it starts with everything its parent has in memory (a result to write, a
scenario to compile) and nothing is pickled. It is niced, quiet (its output goes to
``/dev/null``), dies with its parent (``PR_SET_PDEATHSIG``), ends with ``os._exit`` (never the
parent's exit handlers) and reports through a pipe: ``send(kind=..., **fields)`` in the child,
:meth:`Child.poll` in the parent. A child is forked only from a single-threaded process (a
thread holding a lock at the fork would hang the child): :func:`can_fork`.

The pool runs its tasks by priority (then in the order given) on at most ``size`` children at
once, and at most one *optional* task (an optimization that nobody waits for: the optimized
library of a structure that already has a quick one). It starts them when asked
(:meth:`Pool.pump`, called by :meth:`Pool.submit` and while waiting); at exit it waits for the
tasks that are not optional and stops the optional ones (a file being written is removed:
:func:`~mobman_pin.files.atomic_write`, :func:`~mobman_pin.sim.engine.compiler.install`).
"""

from __future__ import annotations

import atexit
import ctypes
import heapq
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable
from typing import Any

__all__ = ["Child", "Pool", "Task", "can_fork", "in_child", "pool"]

_CHILD = False
_PR_SET_PDEATHSIG = 1
#: The niceness of a child (the run that waits for nothing goes first).
NICE = 10

Job = Callable[[Callable[..., None]], None]


def in_child() -> bool:
    """Whether this process is a child forked by this module."""
    return _CHILD


def can_fork() -> bool:
    """Whether a child can be forked here: POSIX, not a child already, and no other thread."""
    return hasattr(os, "fork") and not _CHILD and threading.active_count() == 1


class Child:
    """A forked process running ``job(send)``; its reports are read with :meth:`poll`.

    Attributes:
        pid: The child's process id.
        status: Its exit code once it has ended (0: the job returned), else ``None``.
    """

    def __init__(self, job: Job, nice: int = NICE) -> None:
        read, write = os.pipe()
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - the child (its work is checked through its reports)
            os.close(read)
            _run_child(job, write, nice)
        os.close(write)
        os.set_blocking(read, False)
        self.pid, self._fd, self._buffer = pid, read, b""
        self.status: int | None = None

    def poll(self) -> list[dict]:
        """The reports the child has written since the last call (never blocks)."""
        reports: list[dict] = []
        while self._fd >= 0:
            try:
                chunk = os.read(self._fd, 65536)
            except BlockingIOError:
                break
            if not chunk:  # the child closed its end: it has ended
                os.close(self._fd)
                self._fd = -1
                break
            self._buffer += chunk
            *lines, self._buffer = self._buffer.split(b"\n")
            reports += [json.loads(line) for line in lines]
        return reports

    def is_alive(self) -> bool:
        """Whether the child is still running."""
        if self.status is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # not ours (a child's copy of its parent's table)
                pid, status = self.pid, -1
            if pid == 0:
                return True
            self.status = os.waitstatus_to_exitcode(status) if status >= 0 else -1
        return False

    def join(self, timeout: float | None = None) -> list[dict]:
        """Wait for the child to end (at most ``timeout`` seconds if given); its last reports."""
        end = math.inf if timeout is None else time.monotonic() + timeout
        while self.is_alive() and time.monotonic() < end:
            time.sleep(0.01)
        if not self.is_alive() and self._fd >= 0:
            os.set_blocking(self._fd, True)
        return self.poll()

    def terminate(self) -> None:
        """Stop the child (SIGTERM: it unwinds, so a file being written is removed) and wait for it."""
        if self.is_alive():
            try:
                os.kill(self.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        self.join()


class Task:
    """A job given to a :class:`Pool`: queued, then run by a child.

    Attributes:
        label: What it is (for messages).
        optional: Nobody waits for it (stopped at exit).
        reports: What its child sent, in order.
        error: What it failed with (a report of kind ``"error"``, or its exit code), or ``None``.
    """

    def __init__(self, job: Job, label: str, optional: bool = False, here: bool = False) -> None:
        self.job, self.label, self.optional = job, label, optional
        #: This process may run it itself while it waits (:meth:`Pool.submit`).
        self.here = here
        self.child: Child | None = None
        self.reports: list[dict] = []
        self.error: str | None = None
        self.ended = False  # ended without a child (run here, or dropped)

    def run_here(self) -> None:
        """Run the job in this process (where no child can be forked)."""
        try:
            self.job(lambda **report: self.record([report]))
        except Exception as exc:
            self.error = f"{type(exc).__name__}: {exc}"
        self.ended = True

    @property
    def done(self) -> bool:
        """Whether it has ended (or was dropped unstarted)."""
        return self.ended or (self.child is not None and not self.child.is_alive())

    def record(self, reports: list[dict]) -> None:
        """Keep what the child reported (a report of kind ``"error"`` is its error)."""
        self.reports += reports
        for r in reports:
            if r.get("kind") == "error":
                self.error = str(r.get("text"))


class Pool:
    """Tasks on at most ``size`` forked children at once (module docstring)."""

    def __init__(self, size: int | None = None) -> None:
        self.size = max(1, size or os.cpu_count() or 1)
        self._queue: list[tuple[int, int, Task]] = []
        self._running: list[Task] = []
        self._order = itertools.count()

    def submit(
        self, job: Job, label: str = "", priority: int = 0, optional: bool = False, here: bool = False
    ) -> Task:
        """Queue ``job(send)`` (lower ``priority`` first) and start what can start. ``here``: this
        process may run it itself while it waits for another task (:meth:`wait`): a writer of
        files may, a compile that a run waits for may not."""
        task = Task(job, label, optional, here)
        if not can_fork():  # a thread is running (or this is a child): the job runs here, now
            task.run_here()
            return task
        heapq.heappush(self._queue, (priority, next(self._order), task))
        self.pump()
        return task

    def pump(self) -> None:
        """Read the running children's reports, and start queued tasks on the free slots."""
        for task in list(self._running):
            task.record(task.child.poll())
            if not task.child.is_alive():
                task.record(task.child.join())
                if task.child.status and task.error is None:
                    task.error = f"it ended with status {task.child.status}"
                self._running.remove(task)
        held: list[tuple[int, int, Task]] = []
        while self._queue and len(self._running) < self.size and can_fork():
            entry = heapq.heappop(self._queue)
            task = entry[2]
            if task.optional and any(t.optional for t in self._running):
                held.append(entry)  # one optimization at a time
                continue
            task.child = Child(task.job)
            self._running.append(task)
        for entry in held:
            heapq.heappush(self._queue, entry)

    def wait(self, task: Task, poll: float = 0.01) -> Task:
        """Wait for ``task`` to end, starting others meanwhile, and running here those queued that
        may be (``submit(here=True)``: the waited one first), rather than sit idle."""
        while True:
            self.pump()
            if task.done and task not in self._running:
                return task
            mine = self._take_here(task)
            if mine is not None:
                mine.run_here()
                continue
            if task.child is None and not self._queue and not self._running:  # pragma: no cover
                task.ended = True
                return task
            time.sleep(poll)

    def _take_here(self, waited: Task) -> Task | None:
        """The queued task this process runs while it waits for ``waited`` (``waited`` itself if
        it may), taken off the queue; ``None``: none may."""
        mine = [e for e in self._queue if e[2].here]
        if not mine:
            return None
        entry = next((e for e in mine if e[2] is waited), min(mine))
        self._queue.remove(entry)
        heapq.heapify(self._queue)
        return entry[2]

    def busy(self) -> bool:
        """Whether a task that is not optional is queued or running."""
        return any(not t.optional for t in self._running) or any(not e[2].optional for e in self._queue)

    def close(self) -> None:
        """Wait for the tasks that are not optional; stop and drop the optional ones."""
        for entry in self._queue:
            if entry[2].optional:
                entry[2].ended = True
        self._queue = [e for e in self._queue if not e[2].optional]
        heapq.heapify(self._queue)
        for task in [t for t in self._running if t.optional]:
            task.child.terminate()
        while self._queue or self._running:
            self.pump()
            time.sleep(0.01)


_POOL: Pool | None = None


def pool() -> Pool:
    """This process's pool (one slot per core)."""
    global _POOL
    if _POOL is None:
        _POOL = Pool()
    return _POOL


def _run_child(job: Job, fd: int, nice: int) -> None:  # pragma: no cover - the child
    """The child's whole life: quiet, niced, ended with its parent; ``os._exit`` (never the
    parent's exit handlers)."""
    global _CHILD, _POOL
    _CHILD = True
    _POOL = None
    code = 0
    try:
        _die_with_parent()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, _exit_on_signal)
        os.nice(nice)
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.dup2(null, 2)
        warnings.simplefilter("ignore")

        def send(**report: Any) -> None:
            os.write(fd, json.dumps(report, allow_nan=True).encode() + b"\n")

        try:
            job(send)
        except Exception as exc:
            send(kind="error", text=f"{type(exc).__name__}: {exc}")
            raise
        for thread in threading.enumerate():  # a compile the job left running: whole, or not at all
            if thread is not threading.current_thread():  # (every thread here is the child's own)
                thread.join()
    except BaseException:
        code = 1
    finally:
        os._exit(code)


def _exit_on_signal(signum: int, frame: Any) -> None:  # pragma: no cover - the child
    raise SystemExit(128 + signum)  # unwinds: a file being written is removed


def _die_with_parent() -> None:  # pragma: no cover - the child
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() == 1:  # the parent died before the call
        raise SystemExit(1)


@atexit.register
def _close_pool() -> None:  # no process left behind
    if _POOL is not None and not _CHILD:
        _POOL.close()
