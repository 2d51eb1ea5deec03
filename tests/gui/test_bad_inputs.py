"""The bad-input corpus through the editor: files given on the command line (`faceedit FILE`, a
real process) and dropped on the window, several in a row.  Each one shows one error dialog
(through gui/dialogs.py) naming the file, and the window stays usable:
a good photo dropped afterwards is detected and fitted, bad landmark files dropped on it are
refused without touching its landmarks, and detection can run again."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from corpus.make_corpus import CASES
from gui_helpers import shared_file
from PySide6.QtCore import QMimeData, QPointF, Qt, QUrl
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


def _errors(rec):
    return rec.kinds("error")


def test_bad_files_on_the_command_line_show_an_error_dialog_each(tmp_path, model_path):
    """`faceedit BAD` (a real process on the test display) for several bad files in a row: the
    editor starts, shows the error through its Dialogs (``--screenshot`` mode prints each dialog to
    stderr) naming the file, and exits 1 without a traceback."""
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "cfg"), FACEEDIT_MODEL=str(model_path),
               QT_QPA_PLATFORM="xcb")
    for path in _inputs(tmp_path, CLI_CASES):
        proc = subprocess.run([sys.executable, "-m", "faceedit", str(path), "--screenshot", str(tmp_path / "w.png")],
                              capture_output=True, text=True, timeout=180, env=env)
        assert proc.returncode == 1, proc.stderr[-2000:]
        errors = [line for line in proc.stderr.splitlines() if line.startswith("faceedit: ")]
        assert len(errors) == 1 and path.name in errors[0], proc.stderr[-2000:]
        assert "Traceback" not in proc.stderr and "unexpected error" not in proc.stderr.lower()
        assert not (tmp_path / "w.png").exists()


def test_bad_files_dropped_in_a_row_show_an_error_each_and_the_window_stays_usable(make_window, qtbot, tmp_path,
                                                                                   shared):
    win = make_window()
    rec = win.dialogs.responder
    ctrl = win.controller
    drops = _inputs(tmp_path, DROP_CASES)
    landmarks = _inputs(tmp_path, LANDMARK_CASES)
    photo = shared_file(shared, "data", "fixtures", "takeo.jpg")
    for k, path in enumerate(drops, start=1):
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
    errors = _errors(rec)
    assert len(errors) == len(drops) + len(landmarks) + 1
    assert not [e for e in errors if "unexpected error" in e[2].lower()], errors


def test_bad_model_archives_imported_in_the_editor_leave_the_installed_model_byte_identical(
        make_window, qtbot, tmp_path, model_path, monkeypatch):
    """File > Import Face Model with hostile or broken archives: an error dialog naming the archive
    each time, the installed model unchanged, nothing written beside it, the window still working."""
    import hashlib
    import shutil

    installed = tmp_path / "installed" / "ict-facekit.npz"
    installed.parent.mkdir()
    shutil.copyfile(model_path, installed)
    digest = hashlib.sha256(installed.read_bytes()).hexdigest()
    monkeypatch.setenv("FACEEDIT_MODEL", str(installed))  # where the editor installs
    win = make_window()
    rec = win.dialogs.responder
    archives = _inputs(tmp_path, ("tar_dotdot_members", "tar_symlink_member", "zip_dotdot_members",
                                  "identity_wrong_vertex_count", "truncated_tar_xz"))
    for k, archive in enumerate(archives, start=1):
        win.import_model(archive)
        qtbot.waitUntil(lambda: not win.installer.busy, timeout=60000)
        assert len(_errors(rec)) == k, rec.seen
        assert archive.name in _errors(rec)[-1][2]
    assert "refused" in _errors(rec)[0][2] and "link" in _errors(rec)[1][2]
    assert hashlib.sha256(installed.read_bytes()).hexdigest() == digest
    assert sorted(p.name for p in installed.parent.iterdir()) == ["ict-facekit.npz"]
    assert win.controller is not None and win.actions_by_name["open"].isEnabled()
