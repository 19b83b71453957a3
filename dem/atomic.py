"""Atomic file writes: the one helper every writer of Mastic uses.

A file is written to a temporary file in its destination folder, flushed to disk
(``fsync``), given the mode an ordinary ``open()`` would give it under the user's umask,
and moved over the destination with ``os.replace``. A reader never sees half a file; a
writer that fails (an exception, Ctrl-C, SIGTERM turned into an exception) leaves the old
file as it was and no temporary file behind.

Only the standard library is imported, so ``shapes/`` (which never imports Taichi) uses it.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from typing import IO, Iterator


def umask() -> int:
    """The process's umask (permission bits an ``open()`` or ``mkdir()`` clears)."""
    # Linux reports it without changing it; os.umask() must set it to read it, which
    # would race with a thread creating a file at that moment
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """Mode of a new file under the umask (``0o644`` for the usual umask 022)."""
    return 0o666 & ~umask()


def dir_mode() -> int:
    """Mode of a new folder under the umask (``0o755`` for the usual umask 022)."""
    return 0o777 & ~umask()


@contextlib.contextmanager
def replacing(path: str | os.PathLike, binary: bool = True, encoding: str = "utf-8") -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; on a clean exit of the block it
    replaces ``path`` (fsync, umask mode, ``os.replace``), on an exception it is removed and
    ``path`` is left untouched. The folder of ``path`` must exist."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": encoding})) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, file_mode())    # mkstemp makes 0600
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_bytes(path: str | os.PathLike, data: bytes) -> str:
    """Write ``data`` to ``path`` atomically; returns ``path`` as a string."""
    with replacing(path) as fh:
        fh.write(data)
    return os.fspath(path)


def write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> str:
    """Write ``text`` to ``path`` atomically; returns ``path`` as a string."""
    with replacing(path, binary=False, encoding=encoding) as fh:
        fh.write(text)
    return os.fspath(path)


def make_temp_dir(parent: str, prefix: str) -> str:
    """A new empty folder in ``parent`` with a unique name starting with ``prefix``, with the
    umask's mode (``tempfile.mkdtemp`` makes 0700, which would stay on a run directory)."""
    path = tempfile.mkdtemp(prefix=prefix, dir=parent)
    os.chmod(path, dir_mode())
    return path


@contextlib.contextmanager
def replacing_by_name(path: str | os.PathLike) -> Iterator[str]:
    """For writers that take a file name, not a file object (meshio's VTK writer): yields
    the name of a temporary file beside ``path``; on a clean exit of the block that file
    is flushed to disk, given the umask's mode and moved over ``path``; on an exception it
    is removed and ``path`` is left untouched."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    base, ext = os.path.splitext(os.path.basename(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{base}.", suffix=f".tmp{ext}", dir=folder)
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
