"""The frontal result dock: it shows a frontalized face (checked on its pixels), follows fits and
sliders, toggles neutral geometry, background and the filled-texels overlay, and exports."""

from __future__ import annotations

import numpy as np
from PIL import Image


def _label_pixels(view) -> np.ndarray:
    """The pixels the result view's image label displays -> (h,w,3) uint8."""
    from PySide6.QtGui import QImage

    img = view.image_label.pixmap().toImage().convertToFormat(QImage.Format_RGB888)
    w, h, bpl = img.width(), img.height(), img.bytesPerLine()
    return np.frombuffer(img.constBits(), np.uint8, bpl * h).reshape(h, bpl)[:, : 3 * w].reshape(h, w, 3).copy()


def _wait_result(qtbot, view, previous=None):
    qtbot.waitUntil(lambda: not view.busy and view.result is not None and view.result is not previous, timeout=60000)
    return view.result


def test_result_view_shows_the_frontalized_face_and_follows_the_options(fitted_window, qtbot, tmp_path):
    win = fitted_window
    view = win.result_view
    win.docks["frontal"].raise_()  # a tab behind the Result dock: shown, it catches up
    assert "frontal" in win.docks and win.docks["frontal"].isVisible()
    r = _wait_result(qtbot, view)
    size = view.SIZE
    assert r.image.shape == (size, size, 4) and np.allclose(r.pose.rotation, np.eye(3))
    px = _label_pixels(view)
    h, w = px.shape[:2]
    assert min(h, w) >= 200
    # the corners show the transparency checkerboard (two greys), the centre a textured face
    corner = px[: h // 10, : w // 10].reshape(-1, 3).astype(int)
    assert set(np.unique(corner)) <= set(range(150, 211))
    centre = px[int(0.35 * h):int(0.65 * h), int(0.35 * w):int(0.65 * w)].astype(float)
    assert centre.std() > 12  # eyes, nose, mouth: not a flat patch
    assert np.abs(centre[..., 0] - centre[..., 2]).mean() > 5  # skin colour, not the grey board
    # the shown pixels are the engine's image, scaled
    small = np.asarray(Image.fromarray(r.image[:, :, :3]).resize((w, h), Image.BILINEAR)).astype(float)
    face = np.asarray(Image.fromarray(r.coverage.astype(np.uint8) * 255).resize((w, h))) > 250
    assert np.abs(small[face] - px[face]).mean() < 12

    # filled-texels overlay: red where the mirror side gave the colour
    view.show_box.setCurrentIndex(view.show_box.findData("filled"))
    over = _label_pixels(view).astype(int)
    red = (over[..., 0] > over[..., 1] + 60) & (over[..., 0] > over[..., 2] + 60)
    assert red.mean() > 0.5 * r.filled_fraction * r.coverage_fraction
    view.show_box.setCurrentIndex(view.show_box.findData("result"))

    # neutral geometry and the photo background: new images, photo around the face
    view.neutral_box.setChecked(True)
    r2 = _wait_result(qtbot, view, r)
    assert not np.array_equal(r2.image, r.image)
    view.background_box.setCurrentIndex(view.background_box.findData("photo"))
    r3 = _wait_result(qtbot, view, r2)
    assert r3.image.shape == (size, size, 3)
    px3 = _label_pixels(view)
    corner3 = px3[: h // 10, : w // 10].astype(float)
    assert np.abs(corner3 - px[: h // 10, : w // 10]).mean() > 10  # no longer the checkerboard

    # a slider change re-renders (the texture is reused: no texture step)
    view.neutral_box.setChecked(False)
    r4 = _wait_result(qtbot, view, r3)
    win.controller.set_weight("jawOpen", 0.8)
    r5 = _wait_result(qtbot, view, r4)
    assert "texture" not in r5.timings
    assert not np.array_equal(r5.coverage, r4.coverage)

    # File > Export > Frontal Image
    act = win.actions_by_name["export_frontal"]
    assert any(getattr(m, "title", lambda: "")() == "&Export" for m in act.associatedObjects())
    with qtbot.waitSignal(view.exported, timeout=60000) as sig:
        assert view.export_to(tmp_path / "front.jpg") is not None
    out = sig.args[0]
    assert out.suffix == ".jpg"  # photo background: JPEG is fine
    with Image.open(out) as im:
        assert im.size == (view.EXPORT_SIZE, view.EXPORT_SIZE) and im.mode == "RGB"
    view.background_box.setCurrentIndex(view.background_box.findData("none"))
    _wait_result(qtbot, view, r5)


def test_a_new_fit_outside_a_drag_supersedes_the_running_frontalization(fitted_window, qtbot):
    """A fit that arrives while the frontal image of an older one is computed (the drop's settling
    fit, an undo) cancels that computation: only the newest fit's image is shown."""
    from faceedit.fit import fit_face

    win = fitted_window
    view, s = win.result_view, win.controller.session
    win.docks["frontal"].raise_()
    r0 = _wait_result(qtbot, view)
    lm = np.asarray(s.landmarks, np.float64)
    fit_a = fit_face(win.model, lm + np.array([3.0, 0.0]))
    fit_b = fit_face(win.model, lm + np.array([-3.0, 1.0]))
    shown = []

    def record(r):
        shown.append(view._texture[0] if r is not None else None)

    view.resultChanged.connect(record)
    view.RESTART_S = 0.0  # the "barely begun" rule off: only the supersession may cancel
    try:
        assert not win.controller.dragging
        s.set_fit(fit_a, cache=False)
        task_a = view._task
        assert task_a is not None
        s.set_fit(fit_b, cache=False)
        assert task_a.cancelled
        r = _wait_result(qtbot, view, r0)
        assert shown and all(f is fit_b for f in shown)
        assert r.texture is view._texture[1] and view._texture[0] is fit_b
    finally:
        del view.RESTART_S
        view.resultChanged.disconnect(record)
        win.controller.inputs_changed()  # back to the controller's own (cached) fit of these landmarks
        qtbot.waitUntil(lambda: win.controller.settled and not view.busy, timeout=60000)


def test_a_result_dock_says_it_is_computing_instead_of_no_fit(fitted_window, qtbot):
    """With a fit and no image shown yet (a photo just fitted), both result docks say what they are
    computing, not "No fit yet", until their image replaces the text."""
    win = fitted_window
    for name, view, text in (("frontal", win.result_view, "Frontalizing…"),
                             ("synthesis", win.synthesis_view, "Synthesizing the expression…")):
        win.docks[name].raise_()
        qtbot.waitUntil(lambda v=view: not v.busy, timeout=60000)
        view.show_message("No fit yet")      # as after IMAGE, before the fit
        view.request(supersede=True)
        assert view.image_label.text() == text
        qtbot.waitUntil(lambda v=view: v.shown_image is not None, timeout=60000)
        assert not view.image_label.pixmap().isNull()


def test_both_result_docks_name_their_exports_alike(tmp_path):
    """One rule for File > Export > Frontal Image and Result Image (``image_dock.export_path``): an image
    suffix is kept, anything else gets ".png" added (nothing of the name dropped), and a transparent
    image asked for as JPEG becomes a PNG."""
    from faceedit.gui.image_dock import export_path

    assert export_path(tmp_path / "a.jpg") == tmp_path / "a.jpg"
    assert export_path(tmp_path / "a.JPEG", alpha=True) == tmp_path / "a.png"
    assert export_path(tmp_path / "a.tif", alpha=True) == tmp_path / "a.tif"
    assert export_path(tmp_path / "face.v2") == tmp_path / "face.v2.png"
    assert export_path(tmp_path / "result") == tmp_path / "result.png"
