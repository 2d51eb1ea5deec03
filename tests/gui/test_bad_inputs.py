"""The bad-input corpus through the editor: files given on the command line (`faceedit FILE`,
in-process through the CLI entry point) and dropped on the window, several in a row.  Each one
shows one error dialog (through gui/dialogs.py) naming the file, and the window stays usable:
a good photo dropped afterwards is detected and fitted, bad landmark files dropped on it are
refused without touching its landmarks, and detection can run again."""

from __future__ import annotations

import traceback

import numpy as np
import pytest
from corpus.make_corpus import CASES
from gui_helpers import DialogRecorder, shared_file
from PySide6.QtCore import QMimeData, QPointF, Qt, QTimer, QUrl
from PySide6.QtGui import QDropEvent

pytestmark = pytest.mark.gui

CLI_CASES = ("text_as_jpg", "not_a_zip", "huge_dimensions_header_only")
DROP_CASES = ("truncated_jpeg_0.5", "zero_bytes_jpg", "newer_version", "embedded_photo_bomb_header",
              "manifest_deep_nesting", "corrupt_png_crc", "weight_nan", "pdf_as_jpeg")
LANDMARK_CASES = ("pts_69_points", "pts_nan", "json_deep_nesting", "pts_binary")


def _inputs(tmp_path, names):
    by_name = {c.name: c for c in CASES}
    out = []
    for name in names:
        folder = tmp_path / name
        folder.mkdir()
        out.append(by_name[name].build(folder))
    return out


def _drop(win, path) -> None:
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(path))])
    win.dropEvent(QDropEvent(QPointF(300, 300), Qt.CopyAction, mime, Qt.LeftButton, Qt.NoModifier))


def _run_cli(path, model_path, monkeypatch, script):
    """`faceedit PATH --model MODEL` in this process; ``script(window, recorder)`` runs inside the
    event loop, then the window is closed.  Returns (exit status, recorder, error text or None)."""
    from faceedit.cli import main
    from faceedit.gui import app as app_mod

    rec = DialogRecorder()
    made = {}
    real = app_mod.create_window

    def create_window(model_path=None, recent=None):
        win = real(model_path, recent)
        win.dialogs.responder = rec  # before the CLI path is opened: its error is recorded too
        made["win"] = win
        return win

    monkeypatch.setattr(app_mod, "create_window", create_window)
    failure = {}

    def run_script():
        from PySide6.QtWidgets import QApplication

        try:
            script(made["win"], rec)
        except BaseException:  # noqa: BLE001 - reported after the loop ends
            failure["text"] = traceback.format_exc()
        finally:
            made["win"].close()
            QApplication.instance().quit()

    QTimer.singleShot(0, run_script)
    status = main([str(path), "--model", str(model_path)])
    return status, rec, failure.get("text")


def _errors(rec):
    return rec.kinds("error")


def test_bad_files_on_the_command_line_and_dropped_show_an_error_each_and_the_window_stays_usable(
        qtbot, tmp_path, model_path, monkeypatch, shared, _config_home):
    # several bad files given on the command line, one editor run each
    for path in _inputs(tmp_path, CLI_CASES):
        def script(win, rec, path=path):
            assert len(_errors(rec)) == 1, rec.seen  # the CLI path was opened before the loop started
            assert path.name in _errors(rec)[0][2]
            assert win.controller is not None and win.controller.session.image is None
            assert win.isVisible() and win.actions_by_name["open"].isEnabled()

        status, rec, failure = _run_cli(path, model_path, monkeypatch, script)
        assert failure is None, failure
        assert status == 0

    # the last run goes on: bad files dropped in a row, a good photo, bad landmarks, a bad file again
    drops = _inputs(tmp_path, DROP_CASES)
    landmarks = _inputs(tmp_path, LANDMARK_CASES)
    photo = shared_file(shared, "data", "fixtures", "takeo.jpg")
    (tmp_path / "again").mkdir()
    last_cli = _inputs(tmp_path / "again", ("random_bytes_as_png",))

    def script(win, rec):
        ctrl = win.controller
        assert len(_errors(rec)) == 1
        for k, path in enumerate(drops, start=2):
            _drop(win, path)
            qtbot.waitUntil(lambda k=k: len(_errors(rec)) == k, timeout=20000)
            assert path.name in _errors(rec)[-1][2], _errors(rec)[-1]
            assert ctrl.session.image is None  # nothing was half-opened
        # still usable: a good photo opens, is detected and fitted
        _drop(win, photo)
        qtbot.waitUntil(lambda: ctrl.session.image_path == photo, timeout=10000)
        qtbot.waitUntil(lambda: ctrl.settled and ctrl.session.fit is not None, timeout=90000)
        before = ctrl.session.landmarks.copy()
        n = len(_errors(rec))
        for k, path in enumerate(landmarks, start=1):
            _drop(win, path)
            qtbot.waitUntil(lambda k=k: len(_errors(rec)) == n + k, timeout=20000)
            assert path.name in _errors(rec)[-1][2]
            np.testing.assert_array_equal(ctrl.session.landmarks, before)
        _drop(win, drops[0])  # a bad photo does not replace the good one
        qtbot.waitUntil(lambda: len(_errors(rec)) == n + len(landmarks) + 1, timeout=20000)
        assert ctrl.session.image_path == photo and ctrl.session.fit is not None
        ctrl.detect()  # and the work runs again
        qtbot.waitUntil(lambda: ctrl.settled and ctrl.session.fit is not None, timeout=90000)
        assert not rec.kinds("question")  # nothing asked: the good photo had no unsaved edits

    status, rec, failure = _run_cli(last_cli[0], model_path, monkeypatch, script)
    assert failure is None, failure
    assert status == 0
    # one dialog per bad input, each an error saying what to do, none "unexpected"
    errors = _errors(rec)
    assert len(errors) == 1 + len(drops) + len(landmarks) + 1
    assert not [e for e in errors if "unexpected error" in e[2].lower()], errors
