"""The recent-files list, kept as JSON in the XDG config folder (``recent.json``)."""

from __future__ import annotations

import json
from pathlib import Path

from faceedit.io.atomic import atomic_write
from faceedit.paths import config_dir


class RecentFiles:
    """Most recent first, at most ``limit`` entries, duplicates removed; missing files are
    skipped by :meth:`paths` but kept until they fall off the end."""

    def __init__(self, path: Path | None = None, limit: int = 10) -> None:
        self.path = Path(path) if path is not None else config_dir() / "recent.json"
        self.limit = limit
        self._items: list[str] = self._read()

    def _read(self) -> list[str]:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            items = data.get("recent", []) if isinstance(data, dict) else []
            return [str(p) for p in items if isinstance(p, str)][: self.limit]
        except (OSError, ValueError):
            return []

    def _write(self) -> None:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_write(self.path, "w") as f:
                json.dump({"version": 1, "recent": self._items}, f, indent=1)
        except OSError:
            pass  # a read-only config folder only costs the list

    def add(self, path: str | Path) -> None:
        p = str(Path(path).expanduser().resolve())
        self._items = [p] + [q for q in self._items if q != p]
        del self._items[self.limit:]
        self._write()

    def remove(self, path: str | Path) -> None:
        p = str(Path(path).expanduser().resolve())
        self._items = [q for q in self._items if q != p]
        self._write()

    def clear(self) -> None:
        self._items = []
        self._write()

    def paths(self) -> list[Path]:
        """Existing recent files, most recent first."""
        return [Path(p) for p in self._items if Path(p).exists()]
