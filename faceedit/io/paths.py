"""Path checks that never raise for a name the OS or ``~`` expansion refuses (a user's typo)."""

from __future__ import annotations

import stat
from collections.abc import Callable
from pathlib import Path


def expand_user(p: str | Path) -> Path:
    """``Path(p).expanduser()``, or ``Path(p)`` unchanged for ``~nobody/x``: no such user's home."""
    try:
        return Path(p).expanduser()
    except RuntimeError:
        return Path(p)


def _quietly(check: Callable[[Path], bool], p: Path) -> bool:
    """``check(p)``, False (not an error) for a name the OS refuses (too long, a NUL byte)."""
    try:
        return check(p)
    except (OSError, ValueError):
        return False


def is_file(p: Path) -> bool:
    """``p.is_file()``; False for a name the OS refuses."""
    return _quietly(Path.is_file, p)


def is_dir(p: Path) -> bool:
    """``p.is_dir()``; False for a name the OS refuses."""
    return _quietly(Path.is_dir, p)


def exists(p: Path) -> bool:
    """``p.exists()``; False for a name the OS refuses."""
    return _quietly(Path.exists, p)


def is_regular_file(p: Path) -> bool:
    """A regular file (not a FIFO or device, which could block a reader or never end)."""
    return _quietly(lambda q: stat.S_ISREG(q.stat().st_mode), p)
