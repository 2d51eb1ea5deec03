"""Manual start in the editor (issue 11): Edit > Place Five Pins.

When no face is found, or the user wants to, they click five pins on the photo in the order
of :data:`faceedit.fit.pins.PIN_NAMES` (the subject's right eye, left eye, nose tip, right and
left mouth corner); the status bar says which comes next, Esc cancels.  The 68 landmarks are
then initialized from the model's mean face posed to the pins
(:func:`faceedit.fit.pins.landmarks_from_pins`) in one undoable step, and the usual dragging
and live refit follow.  This module only handles the clicks; it registers itself through
``gui/panels.register_action``.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtGui import QBrush, QColor, QPen
from PySide6.QtWidgets import QGraphicsEllipseItem, QGraphicsSimpleTextItem

from faceedit.fit.pins import PIN_NAMES, landmarks_from_pins
from faceedit.gui.panels import ActionSpec, register_action

PIN_COLOR = QColor(255, 80, 200)


class PinTool(QObject):
    """Collects five clicks on ``window.photo_view`` and applies the pinned start."""

    def __init__(self, window) -> None:
        super().__init__(window)
        self.window = window
        self.pins: list[tuple[float, float]] = []
        self.items: list = []
        self.active = False

    @property
    def viewport(self):
        return self.window.photo_view.view.viewport()

    def start(self) -> None:
        ctrl = self.window.controller
        if ctrl is None or ctrl.session.image is None:
            self.window.dialogs.error("No photo", "Open a photo first, then place the five pins on its face.")
            return
        self.clear()
        self.active = True
        self.viewport.installEventFilter(self)
        self.viewport.setCursor(Qt.CrossCursor)
        self._prompt()

    def cancel(self) -> None:
        if self.active:
            self.viewport.removeEventFilter(self)
            self.viewport.unsetCursor()
        self.active = False
        self.clear()
        self.window.statusBar().showMessage("Pins cancelled", 3000)

    def clear(self) -> None:
        scene = self.window.photo_view.scene
        for it in self.items:
            scene.removeItem(it)
        self.items, self.pins = [], []

    def _prompt(self) -> None:
        k = len(self.pins)
        self.window.statusBar().showMessage(f"Pin {k + 1} of 5: click the {PIN_NAMES[k]} (Esc cancels)")

    def add_pin(self, x: float, y: float) -> None:
        """Place the next pin at image px ``(x, y)``; the fifth applies the start."""
        if not self.active:
            return
        self.pins.append((float(x), float(y)))
        scene = self.window.photo_view.scene
        h, w = self.window.controller.session.image.shape[:2]
        r = max(2.0, 0.006 * max(h, w))
        dot = QGraphicsEllipseItem(x - r, y - r, 2 * r, 2 * r)
        dot.setPen(QPen(Qt.white, 0))
        dot.setBrush(QBrush(PIN_COLOR))
        dot.setZValue(100)
        label = QGraphicsSimpleTextItem(str(len(self.pins)))
        label.setBrush(QBrush(PIN_COLOR))
        label.setPos(x + r, y - 3 * r)
        label.setScale(r / 4)
        label.setZValue(100)
        for it in (dot, label):
            scene.addItem(it)
            self.items.append(it)
        if len(self.pins) < 5:
            self._prompt()
            return
        pins = np.array(self.pins)
        self.cancel()
        apply_pins(self.window, pins)

    def eventFilter(self, obj, event) -> bool:  # noqa: N802 - Qt name
        if not self.active:
            return False
        if event.type() == QEvent.MouseButtonPress and event.button() == Qt.LeftButton:
            p = self.window.photo_view.view.mapToScene(event.position().toPoint())
            self.add_pin(p.x(), p.y())
            return True
        if event.type() == QEvent.KeyPress and event.key() == Qt.Key_Escape:
            self.cancel()
            return True
        return False


def apply_pins(window, pins) -> bool:
    """Set the landmarks of ``window``'s photo from five pins ``(5, 2)`` px: the posed mean face,
    one undo step ("Place five pins") when landmarks exist; the fit follows.  Errors go to the
    dialogs (False)."""
    ctrl = window.controller
    s = ctrl.session
    try:
        lm = landmarks_from_pins(window.model, pins)
    except Exception as exc:  # noqa: BLE001 - reported to the user
        window.dialogs.exception(exc, "start from the five pins")
        return False
    if ctrl._open_task is not None:  # a detection still running would overwrite the pinned start
        ctrl._open_task.cancel()
        ctrl._open_task = None
    if s.landmarks is None:
        s.set_detected(lm)
        ctrl.inputs_changed()
    else:
        from faceedit.gui import commands as C

        ctrl.undo_stack.push(C.MoveLandmarksCommand(ctrl, np.arange(68), s.landmarks.copy(), lm, "Place five pins"))
    window.statusBar().showMessage("Landmarks from five pins: drag them onto the face, the fit follows", 8000)
    return True


def pin_tool(window) -> PinTool:
    """The window's pin tool (made on first use)."""
    tool = window.__dict__.get("_pin_tool")
    if tool is None:
        tool = window.__dict__["_pin_tool"] = PinTool(window)
    return tool


register_action(ActionSpec("place_pins", "Edit", "Place Five &Pins (Manual Start)…", lambda w: pin_tool(w).start(),
                           "Ctrl+Shift+P"))
