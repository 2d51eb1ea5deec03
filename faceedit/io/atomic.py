"""Atomic file writes: nothing a user made is ever half-written.

Every file FaceEdit writes (images, landmarks, models, projects, meshes) goes through
``atomic_write``: the data goes to a temporary file in the same folder, is flushed to disk,
and only then renamed over the target, so a crash or a full disk leaves the old file intact.

The temporary file is ``.NAME.<pid>.<random>.tmp`` beside ``NAME``.  A process killed in the
middle of a write (``kill -9``, a power cut) cannot remove it; the next write of the same
target does (:func:`remove_stale_temporaries`): a temporary of that target whose writer
process no longer runs, or that is older than ``STALE_AGE_S`` (names without a pid, from
before the pid was part of the name, or a pid since reused), is deleted.
"""

from __future__ import annotations

import functools
import os
import re
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

#: a temporary older than this (seconds) is stale whatever its pid says (no write takes an hour)
STALE_AGE_S = 3600.0


@functools.cache
def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _temp_prefix(path: Path) -> str:
    return f".{path.name}."


def _process_running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True  # someone else's process (or no way to tell): keep its file
    return True


def remove_stale_temporaries(path: str | os.PathLike, now: float | None = None) -> list[Path]:
    """Delete the temporaries that killed writes of ``path`` left beside it -> the files removed.

    Only names of the form ``.NAME.<pid>.<random>.tmp`` or ``.NAME.<random>.tmp`` (this module's)
    are considered; a temporary is removed when its pid is not a running process or when it is
    older than ``STALE_AGE_S``.  Files that vanish meanwhile or cannot be removed are skipped."""
    path = Path(path)
    prefix = _temp_prefix(path)
    pattern = re.compile(re.escape(prefix) + r"(?:(\d+)\.)?[A-Za-z0-9_]+\.tmp")
    now = time.time() if now is None else now
    removed: list[Path] = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    for entry in entries:
        m = pattern.fullmatch(entry.name)
        if m is None:
            continue
        try:
            old = now - entry.stat(follow_symlinks=False).st_mtime > STALE_AGE_S
            pid = int(m.group(1)) if m.group(1) else None
            if old or (pid is not None and not _process_running(pid)):
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            continue
    return removed


@contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "wb", encoding: str | None = None) -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; on a clean exit it replaces ``path``.

    ``mode`` is "wb" or "w" (text, with ``encoding``, default utf-8, and "\\n" newlines).
    The new file gets the usual permissions (0666 less the umask). On any exception the
    temporary file is removed, ``path`` is untouched and the exception propagates (an
    ``OSError`` for an unwritable folder, a full disk, ...).  Temporaries of ``path`` left by
    killed writers are removed first (:func:`remove_stale_temporaries`).
    """
    path = Path(path)
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write mode must be 'wb' or 'w', not {mode!r}")
    remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(prefix=f"{_temp_prefix(path)}{os.getpid()}.", suffix=".tmp", dir=path.parent)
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
