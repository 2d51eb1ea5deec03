"""Issue 7, the editor as a new user finds it: overlays that go stale or hide, the no-model page,
several faces, marker sizes, unsaved changes, the legend and tooltips, the FACS grid."""

from __future__ import annotations

import numpy as np
import pytest
from gui_helpers import DialogRecorder, shared_file, wait_settled
from PIL import Image
from PySide6.QtCore import QPointF, Qt
from PySide6.QtWidgets import QApplication, QScrollArea

from faceedit.errors import ModelNotInstalledError

pytestmark = pytest.mark.gui


# -- item 3: the wireframe is drawn from the current mesh when it is turned on ------------------
def test_wireframe_turned_on_after_a_slider_move_shows_the_new_mesh(fitted_window, qtbot):
    from faceedit.fit import project

    win = fitted_window
    pv = win.photo_view
    s = win.controller.session
    pv.set_overlay_visible("wireframe", True)
    before = pv.wireframe_points().copy()
    pv.set_overlay_visible("wireframe", False)
    win.facs_panel.sliders["jawOpen"].slider.setValue(900)  # the jaw opens while the wireframe is hidden
    qtbot.wait(50)
    pv.set_overlay_visible("wireframe", True)
    shown = pv.wireframe_points()
    expected = project(win.live_mesh.vertices, s.fit.pose)
    assert np.abs(expected - before).max() > 3.0  # px: the jaw really moved on the photo
    np.testing.assert_allclose(shown, expected, atol=1e-6)
    assert not pv.wire_item.pixmap().isNull()


# -- item 4: contact points and chosen vertices are drawn above the landmark handles ------------
def test_contact_and_chosen_markers_are_seen_above_the_landmark_handles(fitted_window, qtbot):
    win = fitted_window
    pv = win.photo_view
    fit = win.controller.session.fit
    assert pv.overlay_visible("landmarks")
    for name in ("contacts", "chosen"):
        pv.set_overlay_visible(name, True)
    pv.zoom_to_face(win.controller.session.landmarks)
    QApplication.processEvents()
    rnd = fit.rounds[-1]
    checked = 0
    for markers, points in ((pv.contact_markers, rnd.contact_points), (pv.chosen_markers, pv.chosen_markers.positions())):
        assert markers.count == 17
        for k, (x, y) in enumerate(points):
            at = pv.view.mapFromScene(QPointF(x, y))
            under = [it for it in pv.view.items(at) if it.isVisible()]
            handles = [it for it in under if it in pv.handles]
            if not handles:
                continue  # no handle at this marker: nothing to hide it
            checked += 1
            assert under[0] in pv.contact_markers.items + pv.chosen_markers.items, f"a landmark handle hides marker {k}"
    assert checked >= 5, "the test needs markers that overlap landmark handles"
    # the markers take no clicks: the handle under them can still be dragged
    assert all(it.acceptedMouseButtons() == Qt.NoButton for it in pv.contact_markers.items)


# -- item 11: landmark handles scale with the face's size on screen ------------------------------
def test_landmark_handles_scale_with_face_size_and_zoom(make_window, qtbot, shared, tmp_path):
    from faceedit.gui.photo_view import HANDLE_RADIUS_MAX, HANDLE_RADIUS_MIN, handle_radius
    from faceedit.render.overlay import MARKER_RADIUS_PER_FACE

    assert HANDLE_RADIUS_MIN == handle_radius(30, 1.0) < handle_radius(250, 1.0) < handle_radius(400, 1.0)
    assert handle_radius(400, 2.0) == HANDLE_RADIUS_MAX
    # a small face in a large photo: the fixture's face shrunk to ~1/4, pasted into a grey canvas
    src = Image.open(shared_file(shared, "data", "fixtures", "lfpw_image_0010.jpg")).convert("RGB")
    small = src.resize((src.width // 4, src.height // 4), Image.LANCZOS)
    canvas = Image.new("RGB", (src.width, src.height), (128, 128, 128))
    canvas.paste(small, (src.width // 3, src.height // 3))
    path = tmp_path / "small_face.png"
    canvas.save(path)
    win = make_window()
    assert win.open_path(path)
    wait_settled(qtbot, win, 90000)
    pv = win.photo_view
    lm = win.controller.session.landmarks
    face_px = float(np.ptp(lm, axis=0).max())
    pv.zoom_to_fit()
    r_fit = pv.handle_radius()
    on_screen = face_px * pv.view.zoom_level()
    # the 68 handles together cover well under the face: each is the overlays' share of it
    assert r_fit <= max(HANDLE_RADIUS_MIN, on_screen * MARKER_RADIUS_PER_FACE) + 0.125
    assert r_fit < 4.0  # smaller than the old fixed 4 px
    handle = pv.handles[30]
    assert handle.boundingRect().width() <= 2 * r_fit + 2
    pv.view.zoom(16.0)
    assert pv.handle_radius() > r_fit  # zoomed in: bigger handles, up to the maximum
    assert pv.handle_radius() == pytest.approx(handle_radius(face_px, pv.view.zoom_level()), abs=0.125)  # quarter px


# -- item 9: several faces: every box drawn, the largest fitted, a click picks another ----------
def _area(face) -> float:
    return face.width * face.height


def _open_breakingbad(make_window, qtbot, shared):
    """A window with the two-person fixture detected and fitted -> (window, its annotated points)."""
    from faceedit.io.landmark_files import read_landmarks

    win = make_window()
    assert win.open_path(shared_file(shared, "data", "fixtures", "breakingbad.jpg"))
    wait_settled(qtbot, win, 90000)
    return win, read_landmarks(shared_file(shared, "data", "fixtures", "breakingbad.pts"))


def test_several_faces_boxes_largest_first_click_picks_another_undo_and_project(make_window, qtbot, shared, tmp_path):
    from faceedit.landmarks import normalized_error
    from faceedit.landmarks.detect import detect_faces

    win, reference = _open_breakingbad(make_window, qtbot, shared)
    ctrl = win.controller
    s = ctrl.session
    # the editor's rule on what the detector gave: the largest face is edited
    assert s.faces and s.face_index == int(np.argmax([_area(f) for f in s.faces]))
    # the faces found at upsample level 1 (both people and a false face), given to the editor
    faces = detect_faces(s.image, upsample=1)
    assert len(faces) >= 2
    ctrl.apply_detection(faces, keep_choice=False)
    wait_settled(qtbot, win, 90000)
    largest = int(np.argmax([_area(f) for f in faces]))
    assert s.face_index == largest and int(np.argmax([f.score for f in faces])) != largest
    err = normalized_error(s.landmarks, reference)
    assert err < 0.08, err  # the annotated (larger) face, not the higher-scoring smaller one
    boxes = win.photo_view.face_boxes()
    assert len(boxes) == len(faces) and [c for _, c in boxes].count(True) == 1 and boxes[largest][1]
    assert all(it.isVisible() for it in win.photo_view.face_items[: len(faces)])
    fit_big = s.fit
    # a click in another face's box fits that face (one undo step)
    other = next(k for k in range(len(faces)) if k != largest and faces[k].score > 0.3)
    rect = win.photo_view.face_items[other].rect()
    win.photo_view.zoom_to_fit()
    QApplication.processEvents()
    at = win.photo_view.view.mapFromScene(rect.center())
    count0 = ctrl.undo_stack.count()
    qtbot.mouseClick(win.photo_view.view.viewport(), Qt.LeftButton, pos=at)
    wait_settled(qtbot, win, 90000)
    assert s.face_index == other and ctrl.undo_stack.count() == count0 + 1
    np.testing.assert_allclose(s.landmarks, faces[other].landmarks)
    assert normalized_error(s.landmarks, reference) > 1.0  # another person
    assert win.photo_view.face_boxes()[other][1]
    fit_other = s.fit
    assert fit_other is not fit_big
    win.actions_by_name["undo"].trigger()
    wait_settled(qtbot, win)
    assert s.face_index == largest and s.fit is fit_big  # the earlier fit, from the cache
    win.actions_by_name["redo"].trigger()
    wait_settled(qtbot, win)
    assert s.face_index == other
    assert f"face {other + 1} of {len(faces)}" in win.status_label.text()  # the status says there are more
    # the keyboard way: Fit > Fit the Next Detected Face
    assert win.actions_by_name["next_face"].isEnabled()
    win.actions_by_name["next_face"].trigger()
    wait_settled(qtbot, win)
    assert s.face_index == (other + 1) % len(faces)
    win.actions_by_name["undo"].trigger()
    wait_settled(qtbot, win)
    assert s.face_index == other
    # remembered in the project
    saved = ctrl.save_project(tmp_path / "two.faceedit")
    win2 = make_window()
    assert win2.open_path(saved)
    wait_settled(qtbot, win2, 90000)
    s2 = win2.controller.session
    assert s2.face_index == other and len(s2.faces) == len(faces)
    np.testing.assert_allclose(s2.landmarks, faces[other].landmarks)
    assert len(win2.photo_view.face_boxes()) == len(faces)
    win2.controller.choose_face(largest)  # and the other face can be picked again after loading
    wait_settled(qtbot, win2, 90000)
    assert normalized_error(s2.landmarks, reference) < 0.08


def test_first_detection_fits_the_larger_face_and_find_more_faces_keeps_it(make_window, qtbot, shared):
    """breakingbad end to end: the larger, annotated face scores below the HOG detector's threshold
    (it is turned) and is confirmed by the CNN detector, so the first detection already edits it;
    Fit > Find More Faces searches deeper and only adds boxes (nothing edited changes); a click on
    the other person's box fits that face."""
    from faceedit.landmarks import normalized_error

    win, reference = _open_breakingbad(make_window, qtbot, shared)
    ctrl = win.controller
    s = ctrl.session
    assert len(s.faces) == 2
    assert s.face_index == int(np.argmax([_area(f) for f in s.faces]))
    assert normalized_error(s.landmarks, reference) < 0.08  # the annotated face, not the other person
    assert float(np.mean(s.fit.residuals)) < 6.0
    before = s.landmarks.copy()
    chosen = s.face_index
    act = win.actions_by_name["more_faces"]
    assert act.isEnabled()
    act.trigger()
    qtbot.waitUntil(lambda: len(s.faces) >= 3 and not ctrl.busy, timeout=90000)
    assert s.face_index == chosen and np.array_equal(s.landmarks, before)  # nothing edited changed
    assert len(win.photo_view.face_boxes()) == len(s.faces)
    other = next(i for i, f in enumerate(s.faces) if i != chosen and f.score > 0.3)  # the other person
    win.photo_view.zoom_to_fit()
    QApplication.processEvents()
    at = win.photo_view.view.mapFromScene(win.photo_view.face_items[other].rect().center())
    qtbot.mouseClick(win.photo_view.view.viewport(), Qt.LeftButton, pos=at)
    wait_settled(qtbot, win, 90000)
    assert s.face_index == other
    assert normalized_error(s.landmarks, reference) > 1.0


# -- item 12: unsaved changes: Save / Discard / Cancel; where Save As proposes to save ----------
def test_quit_with_unsaved_changes_offers_save_discard_cancel(make_window, qtbot, shared, tmp_path, monkeypatch):
    from PySide6.QtWidgets import QFileDialog

    photo = shared_file(shared, "data", "fixtures", "takeo.jpg")
    win = make_window()
    assert win.open_path(photo)
    wait_settled(qtbot, win, 90000)
    assert win.default_project_path() == photo.with_suffix(".faceedit")  # beside the photo
    win.controller.set_weight("jawOpen", 0.7)
    answers = []
    win.dialogs.responder = lambda kind, title, text: answers.append(kind) or "cancel"
    win.close()
    assert answers == ["unsaved"] and win.isVisible()  # Cancel: still open, edits kept
    assert win.controller.session.overrides == {"jawOpen": pytest.approx(0.7)}
    # Save: the Save As dialog opens beside the photo (here answered with a path in tmp)
    target = tmp_path / "saved.faceedit"
    offered = []

    def fake_save(parent, caption, start, filt):
        offered.append(start)
        return str(target), filt

    monkeypatch.setattr(QFileDialog, "getSaveFileName", staticmethod(fake_save))
    win.dialogs.responder = lambda kind, title, text: "save"
    win.close()
    assert offered == [str(photo.with_suffix(".faceedit"))]
    assert target.exists() and not win.isVisible()
    # Discard on another window: closes without writing
    win2 = make_window()
    assert win2.open_path(photo)
    wait_settled(qtbot, win2, 90000)
    win2.controller.set_weight("jawOpen", 0.3)
    rec = DialogRecorder(answer=True)
    win2.dialogs.responder = lambda kind, title, text: rec(kind, title, text) and "discard"
    win2.close()
    assert not win2.isVisible() and [k for k, _, _ in rec.seen] == ["unsaved"]


def test_unsaved_changes_box_has_save_discard_cancel_buttons(qtbot):
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QMessageBox

    from faceedit.gui.dialogs import Dialogs

    d = Dialogs()
    seen = []

    def press_cancel():
        box = next(w for w in QApplication.topLevelWidgets() if isinstance(w, QMessageBox) and w.isVisible())
        seen.append(box.standardButtons())
        box.button(QMessageBox.Cancel).click()

    QTimer.singleShot(200, press_cancel)
    assert d.unsaved_changes("Unsaved changes", "x has edits") == "cancel"
    assert seen == [QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel]


def test_save_as_for_the_demo_photo_proposes_the_documents_folder(make_window, qtbot, tmp_path, monkeypatch):
    from faceedit.demo import demo_image_path
    from faceedit.gui.main_window import documents_dir

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    demo = demo_image_path()
    assert str(tmp_path / "cache") in str(demo)
    win = make_window()
    win.controller.session.set_image(np.zeros((64, 64, 3), np.uint8), demo)
    proposed = win.default_project_path()
    assert proposed.parent == documents_dir() and ".cache" not in str(proposed)
    assert proposed.suffix == ".faceedit"


# -- item 13: a legend of the overlay colours from the toolbar; tooltips -------------------------
def test_legend_from_the_toolbar_and_tooltips_on_toolbar_and_sliders(fitted_window, qtbot):
    from faceedit.gui.legend import ENTRIES
    from faceedit.gui.photo_view import COLORS

    win = fitted_window
    legend = win.actions_by_name["legend"]
    assert legend in win.photo_view.toolbar.actions()
    # at the window's start size the photo gets the width of its toolbar: the legend is not in the » menu
    assert win.photo_view.toolbar.widgetForAction(legend).isVisible()
    dock = win.docks["legend"]
    assert not dock.isVisible()
    legend.trigger()
    qtbot.waitUntil(dock.isVisible, timeout=5000)
    texts = " ".join(lab.text() for _, _, lab in dock.widget().rows).lower()
    for word in ("landmark", "contour", "fitted", "residual", "hull", "normal", "contact", "chosen", "face"):
        assert word in texts, word
    # every swatch shows its overlay's colour
    for key, _, _ in ENTRIES:
        if key in COLORS:
            row = next(r for r in dock.widget().rows if r[0] == key)
            img = row[1].pixmap().toImage()
            c = COLORS[key]
            px = [img.pixelColor(x, y) for x in range(img.width()) for y in range(img.height())]
            assert min(abs(p.red() - c.red()) + abs(p.green() - c.green()) + abs(p.blue() - c.blue()) for p in px) < 40, key
    legend.trigger()
    qtbot.waitUntil(lambda: not dock.isVisible(), timeout=5000)
    # every toolbar button says what it does
    bar = win.photo_view.toolbar
    for act in bar.actions():
        if act.isSeparator():
            continue
        widget = bar.widgetForAction(act)
        tip = act.toolTip() if widget is None or not widget.toolTip() else widget.toolTip()
        if act.text().strip().startswith(("Round", "of")) or widget.__class__.__name__ == "QLabel":
            continue
        assert tip and tip != act.text() and len(tip) > 15, (act.text(), tip)
    # the FACS sliders say which action unit they are and what it does
    tip = win.facs_panel.sliders["mouthSmile_L"].slider.toolTip()
    assert "AU12 lip corner puller: smile" in tip
    for name, row in win.facs_panel.sliders.items():
        assert name in row.slider.toolTip()
        if row.spec.au:
            assert ":" in row.slider.toolTip().splitlines()[0], name  # "AUxx name: what it does"


# -- item 14: FACS rows in one grid, readable AU labels ------------------------------------------
def _contrast(a, b) -> float:
    def lum(c):
        ch = [v / 255.0 for v in (c.red(), c.green(), c.blue())]
        ch = [v / 12.92 if v <= 0.03928 else ((v + 0.055) / 1.055) ** 2.4 for v in ch]
        return 0.2126 * ch[0] + 0.7152 * ch[1] + 0.0722 * ch[2]

    la, lb = sorted((lum(a), lum(b)))
    return (lb + 0.05) / (la + 0.05)


def test_facs_rows_align_in_a_grid_with_readable_labels(fitted_window, qtbot):
    win = fitted_window
    panel = win.facs_panel
    panel.sliders["jawOpen"].slider.setValue(500)  # a row with the "set by you" mark
    QApplication.processEvents()
    rows = list(panel.sliders.values())
    lefts = {row.slider.mapTo(panel, row.slider.rect().topLeft()).x() for row in rows}
    widths = {row.slider.width() for row in rows}
    value_right = {row.value.mapTo(panel, row.value.rect().topRight()).x() for row in rows}
    assert len(lefts) == 1 and len(widths) == 1 and len(value_right) == 1, (lefts, widths, value_right)
    assert widths.pop() >= 60
    # the AU column is readable: text against its background at least 4.5:1 (WCAG AA)
    for name in ("mouthSmile_L", "browDown_R", "jawOpen"):
        label = panel.sliders[name].au
        img = label.grab().toImage()
        bg = img.pixelColor(1, 1)
        far = max((img.pixelColor(x, y) for x in range(img.width()) for y in range(img.height())),
                  key=lambda c: abs(c.lightness() - bg.lightness()))
        assert _contrast(far, bg) >= 4.5, (name, far.name(), bg.name())


# -- items 2 and 7: the no-model page, download, failed import -----------------------------------
def _no_model_window(qtbot, target):
    """The window as `faceedit` opens it without a model: with the store's own error."""
    from faceedit.gui.main_window import MainWindow
    from faceedit.model import load_model

    with pytest.raises(ModelNotInstalledError) as info:
        load_model(target)
    win = MainWindow(model=None, model_error=info.value)
    rec = DialogRecorder()
    win.dialogs.responder = rec
    qtbot.addWidget(win)
    win.show()
    qtbot.waitExposed(win)
    return win, rec


def test_no_model_page_wraps_and_scrolls_at_a_small_window_size(qtbot, tmp_path, monkeypatch, _config_home):
    monkeypatch.setenv("FACEEDIT_MODEL", str(tmp_path / "x.npz"))
    win, _ = _no_model_window(qtbot, tmp_path / "x.npz")
    page = win.no_model_page
    assert isinstance(page, QScrollArea) and page.widgetResizable()
    for size in ((1500, 900), (520, 360), (360, 260)):
        win.resize(*size)
        for _ in range(5):
            QApplication.processEvents()
        text = page.text
        assert text.wordWrap()
        # the label is as tall as its wrapped text needs and no wider than the viewport: nothing cut
        assert text.height() >= text.heightForWidth(text.width()) - 1, size
        assert text.width() <= page.viewport().width(), size
        # the actions are reachable: inside the scrolled page
        page.ensureWidgetVisible(page.download_button)
        QApplication.processEvents()
        vp = page.viewport().rect()
        for b in (page.download_button, page.button):
            tl = b.mapTo(page.viewport(), b.rect().topLeft())
            assert vp.contains(tl), (size, b.text())
    assert "Download" in page.download_button.text() and "Import" in page.button.text()
    assert f"No face model was found at {tmp_path / 'x.npz'}" in page.text.text()
    assert "faceedit model install" not in page.text.text()  # the command line only as the hint
    assert "faceedit model install" in page.hint.text()
    win.close()


class _Server:
    """A local HTTP server for the model download (never the internet): ``body`` bytes at any
    path, sent in 256 KiB chunks ``delay`` s apart."""

    def __init__(self, body: bytes, delay: float = 0.0) -> None:
        import threading
        from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):  # noqa: N802
                import time

                self.send_response(200)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                try:
                    for k in range(0, len(body), 1 << 18):
                        self.wfile.write(body[k:k + (1 << 18)])
                        self.wfile.flush()
                        if delay:
                            time.sleep(delay)
                except (BrokenPipeError, ConnectionResetError):
                    outer.broken = True

            def log_message(self, *a):
                pass

        self.broken = False
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/ICT-FaceKit-master.zip"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


def _point_download_at(monkeypatch, url):
    import functools

    import faceedit.model.install as inst

    monkeypatch.setattr(inst, "download_upstream", functools.partial(inst.download_upstream, url))


def test_download_button_runs_the_install_with_progress_and_cancel(qtbot, tmp_path, monkeypatch, _config_home):
    import io
    import zipfile

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    target = tmp_path / "installed" / "ict-facekit.npz"
    monkeypatch.setenv("FACEEDIT_MODEL", str(target))
    # 1. a slow download, cancelled: stops, leaves no partial file, no error box
    slow = _Server(b"\0" * (12 << 20), delay=0.05)
    try:
        _point_download_at(monkeypatch, slow.url)
        win, rec = _no_model_window(qtbot, target)
        page = win.no_model_page
        page.download_button.click()
        qtbot.waitUntil(lambda: "Downloading the face model:" in win.status_label.text(), timeout=20000)
        assert not page.download_button.isEnabled() and win.cancel_button.isVisible()
        assert win.progress_bar.maximum() == 100 and 0 < win.progress_bar.value() < 100
        win.cancel_button.click()
        qtbot.waitUntil(lambda: not win.installer.busy, timeout=20000)
        assert "cancelled" in win.status_label.text().lower()
        assert not rec.kinds("error") and page.download_button.isEnabled()
        assert not win.progress_bar.isVisible()
        assert not list((tmp_path / "cache" / "faceedit").glob("*.part"))
        assert win.controller is None and not target.exists()
    finally:
        slow.close()
    # 2. a download that is not the model: the install's own message, the status says it failed
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("ICT-FaceKit-master/README.md", "not the model")
    bad = _Server(buf.getvalue())
    try:
        _point_download_at(monkeypatch, bad.url)
        page.download_button.click()
        qtbot.waitUntil(lambda: not win.installer.busy, timeout=20000)
        kind, title, text = rec.seen[-1]
        assert kind == "error" and "download the face model" in text and "FaceXModel" in text
        assert "failed" in win.status_label.text() and "Downloading" not in win.status_label.text()
        assert win.controller is None and page.download_button.isEnabled()
    finally:
        bad.close()
    win.close()


def test_failed_model_import_says_so_in_the_status_bar(qtbot, tmp_path, monkeypatch, _config_home):
    import zipfile

    monkeypatch.setenv("FACEEDIT_MODEL", str(tmp_path / "x.npz"))
    # a FaceXModel folder whose identity file is damaged: the import gets that far, then fails
    src = tmp_path / "ict.zip"
    with zipfile.ZipFile(src, "w") as z:
        z.writestr("FaceXModel/generic_neutral_mesh.obj", "v 0 0 0\nthis is not an obj\n")
        z.writestr("FaceXModel/identity001.obj", "v 1 2\n")
    win, rec = _no_model_window(qtbot, tmp_path / "x.npz")
    seen_status = []
    win.progress_bar.valueChanged.connect(lambda v: seen_status.append(win.status_label.text()))
    win.import_model(src)
    assert "Importing the face model" in win.status_label.text()
    qtbot.waitUntil(lambda: not win.installer.busy, timeout=30000)
    assert rec.kinds("error")
    status = win.status_label.text()
    assert "Could not import the face model" in status and "failed" in status
    assert "Importing" not in status and not win.progress_bar.isVisible()
    win.close()
