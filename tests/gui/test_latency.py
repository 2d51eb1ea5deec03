"""The editor's latency work (issues 8 and 9) keeps it correct: the 3D view's redraw waits for the
result docks and is coalesced, yet after a slider drag ends or a landmark drop settles the Result
docks show the full-quality image of the current inputs and the 3D view, on screen (its front
buffer), shows the current scene; a paint of an unchanged scene shows the last frame
without rendering it again."""

from __future__ import annotations

import numpy as np
import pytest


def _shown_pixels(mesh) -> np.ndarray:
    """The frame the 3D view's window shows -> (h,w,3) uint8: its front buffer, read without
    rendering (the frame the last render or ``Frame()`` put on screen; X's own copy is black in
    these tests, whose window is taller than the virtual screen)."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

    grab = vtkWindowToImageFilter()
    grab.SetInput(mesh.plotter.render_window)
    grab.ReadFrontBufferOn()
    grab.ShouldRerenderOff()
    grab.Update()
    img = grab.GetOutput()
    w, h, _ = img.GetDimensions()
    px = vtk_to_numpy(img.GetPointData().GetScalars())
    return px.reshape(h, w, -1)[::-1, :, :3].copy()


def _vtk_renders(mesh) -> list:
    """A list that grows by one per VTK render of the 3D view's window."""
    count: list = []
    mesh.plotter.render_window.AddObserver("StartEvent", lambda *_: count.append(1))
    return count


def _fresh_frame(mesh) -> np.ndarray:
    """The current scene rendered now, as the X window shows it."""
    mesh.render()
    return _shown_pixels(mesh)


@pytest.fixture
def result_in_front(fitted_window, qtbot):
    win = fitted_window
    win.docks["synthesis"].raise_()
    view = win.synthesis_view
    qtbot.waitUntil(lambda: not view.busy and view.result is not None and not view._full_timer.isActive()
                    and win.mesh_view.current, timeout=60000)
    return win


def test_after_a_slider_drag_the_result_is_full_quality_and_the_3d_view_current(result_in_front, qtbot):
    from faceedit.expression.synthesize import synthesize

    win = result_in_front
    view, ctrl, mesh, s = win.synthesis_view, win.controller, win.mesh_view, win.controller.session
    before = _shown_pixels(mesh)
    renders0 = mesh.renders
    qualities = []
    view.resultChanged.connect(lambda r: qualities.append(view.shown_quality))
    for v in (0.3, 0.5, 0.7, 0.9):  # a drag: the slider is held
        ctrl.set_weight("jawOpen", v)
        qtbot.wait(15)
    assert ctrl.weight_dragging
    qtbot.waitUntil(lambda: "preview" in qualities, timeout=60000)
    ctrl.end_weight_drag()
    qtbot.waitUntil(lambda: not view.busy and view.shown_quality == "full" and not view._full_timer.isActive()
                    and not mesh.redraw_pending, timeout=60000)
    # the Result dock: full quality, and exactly the engine's full-quality image of these weights
    assert qualities[-1] == "full"
    full = synthesize(s.image, ctrl.model, s.fit, s.expression(), quality="full", cache=view._cache[1])
    np.testing.assert_array_equal(view.result.image, full.image)
    # the 3D view: fewer redraws than moves, and what the window shows is the current scene
    assert mesh.current and renders0 < mesh.renders < renders0 + 4
    np.testing.assert_allclose(mesh.skin.points, win.live_mesh.vertices[mesh._skin_vid], atol=1e-5)
    shown = _shown_pixels(mesh)
    assert np.abs(shown.astype(int) - before).sum(2).max() > 60  # the jaw opened on screen
    np.testing.assert_array_equal(shown, _fresh_frame(mesh))
    ctrl.undo_stack.undo()
    qtbot.waitUntil(lambda: not view.busy and view.shown_quality == "full" and mesh.current, timeout=60000)
    # (the live mesh moves incrementally: float32 rounding may change a few pixels by one level)
    assert np.abs(_shown_pixels(mesh).astype(int) - before).max() <= 2


def test_after_a_landmark_drop_the_frontal_result_and_the_3d_view_are_current(fitted_window, qtbot):
    win = fitted_window
    win.docks["frontal"].raise_()
    view, ctrl, mesh, s = win.result_view, win.controller, win.mesh_view, win.controller.session
    qtbot.waitUntil(lambda: not view.busy and view.result is not None and mesh.current, timeout=60000)
    texture0 = ctrl.texture
    order = []
    view.resultChanged.connect(lambda r: order.append("frontal"))
    ctrl.textureChanged.connect(lambda r: order.append("texture"))
    ctrl.begin_drag(8)
    ctrl.end_drag(8, s.landmarks[8] + (0.0, 6.0))
    qtbot.waitUntil(lambda: ctrl.settled and not view.busy and mesh.current and not mesh.redraw_pending, timeout=60000)
    # the frontal image is of the settled fit; the 3D view's texture was projected after it
    assert view._texture[0] is s.fit and ctrl.texture is not texture0 and ctrl.texture.fit is s.fit
    assert order.index("frontal") < order.index("texture")
    assert mesh._texture_image is ctrl.texture.texture.image
    np.testing.assert_array_equal(_shown_pixels(mesh), _fresh_frame(mesh))


def test_a_paint_of_an_unchanged_scene_does_not_render_it_again(fitted_window, qtbot):
    from PySide6.QtCore import QCoreApplication

    win = fitted_window
    mesh = win.mesh_view
    qtbot.waitUntil(lambda: mesh.current and not mesh.redraw_pending, timeout=60000)
    widget = mesh.plotter.interactor
    frame = _shown_pixels(mesh)
    renders = _vtk_renders(mesh)
    widget.repaint()
    win.repaint()  # a relayout of the window paints the 3D view too
    QCoreApplication.processEvents()
    assert renders == [] and mesh.current
    np.testing.assert_array_equal(_shown_pixels(mesh), frame)
    # showing the last frame again must not ask for another paint (it did, ~30 a second)
    from PySide6.QtCore import QEvent, QObject

    paints = []

    class Count(QObject):
        def eventFilter(self, obj, ev):
            if obj is widget and ev.type() == QEvent.Paint:
                paints.append(1)
            return False

    counter = Count()
    QCoreApplication.instance().installEventFilter(counter)
    try:
        widget.update()
        qtbot.wait(600)
    finally:
        QCoreApplication.instance().removeEventFilter(counter)
    assert 1 <= len(paints) <= 4 and renders == []
    # a changed scene without a redraw scheduled: the paint draws it
    mesh.landmark_actor.visibility = True
    mesh._stale = True
    try:
        widget.repaint()
        assert len(renders) == 1 and mesh.current
        shown = _shown_pixels(mesh)
        assert np.abs(shown.astype(int) - frame).sum(2).max() > 60  # the landmark points appeared
        np.testing.assert_array_equal(shown, _fresh_frame(mesh))
    finally:
        mesh.landmark_actor.visibility = False
    # a deferred redraw is due: a paint shows the last frame, the redraw follows
    shown = _shown_pixels(mesh)
    mesh.defer_while, defer = (lambda: True), mesh.defer_while
    n = len(renders)
    mesh.update_later()
    widget.repaint()
    assert len(renders) == n and not mesh.current
    np.testing.assert_array_equal(_shown_pixels(mesh), shown)
    # it waits while defer_while() is true, at most DEFER_MAX_MS
    qtbot.waitUntil(lambda: mesh.current, timeout=5000)
    mesh.defer_while = defer
    assert len(renders) == n + 1
    np.testing.assert_array_equal(_shown_pixels(mesh), frame)


def test_a_slider_move_starts_the_result_before_the_3d_view_moves(result_in_front, qtbot):
    """The slider's UI-thread work is small: the Result dock's worker starts at the first pass of the
    event loop (a posted request, before that pass's repaints) while the 3D view's points and normals
    wait for its redraw; once that is done the 3D view shows, pixel for pixel, the new scene drawn
    from scratch, and its points are the live mesh's."""
    from PySide6.QtCore import QCoreApplication

    win = result_in_front
    view, ctrl, mesh = win.synthesis_view, win.controller, win.mesh_view
    points0 = np.array(mesh.skin.points, copy=True)
    before = _shown_pixels(mesh)
    started = []
    real_start = view._start
    view._start = lambda quality: (started.append((quality, np.array(mesh.skin.points, copy=True))), real_start(quality))[1]
    try:
        ctrl.set_weight("jawOpen", 0.8)
        assert view.busy and not started  # the request is posted, not sent inside the slider's slot
        np.testing.assert_array_equal(mesh.skin.points, points0)  # nothing of the 3D view's work yet
        QCoreApplication.processEvents()
        assert started and started[0][0] == "preview"
        np.testing.assert_array_equal(started[0][1], points0)  # the worker started before the 3D view's update
    finally:
        view._start = real_start
    ctrl.end_weight_drag()
    qtbot.waitUntil(lambda: not view.busy and view.shown_quality == "full" and not view._full_timer.isActive()
                    and mesh.current and not mesh.redraw_pending, timeout=60000)
    np.testing.assert_allclose(mesh.skin.points, win.live_mesh.vertices[mesh._skin_vid], atol=1e-5)
    assert np.abs(mesh.skin.points - points0).max() > 0.3  # cm: the jaw moved
    shown = _shown_pixels(mesh)
    assert np.abs(shown.astype(int) - before).sum(2).max() > 60
    np.testing.assert_array_equal(shown, _fresh_frame(mesh))


def test_a_new_photo_is_shown_fitted_with_its_texture_and_the_result_after_it(make_window, fixture_photo, shared,
                                                                            qtbot):
    """A new photo's first fit brings its 3D texture (projected in the fit's worker, no texture task):
    the fit is shown with the texture of that fit, once; the Result dock's synthesis for that photo
    starts after the projection, not beside it; a second photo goes the same way."""
    from gui_helpers import shared_file

    win = make_window()
    ctrl = win.controller
    win.docks["synthesis"].raise_()
    started: list = []
    shown: list = []
    orig = ctrl.runner.start

    def start(task, *a, **kw):
        started.append((task.name, ctrl.texture is not None))
        return orig(task, *a, **kw)

    ctrl.runner.start = start
    ctrl.textureChanged.connect(lambda tex: shown.append(tex))
    for photo in (fixture_photo, shared_file(shared, "data", "london-set", "001_neutral.jpg")):
        started.clear()
        shown.clear()
        assert win.open_path(photo)
        assert ctrl.wait_settled(90)
        qtbot.waitUntil(lambda: not win.synthesis_view.busy and win.synthesis_view.result is not None, timeout=60000)
        names = [n for n, _ in started]
        assert "texture" not in names, names
        textured = [t for t in shown if t is not None]
        assert len(textured) == 1 and textured[0].fit is ctrl.session.fit is ctrl.texture.fit
        assert ctrl.texture.texture.image.ndim == 3 and ctrl.texture.interior_colors.shape[1] == 3
        assert ("synthesize", True) in started and ("synthesize", False) not in started, started
