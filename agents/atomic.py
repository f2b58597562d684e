"""Atomic file writes: a temporary file in the target's folder, renamed over it when complete.

A reader (or a crash) never sees a half-written result, checkpoint or plot.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def atomic_path(path: Path, suffix: str | None = None) -> Iterator[Path]:
    """A temporary path to write; on success it replaces ``path`` (with the usual permissions).

    ``suffix`` defaults to ``path``'s (savers such as matplotlib and SB3 read the format from it).
    On an exception the temporary file is removed and ``path`` is left as it was.
    """
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix if suffix is None else suffix
    )
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (newlines as given: CSV writers choose their own)."""
    with atomic_path(path, ".tmp") as tmp, tmp.open("w", newline="") as f:
        f.write(text)
