"""Issue 11 in the editor: the turned face image00251 (found by the CNN fallback) fits and is
flagged; on a partly covered photo where no face is found, five pins clicked on the photo start
the fit; pins over existing landmarks are one undo step."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPoint, Qt
from PySide6.QtWidgets import QWidget

from faceedit.fit.pins import pins_from_landmarks
from faceedit.fit.reliability import WARNING
from faceedit.io import load_image, read_landmarks, save_image

from gui_helpers import shared_file, wait_settled


def _click_pins(qtbot, win, pins):
    view = win.photo_view.view
    for x, y in pins:
        p = view.mapFromScene(float(x), float(y))
        qtbot.mouseClick(view.viewport(), Qt.LeftButton, pos=QPoint(p.x(), p.y()))


def test_turned_face_fits_in_the_editor_and_is_flagged(make_window, shared, qtbot):
    win = make_window()
    assert win.open_path(shared_file(shared, "data", "aflw2000-subset", "image00251.jpg"))
    wait_settled(qtbot, win, timeout=120000)
    ctrl = win.controller
    s = ctrl.session
    assert s.faces[s.face_index].detector == "cnn" and s.fit is not None
    panel = win.findChild(QWidget, "fit-check")
    assert "CNN" in panel.source.text()
    assert panel.warning.text().startswith(WARNING)


def test_pins_start_a_fit_where_no_face_is_found(make_window, shared, qtbot, tmp_path):
    rgb = load_image(shared_file(shared, "data", "aflw2000-subset", "image00251.jpg")).rgb.copy()
    rgb[200:260] = 128  # a band over the eyes: neither dlib detector finds the face
    photo = save_image(tmp_path / "covered.png", rgb)
    truth = read_landmarks(shared_file(shared, "data", "aflw2000-subset", "image00251.pts"))
    win = make_window()
    assert win.open_path(photo)
    qtbot.waitUntil(lambda: any(t == "No face found" for _, t, _ in win.dialogs.history), timeout=120000)
    ctrl = win.controller
    assert ctrl.session.landmarks is None and ctrl.session.fit is None

    win.actions_by_name["place_pins"].trigger()
    assert "right eye" in win.statusBar().currentMessage()
    pins = pins_from_landmarks(truth)
    _click_pins(qtbot, win, pins[:2])
    assert "nose tip" in win.statusBar().currentMessage()
    _click_pins(qtbot, win, pins[2:])
    wait_settled(qtbot, win, timeout=60000)
    fit = ctrl.session.fit
    assert fit is not None and fit.pose.yaw < -35  # turned the way the annotation says (yaw -55)
    start = ctrl.session.landmarks.copy()
    assert np.linalg.norm(start[30] - truth[30]) < 8  # the nose tip sits under its pin (click rounding)

    # pins again, elsewhere: one undo step back to the first start
    depth = ctrl.undo_stack.count()
    win.actions_by_name["place_pins"].trigger()
    _click_pins(qtbot, win, pins + np.array([15.0, 5.0]))
    wait_settled(qtbot, win, timeout=60000)
    assert ctrl.undo_stack.count() == depth + 1
    assert np.linalg.norm(ctrl.session.landmarks[30] - start[30]) > 10
    ctrl.undo_stack.undo()
    np.testing.assert_allclose(ctrl.session.landmarks, start)
    wait_settled(qtbot, win, timeout=60000)


def test_escape_cancels_the_pins(make_window, fixture_photo, qtbot):
    win = make_window()
    assert win.open_path(fixture_photo)
    wait_settled(qtbot, win, timeout=90000)
    before = win.controller.session.landmarks.copy()
    win.actions_by_name["place_pins"].trigger()
    _click_pins(qtbot, win, [(10, 10), (20, 10)])
    qtbot.keyClick(win.photo_view.view.viewport(), Qt.Key_Escape)
    assert "cancelled" in win.statusBar().currentMessage()
    _click_pins(qtbot, win, [(30, 30)])  # an ordinary click again
    np.testing.assert_array_equal(win.controller.session.landmarks, before)
