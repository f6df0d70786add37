"""Atomic file output, the package's one writer: every file it writes appears whole or not at all."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from .errors import InputError, MobmanError

__all__ = [
    "LOCK_NAME",
    "MANIFEST",
    "FolderLock",
    "atomic_write",
    "cache_root",
    "file_mode",
    "finish_run_folder",
    "remove_temporaries",
]

#: Suffix of the temporary files :func:`atomic_write` writes beside their target.
_TMP_SUFFIX = ".tmp"


def cache_root() -> Path:
    """The package's cache folder (not created here): ``$MOBMAN_PIN_CACHE``, else
    ``$XDG_CACHE_HOME/mobman_pin``, else ``~/.cache/mobman_pin``."""
    root = os.environ.get("MOBMAN_PIN_CACHE")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "mobman_pin"


def file_mode() -> int:
    """``0o666`` less the process's umask: the mode ``open()`` would give a new file."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp)`` for a temporary file beside ``path``, then rename it over ``path``.

    On any failure (including KeyboardInterrupt) the temporary file is removed and ``path`` is
    left as it was. The file keeps the permissions of the file it replaces, or gets those of an
    ordinary new file (not mkstemp's 0600); it is flushed to disk before the rename.

    Raises:
        InputError: If the folder does not exist.
        MobmanError: If the file cannot be written (the OSError is chained).
    """
    path = Path(path)
    folder = path.parent
    if not folder.is_dir():
        raise InputError(f"cannot write {str(path)!r}: folder {str(folder)!r} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix + _TMP_SUFFIX, dir=folder)
    except OSError as exc:
        raise MobmanError(f"cannot create a file in {str(folder)!r}: {exc}") from exc
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        mode = (path.stat().st_mode & 0o7777) if path.exists() else file_mode()
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise MobmanError(f"cannot write {str(path)!r}: {exc}") from exc
        raise
    return path


#: Name of the manifest a command writes into its output folder: the files of its last run.
MANIFEST = "mobman-run.json"


def finish_run_folder(folder: str | os.PathLike, written: list[str | os.PathLike]) -> list[Path]:
    """Record the files a run wrote into ``folder``; remove those an earlier run wrote and this one did not.

    Each command keeps a manifest (:data:`MANIFEST`) of the files it wrote, so that an output folder
    holds exactly the files of the run that wrote it last: a file listed by the previous manifest
    and not written this time is deleted. Files the package did not write are never touched.

    Args:
        folder: The output folder.
        written: The files this run wrote (paths inside ``folder``).

    Returns:
        The files removed.
    """
    import json

    folder = Path(folder)
    mine = sorted({str(Path(p).resolve().relative_to(folder.resolve())) for p in written})
    manifest = folder / MANIFEST
    before: list[str] = []
    if manifest.is_file():
        try:
            before = [str(p) for p in json.loads(manifest.read_text(encoding="utf-8")).get("files", [])]
        except (OSError, ValueError, AttributeError):
            before = []
    removed = []
    for rel in sorted(set(before) - set(mine)):
        p = (folder / rel).resolve()
        if folder.resolve() in p.parents and p.is_file():
            p.unlink()
            removed.append(p)
            parent = p.parent
            while parent != folder.resolve() and parent.is_dir() and not any(parent.iterdir()):
                parent.rmdir()
                parent = parent.parent
    text = json.dumps({"files": mine}, indent=1)
    atomic_write(manifest, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return removed


def remove_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files an interrupted :func:`atomic_write` left in ``folder`` (recursively).

    They are the hidden files ``.<name>.<random><suffix>.tmp``; call it only on a folder that no
    other run is writing into (one that this process holds a :class:`FolderLock` on).

    Returns:
        The files removed.
    """
    removed = []
    for p in Path(folder).rglob(f".*{_TMP_SUFFIX}"):
        if p.is_file() and not p.is_symlink() and p.name.count(".") >= 3:
            try:
                p.unlink()
            except OSError:
                continue
            removed.append(p)
    return removed


#: Name of the lock file a command holds in its output folder while it runs.
LOCK_NAME = ".mobman-pin.lock"


class FolderLock:
    """An exclusive lock on an output folder, held while one run writes into it.

    A second run into a held folder is refused at once (no waiting). The lock is an ``flock`` on
    :data:`LOCK_NAME` in the folder, so it is released however the holder ends (a crash or
    ``kill -9`` included); the file names the holder's process id for the message and is removed
    when the holder releases it.

    Raises:
        MobmanError: From :meth:`acquire`, if another process holds the folder.
    """

    def __init__(self, folder: str | os.PathLike) -> None:
        self.path = Path(folder) / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> FolderLock:
        import fcntl

        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
                os.close(fd)
                raise MobmanError(
                    f"output folder {str(self.path.parent)!r} is in use by another mobman-pin run "
                    f"(process {holder}); wait for it to end, or choose another --out"
                ) from None
            try:  # the holder before may have removed the file between our open and our lock
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self._fd)  # closing releases the flock
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
