"""Output files that a crash never leaves half-written: each is written to a temporary beside it, flushed
to disk, then renamed onto the target (atomic on POSIX), so the target holds either the old complete file
or the new complete one. The USD writer does the same with its own exporter (usd.py)."""

from __future__ import annotations

import contextlib
import os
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


def write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
