"""The photo view: the photo in a zoomable, pannable QGraphicsView with toggleable overlays.

Scene coordinates are image pixels with pixel centres at integers (the photo item sits at
(-0.5, -0.5)).  Overlays: the 68 landmarks (draggable handles; contour 0-16 in their own colour,
locked ones square), the projected fitted landmarks, residual lines, the projected mesh
wireframe and, for the adaptive contour fit, the hull, contour normals, contact points and
chosen vertices of the round picked in the round selector.

The view never edits the session: drags are reported through signals (and ``drag_policy``
decides whether a handle may move), the main window forwards them to the controller.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from PySide6.QtCore import QEvent, QObject, QPointF, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import (
    QAction,
    QBrush,
    QColor,
    QImage,
    QPainter,
    QPainterPath,
    QPen,
    QPixmap,
    QPolygonF,
)
from PySide6.QtWidgets import (
    QGraphicsEllipseItem,
    QGraphicsItem,
    QGraphicsPathItem,
    QGraphicsPixmapItem,
    QGraphicsPolygonItem,
    QGraphicsRectItem,
    QGraphicsScene,
    QGraphicsView,
    QHBoxLayout,
    QLabel,
    QMenu,
    QSpinBox,
    QToolBar,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from faceedit.gui.overlays import (
    WireframeEdges,
    raster_segments,
    residual_segments,
)

COLORS = {
    "landmark": QColor(255, 214, 40),
    "contour": QColor(255, 80, 200),
    "locked": QColor(255, 255, 255),
    "fitted": QColor(40, 200, 255),
    "residual": QColor(255, 70, 60),
    "hull": QColor(90, 255, 120),
    "normal": QColor(255, 160, 40),
    "contact": QColor(90, 255, 120),
    "chosen": QColor(250, 250, 250),
    "face": QColor(200, 200, 200),
    "face_chosen": QColor(255, 214, 40),
}
WIREFRAME_RGBA = (90, 210, 255, 150)

# overlay name -> (menu text, toolbar text, shown at start); the contour ones go in a drop-down
OVERLAYS = {
    "faces": ("Face boxes", "Faces", True),
    "landmarks": ("Landmarks", "Landmarks", True),
    "fitted": ("Fitted landmarks", "Fitted", True),
    "residuals": ("Residuals", "Residuals", True),
    "wireframe": ("Mesh wireframe", "Wireframe", False),
    "hull": ("Contour hull", "Hull", False),
    "normals": ("Contour normals", "Normals", False),
    "contacts": ("Contact points", "Contacts", False),
    "chosen": ("Chosen vertices", "Chosen", False),
}
CONTOUR_OVERLAYS = ("hull", "normals", "contacts", "chosen")

# what each toolbar toggle shows (its tooltip; the legend names the colours)
OVERLAY_TIPS = {
    "faces": "Boxes of every face the detector found; the fitted face is highlighted. Click another box to fit that face.",
    "landmarks": "The 68 landmarks the fit follows (drag to correct, right-click to lock or reset); jawline ones in pink.",
    "fitted": "Where the fitted model puts each landmark (crosses).",
    "residuals": "Lines from each landmark to its fitted position: the fit's error.",
    "wireframe": "The fitted mesh (with the expression edits) projected on the photo.",
    "hull": "Contour fitting: the silhouette (convex hull) of the projected mesh in the chosen round.",
    "normals": "Contour fitting: the normals along which jawline landmarks meet the silhouette.",
    "contacts": "Contour fitting: where the normals meet the silhouette (contact points).",
    "chosen": "Contour fitting: the mesh vertices chosen as the jawline landmarks in that round.",
}

#: landmark handle radius on screen (px): the overlays' marker size for the face on screen
#: (``render.overlay.marker_size``), within these bounds (grabbable, never covering a close-up)
HANDLE_RADIUS_MIN = 1.5
HANDLE_RADIUS_MAX = 5.0


def handle_radius(face_size_px: float, zoom: float) -> float:
    """Screen radius (px) of a landmark handle for a face ``face_size_px`` image px across
    (``render.overlay.face_size``), shown at ``zoom`` screen px per image px: the same rule as the
    CLI overlays (``render.overlay.marker_size``), clipped to [``HANDLE_RADIUS_MIN``,
    ``HANDLE_RADIUS_MAX``], so a small face is not covered by its handles."""
    from faceedit.render.overlay import marker_size

    if not (np.isfinite(face_size_px) and face_size_px > 0 and np.isfinite(zoom) and zoom > 0):
        return HANDLE_RADIUS_MAX
    return marker_size(float(face_size_px), float(zoom), HANDLE_RADIUS_MIN, HANDLE_RADIUS_MAX).radius


def _cosmetic_pen(color: QColor, width: float = 1.5) -> QPen:
    pen = QPen(color, width)
    pen.setCosmetic(True)
    return pen


def _segments_path(segments: np.ndarray) -> QPainterPath:
    path = QPainterPath()
    for (x0, y0), (x1, y1) in np.asarray(segments, np.float64).reshape(-1, 2, 2):
        path.moveTo(x0, y0)
        path.lineTo(x1, y1)
    return path


def marker_path(kind: str, r: float) -> QPainterPath:
    path = QPainterPath()
    if kind == "cross":
        path.moveTo(-r, -r)
        path.lineTo(r, r)
        path.moveTo(-r, r)
        path.lineTo(r, -r)
    elif kind == "diamond":
        path.addPolygon(QPolygonF([QPointF(0, -r), QPointF(r, 0), QPointF(0, r), QPointF(-r, 0), QPointF(0, -r)]))
    else:
        path.addEllipse(QPointF(0, 0), r, r)
    return path


class MarkerSet:
    """Markers of constant screen size at points (k,2) px (items made on demand, hidden when unused)."""

    def __init__(self, scene: QGraphicsScene, kind: str, color: QColor, radius: float, z: float,
                 filled: bool = False) -> None:
        self.scene = scene
        self.kind = kind
        self.radius = radius
        self.path = marker_path(kind, radius)
        self.pen = _cosmetic_pen(color, 1.6)
        self.brush = QBrush(color) if filled else QBrush(Qt.NoBrush)
        self.z = z
        self.items: list[QGraphicsPathItem] = []
        self.visible = True
        self.count = 0

    def set_points(self, points: np.ndarray | None) -> None:
        pts = np.zeros((0, 2)) if points is None else np.asarray(points, np.float64).reshape(-1, 2)
        while len(self.items) < len(pts):
            it = QGraphicsPathItem(self.path)
            it.setPen(self.pen)
            it.setBrush(self.brush)
            it.setFlag(QGraphicsItem.ItemIgnoresTransformations, True)
            it.setZValue(self.z)
            it.setAcceptedMouseButtons(Qt.NoButton)
            self.scene.addItem(it)
            self.items.append(it)
        for it, (x, y) in zip(self.items, pts):
            it.setPos(x, y)
        self.count = len(pts)
        self._apply()

    def set_visible(self, on: bool) -> None:
        self.visible = bool(on)
        self._apply()

    def set_scale(self, factor: float) -> None:
        """Markers ``factor`` times their base radius (on screen)."""
        self.path = marker_path(self.kind, self.radius * float(factor))
        for it in self.items:
            it.setPath(self.path)

    def _apply(self) -> None:
        for k, it in enumerate(self.items):
            it.setVisible(self.visible and k < self.count)

    def positions(self) -> np.ndarray:
        """Current marker positions (count,2) px (for tests)."""
        return np.array([[it.pos().x(), it.pos().y()] for it in self.items[: self.count]]).reshape(-1, 2)


class LandmarkHandle(QGraphicsEllipseItem):
    """One draggable landmark (constant screen size)."""

    RADIUS = 4.0  # screen px at start; PhotoView scales it with the face and the zoom

    def __init__(self, owner: PhotoView, index: int) -> None:
        r = self.radius = self.RADIUS
        super().__init__(-r, -r, 2 * r, 2 * r)
        self.owner = owner
        self.index = index
        self.contour = index < 17
        self.locked = False
        self._dragging = False
        self._moved = False
        self.setFlag(QGraphicsItem.ItemIgnoresTransformations, True)
        self.setFlag(QGraphicsItem.ItemIsMovable, True)
        self.setFlag(QGraphicsItem.ItemIsSelectable, True)
        self.setFlag(QGraphicsItem.ItemSendsGeometryChanges, True)
        self.setZValue(20)
        # a repaint of the photo (after every fit) blits each handle's cached pixmap instead of calling
        # paint() in Python 68 times, which held the interpreter lock the frontal worker needs
        # (moving a handle keeps its cache: it is not scaled or rotated on screen)
        self.setCacheMode(QGraphicsItem.DeviceCoordinateCache)
        self.setCursor(Qt.PointingHandCursor)
        self.setToolTip(f"Landmark {index}" + (" (contour)" if self.contour else ""))
        self._style()

    def _style(self) -> None:
        color = COLORS["contour" if self.contour else "landmark"]
        pen = QPen(COLORS["locked"] if self.locked else QColor(0, 0, 0, 200), 2.0 if self.locked else 1.0)
        self.setPen(pen)
        self.setBrush(QBrush(color))
        self.update()

    def set_radius(self, r: float) -> None:
        """The handle's radius on screen (px)."""
        if r != self.radius:
            self.radius = float(r)
            self.setRect(-r, -r, 2 * r, 2 * r)

    def set_locked(self, locked: bool) -> None:
        if locked != self.locked:
            self.locked = locked
            self.setFlag(QGraphicsItem.ItemIsMovable, not locked)
            self.setToolTip(f"Landmark {self.index}" + (" (contour)" if self.contour else "") + (" — locked" if locked else ""))
            self._style()

    def paint(self, painter: QPainter, option, widget=None) -> None:
        painter.setRenderHint(QPainter.Antialiasing, True)
        painter.setPen(self.pen())
        painter.setBrush(self.brush())
        if self.locked:
            painter.drawRect(self.rect())
        else:
            painter.drawEllipse(self.rect())
        if self.isSelected():
            painter.setPen(QPen(QColor(255, 255, 255), 1.0, Qt.DashLine))
            painter.setBrush(Qt.NoBrush)
            grow = max(2.0, 0.75 * self.radius)
            painter.drawEllipse(self.rect().adjusted(-grow, -grow, grow, grow))

    def mousePressEvent(self, event) -> None:
        if event.button() == Qt.LeftButton and not self.locked:
            self._dragging = self.owner._drag_allowed(self.index)
            self._moved = False
            self.setFlag(QGraphicsItem.ItemIsMovable, self._dragging)
        super().mousePressEvent(event)

    def itemChange(self, change, value):
        if change == QGraphicsItem.ItemPositionHasChanged and self._dragging:
            self._moved = True
            p = self.pos()
            self.owner._handle_moved(self.index, p.x(), p.y())
        return super().itemChange(change, value)

    def mouseReleaseEvent(self, event) -> None:
        super().mouseReleaseEvent(event)
        if self._dragging:
            self._dragging = False
            self.setFlag(QGraphicsItem.ItemIsMovable, not self.locked)
            p = self.pos()
            self.owner._handle_dropped(self.index, p.x(), p.y(), self._moved)

    def contextMenuEvent(self, event) -> None:
        self.owner._landmark_menu(self.index, event.screenPos())


class FaceBoxItem(QGraphicsRectItem):
    """The box of one detected face; a click on a box that is not the fitted face picks it."""

    def __init__(self, owner: PhotoView, index: int) -> None:
        super().__init__()
        self.owner = owner
        self.index = index
        self.chosen = False
        self.setZValue(1.5)

    def set_chosen(self, chosen: bool, count: int) -> None:
        self.chosen = bool(chosen)
        pen = _cosmetic_pen(COLORS["face_chosen" if chosen else "face"], 2.0 if chosen else 1.5)
        if not chosen:
            pen.setStyle(Qt.DashLine)
        self.setPen(pen)
        self.setAcceptedMouseButtons(Qt.NoButton if chosen else Qt.LeftButton)
        self.setCursor(Qt.ArrowCursor if chosen else Qt.PointingHandCursor)
        r = self.rect()
        size = f"{r.width():.0f}x{r.height():.0f} px"
        self.setToolTip(f"Face {self.index + 1} of {count} ({size}): the fitted face" if chosen else
                        f"Face {self.index + 1} of {count} ({size}): click to fit this face instead")

    def mousePressEvent(self, event) -> None:
        if event.button() == Qt.LeftButton and not self.chosen:
            event.accept()
        else:
            event.ignore()

    def mouseReleaseEvent(self, event) -> None:
        if event.button() == Qt.LeftButton and not self.chosen and self.rect().contains(event.pos()):
            self.owner.faceClicked.emit(self.index)


class _AfterPaint(QObject):
    """Runs ``then()`` once, right after ``widget``'s next paint (an event filter that removes itself)."""

    def __init__(self, widget: QWidget, then: Callable[[], None]) -> None:
        super().__init__(widget)
        self._then = then
        widget.installEventFilter(self)

    def eventFilter(self, obj, event) -> bool:  # noqa: N802 - Qt API
        if event.type() == QEvent.Paint:
            obj.removeEventFilter(self)
            QTimer.singleShot(0, self._fire)  # after this paint event has been handled
        return False

    def _fire(self) -> None:
        then, self._then = self._then, None
        self.deleteLater()
        if then is not None:
            then()


class PhotoGraphicsView(QGraphicsView):
    """Wheel zoom around the cursor, drag the background to pan."""

    def __init__(self, scene: QGraphicsScene, parent: QWidget | None = None) -> None:
        super().__init__(scene, parent)
        self.setRenderHints(QPainter.Antialiasing | QPainter.SmoothPixmapTransform)
        self.setDragMode(QGraphicsView.ScrollHandDrag)
        self.setTransformationAnchor(QGraphicsView.AnchorUnderMouse)
        self.setResizeAnchor(QGraphicsView.AnchorViewCenter)
        self.setViewportUpdateMode(QGraphicsView.SmartViewportUpdate)
        self.setBackgroundBrush(QBrush(QColor(40, 42, 48)))
        self.setFocusPolicy(Qt.StrongFocus)
        self.zoomed: Callable[[], None] | None = None  # called after every zoom change

    def wheelEvent(self, event) -> None:
        steps = event.angleDelta().y() / 120.0
        if steps:
            self.zoom(1.2 ** steps)

    def zoom(self, factor: float) -> None:
        current = self.transform().m11()
        factor = float(np.clip(current * factor, 0.02, 64.0)) / current
        self.scale(factor, factor)
        if self.zoomed is not None:
            self.zoomed()

    def zoom_level(self) -> float:
        return self.transform().m11()


class PhotoView(QWidget):
    """The photo with its overlays and a toolbar (overlay toggles, zoom, round selector).

    ``drag_policy(index) -> bool`` is asked when a drag starts (False: the handle stays put).
    """

    landmarkDragged = Signal(int, float, float)
    landmarkDropped = Signal(int, float, float)
    lockToggled = Signal(int)
    resetRequested = Signal(int)
    roundChanged = Signal(int)
    faceClicked = Signal(int)

    def __init__(self, wire_triangles: np.ndarray | None = None, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.drag_policy: Callable[[int], bool] = lambda i: True
        self.scene = QGraphicsScene(self)
        self.view = PhotoGraphicsView(self.scene, self)
        self.toolbar = QToolBar("Photo overlays", self)
        self.toolbar.setObjectName("photo-toolbar")
        self.overlay_actions: dict[str, QAction] = {}
        contour_menu = QMenu("Contour overlays", self)
        for name, (text, short, on) in OVERLAYS.items():
            act = QAction(text, self)
            act.setIconText(short)
            act.setCheckable(True)
            act.setChecked(on)
            act.setObjectName(f"overlay-{name}")
            act.setToolTip(OVERLAY_TIPS.get(name, f"Show the {text.lower()}"))
            act.toggled.connect(lambda checked, n=name: self.set_overlay_visible(n, checked))
            self.overlay_actions[name] = act
            if name in CONTOUR_OVERLAYS:
                contour_menu.addAction(act)
            else:
                self.toolbar.addAction(act)
        self.toolbar.addSeparator()
        contour_button = QToolButton(self)
        contour_button.setText("Contour")
        contour_button.setToolTip("Contour fitting overlays: hull, normals, contact points, chosen vertices")
        contour_button.setMenu(contour_menu)
        contour_button.setPopupMode(QToolButton.InstantPopup)
        self.toolbar.addWidget(contour_button)
        #: where the main window puts toolbar actions of its own (the legend), before the round selector
        self.toolbar_anchor = self.toolbar.addSeparator()
        self.round_label = QLabel(" Round ")
        self.round_box = QSpinBox(self)
        self.round_box.setObjectName("round-selector")
        self.round_box.setToolTip("Which contour round of the fit the hull, normals, contact points and chosen vertices show")
        self.round_box.setEnabled(False)
        self.round_box.valueChanged.connect(self._round_selected)
        self.round_total = QLabel(" of 0 ")
        self.toolbar.addWidget(self.round_label)
        self.toolbar.addWidget(self.round_box)
        self.toolbar.addWidget(self.round_total)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(0)
        layout.addWidget(self.toolbar)
        layout.addWidget(self.view, 1)
        self.hint = QLabel("Open a photo of a face (File > Open, or drop it here).", self)
        self.hint.setAlignment(Qt.AlignCenter)
        hl = QHBoxLayout()
        hl.addWidget(self.hint)
        layout.addLayout(hl)

        # scene items
        self.photo_item = QGraphicsPixmapItem()
        self.photo_item.setPos(-0.5, -0.5)
        self.photo_item.setTransformationMode(Qt.SmoothTransformation)
        # the photo scaled to the view once per zoom, then blitted: a repaint after every refit (the
        # overlays moved) no longer re-scales the whole photo with smooth filtering (~15 ms)
        self.photo_item.setCacheMode(QGraphicsItem.DeviceCoordinateCache)
        self.photo_item.setZValue(0)
        self.scene.addItem(self.photo_item)
        self.wire_item = QGraphicsPixmapItem()
        self.wire_item.setZValue(1)
        self.wire_item.setTransformationMode(Qt.SmoothTransformation)
        self.scene.addItem(self.wire_item)
        self.hull_item = QGraphicsPolygonItem()
        self.hull_item.setPen(_cosmetic_pen(COLORS["hull"], 1.5))
        self.hull_item.setZValue(2)
        self.scene.addItem(self.hull_item)
        self.normals_item = QGraphicsPathItem()
        self.normals_item.setPen(_cosmetic_pen(COLORS["normal"], 1.5))
        self.normals_item.setZValue(3)
        self.scene.addItem(self.normals_item)
        self.residual_item = QGraphicsPathItem()
        self.residual_item.setPen(_cosmetic_pen(COLORS["residual"], 1.5))
        self.residual_item.setZValue(4)
        self.scene.addItem(self.residual_item)
        for it in (self.wire_item, self.hull_item, self.normals_item, self.residual_item):
            it.setAcceptedMouseButtons(Qt.NoButton)
        # the contour markers sit above the landmark handles (z 20): turned on, they are seen
        # (they take no mouse buttons, so the handles under them can still be dragged)
        self.contact_markers = MarkerSet(self.scene, "dot", COLORS["contact"], 3.0, 24, filled=True)
        self.chosen_markers = MarkerSet(self.scene, "diamond", COLORS["chosen"], 4.0, 25)
        self.fitted_markers = MarkerSet(self.scene, "cross", COLORS["fitted"], 3.5, 7)
        self.handles = [LandmarkHandle(self, i) for i in range(68)]
        for h in self.handles:
            h.setVisible(False)
            self.scene.addItem(h)

        self.face_items: list[FaceBoxItem] = []
        self._photo_shape: tuple[int, int] | None = None
        self._landmarks: np.ndarray | None = None
        self._fit = None
        self._project: Callable[[np.ndarray], np.ndarray] | None = None
        self._wire_edges = WireframeEdges(wire_triangles) if wire_triangles is not None else None
        self._wire_xy: np.ndarray | None = None
        self._wire_source: Callable[[], np.ndarray | None] | None = None
        self._wire_dirty = False
        self._round = -1
        self._drag_index: int | None = None
        self.view.zoomed = self._update_marker_size
        for name in OVERLAYS:
            self.set_overlay_visible(name, self.overlay_actions[name].isChecked())

    # -- content ---------------------------------------------------------------------------
    def set_photo(self, rgb: np.ndarray | None) -> None:
        """Show a photo (H,W,3) uint8 (None: empty view) and zoom it to fit."""
        if rgb is None:
            self.photo_item.setPixmap(QPixmap())
            self._photo_shape = None
            self.hint.setVisible(True)
        else:
            rgb = np.ascontiguousarray(rgb)
            h, w = rgb.shape[:2]
            img = QImage(rgb.data, w, h, 3 * w, QImage.Format_RGB888)
            self.photo_item.setPixmap(QPixmap.fromImage(img.copy()))
            self._photo_shape = (h, w)
            self.scene.setSceneRect(QRectF(-0.5, -0.5, w, h).adjusted(-w * 0.25, -h * 0.25, w * 0.25, h * 0.25))
            self.hint.setVisible(False)
        self.set_landmarks(None, None)
        self.set_faces(None, None)
        self.set_fit(None, None)
        self.set_wireframe_points(None)
        self.zoom_to_fit()

    def zoom_to_fit(self) -> None:
        if self._photo_shape is not None:
            h, w = self._photo_shape
            self.view.fitInView(QRectF(-0.5, -0.5, w, h), Qt.KeepAspectRatio)
            self._update_marker_size()

    def zoom_to_face(self, landmarks: np.ndarray, margin: float = 0.45) -> None:
        """Zoom to the face: the landmarks' box (68,2) px grown by ``margin`` of its size on each side."""
        lm = np.asarray(landmarks, np.float64)
        lo, hi = lm.min(0), lm.max(0)
        size = hi - lo
        c = (lo + hi) / 2.0
        half = size.max() * (0.5 + margin)
        self.view.fitInView(QRectF(c[0] - half, c[1] - half * 1.15, 2 * half, 2 * half), Qt.KeepAspectRatio)
        self._update_marker_size()

    def _update_marker_size(self) -> None:
        """Scale the landmark handles (and the point markers) with the face's size on screen."""
        if self._landmarks is None:
            return
        from faceedit.render.overlay import face_size

        size = face_size(self._landmarks)
        r = round(handle_radius(size, self.view.zoom_level()) * 4) / 4  # quarter px: no churn while dragging
        if r == getattr(self, "_marker_radius", None):
            return
        self._marker_radius = r
        for h in self.handles:
            h.set_radius(r)
        factor = r / LandmarkHandle.RADIUS
        for markers in (self.fitted_markers, self.contact_markers, self.chosen_markers):
            markers.set_scale(factor)

    def handle_radius(self) -> float:
        """The landmark handles' current radius on screen (px)."""
        return self.handles[0].radius

    def set_faces(self, boxes, chosen: int | None) -> None:
        """Every detected face's box (k,4) ``(x0, y0, x1, y1)`` px (edges) and the fitted one's index
        (None: no box is highlighted); None or empty hides them."""
        b = np.zeros((0, 4)) if boxes is None else np.asarray(boxes, np.float64).reshape(-1, 4)
        while len(self.face_items) < len(b):
            it = FaceBoxItem(self, len(self.face_items))
            self.scene.addItem(it)
            self.face_items.append(it)
        on = self.overlay_actions["faces"].isChecked()
        for k, it in enumerate(self.face_items):
            if k < len(b):
                x0, y0, x1, y1 = b[k]
                it.setRect(QRectF(x0 - 0.5, y0 - 0.5, x1 - x0, y1 - y0))  # edges -> scene (centres at integers)
                it.set_chosen(k == chosen, len(b))
            it.setVisible(on and k < len(b))
        self._face_count = len(b)

    def face_boxes(self) -> list[tuple[QRectF, bool]]:
        """The face boxes shown: (scene rect, chosen?) each (for tests and screenshots)."""
        return [(it.rect(), it.chosen) for it in self.face_items[: getattr(self, "_face_count", 0)]]

    def set_landmarks(self, landmarks: np.ndarray | None, locked: np.ndarray | None) -> None:
        """The current landmarks (68,2) px and locks (68,) bool (None hides them)."""
        self._landmarks = None if landmarks is None else np.asarray(landmarks, np.float64).copy()
        show = self._landmarks is not None and self.overlay_actions["landmarks"].isChecked()
        for i, h in enumerate(self.handles):
            if self._landmarks is not None and i != self._drag_index:
                x, y = self._landmarks[i]
                if h.pos().x() != x or h.pos().y() != y:
                    h.setPos(x, y)
            if locked is not None:
                h.set_locked(bool(locked[i]))
            h.setVisible(show)
        self._update_marker_size()
        self._update_residuals()

    def set_locks(self, locked: np.ndarray) -> None:
        for i, h in enumerate(self.handles):
            h.set_locked(bool(locked[i]))

    def update_soon(self, then: Callable[[], None] | None = None) -> None:
        """Repaint the photo and its overlays in the next event-loop pass (not now: a result dock's
        worker starts first and runs beside the paint, which is C++ only, the handles being cached),
        then call ``then()``."""
        vp = self.view.viewport()
        if then is not None:
            _AfterPaint(vp, then)
        vp.update()

    def set_fit(self, fit, project: Callable[[np.ndarray], np.ndarray] | None) -> None:
        """Show a FitResult's overlays; ``project(vertex_ids (k,)) -> (k,2) px`` projects model
        vertices of the fitted mesh (for the chosen vertices)."""
        self._fit = fit
        self._project = project
        n = len(fit.rounds) if fit is not None else 0
        self.round_box.blockSignals(True)
        self.round_box.setRange(0, max(0, n - 1))
        self.round_box.setValue(max(0, n - 1))
        self.round_box.setEnabled(n > 1)
        self.round_box.blockSignals(False)
        self.round_total.setText(f" of {max(0, n - 1)} ")
        self._round = n - 1
        self.fitted_markers.set_points(None if fit is None else fit.landmarks_2d)
        self._update_residuals()
        self._update_round()

    def set_round(self, k: int) -> None:
        self.round_box.setValue(int(k))

    def _round_selected(self, k: int) -> None:
        self._round = int(k)
        self._update_round()
        self.roundChanged.emit(int(k))

    def _update_residuals(self) -> None:
        fit = self._fit
        if fit is None or self._landmarks is None:
            self.residual_item.setPath(QPainterPath())
            return
        self.residual_item.setPath(_segments_path(residual_segments(self._landmarks, fit.landmarks_2d)))

    def _update_round(self) -> None:
        fit = self._fit
        rnd = fit.rounds[self._round] if fit is not None and 0 <= self._round < len(fit.rounds) else None
        if rnd is None:
            self.hull_item.setPolygon(QPolygonF())
            self.normals_item.setPath(QPainterPath())
            self.contact_markers.set_points(None)
            self.chosen_markers.set_points(None)
            return
        self.hull_item.setPolygon(QPolygonF([QPointF(x, y) for x, y in rnd.hull]))
        if len(rnd.normals) and len(rnd.contact_points):
            origin = fit.target_landmarks[:17]
            reach = np.linalg.norm(rnd.contact_points - origin, axis=1)
            span = np.ptp(fit.target_landmarks, axis=0).max()
            length = np.maximum(reach * 1.15, 0.05 * span)
            segs = np.stack([origin - rnd.normals * length[:, None] * 0.3,
                             origin + rnd.normals * length[:, None]], axis=1)
            self.normals_item.setPath(_segments_path(segs))
        else:
            self.normals_item.setPath(QPainterPath())
        self.contact_markers.set_points(rnd.contact_points if len(rnd.contact_points) else None)
        if self._project is not None and len(rnd.chosen_vertices):
            self.chosen_markers.set_points(self._project(rnd.chosen_vertices))
        else:
            self.chosen_markers.set_points(None)

    def set_wireframe_source(self, source: Callable[[], np.ndarray | None] | None) -> None:
        """Where the wireframe comes from: ``source() -> (N,2) px`` (or None) projects the displayed
        mesh.  It is asked when the wireframe is drawn, so turning the overlay on always shows the
        current mesh, even after edits made while it was hidden."""
        self._wire_source = source
        self.invalidate_wireframe()

    def set_wireframe_points(self, xy: np.ndarray | None) -> None:
        """Show fixed projected points (N,2) px as the wireframe (None: no wireframe)."""
        pts = None if xy is None else np.asarray(xy, np.float64)
        self.set_wireframe_source(None if pts is None else (lambda: pts))

    def invalidate_wireframe(self) -> None:
        """The displayed mesh changed: redraw the wireframe now when it is shown, else when it is
        next turned on."""
        self._wire_dirty = True
        if self.overlay_actions["wireframe"].isChecked():
            self._redraw_wireframe()

    def wireframe_points(self) -> np.ndarray | None:
        """The points (N,2) px the wireframe shows (None when it was never drawn or is empty)."""
        return self._wire_xy

    def _redraw_wireframe(self) -> None:
        self._wire_dirty = False
        xy = self._wire_source() if self._wire_source is not None else None
        self._wire_xy = None if xy is None else np.asarray(xy, np.float64)
        if self._wire_xy is None or self._wire_edges is None or self._photo_shape is None:
            self.wire_item.setPixmap(QPixmap())
            return
        h, w = self._photo_shape
        scale = 2 if max(h, w) <= 1600 else 1
        rgba = raster_segments(self._wire_edges.front_segments(self._wire_xy), (h, w), scale, WIREFRAME_RGBA)
        img = QImage(rgba.data, rgba.shape[1], rgba.shape[0], 4 * rgba.shape[1], QImage.Format_RGBA8888)
        self.wire_item.setPixmap(QPixmap.fromImage(img.copy()))
        self.wire_item.setScale(1.0 / scale)
        self.wire_item.setPos(-0.5, -0.5)

    # -- overlays --------------------------------------------------------------------------
    def set_overlay_visible(self, name: str, on: bool) -> None:
        act = self.overlay_actions[name]
        if act.isChecked() != on:
            act.setChecked(on)  # re-enters through toggled
            return
        if name == "faces":
            for k, it in enumerate(self.face_items):
                it.setVisible(on and k < getattr(self, "_face_count", 0))
        elif name == "landmarks":
            for h in self.handles:
                h.setVisible(on and self._landmarks is not None)
        elif name == "fitted":
            self.fitted_markers.set_visible(on)
        elif name == "residuals":
            self.residual_item.setVisible(on)
        elif name == "wireframe":
            self.wire_item.setVisible(on)
            if on and self._wire_dirty:
                self._redraw_wireframe()
        elif name == "hull":
            self.hull_item.setVisible(on)
        elif name == "normals":
            self.normals_item.setVisible(on)
        elif name == "contacts":
            self.contact_markers.set_visible(on)
        elif name == "chosen":
            self.chosen_markers.set_visible(on)

    def overlay_visible(self, name: str) -> bool:
        return self.overlay_actions[name].isChecked()

    # -- drags (from the handles) --------------------------------------------------------
    def _drag_allowed(self, index: int) -> bool:
        ok = bool(self.drag_policy(index))
        self._drag_index = index if ok else None
        return ok

    def _handle_moved(self, index: int, x: float, y: float) -> None:
        self.landmarkDragged.emit(index, x, y)

    def _handle_dropped(self, index: int, x: float, y: float, moved: bool) -> None:
        self._drag_index = None
        self.landmarkDropped.emit(index, x, y)

    def _landmark_menu(self, index: int, screen_pos) -> None:
        h = self.handles[index]
        menu = QMenu(self)
        lock = menu.addAction("Unlock landmark" if h.locked else "Lock landmark")
        reset = menu.addAction("Reset to detected position")
        reset.setEnabled(not h.locked)
        chosen = menu.exec(screen_pos)
        if chosen is lock:
            self.lockToggled.emit(index)
        elif chosen is reset:
            self.resetRequested.emit(index)

    def selected_landmarks(self) -> list[int]:
        return [h.index for h in self.handles if h.isSelected()]

    def handle_scene_pos(self, index: int) -> QPointF:
        return self.handles[index].pos()

    # -- export -------------------------------------------------------------------------------
    def render_overlay_image(self) -> QImage:
        """The photo with the visible overlays at the photo's resolution (RGB888 QImage)."""
        if self._photo_shape is None:
            raise ValueError("there is no photo to export")
        h, w = self._photo_shape
        img = QImage(w, h, QImage.Format_RGB888)
        img.fill(QColor(0, 0, 0))
        painter = QPainter(img)
        painter.setRenderHints(QPainter.Antialiasing | QPainter.SmoothPixmapTransform)
        self.scene.render(painter, QRectF(0, 0, w, h), QRectF(-0.5, -0.5, w, h))
        painter.end()
        return img
