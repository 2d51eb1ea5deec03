"""Errors reach the user as dialogs that say what to do; opening by drop, the recent-files
list, cancelling, and the window without a face model."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from gui_helpers import (
    DialogRecorder,
    close_window,
    new_window,
    shared_file,
    wait_settled,
)
from PIL import Image
from PySide6.QtCore import QMimeData, QPointF, Qt, QTimer, QUrl
from PySide6.QtGui import QDropEvent
from PySide6.QtWidgets import QApplication, QMessageBox

from faceedit.errors import ModelNotInstalledError

pytestmark = pytest.mark.gui


@pytest.fixture(scope="module")
def window(model, _config_home):
    win = new_window(model)
    yield win
    close_window(win)


@pytest.fixture
def recorder(window):
    rec = DialogRecorder()
    window.dialogs.responder = rec
    return rec


def close_next_message_box(seen: list, timeout_ms: int = 20000) -> None:
    """Poll for the next QMessageBox, record (objectName, title, text) and press its default button."""
    waited = [0]

    def poll():
        for w in QApplication.topLevelWidgets():
            if isinstance(w, QMessageBox) and w.isVisible():
                seen.append((w.objectName(), w.windowTitle(), w.text()))
                w.done(QMessageBox.Ok)
                return
        waited[0] += 50
        if waited[0] < timeout_ms:
            QTimer.singleShot(50, poll)

    QTimer.singleShot(50, poll)


def test_non_image_file_shows_a_real_error_box(window, tmp_path, qtbot):
    bad = tmp_path / "holiday.jpg"
    bad.write_text("this is a text file, not a photo\n")
    window.dialogs.responder = None  # the real QMessageBox this time
    seen: list = []
    close_next_message_box(seen)
    assert not window.open_path(bad)
    assert seen, "no message box appeared"
    name, _, text = seen[0]
    assert name == "faceedit-error"
    assert "holiday.jpg" in text
    assert "Choose a JPEG, PNG" in text  # says what to do
    assert window.controller.session.image is None  # nothing was half-opened


def test_face_less_photo_says_no_face_and_landmarks_can_be_imported(window, recorder, tmp_path, qtbot, shared):
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:360, 0:480]
    sky = np.stack([80 + xx / 6, 120 + yy / 5, 200 - yy / 4], axis=2) + rng.normal(0, 6, (360, 480, 3))
    path = tmp_path / "sky.png"
    Image.fromarray(np.clip(sky, 0, 255).astype(np.uint8)).save(path)
    assert window.open_path(path)  # the photo opens; detection runs in the background
    qtbot.waitUntil(lambda: bool(recorder.kinds("error")), timeout=30000)
    _, title, text = recorder.kinds("error")[0]
    assert title == "No face found"
    assert "Import Landmarks" in text  # the ways out, named as the menus name them
    assert "Edit > Place Five Pins" in text
    assert window.actions_by_name["place_pins"].text().replace("&", "").startswith("Place Five Pins")
    s = window.controller.session
    assert s.image is not None and s.landmarks is None and s.fit is None
    qtbot.waitUntil(lambda: not window.controller.busy, timeout=10000)
    # landmarks from a file rescue the photo: the fit runs on them
    pts = shared_file(shared, "data", "fixtures", "einstein.pts")
    assert window.open_path(pts)  # a .pts opened with a photo shown imports landmarks
    wait_settled(qtbot, window)
    assert s.fit is not None and s.landmarks.shape == (68, 2)


def test_damaged_and_newer_projects_give_clear_messages(window, recorder, tmp_path):
    garbage = tmp_path / "broken.faceedit"
    garbage.write_bytes(b"PK\x03\x04 not really a zip" * 20)
    assert not window.open_path(garbage)
    text = recorder.kinds("error")[-1][2]
    assert "broken.faceedit" in text and ("damaged" in text or "not a FaceEdit project" in text)
    newer = tmp_path / "future.faceedit"
    with zipfile.ZipFile(newer, "w") as z:
        z.writestr("project.json", json.dumps({"format": "faceedit-project", "version": 99}))
    assert not window.open_path(newer)
    text = recorder.kinds("error")[-1][2]
    assert "newer FaceEdit" in text and "Update FaceEdit" in text
    truncated = tmp_path / "cut.faceedit"
    with zipfile.ZipFile(truncated, "w") as z:
        z.writestr("project.json", '{"format": "faceedit-project", "version": 1, "landmarks": [[1, 2]]')
    assert not window.open_path(truncated)
    assert "damaged" in recorder.kinds("error")[-1][2]


def test_drop_opens_a_photo_and_it_enters_the_recent_list(window, recorder, qtbot, shared, _config_home):
    photo = shared_file(shared, "data", "fixtures", "takeo.jpg")
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(photo))])
    ev = QDropEvent(QPointF(200, 200), Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier)
    window.dropEvent(ev)
    qtbot.waitUntil(lambda: window.controller.session.image_path == photo, timeout=10000)
    wait_settled(qtbot, window)
    assert window.controller.session.fit is not None
    assert "takeo.jpg" in window.windowTitle()
    # the recent list is persisted in the XDG config folder and offered in the menu
    recent_file = _config_home / "faceedit" / "recent.json"
    assert str(photo.resolve()) in json.loads(recent_file.read_text())["recent"]
    window._fill_recent_menu()
    labels = [a.text() for a in window.recent_menu.actions()]
    assert "takeo.jpg" in labels
    from faceedit.gui.recent import RecentFiles

    assert RecentFiles(recent_file).paths()[0] == photo.resolve()


def test_cancel_drops_the_running_detection(window, recorder, qtbot, shared):
    photo = shared_file(shared, "data", "fixtures", "breakingbad.jpg")
    assert window.open_path(photo)
    assert window.controller.busy and window.cancel_button.isVisible()
    window.cancel_button.click()
    qtbot.waitUntil(lambda: not window.controller.busy, timeout=30000)
    s = window.controller.session
    assert s.image_path == photo and s.landmarks is None and s.fit is None
    assert not recorder.kinds("error")  # a cancel is not an error
    assert "Cancelled" in window.status_label.text()
    window.controller.detect()  # and the work can be started again
    wait_settled(qtbot, window)
    assert s.fit is not None


def test_window_without_model_offers_to_import_one(qtbot, tmp_path, _config_home):
    from faceedit.gui.main_window import MainWindow

    win = MainWindow(model=None, model_error=ModelNotInstalledError("no face model installed at /nowhere/x.npz"))
    rec = DialogRecorder()
    win.dialogs.responder = rec
    qtbot.addWidget(win)
    win.show()
    assert win.stack.currentWidget() is win.no_model_page
    assert win.no_model_page.button.isVisible() and "Import" in win.no_model_page.button.text()
    from faceedit.paths import compiled_model_path

    assert str(compiled_model_path()) in win.no_model_page.text.text()  # where it looked
    assert not win.actions_by_name["open"].isEnabled()
    # opening a photo without a model says what to do
    assert not win.open_path(tmp_path / "x.jpg")
    assert "Import the face model" in rec.seen[-1][2]
    # importing something that is not the model: the install function's message, as a dialog
    bogus = tmp_path / "ict.zip"
    with zipfile.ZipFile(bogus, "w") as z:
        z.writestr("readme.txt", "no model here")
    win.import_model(bogus)
    qtbot.waitUntil(lambda: not win.installer.busy, timeout=30000)
    kind, _, text = rec.seen[-1]
    assert kind == "error" and "import the face model" in text.lower()
    assert "FaceXModel" in text or "ICT" in text
    assert win.controller is None  # still waiting for a model
    win.close()


def test_window_without_model_imports_the_real_model(qtbot, tmp_path, monkeypatch, _config_home):
    """The no-model page's import installs the ICT archive from ../shared and the window starts."""
    from datapaths import MODEL_ARCHIVE, shared_path

    from faceedit.gui.main_window import MainWindow

    shared_path("models", "ict-facekit.tar.xz")
    target = tmp_path / "installed" / "ict-facekit.npz"
    monkeypatch.setenv("FACEEDIT_MODEL", str(target))  # never touch the suite's own model
    win = MainWindow(model=None, model_error=ModelNotInstalledError(f"no face model installed at {target}"))
    rec = DialogRecorder()
    win.dialogs.responder = rec
    qtbot.addWidget(win)
    win.show()
    assert win.stack.currentWidget() is win.no_model_page
    win.import_model(MODEL_ARCHIVE)
    qtbot.waitUntil(lambda: not win.installer.busy, timeout=120000)
    assert not [s for s in rec.seen if s[0] == "error"], rec.seen
    assert target.exists()
    assert win.controller is not None and win.controller.model.n_vertices == 26719
    assert win.stack.currentWidget() is not win.no_model_page
    assert win.actions_by_name["open"].isEnabled()
    win.close()


def test_imported_landmarks_of_another_photo_are_warned_about_or_refused(window, recorder, qtbot, shared):
    """issue 7, item 10: a .pts of another photo is not accepted silently."""
    photo = shared_file(shared, "data", "fixtures", "einstein.jpg")
    assert window.open_path(photo)
    wait_settled(qtbot, window)
    s = window.controller.session
    assert window.controller.face_boxes  # the detection's faces, to compare imported points with
    before = s.landmarks.copy()
    # takeo's points (a 150x225 photo) land in einstein's top-left corner, far from his face
    recorder.seen.clear()
    assert window.open_path(shared_file(shared, "data", "fixtures", "takeo.pts"))
    warnings = recorder.kinds("warning")
    assert len(warnings) == 1 and "may not belong" in warnings[0][1]
    assert "takeo.pts" in warnings[0][2] and "detector" in warnings[0][2]
    assert not np.allclose(s.landmarks, before)  # imported all the same: the user decides (undoable)
    window.controller.undo_stack.undo()
    np.testing.assert_allclose(s.landmarks, before)
    wait_settled(qtbot, window)
    # the photo's own annotation: no warning
    recorder.seen.clear()
    assert window.open_path(shared_file(shared, "data", "fixtures", "einstein.pts"))
    assert recorder.kinds("warning") == [] and recorder.kinds("error") == []
    wait_settled(qtbot, window)
    # on takeo (150x225) einstein's points all lie off the photo: refused, nothing changes
    assert window.open_path(shared_file(shared, "data", "fixtures", "takeo.jpg"))
    wait_settled(qtbot, window)
    before = s.landmarks.copy()
    recorder.seen.clear()
    assert not window.open_path(shared_file(shared, "data", "fixtures", "einstein.pts"))
    errors = recorder.kinds("error")
    assert len(errors) == 1 and "none of its 68 points lies inside" in errors[0][2] and "einstein.pts" in errors[0][2]
    np.testing.assert_allclose(s.landmarks, before)
