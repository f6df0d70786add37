"""Generated C for the fast engine: compiled once per program, cached on disk, safe to share.

The program's three functions (:mod:`~mobman_pin.sim.engine.program`) are written as C by
CasADi's code generator and compiled by the system's C compiler into one shared library, in
the user's cache directory, named by a SHA-256 of everything it depends on: the functions'
serialized graphs (which hold the robot's structure, the baked constants and the fuzzy table),
CasADi's version and the compiler command. Several processes that need the same library at
once (sweep workers) take a file lock: one compiles, the others wait and load its result. The
library is written under a temporary name and renamed into place, so a crash never leaves a
half-written one.

**A cache that trusts nothing it did not write.** A library in the cache is code that every
later run loads. The folder is created private (0700); a folder or library that is not the
user's own (or root's) or that others may write to is refused (:class:`UntrustedCacheError`:
``engine="fast"`` then runs on CasADi's VM with a warning). Each library's SHA-256 is recorded
beside it when it is compiled (``step-<key>.sha256``) and checked before it is loaded; a library
whose content does not match is compiled again. To share a prebuilt cache (a cluster's workers),
let one account build it, then make it read-only for everyone else (``chmod -R go-w``) and owned
by that account or root; every user points ``MOBMAN_PIN_CACHE`` at it.

**No slow first run.** ``engine="fast"`` does not wait for a library that is not in the cache:
:func:`compile_in_background` compiles it in a thread (from serialized copies of the functions,
so nothing is shared with the run) while the run goes on CasADi's VM; the next run of that
structure, in this process or another, loads the library. It is built twice: first
:attr:`Optimization.QUICK` (``-O0``: half the compile, a step about twice as slow), then
:attr:`Optimization.FULL` (``-O1``) behind it; a run loads the best one there is. A process that
ends waits for the quick library (:func:`finish_compiles`, at exit) and stops the optimized one
if it is still compiling (the next run builds it): no compiler is left running and no library
half written.

**Programs too.** The traced programs whose functions these libraries hold are kept in the same
folder and trusted the same way (:mod:`~mobman_pin.sim.engine.program_cache`): a new process
loads a structure's program instead of tracing it again.

Environment: ``MOBMAN_PIN_CACHE`` (the cache folder; default ``$XDG_CACHE_HOME/mobman_pin`` or
``~/.cache/mobman_pin``), ``CC`` (the compiler; default ``gcc``, then ``cc``).
"""

from __future__ import annotations

import atexit
import fcntl
import hashlib
import os
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from enum import Enum
from pathlib import Path
from typing import Any, NamedTuple

import casadi as ca

from ...errors import MobmanError
from ...files import cache_root

__all__ = [
    "CFLAGS",
    "LEVELS",
    "CompileError",
    "GeneratedHeader",
    "Optimization",
    "UntrustedCacheError",
    "abandon_optional",
    "best_cached",
    "cache_dir",
    "compile_in_background",
    "compiled_functions",
    "compiled_source",
    "ensure_library",
    "failed_compiles",
    "find_compiler",
    "finish_compiles",
    "is_cached",
    "library_key",
    "library_path",
    "pending_compiles",
    "quick_only",
    "register_background",
    "wait_first_libraries",
]

#: Flags of the compilation, besides its :class:`Optimization`.
CFLAGS: tuple[str, ...] = ("-fPIC", "-shared", "-fno-math-errno")


class Optimization(str, Enum):
    """How hard the C compiler works on a library: its flag.

    A new structure's first library is built :attr:`QUICK` (TIAGo's every-limit step: 6 s of
    ``gcc`` instead of 14, a step about twice as slow: 0.94 s for a 20 s run instead of 0.48),
    and the :attr:`FULL` one behind it when the machine has a core to spare; a run loads the best
    one in the cache (:func:`best_cached`)."""

    QUICK = "-O0"  #: the first build of ``engine="fast"``
    #: ``-O1``: on these straight-line graphs ``-O2``/``-O3`` take several times longer to compile
    #: for a few per cent of speed (docs/performance.md); ``engine="compiled"``'s build
    FULL = "-O1"


#: The levels, best first.
LEVELS: tuple[Optimization, ...] = (Optimization.FULL, Optimization.QUICK)
#: Flags of the hand-written C compiled with the generated code (the compiled loop's QP, GJK):
#: loops, where ``-O2`` pays, in a fraction of a second.
SOURCE_CFLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-fno-math-errno")


class GeneratedHeader(NamedTuple):
    """A C header the package generates (:mod:`~mobman_pin.sim.engine.c_layout`): among a library's
    ``sources``, written beside the C files that include it, its text part of the library's key."""

    name: str
    text: str

    def read_bytes(self) -> bytes:
        return self.text.encode()


def _source_bytes(src: Any) -> bytes:
    return src.read_bytes() if isinstance(src, GeneratedHeader) else Path(src).read_bytes()


class CompileError(MobmanError):
    """The C compiler failed on the generated step (the message holds its first error lines)."""


class UntrustedCacheError(CompileError):
    """The library cache (or a library in it) is not the user's own, or others may write to it."""


def _check_private(path: Path, what: str) -> None:
    """UntrustedCacheError unless ``path`` belongs to this user (or root) and no one else may write it."""
    st = path.stat()
    owners = {os.getuid(), 0}
    if st.st_uid not in owners:
        raise UntrustedCacheError(
            f"{what} {str(path)!r} belongs to another user (uid {st.st_uid}): its code would run in this "
            "process; use a cache of your own (MOBMAN_PIN_CACHE) or one owned by root"
        )
    if st.st_mode & 0o022:
        raise UntrustedCacheError(
            f"{what} {str(path)!r} is writable by others (mode {st.st_mode & 0o777:o}): anyone could put "
            "code there; chmod go-w it, or use a cache of your own (MOBMAN_PIN_CACHE)"
        )


def cache_dir() -> Path:
    """The folder of the compiled steps (created private on first use, checked at every use).

    Raises:
        UntrustedCacheError: If it is not the user's (or root's), or others may write to it.
    """
    base = cache_root()
    path = base / "engine"
    if not path.is_dir():
        base.mkdir(parents=True, exist_ok=True, mode=0o700)
        path.mkdir(exist_ok=True, mode=0o700)
    _check_private(path, "the engine cache folder")
    return path


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def trusted(lib: Path) -> bool:
    """Whether ``lib`` is the library this cache compiled: private, and its content's hash is the
    one recorded when it was compiled."""
    record = lib.with_suffix(".sha256")
    if not (lib.is_file() and record.is_file()):
        return False
    _check_private(lib, "the compiled library")
    _check_private(record, "the library's hash record")
    return record.read_text(encoding="ascii").strip() == _sha256(lib)


def find_compiler() -> list[str] | None:
    """The C compiler command (``$CC``, else ``gcc``, else ``cc``), or ``None`` if there is none."""
    cc = os.environ.get("CC")
    if cc:
        cmd = shlex.split(cc)
        return cmd if cmd and shutil.which(cmd[0]) else None
    for name in ("gcc", "cc"):
        found = shutil.which(name)
        if found:
            return [found]
    return None


#: What the generated code is made from besides the functions (part of every library's key).
CODEGEN = "cse"


#: Each function's serialization and its digest, by the function (serializing a large graph
#: takes 0.1-0.8 s, and a first run needs it three times: is it cached, compile it, keep the
#: program on disk).
_SERIALIZED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def serialized(f: ca.Function) -> tuple[bytes, str]:
    """``f``'s digest (the library key's part) and its serialization, computed once per function."""
    got = _SERIALIZED.get(f)
    if got is None:
        blob = f.serialize()
        got = _SERIALIZED[f] = (hashlib.sha256(f.name().encode() + b"\0" + blob.encode()).digest(), blob)
    return got


def remember_serialized(f: ca.Function, digest: bytes, blob: str) -> None:
    """Record that ``f`` was deserialized from ``blob`` of ``digest`` (a program loaded from disk:
    its library key without serializing it again)."""
    _SERIALIZED[f] = (digest, blob)


def _digest(f: ca.Function) -> bytes:
    return serialized(f)[0]


def library_key(
    functions: list[ca.Function],
    compiler: list[str],
    sources: tuple[Path, ...] = (),
    level: Optimization = Optimization.FULL,
) -> str:
    """The SHA-256 naming the library of ``functions`` (and the C ``sources`` compiled with them)
    built by ``compiler`` at ``level``."""
    h = hashlib.sha256()
    h.update(ca.__version__.encode())
    flags = [os.path.basename(compiler[0]), *compiler[1:], level.value, *CFLAGS, *SOURCE_CFLAGS, CODEGEN]
    h.update(" ".join(flags).encode())
    for f in functions:
        h.update(_digest(f))
    for src in sources:
        h.update(b"\0source\0" + _source_bytes(src))
    return h.hexdigest()[:32]


def _optimized(f: ca.Function) -> ca.Function:
    """``f`` with its common subexpressions eliminated (the same function, fewer nodes: the C the
    code generator writes is smaller and faster; the VM's functions are built without it)."""
    if not f.is_a("SXFunction"):
        return f
    return ca.Function(f.name(), f.sx_in(), f.call(f.sx_in()), {"cse": True})


class Abandoned(Exception):  # noqa: N818 - a control-flow signal, not an error
    """A compile given up (the process ends, and the library was only an optimization)."""


def _run(cmd: list[str], compiler: list[str], abandon: threading.Event | None = None) -> None:
    """Run a compiler command; CompileError with its first lines if it fails; :class:`Abandoned`
    (the compiler stopped) if ``abandon`` is set meanwhile."""
    # a session of its own: stopping it stops its cc1 and as too (they hold its pipes open)
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        while True:
            try:
                out, err = proc.communicate(timeout=0.1)
                break
            except subprocess.TimeoutExpired:
                if abandon is not None and abandon.is_set():
                    raise Abandoned() from None
    except BaseException:  # abandoned, interrupted, or the process ends: no compiler left running
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        proc.communicate()
        raise
    if proc.returncode != 0:
        said = (err.strip() or out.strip()).splitlines()[:5]
        first = "; ".join(said) if said else f"it exited with status {proc.returncode} and said nothing"
        raise CompileError(f"the C compiler failed on the generated step ({compiler[0]}): {first}")


def _compile(
    functions: list[ca.Function],
    compiler: list[str],
    target: Path,
    sources: tuple = (),
    level: Optimization = Optimization.FULL,
    abandon: threading.Event | None = None,
) -> None:
    with tempfile.TemporaryDirectory(prefix="mobman-cg-") as tmp:
        cg = ca.CodeGenerator("mobman_step.c", {"with_header": False})
        for f in functions:
            cg.add(_optimized(f))
        cg.generate(tmp + os.sep)
        src = Path(tmp) / "mobman_step.c"
        objects = [str(o) for o in _source_objects(sources, compiler, abandon)]
        cmd = [*compiler, level.value, *CFLAGS, str(src), *objects]
        install(lambda out: _run([*cmd, "-o", out, "-lm"], compiler, abandon), target)


def _sources_key(compiler: list[str], sources: tuple, flags: tuple[str, ...] = ()) -> str:
    """The SHA-256 naming what the hand-written C ``sources`` compile to with ``compiler``,
    :data:`SOURCE_CFLAGS` and ``flags``."""
    command = [os.path.basename(compiler[0]), *compiler[1:], *SOURCE_CFLAGS, *flags]
    h = hashlib.sha256(" ".join(command).encode())
    for src in sources:
        h.update(b"\0source\0" + _source_bytes(src))
    return h.hexdigest()[:32]


def _source_objects(sources: tuple, compiler: list[str], abandon: threading.Event | None) -> list[Path]:
    """The objects of the hand-written C among ``sources`` (small, compiled optimized), from the
    cache or compiled now: the same for every library that links them (1.2 s of ``-O2`` each,
    once per machine instead of once per library)."""
    files = [s for s in sources if not isinstance(s, GeneratedHeader)]
    if not files:
        return []
    key = _sources_key(compiler, sources)
    objects = []
    for k, source in enumerate(files):
        obj = cache_dir() / f"source-{key}-{k}.o"

        def build(target: Path, source=source) -> None:
            with tempfile.TemporaryDirectory(prefix="mobman-src-") as tmp:
                for header in (s for s in sources if isinstance(s, GeneratedHeader)):
                    (Path(tmp) / header.name).write_text(header.text, encoding="utf-8")
                cmd = [*compiler, *SOURCE_CFLAGS, f"-I{tmp}", "-c", str(source)]
                install(lambda out: _run([*cmd, "-o", out], compiler, abandon), target)

        _cached(obj, build)
        objects.append(obj)
    return objects


def install(build, target: Path) -> None:
    """``build(path)`` writes a library at ``path``: put it in place as ``target``, private, its
    SHA-256 recorded beside it; both renamed into place, so that no crash leaves half of either."""
    partial = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    record = target.with_suffix(".sha256")
    partial_record = record.with_name(f".{record.name}.{os.getpid()}.tmp")
    try:
        build(str(partial))
        os.chmod(partial, 0o700)
        partial_record.write_text(_sha256(partial), encoding="ascii")
        os.chmod(partial_record, 0o600)
        os.replace(partial, target)
        os.replace(partial_record, record)
    finally:
        partial.unlink(missing_ok=True)
        partial_record.unlink(missing_ok=True)


def _cached(lib: Path, build) -> bool:
    """Make sure the cache holds ``lib``, whole and trusted (``build(lib)`` if not, under the
    library's file lock: one process compiles, the others wait for it). Whether this call built it."""
    if trusted(lib):
        return False
    with open(lib.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if trusted(lib):  # another process compiled it meanwhile
                return False
            build(lib)  # missing, or not what was compiled: compile it (again)
            return True
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def compiled_source(name: str, sources: tuple[Path, ...], flags: tuple[str, ...] = ()) -> Path:
    """The shared library of the hand-written C ``sources`` (compiled with :data:`SOURCE_CFLAGS`
    and ``flags``: include folders, libraries to link), from the cache or compiled now; named
    ``<name>-<key>.so`` by a SHA-256 of the sources, the compiler and the flags.

    Raises:
        UntrustedCacheError: If the cache or the library is not private (module docstring).
        CompileError: If there is no C compiler, or it fails.
    """
    compiler = find_compiler()
    if compiler is None:
        raise CompileError(f"{name} needs a C compiler and none was found (set CC, or install gcc)")
    lib = cache_dir() / f"{name}-{_sources_key(compiler, sources, flags)}.so"
    cmd = [*compiler, *SOURCE_CFLAGS, "-shared", *map(str, sources), *flags]
    _cached(lib, lambda target: install(lambda out: _run([*cmd, "-o", out, "-lm"], compiler), target))
    return lib


def library_path(
    functions: list[ca.Function],
    compiler: list[str],
    sources: tuple = (),
    level: Optimization = Optimization.FULL,
) -> Path:
    """Where the library of ``functions`` (and ``sources``) built at ``level`` is kept."""
    return cache_dir() / f"step-{library_key(functions, compiler, sources, level)}.so"


def best_cached(
    functions: list[ca.Function], compiler: list[str], sources: tuple = ()
) -> Optimization | None:
    """The best level (:data:`LEVELS`) at which the library of ``functions`` is in the cache,
    whole and trusted; ``None``: at none.

    Raises:
        UntrustedCacheError: If the cache or a library is not private.
    """
    for level in LEVELS:
        if trusted(library_path(functions, compiler, sources, level)):
            return level
    return None


def ensure_library(
    functions: list[ca.Function],
    compiler: list[str],
    sources: tuple = (),
    level: Optimization = Optimization.FULL,
    abandon: threading.Event | None = None,
) -> tuple[Path, bool]:
    """The library of ``functions`` at ``level``, from the cache or compiled now; its path and
    whether this call compiled it."""
    lib = library_path(functions, compiler, sources, level)
    return lib, _cached(lib, lambda target: _compile(functions, compiler, target, sources, level, abandon))


def compiled_functions(
    functions: list[ca.Function],
    compiler: list[str],
    sources: tuple[Path, ...] = (),
    level: Optimization = Optimization.FULL,
) -> tuple[list[ca.Function], Path, bool]:
    """The ``functions`` as compiled C (with the C ``sources`` beside them in the library): the
    best library in the cache that is at least ``level``, or one compiled now at ``level``.

    Returns:
        The loaded functions (same names and signatures), the library's path, and whether it was
        compiled by this call (``False``: found in the cache, checked).

    Raises:
        UntrustedCacheError: If the cache or the library is not private (module docstring).
        CompileError: If the compiler fails.
    """
    best = best_cached(functions, compiler, sources)
    if best is not None and LEVELS.index(best) <= LEVELS.index(level):
        lib, built = library_path(functions, compiler, sources, best), False
    else:
        lib, built = ensure_library(functions, compiler, sources, level)
    return [ca.external(f.name(), str(lib)) for f in functions], lib, built


def is_cached(functions: list[ca.Function], compiler: list[str], sources: tuple[Path, ...] = ()) -> bool:
    """Whether a library of ``functions`` is in the cache at some level, whole and trusted.

    Raises:
        UntrustedCacheError: If the cache or the library is not private.
    """
    return best_cached(functions, compiler, sources) is not None


class BackgroundCompile(threading.Thread):
    """A library being compiled into the cache at each of ``levels`` in turn
    (:func:`compile_in_background`).

    Attributes:
        error: The :class:`CompileError` (or other exception) it ended with, or ``None``.
        first_ready: Set once the first level's library is in the cache (or the compile failed).
    """

    def __init__(
        self,
        blobs: list[str],
        compiler: list[str],
        key: str,
        sources: tuple = (),
        levels: tuple = LEVELS[::-1],
        behind: bool = False,
    ) -> None:
        # a daemon, waited for at exit by finish_compiles (which first stops what is optional)
        super().__init__(name=f"mobman-compile-{key[:12]}", daemon=True)
        self._blobs, self._compiler, self._sources, self._levels = blobs, compiler, sources, levels
        self._behind = behind
        self.error: BaseException | None = None
        self.first_ready = threading.Event()
        self._abandon = threading.Event()
        #: Whether its error has been told (:func:`failed_compiles`).
        self.reported = False

    @property
    def optional(self) -> bool:
        """Whether what is left is only an optimization (its first level is in the cache, or it
        builds the optimized library of a structure that has a quick one)."""
        return (self._behind or self.first_ready.is_set()) and self.error is None

    def abandon(self) -> None:
        """Give up what is left of an optional compile (the compiler is stopped; nothing half written)."""
        if self.optional:
            self._abandon.set()

    def run(self) -> None:
        try:
            functions = [ca.Function.deserialize(b) for b in self._blobs]
            for k, level in enumerate(self._levels):
                optional = self._behind or k > 0
                if optional and (self._abandon.is_set() or _NO_MORE_OPTIMIZING.is_set()):
                    break
                abandon = self._abandon if optional else None
                ensure_library(functions, self._compiler, self._sources, level, abandon)
                self.first_ready.set()
        except Abandoned:
            pass
        except BaseException as exc:  # kept for the next run to report
            self.error = exc
        finally:
            self.first_ready.set()


_BACKGROUND: dict[str, BackgroundCompile] = {}
_BACKGROUND_LOCK = threading.Lock()
#: Set when the process ends: a compile that is only an optimization is not started any more.
_NO_MORE_OPTIMIZING = threading.Event()


#: The levels a background compile builds in turn (:func:`quick_only`: the quick one alone).
_BACKGROUND_LEVELS: tuple[Optimization, ...] = LEVELS[::-1]


def quick_only() -> None:
    """Background compiles of this process build the quick library alone (a child that
    compiles ahead: the optimized one is not its work)."""
    global _BACKGROUND_LEVELS
    _BACKGROUND_LEVELS = (Optimization.QUICK,)


def compile_in_background(
    functions: list[ca.Function],
    compiler: list[str],
    sources: tuple[Path, ...] = (),
    levels: tuple[Optimization, ...] | None = None,
    behind: bool = False,
) -> BackgroundCompile:
    """Start compiling ``functions`` (and ``sources``) into the cache in a thread, at each of
    ``levels`` in turn (default: quick, then full), once per library and process; the thread
    already started for it if there is one (running, or ended: see its ``error``). ``behind``:
    the whole of it is an optimization (given up at exit)."""
    levels = _BACKGROUND_LEVELS if levels is None else levels
    key = library_key(functions, compiler, sources, levels[-1])
    with _BACKGROUND_LOCK:
        job = _BACKGROUND.get(key)
        if job is None or (not job.is_alive() and job.error is None):  # none yet, or its library gone
            blobs = [serialized(f)[1] for f in functions]
            job = _BACKGROUND[key] = BackgroundCompile(
                blobs, compiler, key, tuple(sources), tuple(levels), behind
            )
            job.start()
    return job


def register_background(key: str, job: Any) -> None:
    """Count ``job`` (``is_alive``, ``join``, ``error``, ``reported``: a child tracing and compiling
    a structure, :mod:`~mobman_pin.sim.engine.first_run`) among this process's background
    compilations, waited for and reported as they are."""
    with _BACKGROUND_LOCK:
        _BACKGROUND[key] = job


def pending_compiles(optional: bool = True) -> list[BackgroundCompile]:
    """The background compilations still running in this process (and the children compiling
    for it); without ``optional``, only those whose first library is not yet in the cache."""
    with _BACKGROUND_LOCK:
        return [
            job
            for job in _BACKGROUND.values()
            if job.is_alive() and (optional or not getattr(job, "optional", False))
        ]


def wait_first_libraries() -> list:
    """Wait until each background compile of this process has its first library in the cache (a
    child tracing a structure: until it ends); the compiles waited for."""
    jobs = pending_compiles()
    for job in jobs:
        ready = getattr(job, "first_ready", None)
        if ready is not None:
            ready.wait()
        else:
            job.join()
    return jobs


def abandon_optional() -> None:
    """Stop the compiles that are only optimizations (the process ends: the next one compiles
    them, or runs on the quick library meanwhile)."""
    _NO_MORE_OPTIMIZING.set()
    with _BACKGROUND_LOCK:
        jobs = list(_BACKGROUND.values())
    for job in jobs:
        stop = getattr(job, "abandon", None)
        if stop is not None and job.is_alive():
            stop()


def finish_compiles() -> None:
    """Wait for the compiles whose first library is not yet in the cache, then stop the ones
    that are only optimizations (what a process does before it ends: the next run finds a
    library, and no compiler is left running)."""
    while pending_compiles(optional=False):
        time.sleep(0.02)
    abandon_optional()
    with _BACKGROUND_LOCK:
        jobs = list(_BACKGROUND.values())
    for job in jobs:  # what is left ends now (stopped); and the last reports of a child
        job.join()
    _NO_MORE_OPTIMIZING.clear()  # (a process that goes on, as a test's or a notebook's, optimizes again)


def failed_compiles() -> list[BackgroundCompile]:
    """The background compilations that ended with an error not yet reported (each is returned
    once: the caller reports it)."""
    with _BACKGROUND_LOCK:
        failed = [
            job for job in _BACKGROUND.values() if not job.is_alive() and job.error and not job.reported
        ]
        for job in failed:
            job.reported = True
        return failed


@atexit.register
def _report_failures_at_exit() -> None:  # a script's last run: say what the next one will meet
    for job in failed_compiles():
        print(f"mobman_pin: {job.error}; the fast engine runs on CasADi's VM", file=sys.stderr)


atexit.register(finish_compiles)  # no compiler left running, no library half written
