"""Traced programs kept on disk: a new process loads the program of a structure traced before
instead of tracing it again.

Tracing a structure's step is most of a short run in a new process (TIAGo 6D: about 1.5 s of
trace and serialization for a 0.17 s compiled run), and every command-line call or sweep
worker is a new process. :func:`load_program <mobman_pin.sim.engine.loading.load_program>` keeps
each program it traced in the engine's cache (``program-<key>.pkl``) with the functions it
built, their serializations and digests (so the library's key needs no serialization either),
and the traced limited step. The key is a SHA-256 of the program's structure key
(:func:`~mobman_pin.sim.engine.loading.program_key`), CasADi's version and the package's own
source: a change of the code that traces makes a new key, never a stale program.

A program file is code-equivalent data (it is unpickled), so it is trusted as the libraries are
(:mod:`~mobman_pin.sim.engine.compiler`): private, its SHA-256 recorded when it was written and
checked before it is read; one that does not match is traced again and rewritten.
"""

from __future__ import annotations

import functools
import hashlib
import pickle
import zlib
from pathlib import Path
from typing import Any

import casadi as ca

from .compiler import cache_dir, install, remember_serialized, serialized, trusted

__all__ = ["is_kept", "load", "program_file", "source_digest", "store"]

#: The format of the program files (part of their key): 2, a zlib-compressed pickle.
FORMAT = 2
#: zlib's level: the serialized graphs shrink about 7× (the paper's qp + traction program, 12.6 MB
#: to 1.8 MB) in 0.1 s; higher levels take 3× longer for 15 % less.
LEVEL = 1


@functools.cache
def source_digest() -> str:
    """A SHA-256 of the package's Python sources (the code that traces a program)."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()


def program_file(key: tuple) -> Path:
    """Where the program of the structure ``key`` is kept."""
    h = hashlib.sha256(repr((FORMAT, ca.__version__, source_digest(), key)).encode())
    return cache_dir() / f"program-{h.hexdigest()[:32]}.pkl"


def _pack(f: ca.Function | None) -> tuple | None:
    return None if f is None else serialized(f)


def _unpack(packed: tuple | None) -> ca.Function | None:
    if packed is None:
        return None
    digest, blob = packed
    f = ca.Function.deserialize(blob)
    remember_serialized(f, digest, blob)
    return f


def store(key: tuple, program: Any) -> None:
    """Keep ``program`` (what it has built) on disk for the structure ``key``; written whole or
    not at all."""
    state = program.snapshot(_pack)
    data = zlib.compress(pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL), LEVEL)
    target = program_file(key)
    install(lambda out: Path(out).write_bytes(data), target)


def is_kept(key: tuple) -> bool:
    """Whether a program of the structure ``key`` is on disk, whole and trusted.

    Raises:
        UntrustedCacheError: If the cache or the file is not private.
    """
    return trusted(program_file(key))


def load(key: tuple, program_type: type) -> Any | None:
    """The program of the structure ``key`` kept on disk, or ``None`` (none, or not trusted).

    Raises:
        UntrustedCacheError: If the cache or the file is not private.
    """
    path = program_file(key)
    if not trusted(path):
        return None
    try:
        state = pickle.loads(zlib.decompress(path.read_bytes()))
        return program_type.restore(state, _unpack)
    except Exception:  # a file of another layout: traced again (and rewritten)
        return None
