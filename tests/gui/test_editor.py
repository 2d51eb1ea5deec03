"""The editor end to end on real photos: open, fit, draw, drag, undo, sliders, projects."""

from __future__ import annotations

import numpy as np
import pytest
from gui_helpers import drag_landmark, wait_settled

from faceedit.gui.mesh_view import BACKGROUND

pytestmark = pytest.mark.gui


def background_difference(img: np.ndarray) -> np.ndarray:
    """Per-pixel |img - background| summed over channels (H,W)."""
    bg = np.array(BACKGROUND) * 255.0
    return np.abs(img.astype(np.float64) - bg).sum(axis=2)


def test_open_fixture_fits_and_draws_textured_mesh(fitted_window):
    win = fitted_window
    s = win.controller.session
    assert s.landmarks.shape == (68, 2)
    assert s.fit is not None and s.fit.method == "adaptive"
    # the detected landmarks are on the face: the fit reproduces them to a few px
    assert float(np.mean(s.fit.residuals)) < 6.0
    # the photo view shows all 68 handles where the landmarks are
    pos = np.array([[h.pos().x(), h.pos().y()] for h in win.photo_view.handles])
    np.testing.assert_allclose(pos, s.landmarks, atol=1e-6)
    assert all(h.isVisible() for h in win.photo_view.handles)
    np.testing.assert_allclose(win.photo_view.fitted_markers.positions(), s.fit.landmarks_2d, atol=1e-6)
    # the 3D view really drew the mesh: a plausible share of its pixels differ from the background
    img = win.mesh_view.screenshot()
    differs = background_difference(img) > 30
    assert 0.15 < differs.mean() < 0.95, differs.mean()
    # ... and drew it textured with the photo: switching the texture off changes the face pixels
    win.actions_by_name["textured"].setChecked(False)
    plain = win.mesh_view.screenshot()
    win.actions_by_name["textured"].setChecked(True)
    changed = np.abs(plain.astype(int) - img.astype(int)).sum(2) > 30
    assert changed[differs].mean() > 0.3
    # the texture came from this photo: most of the skin texels that the photo saw are set
    tex = win.controller.texture.texture
    assert tex.visible_fraction > 0.3
    assert tex.image[tex.visible].std() > 10


def test_fit_panel_times_the_fit_alone_and_about_lists_the_start_up_steps(fitted_window):
    """Issue 13: the first fit's panel shows the fit's own time (the per-model caches came from
    the model file in the warm-up, and are never counted); About lists the start-up steps."""
    win = fitted_window
    fit = win.controller.session.fit
    panel = win.docks["fit"].widget()
    assert panel.fields["time"].text() == f"{fit.fit_ms:.0f} ms"
    text = win.about_text()
    assert "Start-up of this session:" in text
    for step in ("fitter caches (from the model file)", "texture atlas (from the model file)", "dlib models",
                 "first photo detected, fitted"):
        assert step in text, step
    win.about()
    kind, title, shown = win.dialogs.responder.seen[-1]
    assert (kind, title) == ("info", "About FaceEdit") and "dlib models" in shown


def test_drag_landmark_follows_live_refits_and_undo_restores(fitted_window, qtbot):
    win = fitted_window
    ctrl = win.controller
    s = ctrl.session
    fit0 = s.fit
    lm0 = s.landmarks.copy()
    stack0 = ctrl.undo_stack.count()
    seen_live = []

    def during():
        # while the button is still down the fit has followed the drag at least once
        qtbot.waitUntil(lambda: s.fit is not fit0, timeout=20000)
        seen_live.append(s.fit)

    end = drag_landmark(qtbot, win, 8, (0.0, 12.0), during=during)
    assert seen_live and seen_live[0] is not fit0
    wait_settled(qtbot, win)
    assert ctrl.undo_stack.count() == stack0 + 1
    handle = win.photo_view.handles[8]
    np.testing.assert_allclose(s.landmarks[8], [handle.pos().x(), handle.pos().y()], atol=1e-9)
    # where the mouse let go (mouse events land on whole view pixels)
    px = 1.0 / win.photo_view.view.zoom_level()
    np.testing.assert_allclose(s.landmarks[8], [end.x(), end.y()], atol=px + 1e-6)
    np.testing.assert_allclose(np.delete(s.landmarks, 8, 0), np.delete(lm0, 8, 0))
    fit1 = s.fit
    assert fit1 is not fit0
    np.testing.assert_allclose(fit1.target_landmarks, s.landmarks)
    # the chin moved down: the fitted chin follows
    assert fit1.landmarks_2d[8, 1] > fit0.landmarks_2d[8, 1] + 2.0
    # overlays and mesh follow the new fit
    np.testing.assert_allclose(win.photo_view.fitted_markers.positions(), fit1.landmarks_2d, atol=1e-6)
    # undo: landmarks and the earlier fit come back exactly
    win.actions_by_name["undo"].trigger()
    np.testing.assert_allclose(s.landmarks, lm0)
    assert s.fit is fit0
    np.testing.assert_allclose(win.photo_view.fitted_markers.positions(), fit0.landmarks_2d, atol=1e-6)
    np.testing.assert_allclose(win.photo_view.handles[8].pos().y(), lm0[8, 1])
    # redo brings the refit back
    win.actions_by_name["redo"].trigger()
    assert s.fit is fit1


def test_locked_landmark_cannot_be_dragged_and_reset_returns_to_detection(fitted_window, qtbot):
    win = fitted_window
    ctrl = win.controller
    s = ctrl.session
    ctrl.toggle_lock(30)
    assert s.locked[30] and win.photo_view.handles[30].locked
    lm0 = s.landmarks.copy()
    drag_landmark(qtbot, win, 30, (15.0, 0.0), steps=3, pause_ms=20)
    qtbot.wait(50)
    np.testing.assert_allclose(s.landmarks, lm0)
    np.testing.assert_allclose(win.photo_view.handles[30].pos().x(), lm0[30, 0])
    # unlock (undo the lock), move one by command, reset it to the detected position
    win.actions_by_name["undo"].trigger()
    assert not s.locked[30]
    ctrl.move_landmarks([30], [lm0[30] + (6.0, -4.0)])
    np.testing.assert_allclose(s.landmarks[30], lm0[30] + (6.0, -4.0))
    ctrl.reset_landmarks([30])
    np.testing.assert_allclose(s.landmarks[30], s.detected[30])
    wait_settled(qtbot, win)


def test_slider_moves_mesh_live_and_merges_into_one_undo_step(fitted_window, qtbot):
    win = fitted_window
    ctrl = win.controller
    s = ctrl.session
    mesh = win.mesh_view
    before = np.array(mesh.skin.points, copy=True)
    count0 = ctrl.undo_stack.count()
    row = win.facs_panel.sliders["jawOpen"]
    renders0 = mesh.renders
    for v in (200, 400, 650):
        row.slider.setValue(v)
    assert s.overrides["jawOpen"] == pytest.approx(0.65)
    # the points move at the redraw (no 3D work before the Result dock has started), which waits for
    # the end of the event-loop pass (and the Result dock's image): one for the three moves, and the
    # view ends current with the last one
    assert mesh.redraw_pending and not mesh.current
    np.testing.assert_array_equal(np.array(mesh.skin.points), before)
    qtbot.waitUntil(lambda: mesh.current, timeout=10000)
    assert mesh.renders == renders0 + 1
    after = np.array(mesh.skin.points, copy=True)
    moved = np.linalg.norm(after - before, axis=1)
    assert moved.max() > 0.5  # cm: the jaw opened
    # the model says where: the mesh equals the model evaluated with the new weight
    expected = ctrl.model.vertices(s.fit.identity, s.expression())[mesh._skin_vid]
    np.testing.assert_allclose(after, expected, atol=2e-4)
    # the points array of the same pyvista mesh was updated in place (no new actor)
    assert mesh.skin_actor.mapper.dataset is mesh.skin or mesh.skin_actor.mapper.GetInput() is mesh.skin
    # three moves of one slider -> one undo command
    assert ctrl.undo_stack.count() == count0 + 1
    row.slider.sliderReleased.emit()
    row.slider.setValue(800)
    assert ctrl.undo_stack.count() == count0 + 2
    win.actions_by_name["undo"].trigger()
    assert s.overrides["jawOpen"] == pytest.approx(0.65)
    win.actions_by_name["undo"].trigger()
    assert "jawOpen" not in s.overrides
    qtbot.waitUntil(lambda: mesh.current, timeout=10000)
    np.testing.assert_allclose(np.array(mesh.skin.points), before, atol=2e-4)
    assert row.slider.value() == int(round(s.fitted_expression()[s.expression_names.index("jawOpen")] * 1000))
    # filter and reset
    win.facs_panel.filter.setText("AU12")
    visible = [n for n, r in win.facs_panel.sliders.items() if not r.isHidden()]
    assert visible and all("Smile" in n for n in visible)
    win.facs_panel.filter.setText("")
    row.slider.setValue(300)
    win.facs_panel.reset_button.click()
    assert s.overrides == {}


def test_method_switch_refits_and_undoes(fitted_window, qtbot):
    win = fitted_window
    ctrl = win.controller
    s = ctrl.session
    fit0 = s.fit
    win.facs_panel.method_box.setCurrentText("fixed")
    wait_settled(qtbot, win)
    assert s.method == "fixed" and s.fit.method == "fixed"
    assert win.method_actions["fixed"].isChecked()
    # fixed correspondences: the contour uses the model's fixed landmark vertices
    np.testing.assert_array_equal(s.fit.landmark_vertices, ctrl.model.landmark_vertices)
    win.actions_by_name["undo"].trigger()
    assert s.method == "adaptive" and s.fit is fit0
    assert win.facs_panel.method_box.currentText() == "adaptive"
    # the round selector steps through the adaptive rounds and redraws the contour overlays
    pv = win.photo_view
    for name in ("hull", "normals", "contacts", "chosen"):
        pv.set_overlay_visible(name, True)
    assert pv.round_box.maximum() == len(fit0.rounds) - 1 >= 1
    pv.set_round(1)
    hull = pv.hull_item.polygon()
    assert hull.size() == len(fit0.rounds[1].hull) > 2
    assert pv.contact_markers.count == 17 and pv.chosen_markers.count == 17
    np.testing.assert_allclose(pv.contact_markers.positions(), fit0.rounds[1].contact_points, atol=1e-6)
    pv.set_round(0)
    assert pv.contact_markers.count == len(fit0.rounds[0].contact_points)


def test_project_save_and_reopen_restores_the_state(fitted_window, make_window, qtbot, tmp_path):
    """Edits saved to a .faceedit file come back in a fresh window."""
    win = fitted_window
    ctrl = win.controller
    s = ctrl.session
    ctrl.move_landmarks([36], [s.landmarks[36] + (2.0, 1.0)])
    ctrl.set_locked([0, 16], True)
    wait_settled(qtbot, win)
    ctrl.set_weight("mouthSmile_L", 0.7)
    ctrl.end_weight_drag()
    ctrl.set_weight("browInnerUp_R", 0.4)
    assert not ctrl.undo_stack.isClean()
    path = tmp_path / "session.faceedit"
    assert win.save_project_to(path)
    assert path.exists() and ctrl.undo_stack.isClean()
    assert "session.faceedit" in win.windowTitle() and "*" not in win.windowTitle()
    assert not list(tmp_path.glob(".*tmp"))  # atomic save leaves no temporary file

    win2 = make_window()
    assert win2.open_path(path)
    wait_settled(qtbot, win2)
    s2 = win2.controller.session
    np.testing.assert_array_equal(s2.image, s.image)
    np.testing.assert_allclose(s2.landmarks, s.landmarks)
    np.testing.assert_allclose(s2.detected, s.detected)
    np.testing.assert_array_equal(s2.locked, s.locked)
    assert s2.method == s.method
    assert s2.overrides == pytest.approx(s.overrides)
    np.testing.assert_allclose(s2.fit.pose.rotation, s.fit.pose.rotation, atol=1e-12)
    np.testing.assert_allclose(s2.fit.identity, s.fit.identity, atol=1e-12)
    np.testing.assert_allclose(s2.expression(), s.expression(), atol=1e-12)
    np.testing.assert_allclose(win2.mesh_view.skin.points, win.mesh_view.skin.points, atol=1e-4)
    assert win2.photo_view.handles[0].locked and win2.photo_view.handles[16].locked
    assert win2.facs_panel.sliders["mouthSmile_L"].slider.value() == 700
    # the project is in the recent list (persisted in the config folder)
    assert path.resolve() in win2.recent.paths()


def test_exports_mesh_landmarks_and_overlay(fitted_window, tmp_path):
    import trimesh
    from PIL import Image

    from faceedit.io.landmark_files import read_landmarks

    win = fitted_window
    s = win.controller.session
    written = win.export_mesh_to(tmp_path / "face.obj")
    names = sorted(p.name for p in written)
    assert names == ["face.mtl", "face.obj", "face_skin.png"]
    scene = trimesh.load(tmp_path / "face.obj")
    geom = list(scene.geometry.values()) if hasattr(scene, "geometry") else [scene]
    # the skin and the eyes and mouth interior
    assert sum(len(g.faces) for g in geom) == len(win.controller._skin) + len(win.controller._interior)
    # also when the 3D view hides the interior: an export never has a hole for a mouth
    win.actions_by_name["interior3d"].setChecked(False)
    written = win.export_mesh_to(tmp_path / "hidden.obj")
    scene = trimesh.load(tmp_path / "hidden.obj")
    geom = list(scene.geometry.values()) if hasattr(scene, "geometry") else [scene]
    assert sum(len(g.faces) for g in geom) == len(win.controller._skin) + len(win.controller._interior)
    win.actions_by_name["interior3d"].setChecked(True)
    tex = np.asarray(Image.open(tmp_path / "face_skin.png"))
    np.testing.assert_array_equal(tex, win.controller.texture.texture.image)
    win.facs_panel.sliders["jawOpen"].slider.setValue(400)  # an edited expression
    assert s.expression()[win.model.expression_index("jawOpen")] == pytest.approx(0.4)
    assert win.export_mesh_to(tmp_path / "face.glb") and (tmp_path / "face.glb").stat().st_size > 100_000
    # the GLB: the texture shown, coloured eyes/mouth, the 53 shapes with the sliders' weights
    import io

    import pygltflib

    g = pygltflib.GLTF2.load(str(tmp_path / "face.glb"))
    gm = g.meshes[0]
    assert gm.extras["targetNames"] == list(win.model.expression_names)
    np.testing.assert_allclose(gm.weights, s.expression(), atol=1e-7)
    assert all(len(p.targets) == 53 for p in gm.primitives) and gm.primitives[1].attributes.COLOR_0 is not None
    view = g.bufferViews[g.images[0].bufferView]
    png = g.binary_blob()[view.byteOffset:view.byteOffset + view.byteLength]
    np.testing.assert_array_equal(np.asarray(Image.open(io.BytesIO(png)).convert("RGB")),
                                  win.controller.texture.texture.image)
    assert win.export_mesh_to(tmp_path / "face.ply")
    ply = trimesh.load(tmp_path / "face.ply", process=False)
    np.testing.assert_allclose(ply.vertices, win.live_mesh.vertices, atol=1e-5)
    out = win.export_landmarks_to(tmp_path / "face.pts")
    np.testing.assert_allclose(read_landmarks(out), s.landmarks, atol=1e-3)
    over = win.export_overlay_to(tmp_path / "overlay.png")
    img = np.asarray(Image.open(over).convert("RGB"))
    assert img.shape == s.image.shape
    # overlays were drawn on top of the photo near the landmarks
    diff = np.abs(img.astype(int) - s.image.astype(int)).sum(2)
    x, y = np.rint(s.landmarks[30]).astype(int)
    assert diff[y - 3:y + 4, x - 3:x + 4].max() > 60
    assert diff.mean() < 40


def test_camera_resets_and_display_toggles(fitted_window):
    win = fitted_window
    mv = win.mesh_view
    fit = win.controller.session.fit
    win.actions_by_name["cam_pose"].trigger()
    cam = mv.plotter.camera
    d = np.array(cam.position) - np.array(cam.focal_point)
    d /= np.linalg.norm(d)
    # the view direction is the photo camera's axis in model space
    np.testing.assert_allclose(d, fit.pose.rotation.T @ [0, 0, 1], atol=1e-6)
    win.actions_by_name["cam_front"].trigger()
    d = np.array(cam.position) - np.array(cam.focal_point)
    np.testing.assert_allclose(d / np.linalg.norm(d), [0, 0, 1], atol=1e-9)
    base = mv.screenshot()
    win.actions_by_name["interior3d"].setChecked(False)
    assert not mv.interior_actor.visibility
    no_interior = mv.screenshot()
    assert np.abs(no_interior.astype(int) - base.astype(int)).sum(2).max() > 60  # eyes and teeth went
    win.actions_by_name["interior3d"].setChecked(True)
    win.actions_by_name["landmarks3d"].setChecked(True)
    with_lm = mv.screenshot()
    assert np.abs(with_lm.astype(int) - base.astype(int)).sum(2).max() > 60
    np.testing.assert_allclose(mv.landmarks.points, win.live_mesh.vertices[fit.landmark_vertices], atol=1e-5)
    win.actions_by_name["wireframe3d"].setChecked(True)
    assert mv.skin_actor.prop.show_edges
    win.photo_view.set_overlay_visible("wireframe", True)
    assert not win.photo_view.wire_item.pixmap().isNull()


def test_undo_while_a_refit_runs_keeps_the_restored_fit(fitted_window, qtbot):
    win = fitted_window
    ctrl = win.controller
    s = ctrl.session
    fit0 = s.fit
    ctrl.move_landmarks([48], [s.landmarks[48] + (3.0, 2.0)])
    assert ctrl.busy  # the refit runs in the background; the window stays usable
    win.actions_by_name["undo"].trigger()
    assert s.fit is fit0  # at once, from the fit cache
    qtbot.waitUntil(lambda: not ctrl.busy, timeout=30000)
    assert s.fit is fit0 and ctrl.settled  # the stale refit did not overwrite it
    win.actions_by_name["redo"].trigger()
    wait_settled(qtbot, win)
    np.testing.assert_allclose(s.fit.target_landmarks, s.landmarks)


def test_a_3d_view_closed_before_it_was_built_builds_nothing(qtbot, model):
    """The 3D view is built from a timer after the first paint; a window closed (and its widgets
    deleted by Qt) before then must not have the timer build on a deleted widget."""
    import shiboken6
    from PySide6.QtWidgets import QWidget

    from faceedit.gui.mesh_view import MeshView
    from faceedit.render.atlas import interior_triangles, skin_triangles

    parent = QWidget()
    view = MeshView(model, skin_triangles(model), interior_triangles(model), parent)
    parent.show()
    qtbot.waitExposed(parent)
    view._schedule_build()  # as the first paint does
    parent.deleteLater()  # closed at once: Qt deletes the view with its parent
    qtbot.waitUntil(lambda: not shiboken6.isValid(view), timeout=5000)
    view._prep.join(60)
    qtbot.wait(100)  # the build timer fires (pytest-qt fails the test on an exception in it)
    assert not view.__dict__.get("built")
