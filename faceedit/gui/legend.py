"""The legend of the photo overlays: what each colour and marker on the photo means.

A dock panel registered through :mod:`faceedit.gui.panels` (hidden at start); the photo
toolbar's "Legend" button shows and hides it.  The swatches are drawn with the photo view's own
colours (``photo_view.COLORS``), so the legend cannot drift from what is drawn.
"""

from __future__ import annotations

from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QColor, QPainter, QPen, QPixmap
from PySide6.QtWidgets import QGridLayout, QLabel, QVBoxLayout, QWidget

from faceedit.gui.panels import PanelSpec, register_panel
from faceedit.gui.photo_view import COLORS, WIREFRAME_RGBA, marker_path

SWATCH = 22  # px

# (colour key, swatch kind, text); the order of the photo toolbar
ENTRIES = (
    ("face_chosen", "box", "Fitted face (its detector box)"),
    ("face", "dashbox", "Another detected face: click its box to fit it"),
    ("landmark", "handle", "Landmark (drag to correct it)"),
    ("contour", "handle", "Contour (jawline) landmark, 0-16"),
    ("locked", "square", "Locked landmark (white square outline)"),
    ("fitted", "cross", "Fitted landmark: where the model puts it"),
    ("residual", "line", "Residual: landmark to fitted landmark"),
    ("wireframe", "mesh", "Mesh wireframe (the fitted mesh with the expression)"),
    ("hull", "line", "Contour hull: silhouette of the projected mesh"),
    ("normal", "line", "Contour normal at a jawline landmark"),
    ("contact", "dot", "Contact point: normal meets the hull"),
    ("chosen", "diamond", "Chosen vertex: the mesh vertex used as jawline landmark"),
)


def entry_color(key: str) -> QColor:
    if key == "wireframe":
        r, g, b, _ = WIREFRAME_RGBA
        return QColor(r, g, b)
    return COLORS[key]


def swatch(key: str, kind: str, size: int = SWATCH) -> QPixmap:
    """A small picture of one overlay element on a dark background (the photo view's)."""
    pix = QPixmap(size, size)
    pix.fill(QColor(40, 42, 48))
    p = QPainter(pix)
    p.setRenderHint(QPainter.Antialiasing, True)
    color = entry_color(key)
    c = size / 2.0
    pen = QPen(color, 1.6)
    if kind in ("handle", "square"):
        p.setPen(QPen(QColor(0, 0, 0, 200), 1.0) if kind == "handle" else QPen(COLORS["locked"], 2.0))
        p.setBrush(COLORS["landmark"] if kind == "square" else color)
        if kind == "square":
            p.drawRect(int(c - 4), int(c - 4), 8, 8)
        else:
            p.drawEllipse(QPointF(c, c), 4.0, 4.0)
    elif kind in ("box", "dashbox"):
        pen.setWidthF(2.0 if kind == "box" else 1.5)
        if kind == "dashbox":
            pen.setStyle(Qt.DashLine)
        p.setPen(pen)
        p.drawRect(3, 3, size - 7, size - 7)
    elif kind == "line":
        p.setPen(pen)
        p.drawLine(QPointF(3, size - 5), QPointF(size - 3, 5))
    elif kind == "mesh":
        p.setPen(QPen(color, 1.0))
        for k in (4, 11, 18):
            p.drawLine(QPointF(k, 3), QPointF(k, size - 3))
            p.drawLine(QPointF(3, k), QPointF(size - 3, k))
    else:  # cross, dot, diamond: the photo view's own marker shapes
        p.setPen(pen)
        p.setBrush(color if kind == "dot" else Qt.NoBrush)
        p.translate(c, c)
        p.drawPath(marker_path(kind, 4.0 if kind != "dot" else 3.0))
    p.end()
    return pix


class LegendPanel(QWidget):
    """One row per overlay element: its swatch and what it means."""

    def __init__(self, window=None) -> None:
        super().__init__()
        self.setObjectName("overlay-legend")
        outer = QVBoxLayout(self)
        outer.setContentsMargins(6, 6, 6, 6)
        grid = QGridLayout()
        grid.setHorizontalSpacing(8)
        self.rows: list[tuple[str, QLabel, QLabel]] = []
        for r, (key, kind, text) in enumerate(ENTRIES):
            pic = QLabel()
            pic.setPixmap(swatch(key, kind))
            pic.setFixedSize(SWATCH, SWATCH)
            lab = QLabel(text)
            lab.setWordWrap(True)
            grid.addWidget(pic, r, 0, Qt.AlignTop)
            grid.addWidget(lab, r, 1)
            self.rows.append((key, pic, lab))
        grid.setColumnStretch(1, 1)
        outer.addLayout(grid)
        outer.addStretch(1)


register_panel(PanelSpec("legend", "Overlay Colours", LegendPanel, Qt.RightDockWidgetArea, False, 30))
