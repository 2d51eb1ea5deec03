"""Helpers shared by the GUI tests (windows, dialog recording, state reset, mouse drags)."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import QEvent, QPointF, Qt
from PySide6.QtGui import QMouseEvent
from PySide6.QtWidgets import QApplication


class DialogRecorder:
    """Answers the window's dialogs (instead of modal boxes) and records them."""

    def __init__(self, answer: bool = True) -> None:
        self.answer = answer
        self.seen: list[tuple[str, str, str]] = []

    def __call__(self, kind, title, text) -> bool:
        self.seen.append((kind, title, text))
        return self.answer

    def kinds(self, kind: str) -> list[tuple[str, str, str]]:
        return [d for d in self.seen if d[0] == kind]


def new_window(model, **kw):
    from faceedit.gui.app import make_app
    from faceedit.gui.main_window import MainWindow

    app = make_app()
    win = MainWindow(model=model, **kw)
    win.dialogs.responder = DialogRecorder()
    win.resize(1400, 850)
    win.show()
    for _ in range(20):
        app.processEvents()
    return win


def close_window(win) -> None:
    win.dialogs.responder = DialogRecorder()
    win.close()
    win.deleteLater()


def shared_file(shared, *parts):
    """A file under ../shared that must exist (fail, not skip); ``shared`` is the root fixture's path."""
    from datapaths import shared_path

    return shared_path(*parts) if shared is None else _existing(shared.joinpath(*parts))


def _existing(p):
    if not p.exists():
        pytest.fail(f"test data missing: {p} (the tests need ../shared beside the checkout)")
    return p


def reset_window(win, qtbot) -> None:
    """Undo every edit and put the display options back to their defaults."""
    from faceedit.gui.photo_view import OVERLAYS

    ctrl = win.controller
    win.dialogs.responder = DialogRecorder()
    ctrl.undo_stack.setIndex(0)
    ctrl.undo_stack.clear()
    ctrl.undo_stack.setClean()
    qtbot.waitUntil(lambda: ctrl.settled, timeout=60000)
    for key, on in (("textured", True), ("smooth", True), ("wireframe3d", False), ("landmarks3d", False),
                    ("interior3d", True)):
        win.actions_by_name[key].setChecked(on)
    for name, (_, _, on) in OVERLAYS.items():
        win.photo_view.set_overlay_visible(name, on)
    win.facs_panel.filter.setText("")
    win.mesh_view.reset_camera_frontal()
    assert ctrl.session.overrides == {} and not ctrl.session.locked.any()
    np.testing.assert_allclose(ctrl.session.landmarks, ctrl.session.detected)


def wait_settled(qtbot, win, timeout=60000):
    qtbot.waitUntil(lambda: win.controller.settled, timeout=timeout)


def _mouse(widget, kind, pos: QPointF, buttons):
    button = Qt.LeftButton if kind != QEvent.MouseMove else Qt.NoButton
    ev = QMouseEvent(kind, pos, widget.mapToGlobal(pos.toPoint()).toPointF(), button, buttons, Qt.NoModifier)
    QApplication.sendEvent(widget, ev)


def drag_landmark(qtbot, win, index: int, delta_px: tuple[float, float], steps: int = 6, pause_ms: int = 60,
                  during=None):
    """Drag handle ``index`` by ``delta_px`` image px with real mouse events on the photo view;
    ``during()`` runs before the release.  Returns the scene point aimed at."""
    view = win.photo_view.view
    handle = win.photo_view.handles[index]
    start_scene = handle.pos()
    vp = view.viewport()
    start = QPointF(view.mapFromScene(start_scene))
    end_scene = start_scene + QPointF(*delta_px)
    end = QPointF(view.mapFromScene(end_scene))
    _mouse(vp, QEvent.MouseButtonPress, start, Qt.LeftButton)
    for k in range(1, steps + 1):
        _mouse(vp, QEvent.MouseMove, start + (end - start) * (k / steps), Qt.LeftButton)
        qtbot.wait(pause_ms)
    if during is not None:
        during()
    _mouse(vp, QEvent.MouseButtonRelease, end, Qt.NoButton)
    return end_scene
