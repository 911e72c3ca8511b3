"""Output files that a crash never leaves half-written: each is written to a temporary beside it, flushed
to disk, then renamed onto the target (atomic on POSIX), so the target holds either the old complete file
or the new complete one (the USD writer exports through it too). Also the checks of output paths that
every command runs before anything compiles: a bad path fails in a second, not after the simulation."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path`` to write; on success it replaces ``path``, on any exception
    (Ctrl-C included) it is removed and ``path`` is left as it was."""
    target = Path(path)
    tmp = target.with_name(f".{target.name}.tmp{target.suffix}")  # same suffix: writers pick formats by it
    try:
        yield tmp
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    if hasattr(os, "O_DIRECTORY"):  # make the rename itself durable
        fd = os.open(target.absolute().parent, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


# Output paths, checked before a run starts (here, for UsdWriter, record and the command line alike),
# so that a bad path fails in a second rather than after the simulation.

def _as_path(name, value) -> Path:
    if not isinstance(value, (str, os.PathLike)):
        raise TypeError(f"{name}={value!r} must be a file path (str or os.PathLike), not {type(value).__name__}")
    return Path(value)


def _probe_writable(name, value, directory: Path) -> None:
    """Create and delete a file in ``directory``: permission bits alone would say yes to root, and
    nothing but trying tells a read-only mount or a pseudo-filesystem such as /proc."""
    try:
        fd, probe = tempfile.mkstemp(dir=directory, prefix=".warp-dem-write-test-")
    except OSError as e:
        raise PermissionError(f"{name}={os.fspath(value)!r}: cannot create files in directory "
                              f"{os.fspath(directory)!r} ({e.strerror or e})") from None
    os.close(fd)
    os.unlink(probe)


def _check_parent(name, value, p: Path) -> None:
    parent = p.absolute().parent
    if not parent.exists():
        raise FileNotFoundError(f"{name}={os.fspath(value)!r}: directory {os.fspath(parent)!r} does not exist")
    if not parent.is_dir():
        raise NotADirectoryError(f"{name}={os.fspath(value)!r}: {os.fspath(parent)!r} is not a directory")
    _probe_writable(name, value, parent)


def writable_file(name, value, suffixes=None) -> Path:
    """``value`` as a Path that a file can be written to: ending in one of ``suffixes`` (if given), not a
    directory, in an existing, writable directory. TypeError for a non-path, ValueError for a wrong
    suffix, OSError (FileNotFoundError, NotADirectoryError, ...) for the file system saying no."""
    p = _as_path(name, value)
    if suffixes and p.suffix not in suffixes:
        raise ValueError(f"{name}={os.fspath(value)!r} must end in {' or '.join(suffixes)}")
    if p.is_dir():
        raise IsADirectoryError(f"{name}={os.fspath(value)!r} is a directory; allowed: a file name"
                                + (f" ending in {' or '.join(suffixes)}" if suffixes else ""))
    _check_parent(name, value, p)
    return p


def writable_dir(name, value) -> Path:
    """``value`` as a Path of a writable directory: one that exists, or one that can be made in an existing,
    writable parent (one level only: a typo in a parent should not create a tree)."""
    p = _as_path(name, value)
    if p.exists():
        if not p.is_dir():
            raise NotADirectoryError(f"{name}={os.fspath(value)!r} exists and is not a directory")
        _probe_writable(name, value, p)
    else:
        _check_parent(name, value, p)
    return p

