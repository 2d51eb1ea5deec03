"""The wrinkle-patch browser's list model: the rows of a wrinkle table (``faceedit.wrinkles.table``)
under the current filter, with thumbnails loaded lazily and cached.

Only the rows' columns are read up front (one query, fast at thousands of rows); a thumbnail is
read from the table (PNG decode + resize) only when a view asks for the row's decoration, i.e.
when the row is painted.  Requests are queued and served a few milliseconds at a time from the
event loop (``BUDGET_MS`` per pass), so scrolling never waits for a decode; a request whose row
is no longer visible (``is_visible``, set by the view) is dropped.  Thumbnails are kept in an
LRU cache of ``CACHE_SIZE`` pixmaps keyed by row id (a row's patch never changes: edits touch the
curator's fields only, and undoing a delete restores the same id with the same bytes).

The table connection belongs to the UI thread (SQLite connections are per thread); work in
other threads opens the file itself.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable

import numpy as np
from PySide6.QtCore import QAbstractListModel, QModelIndex, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QColor, QImage, QPainter, QPixmap

ID_ROLE = Qt.UserRole + 1
ROW_ROLE = Qt.UserRole + 2

REGION_LABELS = {
    "eye_corner_left": "Left eye corner",
    "eye_corner_right": "Right eye corner",
    "glabella": "Glabella",
    "nasolabial_left": "Left nasolabial fold",
    "nasolabial_right": "Right nasolabial fold",
}


def region_label(region: str) -> str:
    """The region's name in words (the subject's left/right)."""
    return REGION_LABELS.get(region, region.replace("_", " ").capitalize())


def rgb_pixmap(rgb: np.ndarray) -> QPixmap:
    """(h,w,3) uint8 RGB -> QPixmap (copied)."""
    a = np.ascontiguousarray(rgb, np.uint8)
    h, w = a.shape[:2]
    return QPixmap.fromImage(QImage(a.data, w, h, 3 * w, QImage.Format_RGB888).copy())


def dimmed(pix: QPixmap) -> QPixmap:
    """``pix`` faded over grey: how an excluded row's thumbnail is drawn."""
    out = QPixmap(pix.size())
    out.fill(QColor(128, 128, 128))
    p = QPainter(out)
    p.setOpacity(0.3)
    p.drawPixmap(0, 0, pix)
    p.end()
    return out


def row_caption(row) -> str:
    """The text under a thumbnail: person and expression, with marks for excluded / flagged."""
    marks = ("✕ " if not row.included else "") + ("⚑ " if row.flag else "")
    return f"{marks}{row.person} · {row.expression}"


def row_tooltip(row) -> str:
    parts = [f"Row {row.id}: {row.person}, {row.expression}, {region_label(row.region)}",
             "included" if row.included else "excluded (never matched)"]
    if row.flag:
        parts.append(f"flag: {row.flag}")
    if row.tag:
        parts.append(f"tag: {row.tag}")
    if row.note:
        parts.append(f"note: {row.note}")
    parts.append(f"from {row.source_path}")
    parts.append(f"added {row.added_at}")
    return "\n".join(parts)


class PatchListModel(QAbstractListModel):
    """Rows of one table (``set_rows``), thumbnails on demand.  ``requested`` holds every row id
    whose thumbnail a view asked for since the last :meth:`set_table` (what the laziness test
    checks); ``loaded`` counts thumbnails read from the table.  ``thumbnailsLoaded`` fires after a
    pass that loaded some."""

    thumbnailsLoaded = Signal()

    THUMB = 72        # px, square
    CACHE_SIZE = 1500  # pixmaps kept
    BUDGET_MS = 12.0   # per event-loop pass

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.table = None
        self._rows: list = []
        self._pos: dict[int, int] = {}
        self._cache: OrderedDict[int, QPixmap] = OrderedDict()
        self._dim: dict[int, QPixmap] = {}
        self._queue: OrderedDict[int, None] = OrderedDict()
        self.requested: set[int] = set()
        self.loaded = 0
        self.failed: dict[int, str] = {}
        self.is_visible: Callable[[int], bool] | None = None  # row position -> still on screen?
        self._placeholder = QPixmap(self.THUMB, self.THUMB)
        self._placeholder.fill(QColor(60, 60, 60))
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(0)
        self._timer.timeout.connect(self._load_some)

    # -- content ----------------------------------------------------------------------------
    def set_table(self, table) -> None:
        """Show ``table`` (a WrinkleTable or None); empties the rows and the thumbnail cache."""
        self.beginResetModel()
        self.table = table
        self._rows, self._pos = [], {}
        self._cache.clear()
        self._dim.clear()
        self._queue.clear()
        self.requested = set()
        self.failed = {}
        self.loaded = 0
        self.endResetModel()

    def set_rows(self, rows: list) -> None:
        """Replace the listed rows (WrinkleRow, in display order); cached thumbnails stay."""
        self.beginResetModel()
        self._rows = list(rows)
        self._pos = {r.id: i for i, r in enumerate(self._rows)}
        self._queue.clear()
        self.endResetModel()

    def update_row(self, row) -> None:
        """A listed row's fields changed (``row`` the new WrinkleRow)."""
        i = self._pos.get(row.id)
        if i is None:
            return
        self._rows[i] = row
        ix = self.index(i)
        self.dataChanged.emit(ix, ix)

    def row_at(self, position: int):
        return self._rows[position]

    def position(self, row_id: int) -> int | None:
        return self._pos.get(int(row_id))

    def ids(self) -> list[int]:
        return [r.id for r in self._rows]

    def cached(self, row_id: int) -> bool:
        return int(row_id) in self._cache

    # -- Qt model ---------------------------------------------------------------------------
    def rowCount(self, parent=QModelIndex()) -> int:  # noqa: N802 - Qt API
        return 0 if parent.isValid() else len(self._rows)

    def data(self, index, role=Qt.DisplayRole):
        if not index.isValid() or index.row() >= len(self._rows):
            return None
        row = self._rows[index.row()]
        if role == Qt.DisplayRole:
            return row_caption(row)
        if role == Qt.DecorationRole:
            return self._thumbnail(row, index.row())
        if role == Qt.ToolTipRole:
            return row_tooltip(row)
        if role == Qt.ForegroundRole:
            return QColor(150, 150, 150) if not row.included else None
        if role == Qt.SizeHintRole:
            return QSize(self.THUMB + 24, self.THUMB + 30)
        if role == ID_ROLE:
            return row.id
        if role == ROW_ROLE:
            return row
        return None

    # -- thumbnails -------------------------------------------------------------------------
    def _thumbnail(self, row, position: int) -> QPixmap:
        pix = self._cache.get(row.id)
        if pix is None:
            self.requested.add(row.id)
            if row.id not in self._queue and row.id not in self.failed:
                self._queue[row.id] = None
                if not self._timer.isActive():
                    self._timer.start()
            return self._placeholder
        self._cache.move_to_end(row.id)
        if not row.included:
            d = self._dim.get(row.id)
            if d is None:
                d = self._dim[row.id] = dimmed(pix)
            return d
        return pix

    def thumbnail_now(self, row_id: int) -> QPixmap:
        """The row's thumbnail, read now if not cached (for the detail and match panes)."""
        pix = self._cache.get(int(row_id))
        if pix is None:
            pix = self._read(int(row_id))
        return pix if pix is not None else self._placeholder

    def _read(self, row_id: int) -> QPixmap | None:
        from faceedit.errors import FaceEditError

        try:
            pix = rgb_pixmap(self.table.thumbnail(row_id, self.THUMB))
        except FaceEditError as exc:  # a damaged patch: the row shows the placeholder, its tooltip says why
            self.failed[row_id] = str(exc)
            return None
        self.loaded += 1
        self._cache[row_id] = pix
        self._cache.move_to_end(row_id)
        while len(self._cache) > self.CACHE_SIZE:
            old, _ = self._cache.popitem(last=False)
            self._dim.pop(old, None)
        return pix

    def _load_some(self) -> None:
        if self.table is None:
            self._queue.clear()
            return
        t0 = time.perf_counter()
        changed = []
        while self._queue and (time.perf_counter() - t0) * 1000.0 < self.BUDGET_MS:
            row_id, _ = self._queue.popitem(last=False)
            pos = self._pos.get(row_id)
            if pos is None or row_id in self._cache:
                continue
            if self.is_visible is not None and not self.is_visible(pos):
                self.requested.discard(row_id)  # scrolled away before its turn: asked again if it comes back
                continue
            if self._read(row_id) is not None:
                changed.append(pos)
        for pos in changed:
            ix = self.index(pos)
            self.dataChanged.emit(ix, ix, [Qt.DecorationRole])
        if self._queue:
            self._timer.start()
        if changed:
            self.thumbnailsLoaded.emit()

    @property
    def pending(self) -> int:
        return len(self._queue)
