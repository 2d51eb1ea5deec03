"""Issue 9 in the editor: the Result dock shows the synthesized photo and follows the FACS sliders
(preview while held, full quality on release, undo restores the pixels); the expression dock's
presets (apply, intensity, mix, save, delete), Neutralize and Transfer from... are undoable steps;
a project saved with a user preset and the view options reopens identically; old files open."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest
from gui_helpers import shared_file
from PIL import Image

from faceedit.expression.presets import load_preset, mix, scale, weights_vector


def _label_pixels(view) -> np.ndarray:
    from PySide6.QtGui import QImage

    img = view.image_label.pixmap().toImage().convertToFormat(QImage.Format_RGB888)
    w, h, bpl = img.width(), img.height(), img.bytesPerLine()
    return np.frombuffer(img.constBits(), np.uint8, bpl * h).reshape(h, bpl)[:, : 3 * w].reshape(h, w, 3).copy()


def _settled(qtbot, win, quality="full"):
    """Wait until the Result dock shows an image of ``quality`` for the current inputs."""
    view = win.synthesis_view
    qtbot.waitUntil(lambda: not view.busy and view.result is not None and view.shown_quality == quality
                    and not view._full_timer.isActive(), timeout=60000)
    return view.result


@pytest.fixture
def editor(fitted_window, fixture_photo, qtbot, tmp_path):
    """The fitted window with the Result dock in front and the user presets in a temporary folder."""
    win = fitted_window
    win.docks["synthesis"].raise_()
    dock = win.expression_dock
    dock.user_dir = tmp_path / "presets"
    dock.refresh_presets()
    _settled(qtbot, win)
    yield win
    if win.controller.project_path is not None:  # a project was saved or opened: back to the fixture photo
        win.controller.undo_stack.setClean()
        assert win.open_path(fixture_photo)
        qtbot.waitUntil(lambda: win.controller.settled, timeout=90000)
    win.synthesis_view._show_options({"mode": "photo", "compare": "after", "split": 0.5, "zoom": True})
    win.synthesis_view._options_changed(render=True)
    dock.user_dir = None


def test_the_result_follows_a_slider_drag_and_undo_restores_its_pixels(editor, qtbot):
    win = editor
    view, ctrl, s = win.synthesis_view, win.controller, win.controller.session
    r0 = view.result
    px0 = _label_pixels(view)
    assert view.shown_quality == "full" and r0.image.shape == s.image.shape
    assert np.array_equal(r0.image[~r0.changed], s.image[~r0.changed])  # only the changed region may differ
    # the hidden frontal tab does not compute meanwhile
    qtbot.waitUntil(lambda: not win.result_view.busy, timeout=60000)
    frontal_before = win.result_view.result
    qualities = []
    view.resultChanged.connect(lambda r: qualities.append(view.shown_quality))
    slider = win.facs_panel.sliders["jawOpen"].slider
    slider.setSliderDown(True)
    for v in (300, 550, 800):
        slider.setValue(v)
        qtbot.wait(30)
    qtbot.waitUntil(lambda: "preview" in qualities, timeout=60000)
    assert ctrl.weight_dragging
    slider.setSliderDown(False)  # sliderReleased -> end_weight_drag -> full quality
    r1 = _settled(qtbot, win)
    assert qualities[-1] == "full" and not ctrl.weight_dragging
    # the info line gives this update's time to show (not the one before it)
    assert view.info.text().startswith("full · ") and f"· {view.last_update_ms:.0f} ms to show" in view.info.text()
    assert s.overrides == {"jawOpen": 0.8} and ctrl.undo_stack.count() == 1  # one undo step for the drag
    assert r1.changed.any() and not np.array_equal(r1.image, r0.image)
    assert np.array_equal(r1.image[~r1.changed], s.image[~r1.changed])
    px1 = _label_pixels(view)
    assert px1.shape == px0.shape and np.abs(px1.astype(int) - px0).mean() > 0.5  # the mouth opened on screen
    assert win.result_view.result is frontal_before and win.result_view._stale
    ctrl.undo_stack.undo()
    r2 = _settled(qtbot, win)
    assert s.overrides == {}
    np.testing.assert_array_equal(r2.image, r0.image)
    np.testing.assert_array_equal(_label_pixels(view), px0)


def test_preset_intensity_mix_and_neutralize_are_undo_steps(editor, qtbot):
    win = editor
    dock, ctrl, s = win.expression_dock, win.controller, win.controller.session
    names = s.expression_names
    fitted = s.fitted_expression()
    r0 = win.synthesis_view.result
    smiling = load_preset("smiling")
    dock.select("smiling")
    assert dock.apply_selected()
    np.testing.assert_allclose(s.expression(), weights_vector(smiling.weights, names))
    assert s.expression_source["preset"] == "smiling" and "smiling at 100%" in dock.status.text()
    r1 = _settled(qtbot, win)
    assert not np.array_equal(r1.image, r0.image)
    # an intensity drag is one step
    dock.intensity.setSliderDown(True)
    for v in (90, 70, 60):
        dock.intensity.setValue(v)
    dock.intensity.setSliderDown(False)
    assert ctrl.undo_stack.count() == 2
    np.testing.assert_allclose(s.expression(), weights_vector(scale(smiling.weights, 0.6), names))
    # a second preset mixed in
    surprised = load_preset("surprised")
    dock.mix_amount.setValue(40)
    dock.mix_box.setCurrentIndex(dock.mix_box.findData("surprised"))
    want = weights_vector(scale(mix(smiling.weights, surprised.weights, 0.4), 0.6), names)
    np.testing.assert_allclose(s.expression(), want)
    assert s.expression_source["mix"] == "surprised" and "mixed with surprised 40%" in dock.status.text()
    # neutralize: all zeros, one step
    n = ctrl.undo_stack.count()
    dock.neutralize()
    assert ctrl.undo_stack.count() == n + 1 and not s.expression().any()
    assert s.expression_source == {"kind": "neutral"}
    r2 = _settled(qtbot, win)
    assert not np.array_equal(r2.image, r1.image)
    # the shapes kept at this face's own level (lfpw_image_0010's fit: cheekPuff_R, noseSneer_R) are named
    # beside the result: lowering their sliders has no effect on the photo
    from faceedit.expression.synthesize import held_weights

    held = held_weights(win.model, s.fit, s.expression())
    assert "cheekPuff_R" in held
    info = win.synthesis_view.info.text()
    assert "kept at this face's own level" in info and f"cheekPuff_R {held['cheekPuff_R']:.2f}" in info
    ctrl.undo_stack.undo()
    np.testing.assert_allclose(s.expression(), want)
    assert dock.mix_box.currentData() == "surprised" and dock.intensity.value() == 60
    while ctrl.undo_stack.canUndo():
        ctrl.undo_stack.undo()
    np.testing.assert_allclose(s.expression(), fitted)
    assert s.expression_source is None and "fitted" in dock.status.text()
    np.testing.assert_array_equal(_settled(qtbot, win).image, r0.image)
    # Edit > Reset Expression forgets the preset too (and is undone in one step)
    dock.apply_preset("sad", intensity=1.0)
    win.actions_by_name["reset_expression"].trigger()
    assert s.overrides == {} and s.expression_source is None
    ctrl.undo_stack.undo()
    assert s.expression_source["preset"] == "sad"


def test_transfer_from_a_photo_and_a_project(editor, qtbot, shared, tmp_path):
    from faceedit.fit import fit_face
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.io.images import load_image
    from faceedit.session import Session, save_project

    win = editor
    dock, ctrl, s = win.expression_dock, win.controller, win.controller.session
    fitted = s.fitted_expression()
    photo = shared_file(shared, "data", "fixtures", "einstein.jpg")
    with qtbot.waitSignal(dock.transferred, timeout=120000):
        assert dock.transfer_from(photo) is not None
        assert dock.busy and dock.cancel_button.isVisibleTo(dock) and not dock.neutral_button.isEnabled()
    assert ctrl.undo_stack.count() == 1 and not dock.busy
    assert s.expression_source == {"kind": "transfer", "source": str(photo.resolve()), "from": "photo"}
    assert set(s.overrides) == set(s.expression_names) and not np.allclose(s.expression(), fitted)
    assert "transferred from the photo einstein.jpg" in dock.status.text()
    # from a project: its saved fit's weights, exactly
    other = Session(s.expression_names)
    other.set_image(load_image(photo).rgb, photo)
    other.set_detected(read_landmarks(photo.with_suffix(".pts")))
    fit = fit_face(win.model, other.landmarks)
    other.set_fit(fit)
    project = save_project(other, tmp_path / "einstein.faceedit")
    with qtbot.waitSignal(dock.transferred, timeout=120000):
        dock.transfer_from(project)
    assert ctrl.undo_stack.count() == 2 and s.expression_source["from"] == "project"
    np.testing.assert_allclose(s.expression(), np.clip(fit.expression, 0, 1))
    ctrl.undo_stack.undo()
    assert s.expression_source["from"] == "photo"
    ctrl.undo_stack.undo()
    np.testing.assert_allclose(s.expression(), fitted)
    # cancelled: nothing applied; a file that is no photo: a dialog, nothing applied
    dock.transfer_from(photo)
    dock.cancel_transfer()
    qtbot.waitUntil(lambda: not dock.busy, timeout=60000)
    assert "cancelled" in dock.status.text().lower() and ctrl.undo_stack.count() == 2  # no new step
    bad = tmp_path / "notes.jpg"
    bad.write_text("not a photo")
    dock.transfer_from(bad)
    qtbot.waitUntil(lambda: not dock.busy, timeout=60000)
    errors = win.dialogs.responder.kinds("error")
    assert errors and "notes.jpg" in errors[-1][2] and ctrl.undo_stack.count() == 2


def test_a_user_preset_and_view_options_reopen_identically(editor, qtbot, tmp_path):
    win = editor
    dock, ctrl, view = win.expression_dock, win.controller, win.synthesis_view
    s = ctrl.session
    dock.apply_preset("smiling", intensity=0.7)
    ctrl.set_weight("browInnerUp_L", 0.55)
    ctrl.end_weight_drag()
    shown = s.expression()
    win.dialogs.responder.answer = True
    answers = iter(["my smile"])
    rec = win.dialogs.responder
    win.dialogs.responder = lambda kind, title, text: next(answers) if kind == "text" else rec(kind, title, text)
    try:
        path = dock.save_current_dialog()
    finally:
        win.dialogs.responder = rec
    assert path == dock.user_dir / "my smile.json" and path.exists()
    assert "my smile" in dock.presets and not dock.presets["my smile"].builtin
    assert dock.save_current("smiling") is None  # a built-in name is refused, said in a dialog
    assert "built-in" in rec.kinds("error")[-1][2]
    dock.intensity.setValue(100)  # re-applies the applied preset (smiling) at 100%
    ctrl.end_weight_drag()
    dock.select("my smile")
    assert dock.apply_selected() and dock.delete_button.isEnabled()
    assert s.expression_source["preset"] == "my smile"
    np.testing.assert_allclose(s.expression(), shown, atol=1e-6)  # the preset holds all shapes shown
    dock.intensity.setValue(80)  # keyboard-like change: re-applies the user preset at 80%
    ctrl.end_weight_drag()
    view.compare_box.setCurrentIndex(view.compare_box.findData("split"))
    view.split_slider.setValue(30)
    front = win.result_view  # the Frontal result tab's options are saved too
    front.show_box.setCurrentIndex(front.show_box.findData("filled"))
    view.mode_box.setCurrentIndex(view.mode_box.findData("frontal"))
    r_frontal = _settled(qtbot, win)
    assert r_frontal.image.shape == (view.FRONTAL_SIZE, view.FRONTAL_SIZE, 3)
    split = view.displayed()
    x = int(round(0.3 * split.shape[1]))
    np.testing.assert_array_equal(split[:, : x - 1], view.before_image()[:, : x - 1])
    np.testing.assert_array_equal(split[:, x + 1:], r_frontal.image[:, x + 1:])
    state, options = s.expression_state(), dict(s.view_options)
    assert options["synthesis"] == {"mode": "frontal", "compare": "split", "split": 0.3, "zoom": True}
    assert options["frontal"] == {"neutral": False, "background": "none", "show": "filled"}
    expression = s.expression()
    project = tmp_path / "smile.faceedit"
    assert win.save_project_to(project)
    front.show_box.setCurrentIndex(front.show_box.findData("result"))  # reopening must bring "filled" back
    # the preset file is gone: the project still reopens with its weights and says so
    assert dock.delete_selected() and not path.exists()
    assert rec.kinds("question") and "my smile" not in dock.presets
    assert not dock.delete_button.isEnabled()
    ctrl.undo_stack.setIndex(0)
    _settled(qtbot, win)
    assert ctrl.open_project(project)
    qtbot.waitUntil(lambda: ctrl.settled, timeout=60000)
    r = _settled(qtbot, win)
    assert s.expression_state() == state and s.view_options == options
    np.testing.assert_array_equal(s.expression(), expression)
    assert view.options == options["synthesis"] and view.split_slider.isVisibleTo(view)
    assert front.show_mode == "filled"
    front.show_box.setCurrentIndex(front.show_box.findData("result"))
    np.testing.assert_array_equal(r.image, r_frontal.image)
    assert "my smile (no longer in your presets) at 80%" in dock.status.text()


def test_a_version_2_project_opens_in_the_editor(editor, qtbot, tmp_path):
    win = editor
    ctrl, s = win.controller, win.controller.session
    ctrl.set_weight("jawOpen", 0.6)
    ctrl.end_weight_drag()
    path = tmp_path / "old.faceedit"
    assert win.save_project_to(path)
    with zipfile.ZipFile(path) as z:
        manifest = json.loads(z.read("project.json"))
        members = {n: z.read(n) for n in z.namelist() if n != "project.json"}
    for key in ("expression_source", "result_view"):
        manifest.pop(key)
    manifest["version"] = 2
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("project.json", json.dumps(manifest))
        for n, data in members.items():
            z.writestr(n, data)
    ctrl.undo_stack.setIndex(0)
    assert ctrl.open_project(path)
    qtbot.waitUntil(lambda: ctrl.settled, timeout=60000)
    r = _settled(qtbot, win)
    assert s.overrides == {"jawOpen": 0.6} and s.expression_source is None and s.view_options == {}
    assert win.synthesis_view.options["mode"] == "photo" and r.changed.any()


def test_export_result_image(editor, qtbot, tmp_path):
    win = editor
    view = win.synthesis_view
    win.controller.set_weight("mouthSmile_L", 0.9)
    win.controller.end_weight_drag()
    r = _settled(qtbot, win)
    act = win.actions_by_name["export_result"]
    assert any(getattr(m, "title", lambda: "")() == "&Export" for m in act.associatedObjects())
    with qtbot.waitSignal(view.exported, timeout=60000) as sig:
        assert view.export_to(tmp_path / "result") is not None
    out = sig.args[0]
    assert out.name == "result.png"
    with Image.open(out) as im:
        got = np.asarray(im.convert("RGB"))
    np.testing.assert_array_equal(got, r.image)
    assert not list(tmp_path.glob("*.tmp"))


def test_result_options_mark_the_project_unsaved_and_wrinkles_in_the_result_reopens(editor, qtbot, tmp_path):
    win = editor
    ctrl, s = win.controller, win.controller.session
    front, browser = win.result_view, win.wrinkle_browser
    project = tmp_path / "options.faceedit"
    assert win.save_project_to(project)
    assert not ctrl.modified and " *" not in win.windowTitle()
    try:
        # a result dock's option is saved in the project: changing it marks it unsaved (no undo step)
        front.background_box.setCurrentIndex(front.background_box.findData("photo"))
        assert ctrl.modified and " *" in win.windowTitle() and ctrl.undo_stack.isClean()
        browser.result_box.setChecked(True)
        assert s.view_options["wrinkles"] == {"in_result": True}
        assert win.save_project_to(project)
        assert not ctrl.modified and " *" not in win.windowTitle()
        browser.result_box.setChecked(False)
        assert ctrl.modified and s.view_options["wrinkles"] == {"in_result": False}
        front.background_box.setCurrentIndex(front.background_box.findData("none"))
        win.dialogs.responder.seen.clear()
        assert win.open_path(project)  # unsaved options: the user is asked first (the recorder discards)
        assert win.dialogs.responder.kinds("unsaved")
        qtbot.waitUntil(lambda: ctrl.settled, timeout=60000)
        assert browser.result_box.isChecked() and front.background == "photo" and not ctrl.modified
        # a project saved without the option (older files) opens with it off
        assert win.save_project_to(project)
        with zipfile.ZipFile(project) as z:
            files = {n: z.read(n) for n in z.namelist()}
        doc = json.loads(files["project.json"])
        assert doc["result_view"]["wrinkles"] == {"in_result": True}
        del doc["result_view"]["wrinkles"]
        files["project.json"] = json.dumps(doc).encode()
        old = tmp_path / "old-options.faceedit"
        with zipfile.ZipFile(old, "w") as z:
            for n, data in files.items():
                z.writestr(n, data)
        assert win.open_path(old)
        qtbot.waitUntil(lambda: ctrl.settled, timeout=60000)
        assert not browser.result_box.isChecked() and not ctrl.modified
    finally:
        browser.result_box.setChecked(False)
        front.background_box.setCurrentIndex(front.background_box.findData("none"))
