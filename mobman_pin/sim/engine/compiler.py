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
structure, in this process or another, loads the library. The thread is not a daemon: a process
that ends first waits for it, so no compiler is left running and no library half written.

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
import subprocess
import sys
import tempfile
import threading
import weakref
from pathlib import Path
from typing import Any, NamedTuple

import casadi as ca

from ...errors import MobmanError

__all__ = [
    "CFLAGS",
    "CompileError",
    "GeneratedHeader",
    "UntrustedCacheError",
    "cache_dir",
    "compile_in_background",
    "compiled_functions",
    "compiled_source",
    "failed_compiles",
    "find_compiler",
    "is_cached",
    "library_key",
    "pending_compiles",
    "register_background",
]

#: Flags of the compilation (``-O1``: on these straight-line graphs ``-O2``/``-O3`` take several
#: times longer to compile for a few per cent of speed; docs/performance.md).
CFLAGS: tuple[str, ...] = ("-O1", "-fPIC", "-shared", "-fno-math-errno")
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
    root = os.environ.get("MOBMAN_PIN_CACHE")
    if root:
        base = Path(root)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = (Path(xdg) if xdg else Path.home() / ".cache") / "mobman_pin"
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


def library_key(functions: list[ca.Function], compiler: list[str], sources: tuple[Path, ...] = ()) -> str:
    """The SHA-256 naming the library of ``functions`` (and the C ``sources`` compiled with them)
    built by ``compiler``."""
    h = hashlib.sha256()
    h.update(ca.__version__.encode())
    h.update(
        " ".join([os.path.basename(compiler[0]), *compiler[1:], *CFLAGS, *SOURCE_CFLAGS, CODEGEN]).encode()
    )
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


def _run(cmd: list[str], compiler: list[str]) -> None:
    """Run a compiler command; CompileError with its first lines if it fails."""
    run = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        said = (run.stderr.strip() or run.stdout.strip()).splitlines()[:5]
        first = "; ".join(said) if said else f"it exited with status {run.returncode} and said nothing"
        raise CompileError(f"the C compiler failed on the generated step ({compiler[0]}): {first}")


def _compile(functions: list[ca.Function], compiler: list[str], target: Path, sources: tuple = ()) -> None:
    with tempfile.TemporaryDirectory(prefix="mobman-cg-") as tmp:
        cg = ca.CodeGenerator("mobman_step.c", {"with_header": False})
        for f in functions:
            cg.add(_optimized(f))
        cg.generate(tmp + os.sep)
        src = Path(tmp) / "mobman_step.c"
        objects = []
        for header in (s for s in sources if isinstance(s, GeneratedHeader)):
            (Path(tmp) / header.name).write_text(header.text, encoding="utf-8")
        files = [s for s in sources if not isinstance(s, GeneratedHeader)]
        for k, source in enumerate(files):  # the hand-written C: small, compiled optimized
            obj = Path(tmp) / f"source{k}.o"
            _run([*compiler, *SOURCE_CFLAGS, f"-I{tmp}", "-c", str(source), "-o", str(obj)], compiler)
            objects.append(str(obj))
        cmd = [*compiler, *CFLAGS, str(src), *objects]
        install(lambda out: _run([*cmd, "-o", out, "-lm"], compiler), target)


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
    command = [os.path.basename(compiler[0]), *compiler[1:], *SOURCE_CFLAGS, *flags]
    h = hashlib.sha256(" ".join(command).encode())
    for src in sources:
        h.update(b"\0source\0" + _source_bytes(src))
    lib = cache_dir() / f"{name}-{h.hexdigest()[:32]}.so"
    cmd = [*compiler, *SOURCE_CFLAGS, "-shared", *map(str, sources), *flags]
    _cached(lib, lambda target: install(lambda out: _run([*cmd, "-o", out, "-lm"], compiler), target))
    return lib


def compiled_functions(
    functions: list[ca.Function], compiler: list[str], sources: tuple[Path, ...] = ()
) -> tuple[list[ca.Function], Path, bool]:
    """The ``functions`` as compiled C (with the C ``sources`` beside them in the library), from
    the cache or compiled now.

    Returns:
        The loaded functions (same names and signatures), the library's path, and whether it was
        compiled by this call (``False``: found in the cache, checked).

    Raises:
        UntrustedCacheError: If the cache or the library is not private (module docstring).
        CompileError: If the compiler fails.
    """
    key = library_key(functions, compiler, sources)
    lib = cache_dir() / f"step-{key}.so"
    built = _cached(lib, lambda target: _compile(functions, compiler, target, sources))
    return [ca.external(f.name(), str(lib)) for f in functions], lib, built


def is_cached(functions: list[ca.Function], compiler: list[str], sources: tuple[Path, ...] = ()) -> bool:
    """Whether the library of ``functions`` is in the cache, whole and trusted (nothing to compile).

    Raises:
        UntrustedCacheError: If the cache or the library is not private.
    """
    return trusted(cache_dir() / f"step-{library_key(functions, compiler, sources)}.so")


class BackgroundCompile(threading.Thread):
    """A library being compiled into the cache (:func:`compile_in_background`).

    Attributes:
        error: The :class:`CompileError` (or other exception) it ended with, or ``None``.
    """

    def __init__(self, blobs: list[str], compiler: list[str], key: str, sources: tuple = ()) -> None:
        super().__init__(name=f"mobman-compile-{key[:12]}", daemon=False)
        self._blobs, self._compiler, self._sources = blobs, compiler, sources
        self.error: BaseException | None = None
        #: Whether its error has been told (:func:`failed_compiles`).
        self.reported = False

    def run(self) -> None:
        try:
            compiled_functions(
                [ca.Function.deserialize(b) for b in self._blobs], self._compiler, self._sources
            )
        except BaseException as exc:  # kept for the next run to report
            self.error = exc


_BACKGROUND: dict[str, BackgroundCompile] = {}
_BACKGROUND_LOCK = threading.Lock()


def compile_in_background(
    functions: list[ca.Function], compiler: list[str], sources: tuple[Path, ...] = ()
) -> BackgroundCompile:
    """Start compiling ``functions`` (and ``sources``) into the cache in a thread, once per library
    and process; the thread already started for it if there is one (running, or ended: see its
    ``error``)."""
    key = library_key(functions, compiler, sources)
    with _BACKGROUND_LOCK:
        job = _BACKGROUND.get(key)
        if job is None or (not job.is_alive() and job.error is None):  # none yet, or its library gone
            blobs = [serialized(f)[1] for f in functions]
            job = _BACKGROUND[key] = BackgroundCompile(blobs, compiler, key, tuple(sources))
            job.start()
    return job


def register_background(key: str, job: Any) -> None:
    """Count ``job`` (``is_alive``, ``join``, ``error``, ``reported``: a child tracing and compiling
    a structure, :mod:`~mobman_pin.sim.engine.first_run`) among this process's background
    compilations, waited for and reported as they are."""
    with _BACKGROUND_LOCK:
        _BACKGROUND[key] = job


def pending_compiles() -> list[BackgroundCompile]:
    """The background compilations still running in this process (and the children compiling
    for it)."""
    with _BACKGROUND_LOCK:
        return [job for job in _BACKGROUND.values() if job.is_alive()]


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
