"""Path checks that never raise for a name the OS or ``~`` expansion refuses (a user's typo)."""

from __future__ import annotations

import stat
from pathlib import Path


def expand_user(p: str | Path) -> Path:
    """``Path(p).expanduser()``, or ``Path(p)`` unchanged for ``~nobody/x``: no such user's home."""
    try:
        return Path(p).expanduser()
    except RuntimeError:
        return Path(p)


def is_file(p: Path) -> bool:
    """``p.is_file()``, False (not an error) for a name the OS refuses (too long, a NUL byte)."""
    try:
        return p.is_file()
    except (OSError, ValueError):
        return False


def is_dir(p: Path) -> bool:
    """``p.is_dir()``, False (not an error) for a name the OS refuses."""
    try:
        return p.is_dir()
    except (OSError, ValueError):
        return False


def exists(p: Path) -> bool:
    """``p.exists()``, False (not an error) for a name the OS refuses."""
    try:
        return p.exists()
    except (OSError, ValueError):
        return False


def is_regular_file(p: Path) -> bool:
    """A regular file (not a FIFO or device, which could block a reader or never end)."""
    try:
        return stat.S_ISREG(p.stat().st_mode)
    except (OSError, ValueError):
        return False
