"""Where sweep runs execute: a local process pool whose workers die with their parent, or Dask.

Workers of :func:`local_executor` watch the process that created the pool (a ``pidfd`` on Linux,
polling elsewhere) and exit at once when it is gone, however it died (``kill -KILL`` included),
so a killed sweep leaves no worker behind; the fork server and the resource tracker then see
their last client go and exit too.
"""

from __future__ import annotations

import ast
import multiprocessing
import os
import sys
import threading
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path

from ..errors import ConfigError, MobmanError
from ..validation import integer

__all__ = [
    "check_main_guard",
    "check_scheduler_address",
    "cores",
    "dask_executor",
    "local_executor",
    "stop_workers",
]

_PREFERRED_START_METHODS = ("forkserver", "spawn")


def cores() -> int:
    """Cores available to this process."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def _exit_when_gone(pid: int) -> None:
    """Block until process ``pid`` has exited, then end this process at once."""
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        fd = None
    if fd is not None:
        import select

        poller = select.poll()
        poller.register(fd, select.POLLIN)
        poller.poll()  # readable when the process has exited
    else:  # pragma: no cover - platforms without pidfd
        while True:
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                break
            except PermissionError:
                pass
            time.sleep(0.5)
    os._exit(1)


def _watch_parent(pid: int) -> None:
    """Worker initializer: a daemon thread that ends the worker when the sweep's process ``pid`` dies."""
    threading.Thread(target=_exit_when_gone, args=(pid,), name="mobman-parent-watch", daemon=True).start()


def local_executor(workers: int | None = None) -> ProcessPoolExecutor:
    """A local process pool for :func:`mobman_pin.sweep`.

    Workers are started with the ``forkserver`` method (``spawn`` where it does not exist),
    with :mod:`mobman_pin.sim` preloaded in the fork server so a worker starts in milliseconds,
    and each watches this process and exits when it dies. ``fork`` works with Pinocchio itself,
    but it is unsafe from a multi-threaded parent (a Dask client, BLAS threads), which a sweep
    often is.

    Args:
        workers: Number of worker processes (default: all cores available to this process).

    Raises:
        ConfigError: If ``workers`` is not a positive integer.
    """
    workers = cores() if workers is None else integer(workers, "workers", 1)
    method = next(m for m in _PREFERRED_START_METHODS if m in multiprocessing.get_all_start_methods())
    ctx = multiprocessing.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(["mobman_pin.sim"])
    return ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_watch_parent, initargs=(os.getpid(),)
    )


def stop_workers(executor: ProcessPoolExecutor, timeout: float = 5.0) -> None:
    """Terminate the worker processes of a local pool and wait for them (an interrupted sweep),
    so that the pool then shuts down at once and releases its semaphores."""
    processes = list((getattr(executor, "_processes", None) or {}).values())
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        p.join(timeout)


def _has_main_guard(tree: ast.Module) -> bool:
    for node in tree.body:
        if (
            isinstance(node, ast.If)
            and "__name__" in ast.unparse(node.test)
            and "__main__" in ast.unparse(node.test)
        ):
            return True
    return False


def check_main_guard() -> None:
    """Refuse to start a process pool from a script without ``if __name__ == "__main__":``.

    Pools that start workers with ``forkserver`` or ``spawn`` import the main script again in
    every worker; without the guard each worker would run the script's sweep again, and every run
    would fail with ``BrokenProcessPool``. Interactive sessions, ``python -c`` and notebooks have
    no script and pass.

    Raises:
        ConfigError: If the main module is a script file with no such guard.
    """
    if multiprocessing.parent_process() is not None:
        raise ConfigError(
            "sweep() was called while a worker process imported the main script: put the code that "
            'calls sweep() under `if __name__ == "__main__":`'
        )
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path or getattr(main, "__spec__", None) is not None:  # no script, or `python -m module`
        return
    try:
        tree = ast.parse(Path(path).read_text(encoding="utf-8"))
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return
    if not _has_main_guard(tree):
        raise ConfigError(
            f'{path} starts a process pool (sweep) without `if __name__ == "__main__":`: each worker '
            "imports the script again; put the code that calls sweep() under that guard"
        )


def check_scheduler_address(address: object) -> str:
    """``address`` if it looks like a Dask scheduler address (``tcp://host:port`` or ``host:port``),
    else :class:`ConfigError`; nothing is contacted."""
    if not isinstance(address, str) or ("://" not in address and ":" not in address):
        raise ConfigError(f"scheduler must be an address such as tcp://127.0.0.1:8786, got {address!r}")
    return address


def dask_executor(address: str) -> tuple[Executor, object]:
    """A ``concurrent.futures`` executor on the Dask scheduler at ``address``, and its client.

    Raises:
        ConfigError: If dask.distributed is missing or ``address`` is not a scheduler address.
        MobmanError: If the scheduler cannot be reached.
    """
    if not isinstance(address, str) or ("://" not in address and ":" not in address):
        raise ConfigError(f"scheduler must be an address such as tcp://127.0.0.1:8786, got {address!r}")
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from exc
    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise MobmanError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from None
    except ValueError as exc:
        raise ConfigError(f"scheduler {address!r} is not a Dask scheduler address: {exc}") from None
    return client.get_executor(), client
