"""The wrinkle browser's "Matches" pane: which table rows the current face matches, per region
(Eq. 5) and over all five regions (Eq. 6), with their distances (``faceedit.wrinkles.match``).

The face's patches and features come from the session's fit (``faceedit.wrinkles.features.
face_patches``: the photo's filled UV texture, cut per region, Gabor features), computed off the
UI thread once per fit; the match reads the table in the worker thread through its own
connection (SQLite connections belong to their thread) and is redone when the table's rows
change (an excluded row never matches).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QIcon
from PySide6.QtWidgets import (
    QAbstractItemView,
    QComboBox,
    QHBoxLayout,
    QLabel,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from faceedit.gui.wrinkle_model import region_label


@dataclass
class FaceWrinkles:
    """One fitted face's wrinkle inputs: ``fit`` they belong to, ``texture`` the filled UV
    texture (FilledTexture), ``patches`` {region: (h,w,3) uint8}, ``features`` {region: (D,) f32}."""

    fit: object
    texture: object
    patches: dict
    features: dict


@dataclass
class FaceMatches:
    """``face`` (FaceWrinkles); ``by_expression`` {expression: ({region: RegionMatch}, PersonMatch)};
    ``table`` the path matched against; ``ms`` the time of the match (features excluded)."""

    face: FaceWrinkles
    by_expression: dict = field(default_factory=dict)
    table: str = ""
    ms: float = 0.0

    def used_rows(self, expression: str) -> dict[str, int]:
        """{region: row id} Eq. 6 picked for ``expression`` (empty when nobody has all regions)."""
        hit = self.by_expression.get(expression)
        return dict(hit[1].rows) if hit is not None and hit[1].person else {}


def face_wrinkles(photo: np.ndarray, model, fit) -> FaceWrinkles:
    """The current face's patches and features (``faceedit.wrinkles.features.face_patches``)."""
    from faceedit.wrinkles.features import face_patches

    texture, patches, feats = face_patches(photo, model, fit)
    return FaceWrinkles(fit, texture, patches, feats)


def match_face(table_path, face: FaceWrinkles, weights: dict | None = None) -> FaceMatches:
    """Eq. 5 and Eq. 6 of ``face`` over every expression of the table at ``table_path`` (opened
    here, so this runs in any thread)."""
    import time

    from faceedit.wrinkles.match import match_table
    from faceedit.wrinkles.table import WrinkleTable

    t0 = time.perf_counter()
    with WrinkleTable.open(table_path) as table:
        res = match_table(table, face.features, None, weights)
    return FaceMatches(face, res, str(table_path), 1000.0 * (time.perf_counter() - t0))


COLUMNS = ("Region", "Patch", "Row", "Person", "Distance")


class MatchesPane(QWidget):
    """The matches of the current face for one expression (the combo): a line per region (Eq. 5)
    and one for the person Eq. 6 picks, with distances.  ``rowActivated(row id)`` when a match is
    double-clicked (the browser then shows that row); ``expressionChanged(name)``."""

    rowActivated = Signal(int)
    expressionChanged = Signal(str)

    def __init__(self, thumbnail) -> None:
        super().__init__()
        self.setObjectName("wrinkle-matches")
        self.thumbnail = thumbnail  # row id -> QPixmap
        self.matches: FaceMatches | None = None
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        top = QHBoxLayout()
        top.addWidget(QLabel("Match against"))
        self.expression_box = QComboBox()
        self.expression_box.setObjectName("wrinkle-match-expression")
        self.expression_box.setToolTip("The table's rows of this expression are searched (Eq. 5 and 6)")
        self.expression_box.currentTextChanged.connect(self._on_expression)
        top.addWidget(self.expression_box, 1)
        lay.addLayout(top)
        self.grid = QTableWidget(0, len(COLUMNS))
        self.grid.setObjectName("wrinkle-match-grid")
        self.grid.setHorizontalHeaderLabels(list(COLUMNS))
        self.grid.verticalHeader().setVisible(False)
        self.grid.setEditTriggers(QAbstractItemView.NoEditTriggers)
        self.grid.setSelectionBehavior(QAbstractItemView.SelectRows)
        self.grid.setIconSize(QSize(40, 40))
        self.grid.cellDoubleClicked.connect(self._on_double_click)
        lay.addWidget(self.grid, 1)
        self.info = QLabel("Open a photo and a wrinkle table to see its matches.")
        self.info.setObjectName("wrinkle-match-info")
        self.info.setWordWrap(True)
        lay.addWidget(self.info)

    @property
    def expression(self) -> str:
        return self.expression_box.currentText()

    def set_expressions(self, names: list[str]) -> None:
        """The expressions the table has; keeps the chosen one, else prefers a non-neutral one."""
        keep = self.expression
        self.expression_box.blockSignals(True)
        self.expression_box.clear()
        self.expression_box.addItems(names)
        if keep in names:
            self.expression_box.setCurrentText(keep)
        else:
            other = [n for n in names if n != "neutral"]
            if other:
                self.expression_box.setCurrentText("smiling" if "smiling" in other else other[0])
        self.expression_box.blockSignals(False)
        self._fill()

    def _on_expression(self, name: str) -> None:
        self._fill()
        self.expressionChanged.emit(name)

    def set_matches(self, matches: FaceMatches | None, message: str = "") -> None:
        self.matches = matches
        self._fill(message)

    def rows(self) -> list[tuple[str, int, str, float]]:
        """What the grid shows: (region or "all", row id, person, distance) per line."""
        out = []
        for i in range(self.grid.rowCount()):
            key = self.grid.item(i, 0).data(Qt.UserRole)
            rid = self.grid.item(i, 2).data(Qt.UserRole)
            out.append((key, rid, self.grid.item(i, 3).text(), self.grid.item(i, 4).data(Qt.UserRole)))
        return out

    def _fill(self, message: str = "") -> None:
        from faceedit.wrinkles.regions import REGIONS

        self.grid.setRowCount(0)
        m = self.matches
        hit = m.by_expression.get(self.expression) if m is not None else None
        if hit is None:
            self.info.setText(message or ("No rows of this expression in the table." if m is not None else
                                          "Open a photo and a wrinkle table to see its matches."))
            return
        regions, person = hit
        lines = [(r, regions[r]) for r in REGIONS if r in regions]
        self.grid.setRowCount(len(lines) + 1)
        for i, (r, rm) in enumerate(lines):
            self._line(i, r, region_label(r), rm.row, rm.person, rm.distance,
                       "Eq. 5: the nearest included row of this region")
        weights = ", ".join(f"{region_label(r)} {w:.3f}" for r, w in person.weights.items())
        rid = person.rows.get("nasolabial_left", next(iter(person.rows.values()), -1)) if person.person else -1
        self._line(len(lines), "all", "All five (Eq. 6)", rid, person.person or "–", person.distance,
                   f"Eq. 6: the person nearest over all regions, weights {weights}")
        self.grid.resizeColumnsToContents()
        text = (f"{m.ms:.0f} ms over {m.table}" if not message else message)
        if person.person:
            text = f"Eq. 6 uses {person.person}'s rows " + ", ".join(str(v) for v in person.rows.values()) + f" · {text}"
        self.info.setText(text)

    def _line(self, i: int, key: str, label: str, rid: int, person: str, distance: float, tip: str) -> None:
        cells = [QTableWidgetItem(label), QTableWidgetItem(""), QTableWidgetItem(str(rid) if rid >= 0 else "–"),
                 QTableWidgetItem(person or "–"),
                 QTableWidgetItem(f"{distance:.4f}" if np.isfinite(distance) else "–")]
        cells[0].setData(Qt.UserRole, key)
        cells[2].setData(Qt.UserRole, int(rid))
        cells[4].setData(Qt.UserRole, float(distance))
        if rid >= 0:
            cells[1].setIcon(QIcon(self.thumbnail(rid)))
        for c, cell in enumerate(cells):
            cell.setToolTip(tip)
            self.grid.setItem(i, c, cell)
        self.grid.setRowHeight(i, 44)

    def _on_double_click(self, row: int, _col: int) -> None:
        rid = self.grid.item(row, 2).data(Qt.UserRole)
        if rid is not None and rid >= 0:
            self.rowActivated.emit(int(rid))
