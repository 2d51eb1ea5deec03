"""Atomic file writes: nothing a user made is ever half-written.

Every file FaceEdit writes (images, landmarks, models, projects, meshes) goes through
``atomic_write``: the data goes to a temporary file in the same folder, is flushed to disk,
and only then renamed over the target, so a crash or a full disk leaves the old file intact.
"""

from __future__ import annotations

import functools
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO


@functools.cache
def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb", encoding: str | None = None) -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; on a clean exit it replaces ``path``.

    ``mode`` is "wb" or "w" (text, with ``encoding``, default utf-8, and "\\n" newlines).
    The new file gets the usual permissions (0666 less the umask). On any exception the
    temporary file is removed, ``path`` is untouched and the exception propagates (an
    ``OSError`` for an unwritable folder, a full disk, ...).
    """
    path = Path(path)
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write mode must be 'wb' or 'w', not {mode!r}")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        if mode == "w":
            f = os.fdopen(fd, "w", encoding=encoding or "utf-8", newline="\n")
        else:
            f = os.fdopen(fd, "wb")
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
