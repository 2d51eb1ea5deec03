"""The FaceEdit main window: photo view (left), 3D view (right), docked panels, menus.

The window observes the controller's session (``session.changed``) and forwards user intents
to the controller; panels come from the registry in :mod:`faceedit.gui.panels` (the FACS
sliders and the fit summary are registered here, later features register their own).
With no face model installed it shows a page that offers to import one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QSize, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QActionGroup, QKeySequence
from PySide6.QtWidgets import (
    QDockWidget,
    QFileDialog,
    QLabel,
    QMainWindow,
    QProgressBar,
    QSplitter,
    QStackedWidget,
    QToolButton,
)

from faceedit import __version__
from faceedit.errors import FaceEditError
from faceedit.gui import exports
from faceedit.gui.dialogs import Dialogs
from faceedit.gui import expression_dock as _expression_dock  # noqa: F401  (registers the Expression presets dock)
from faceedit.gui import fit_check as _fit_check  # noqa: F401  (registers the Landmark check panel)
from faceedit.gui import inspector as _inspector  # noqa: F401  (registers File > Open Evaluation Report)
from faceedit.gui import pins_tool as _pins_tool  # noqa: F401  (registers Edit > Place Five Pins)
from faceedit.gui.model_install import ModelInstaller, NoModelPage, no_model_message
from faceedit.gui.panels import registered_actions, registered_panels
from faceedit.gui.recent import RecentFiles
import faceedit.gui.result_view  # noqa: E402,F401  (registers the frontal result dock and File > Export > Frontal Image)
import faceedit.gui.synthesis_view  # noqa: E402,F401  (registers the Result dock and File > Export > Result Image)
import faceedit.gui.wrinkle_browser  # noqa: E402,F401  (registers the wrinkle-patch browser dock and its File actions)
from faceedit.session import (
    EXPRESSION,
    FACES,
    FIT,
    IMAGE,
    LANDMARKS,
    LOCKS,
    METHOD,
    METHODS,
    PROJECT_SUFFIX,
)

IMAGE_FILTER = "Photos (*.jpg *.jpeg *.png *.bmp *.tif *.tiff *.webp *.pgm *.ppm)"
PROJECT_FILTER = f"FaceEdit projects (*{PROJECT_SUFFIX})"
OPEN_FILTER = f"Photos and projects (*.jpg *.jpeg *.png *.bmp *.tif *.tiff *.webp *.pgm *.ppm *{PROJECT_SUFFIX});;" \
              f"{IMAGE_FILTER};;{PROJECT_FILTER};;All files (*)"


def documents_dir() -> Path:
    """The user's Documents folder (Qt's idea of it; the home folder when there is none)."""
    from PySide6.QtCore import QStandardPaths

    loc = QStandardPaths.writableLocation(QStandardPaths.DocumentsLocation)
    return Path(loc) if loc else Path.home()


def _is_demo_photo(path: Path) -> bool:
    from faceedit.demo import DEMO_FILENAME
    from faceedit.paths import cache_dir

    try:
        return path.name == DEMO_FILENAME and path.resolve().parent == cache_dir().resolve()
    except OSError:
        return False


from faceedit.gui import facs_panel as _facs_panel  # noqa: E402,F401  (registers the FACS sliders)
import faceedit.gui.fit_info  # noqa: E402,F401  (registers the fit summary)
import faceedit.gui.legend  # noqa: E402, F401 - registers the overlay legend panel


#: work shorter than this shows no progress bar (the status text and Cancel still show at once)
PROGRESS_DELAY_MS = 250


class MainWindow(QMainWindow):
    """``model``: a FaceModel, or None with ``model_error`` saying why there is none.

    ``overlaysUpdated`` fires when the photo overlays show a new fit (after their paint),
    ``meshUpdated`` when the 3D view has drawn (a new shape, expression or texture; the redraw
    waits for the result docks, ``MeshView.update_later``).
    """

    overlaysUpdated = Signal()
    meshUpdated = Signal()

    def __init__(self, model=None, model_error: BaseException | None = None,
                 recent: RecentFiles | None = None) -> None:
        super().__init__()
        self.setObjectName("faceedit-main")
        self.setWindowTitle("FaceEdit")
        self.resize(1500, 900)
        self.setAcceptDrops(True)
        self.dialogs = Dialogs(self)
        self.recent = recent if recent is not None else RecentFiles()
        self.model = None
        self.controller = None
        self.photo_view = None
        self.mesh_view = None
        self.facs_panel = None
        self.docks: dict[str, QDockWidget] = {}
        self.teardown_hooks: list = []  # called when the window closes (panels disconnect here)
        #: () -> bool of the views whose result the user waits for (the result docks register
        #: theirs): while one is true, the 3D view's redraw and its texture projection wait
        self.foreground_work: list = []
        self._torn_down = False
        self.installer = ModelInstaller(self)
        self.stack = QStackedWidget()
        self.setCentralWidget(self.stack)
        self._build_status_bar()
        self._build_menus()
        if model is not None:
            self.set_model(model)
        else:
            self.no_model_page = NoModelPage(self, no_model_message(model_error))
            self.stack.addWidget(self.no_model_page)
            self.stack.setCurrentWidget(self.no_model_page)
        self._update_actions()

    # -- building ---------------------------------------------------------------------------------
    def _build_status_bar(self) -> None:
        bar = self.statusBar()
        self.status_label = QLabel("")
        self.progress_bar = QProgressBar()
        self.progress_bar.setObjectName("progress")
        self.progress_bar.setMaximumWidth(180)
        self.progress_bar.setRange(0, 0)
        self.progress_bar.setVisible(False)
        self.cancel_button = QToolButton()
        self.cancel_button.setObjectName("cancel")
        self.cancel_button.setText("Cancel")
        self.cancel_button.setVisible(False)
        self.cancel_button.clicked.connect(self.cancel_work)
        # the bar shows only for work that lasts (PROGRESS_DELAY_MS): a refit or a result that takes
        # tens of ms would flash it, and its busy animation and range changes repaint the window on the
        # UI thread while the worker wants the interpreter lock (issue 8's drop -> result latency)
        self._progress_timer = QTimer(self)
        self._progress_timer.setSingleShot(True)
        self._progress_timer.setInterval(PROGRESS_DELAY_MS)
        self._progress_timer.timeout.connect(lambda: self.progress_bar.setVisible(True))
        bar.addWidget(self.status_label, 1)
        bar.addPermanentWidget(self.progress_bar)
        bar.addPermanentWidget(self.cancel_button)

    def _action(self, text: str, slot=None, shortcut=None, checkable=False, checked=False, name=None) -> QAction:
        act = QAction(text, self)
        if shortcut:
            act.setShortcut(QKeySequence(shortcut))
        if checkable:
            act.setCheckable(True)
            act.setChecked(checked)
        if slot is not None:
            (act.toggled if checkable else act.triggered).connect(slot)
        if name:
            act.setObjectName(name)
        return act

    def _build_menus(self) -> None:
        mb = self.menuBar()
        a = self.actions_by_name = {}

        def add(menu, key, *args, **kw):
            act = self._action(*args, name=key, **kw)
            a[key] = act
            menu.addAction(act)
            return act

        f = mb.addMenu("&File")
        add(f, "open", "&Open…", self.open_dialog, QKeySequence.Open)
        self.recent_menu = f.addMenu("Open &Recent")
        self.recent_menu.aboutToShow.connect(self._fill_recent_menu)
        add(f, "open_demo", "Open &Demo Photo", self.open_demo)
        f.addSeparator()
        add(f, "save", "&Save Project", self.save_project, QKeySequence.Save)
        add(f, "save_as", "Save Project &As…", self.save_project_as, QKeySequence.SaveAs)
        add(f, "embed", "Embed Photo in Project", None, checkable=True, checked=True)
        f.addSeparator()
        add(f, "import_landmarks", "Import &Landmarks (.pts)…", self.import_landmarks_dialog)
        for spec in registered_actions("File"):  # feature modules (gui/panels.register_action)
            add(f, spec.id, spec.text, lambda *_, spec=spec: spec.slot(self), spec.shortcut)
        ex = f.addMenu("&Export")
        for spec in registered_actions("Export"):  # gui/exports.py, then the result docks add theirs
            add(ex, spec.id, spec.text, lambda *_, spec=spec: spec.slot(self), spec.shortcut)
        f.addSeparator()
        add(f, "import_model", "Import Face &Model…", self.import_model_dialog)
        f.addSeparator()
        add(f, "quit", "&Quit", self.close, QKeySequence.Quit)

        self.edit_menu = mb.addMenu("&Edit")
        self.edit_undo_anchor = self.edit_menu.addSeparator()
        add(self.edit_menu, "lock", "&Lock / Unlock Selected Landmarks", self.toggle_lock_selected, "L")
        add(self.edit_menu, "reset_selected", "&Reset Selected Landmarks", self.reset_selected, "R")
        add(self.edit_menu, "reset_all", "Reset &All Landmarks", lambda: self.controller.reset_landmarks())
        self.edit_menu.addSeparator()
        add(self.edit_menu, "reset_expression", "Reset &Expression", lambda: self.controller.reset_weights())
        for spec in registered_actions("Edit"):  # feature modules (gui/panels.register_action)
            add(self.edit_menu, spec.id, spec.text, lambda *_, spec=spec: spec.slot(self), spec.shortcut)

        self.view_menu = mb.addMenu("&View")
        self.overlay_menu = self.view_menu.addMenu("Photo &Overlays")
        add(self.view_menu, "zoom_fit", "&Zoom Photo to Fit", lambda: self.photo_view.zoom_to_fit(), "Ctrl+0")
        add(self.view_menu, "zoom_face", "Zoom Photo to &Face", self.zoom_to_face, "Ctrl+1")
        self.view_menu.addSeparator()
        add(self.view_menu, "textured", "3D: &Texture", lambda on: self.mesh_view.set_textured(on),
            checkable=True, checked=True)
        add(self.view_menu, "smooth", "3D: &Smooth Shading", lambda on: self.mesh_view.set_smooth(on),
            checkable=True, checked=True)
        add(self.view_menu, "wireframe3d", "3D: &Wireframe", lambda on: self.mesh_view.set_wireframe(on),
            checkable=True)
        add(self.view_menu, "landmarks3d", "3D: &Landmark Vertices", lambda on: self.mesh_view.set_landmarks_visible(on),
            checkable=True)
        add(self.view_menu, "interior3d", "3D: &Eyes and Mouth Interior", lambda on: self.mesh_view.set_interior_visible(on),
            checkable=True, checked=True)
        add(self.view_menu, "cam_front", "3D Camera: &Frontal", lambda: self.mesh_view.reset_camera_frontal(), "F")
        add(self.view_menu, "cam_pose", "3D Camera: &Photo Pose", self.camera_to_pose, "P")
        self.view_menu.addSeparator()
        self.panels_menu = self.view_menu.addMenu("&Panels")

        fm = mb.addMenu("F&it")
        self.method_group = QActionGroup(self)
        self.method_actions = {}
        for m in METHODS:
            act = add(fm, f"method_{m}", f"{m.capitalize()} contour", lambda on, m=m: on and self.controller.set_method(m),
                      checkable=True, checked=(m == "adaptive"))
            self.method_group.addAction(act)
            self.method_actions[m] = act
        fm.addSeparator()
        add(fm, "refit", "&Refit from Scratch", lambda: self.controller.refit(), "Ctrl+R")
        add(fm, "detect", "&Detect Landmarks Again", lambda: self.controller.detect())
        add(fm, "next_face", "Fit the &Next Detected Face", self.fit_next_face, "N")
        add(fm, "more_faces", "&Find More Faces (Slower Search)", lambda: self.controller.find_more_faces())
        add(fm, "cancel", "&Cancel", self.cancel_work, "Esc")

        hm = mb.addMenu("&Help")
        add(hm, "about", "&About FaceEdit", self.about)

    def set_model(self, model) -> None:
        """Build the editor around ``model`` (once)."""
        from faceedit.gui.controller import EditorController
        from faceedit.gui.live_mesh import LiveMesh
        from faceedit.gui.mesh_view import MeshView
        from faceedit.gui.photo_view import PhotoView

        if self.controller is not None:
            return
        self.model = model
        ctrl = self.controller = EditorController(model, self)
        face = model.vertex_masks["face"]
        wire = model.triangles[face[model.triangles].all(1)]
        self.photo_view = PhotoView(wire, self)
        self.photo_view.drag_policy = ctrl.begin_drag
        self.photo_view.landmarkDragged.connect(lambda i, x, y: ctrl.preview_landmark(i, (x, y)))
        self.photo_view.landmarkDropped.connect(lambda i, x, y: ctrl.end_drag(i, (x, y)))
        self.photo_view.lockToggled.connect(ctrl.toggle_lock)
        self.photo_view.resetRequested.connect(lambda i: ctrl.reset_landmarks([i]))
        self.photo_view.faceClicked.connect(ctrl.choose_face)
        for act in self.photo_view.overlay_actions.values():
            self.overlay_menu.addAction(act)
        from faceedit.gui.controller import interior_triangles, skin_triangles

        self.mesh_view = MeshView(model, skin_triangles(model), interior_triangles(model), self)
        self.mesh_view.defer_while = ctrl.defer_texture = self.foreground_busy
        self.mesh_view.rendered.connect(self.meshUpdated)
        self.live_mesh = LiveMesh(model)
        self.splitter = QSplitter(Qt.Horizontal)
        self.splitter.addWidget(self.photo_view)
        self.splitter.addWidget(self.mesh_view)
        self.splitter.setSizes([600, 600])
        self.stack.addWidget(self.splitter)
        self.stack.setCurrentWidget(self.splitter)
        undo = ctrl.undo_stack.createUndoAction(self, "&Undo")
        undo.setShortcut(QKeySequence.Undo)
        undo.setObjectName("undo")
        redo = ctrl.undo_stack.createRedoAction(self, "&Redo")
        redo.setShortcut(QKeySequence.Redo)
        redo.setObjectName("redo")
        self.edit_menu.insertAction(self.edit_undo_anchor, undo)
        self.edit_menu.insertAction(self.edit_undo_anchor, redo)
        self.actions_by_name["undo"] = undo
        self.actions_by_name["redo"] = redo
        ctrl.session.changed.connect(self._on_session_changed)
        ctrl.failed.connect(self._on_failed)
        ctrl.warned.connect(self.dialogs.warning)
        ctrl.progress.connect(self._on_progress)
        ctrl.busyChanged.connect(self._on_busy)
        ctrl.textureChanged.connect(self._on_texture)
        ctrl.modifiedChanged.connect(self._update_title)
        ctrl.undo_stack.indexChanged.connect(self._update_actions)
        ctrl.projectPathChanged.connect(self._update_title)
        ctrl.imageOpened.connect(self._update_title)
        self._wire_timer = QTimer(self)
        self._wire_timer.setSingleShot(True)
        self._wire_timer.setInterval(0)
        self._wire_timer.timeout.connect(self._update_wireframe)
        self._build_panels()
        if "legend" in self.docks:
            legend = self.docks["legend"].toggleViewAction()
            legend.setText("Legend")
            legend.setObjectName("show-legend")
            legend.setToolTip("What the colours and markers on the photo mean")
            self.photo_view.toolbar.insertAction(self.photo_view.toolbar_anchor, legend)
            self.actions_by_name["legend"] = legend
            if "fit" in self.docks:  # a tab beside the fit summary, brought to the front when asked for
                self.tabifyDockWidget(self.docks["fit"], self.docks["legend"])
                self.docks["fit"].raise_()
                legend.triggered.connect(lambda on: on and self.docks["legend"].raise_())
        for first, second in (("frontal", "synthesis"),):  # tabs, the second in front
            if first in self.docks and second in self.docks:
                self.tabifyDockWidget(self.docks[first], self.docks[second])
                self.docks[second].raise_()
        self._update_actions()
        self._update_title()

    def _build_panels(self) -> None:
        for spec in registered_panels():
            if spec.id in self.docks:
                continue
            try:
                widget = spec.factory(self)
            except Exception as exc:  # noqa: BLE001 - a broken panel must not take the editor down
                self.dialogs.warning("Panel unavailable", f"The panel '{spec.title}' could not be built ({exc}).")
                continue
            dock = QDockWidget(spec.title, self)
            dock.setObjectName(f"dock-{spec.id}")
            dock.setWidget(widget)
            self.addDockWidget(spec.area, dock)
            dock.setVisible(spec.visible)
            self.docks[spec.id] = dock
            self.panels_menu.addAction(dock.toggleViewAction())
        if "facs" in self.docks:
            self.resizeDocks([self.docks["facs"]], [360], Qt.Horizontal)

    # -- session -> views -----------------------------------------------------------------------
    def _on_session_changed(self, kind: str, detail) -> None:
        s = self.controller.session
        if kind == IMAGE:
            self.photo_view.set_photo(s.image)
            self._zoom_face_pending = True
            self.mesh_view.set_texture(None, render=False)
            self.mesh_view.set_interior_colors(None)
            if self.facs_panel is not None:
                self.facs_panel.set_enabled(False)
        elif kind == LANDMARKS:
            self.photo_view.set_landmarks(s.landmarks, s.locked)
            if getattr(self, "_zoom_face_pending", False) and s.landmarks is not None:
                self._zoom_face_pending = False
                self.photo_view.zoom_to_face(s.landmarks)
        elif kind == LOCKS:
            self.photo_view.set_locks(s.locked)
        elif kind == FACES:
            self.photo_view.set_faces([f.box for f in s.faces], s.face_index)
        elif kind == METHOD:
            if self.facs_panel is not None:
                self.facs_panel.show_method(s.method)
            act = self.method_actions.get(s.method)
            if act is not None and not act.isChecked():
                act.blockSignals(True)
                act.setChecked(True)
                act.blockSignals(False)
        elif kind == FIT:
            self._show_fit()
        elif kind == EXPRESSION:
            self._show_expression()
        self._update_actions()

    def foreground_busy(self) -> bool:
        """A result the user waits for is being computed (``foreground_work``)."""
        try:
            return any(busy() for busy in self.foreground_work)
        except RuntimeError:  # a dock deleted while the window closes
            return False

    def _project_fitted(self, ids: np.ndarray) -> np.ndarray:
        from faceedit.fit import project

        fit = self.controller.session.fit
        return project(self.live_mesh.points(ids), fit.pose)

    def _show_fit(self) -> None:
        s = self.controller.session
        fit = s.fit
        if fit is None:
            self.photo_view.set_fit(None, None)
            self.photo_view.set_wireframe_source(None)
            return
        self.live_mesh.set_weights(fit.identity, s.expression())
        # the photo overlays are set now and painted in the next event-loop pass, beside the result
        # docks' worker (they hear of the fit after this window: a synchronous repaint here delayed
        # their start by its whole time; the paint is C++ only, the landmark handles being cached,
        # so it hardly competes for the interpreter lock); the 3D view redraws when their image is
        # shown (MeshView.update_later): Python work on the UI thread while their worker runs slows
        # it down several times over
        self.photo_view.set_fit(fit, self._project_fitted)
        self._update_wireframe()
        self.photo_view.update_soon(self.overlaysUpdated.emit)
        self.mesh_view.set_landmark_vertices(fit.landmark_vertices)
        # the whole mesh (evaluated lazily by live_mesh) is set when the 3D view redraws, after the
        # result docks' image
        self.mesh_view.set_vertices_later(lambda: self.live_mesh.vertices)
        if not getattr(self, "_camera_set", False):
            self._camera_set = True
            self.mesh_view.reset_camera_frontal(render=False)
        self.mesh_view.update_later()
        if self.facs_panel is not None:
            self.facs_panel.set_enabled(True)
            self.facs_panel.show_weights(s.expression_names, s.expression(), s.overrides)

    def _show_expression(self) -> None:
        s = self.controller.session
        if s.fit is None:
            return
        self.live_mesh.set_expression(s.expression())
        # the actors move at the redraw (the mesh evaluated then, by live_mesh), coalesced, after the
        # result docks' new image
        self.mesh_view.set_vertices_later(lambda: self.live_mesh.vertices)
        self.mesh_view.update_later()
        if self.facs_panel is not None:
            self.facs_panel.show_weights(s.expression_names, s.expression(), s.overrides)
        if self.photo_view.overlay_visible("wireframe"):
            self._wire_timer.start()  # coalesce: at most one redraw per event-loop pass
        else:
            self.photo_view.invalidate_wireframe()  # drawn from the current mesh when turned on

    def _update_wireframe(self) -> None:
        self.photo_view.set_wireframe_source(self._projected_mesh)

    def _projected_mesh(self) -> np.ndarray | None:
        """The displayed mesh projected on the photo (N,2) px, None without a fit."""
        from faceedit.fit import project

        fit = self.controller.session.fit
        return None if fit is None else project(self.live_mesh.vertices, fit.pose)

    def _on_texture(self, result) -> None:
        if result is None:
            self.mesh_view.set_texture(None, render=False)
            self.mesh_view.set_interior_colors(None)
        else:
            self.mesh_view.set_interior_colors(result.interior_colors)
            self.mesh_view.set_texture(result.texture.image, render=False)
        self.mesh_view.update_later()

    def _on_failed(self, exc: BaseException, action: str) -> None:
        self.status_label.setText(f"Could not {action}.")
        self.dialogs.exception(exc, action)

    def _on_progress(self, text: str, fraction: float) -> None:
        if text:
            self.status_label.setText(text)
        if fraction >= 1.0:  # done ("Ready"): the bar hides with the work; changing its range repaints
            return
        top = 0 if fraction < 0 else 100  # a range change restarts the bar's animation: only when it changes
        if self.progress_bar.maximum() != top:
            self.progress_bar.setRange(0, top)
        if top:
            self.progress_bar.setValue(int(fraction * 100))

    def _on_busy(self, busy: bool) -> None:
        if busy:
            if not self.progress_bar.isVisible():
                self._progress_timer.start()
        else:
            self._progress_timer.stop()
            self.progress_bar.setVisible(False)
        self.cancel_button.setVisible(busy)
        self.cancel_button.setEnabled(busy)
        if not busy and self.controller.session.fit is not None:
            fit = self.controller.session.fit
            s = self.controller.session
            faces = ""
            if len(s.faces) > 1 and s.face_index is not None:
                faces = (f" — face {s.face_index + 1} of {len(s.faces)} "
                         "(click another face's box, or Fit > Fit the Next Detected Face, to fit it)")
            self.status_label.setText(
                f"Fitted ({fit.method}): mean residual {float(np.mean(fit.residuals)):.2f} px, {fit.fit_ms:.0f} ms{faces}")

    def _update_title(self, *_) -> None:
        name = "FaceEdit"
        ctrl = self.controller
        if ctrl is not None:
            if ctrl.project_path is not None:
                doc = Path(ctrl.project_path).name
            elif ctrl.session.image_path is not None:
                doc = Path(ctrl.session.image_path).name
            else:
                doc = None
            if doc:
                star = " *" if ctrl.modified else ""
                name = f"{doc}{star} — FaceEdit"
        self.setWindowTitle(name)

    def _update_actions(self, *_) -> None:
        a = self.actions_by_name
        have_model = self.controller is not None
        s = self.controller.session if have_model else None
        have_image = bool(s is not None and s.image is not None)
        have_lm = bool(s is not None and s.landmarks is not None)
        have_fit = bool(s is not None and s.fit is not None)
        for key in ("open", "open_demo"):
            a[key].setEnabled(have_model)
        self.recent_menu.setEnabled(have_model)
        for key in ("save", "save_as", "import_landmarks", "export_overlay", "detect"):
            a[key].setEnabled(have_image)
        for key in ("export_landmarks", "zoom_face", "lock", "reset_selected", "reset_all"):
            a[key].setEnabled(have_lm)
        a["next_face"].setEnabled(bool(have_lm and len(s.faces) > 1))
        a["more_faces"].setEnabled(bool(have_model and self.controller.can_find_more_faces()))
        for key in ("export_mesh", "reset_expression", "cam_pose", "refit"):
            a[key].setEnabled(have_fit)
        for key in ("zoom_fit", "textured", "smooth", "wireframe3d", "landmarks3d", "interior3d", "cam_front"):
            a[key].setEnabled(have_model)
        for act in self.method_actions.values():
            act.setEnabled(have_model)

    # -- commands from the menus ----------------------------------------------------------------
    def _confirm_discard(self) -> bool:
        """Before the current edits go away (quit, open another file): Save / Discard / Cancel.
        True when it is fine to go on (saved, discarded, or nothing to save)."""
        ctrl = self.controller
        if ctrl is None or not ctrl.modified or ctrl.session.image is None:
            return True
        name = Path(ctrl.project_path or ctrl.session.image_path or "the photo").name
        answer = self.dialogs.unsaved_changes(
            "Unsaved changes", f"{name} has edits that are not saved in a project. Save them before going on?")
        if answer == "save":
            return self.save_project()
        return answer == "discard"

    def open_path(self, path: str | Path) -> bool:
        """Open a photo, a .faceedit project or (for the current photo) a .pts landmark file."""
        path = Path(path)
        if self.controller is None:
            self.dialogs.error("No face model installed",
                               "Import the face model first (File > Import Face Model), then open the photo again.")
            return False
        suffix = path.suffix.lower()
        if suffix in (".pts", ".json") and self.controller.session.image is not None:
            return self.controller.import_landmarks(path)
        if not self._confirm_discard():
            return False
        if suffix == PROJECT_SUFFIX:
            ok = self.controller.open_project(path)
            if ok and self.controller.project_warnings:
                self.dialogs.warning("Project opened with warnings", "\n".join(self.controller.project_warnings))
        else:
            ok = self.controller.open_image(path)
        if ok:
            self.recent.add(path)
            self._camera_set = False
        self._update_actions()
        self._update_title()
        return ok

    def open_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open a photo or project", str(self.last_dir()), OPEN_FILTER)
        if path:
            self.open_path(path)

    def open_demo(self) -> None:
        try:
            from faceedit.demo import demo_image_path

            path = demo_image_path()
        except Exception as exc:  # noqa: BLE001 - reported
            self.dialogs.exception(exc, "find the demo photo")
            return
        self.open_path(path)

    def _fill_recent_menu(self) -> None:
        self.recent_menu.clear()
        paths = self.recent.paths()
        for p in paths:
            act = self.recent_menu.addAction(p.name)
            act.setToolTip(str(p))
            act.setStatusTip(str(p))
            act.triggered.connect(lambda checked=False, p=p: self.open_path(p))
        if not paths:
            self.recent_menu.addAction("(none)").setEnabled(False)
        else:
            self.recent_menu.addSeparator()
            self.recent_menu.addAction("Clear List", self.recent.clear)

    def last_dir(self) -> Path:
        paths = self.recent.paths()
        return paths[0].parent if paths else Path.home()

    def save_project(self) -> bool:
        ctrl = self.controller
        if ctrl.project_path is not None:
            return self.save_project_to(ctrl.project_path)
        return self.save_project_as()

    def save_project_as(self) -> bool:
        path, _ = QFileDialog.getSaveFileName(self, "Save project", str(self.default_project_path()), PROJECT_FILTER)
        return bool(path) and self.save_project_to(path)

    def default_project_path(self) -> Path:
        """Where Save As proposes to save: the project's own path, else beside the photo as
        ``PHOTO.faceedit``; for the demo photo (kept in a hidden cache folder) the user's
        Documents folder."""
        ctrl = self.controller
        if ctrl.project_path is not None:
            return Path(ctrl.project_path)
        image = ctrl.session.image_path
        if image is None:
            return self.last_dir() / f"face{PROJECT_SUFFIX}"
        image = Path(image)
        if _is_demo_photo(image):
            return documents_dir() / f"faceedit-demo{PROJECT_SUFFIX}"
        return image.with_suffix(PROJECT_SUFFIX)

    def save_project_to(self, path: str | Path) -> bool:
        try:
            written = self.controller.save_project(path, self.actions_by_name["embed"].isChecked())
        except (FaceEditError, OSError) as exc:
            self.dialogs.exception(exc, "save the project")
            return False
        self.recent.add(written)
        self.status_label.setText(f"Saved {written}")
        return True

    def import_landmarks_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Import landmarks", str(self.last_dir()),
                                              "Landmark files (*.pts *.json);;All files (*)")
        if path:
            self.controller.import_landmarks(path)

    # landmarks
    def toggle_lock_selected(self) -> None:
        sel = self.photo_view.selected_landmarks()
        if sel:
            s = self.controller.session
            self.controller.set_locked(sel, not bool(s.locked[sel].all()))

    def reset_selected(self) -> None:
        sel = self.photo_view.selected_landmarks()
        if sel:
            self.controller.reset_landmarks(sel)

    def zoom_to_face(self) -> None:
        s = self.controller.session
        if s.landmarks is not None:
            self.photo_view.zoom_to_face(s.landmarks)

    def fit_next_face(self) -> None:
        """Fit the next of the detected faces (in the detector's order, wrapping around)."""
        s = self.controller.session
        if len(s.faces) > 1:
            current = -1 if s.face_index is None else s.face_index
            self.controller.choose_face((current + 1) % len(s.faces))

    def camera_to_pose(self) -> None:
        fit = self.controller.session.fit
        if fit is not None:
            self.mesh_view.reset_camera_to_pose(fit.pose.rotation)

    def cancel_work(self) -> None:
        if self.controller is not None and self.controller.busy:
            self.controller.cancel()
            self.status_label.setText("Cancelled.")
        self.installer.cancel()

    # exports (gui/exports.py) and model import (gui/model_install.py)
    def export_mesh(self):
        return exports.export_mesh(self)

    def export_mesh_to(self, path: str | Path) -> list[Path]:
        return exports.export_mesh_to(self, path)

    def export_landmarks_to(self, path: str | Path) -> Path | None:
        return exports.export_landmarks_to(self, path)

    def export_overlay_to(self, path: str | Path) -> Path | None:
        return exports.export_overlay_to(self, path)

    def import_model_dialog(self, folder: bool = False) -> None:
        self.installer.ask(folder)

    def import_model(self, source: str | Path) -> None:
        """Install the model from ``source`` in the background (faceedit.model.install)."""
        self.installer.install(Path(source))

    def download_model(self) -> None:
        """Download the model upstream and install it, in the background with progress and cancel."""
        self.installer.install(None)

    def about_text(self) -> str:
        """What About says: the version, what FaceEdit does, and this start's steps and times."""
        from faceedit.startup_log import STARTUP

        lines = STARTUP.lines()
        steps = ("\n\nStart-up of this session:\n" + "\n".join(lines)) if lines else ""
        return (f"FaceEdit {__version__}\n\nFits the ICT-FaceKit face model to one photo (adaptive contour "
                "fitting, Hong et al., Sensors 2020) and edits its expression with FACS sliders." + steps)

    def about(self) -> None:
        self.dialogs.info("About FaceEdit", self.about_text())

    def window_image(self) -> np.ndarray:
        """A picture of the whole window -> (H, W, 3) uint8; the 3D view is pasted from its own
        render (an OpenGL view is not always part of a widget grab)."""
        from PySide6.QtCore import QPoint

        arr = exports.qimage_rgb(self.grab().toImage())
        h, w = arr.shape[:2]
        if self.mesh_view is not None and self.mesh_view.isVisible():
            shot = self.mesh_view.screenshot()
            dpr = self.devicePixelRatioF()
            top_left = self.mesh_view.mapTo(self, QPoint(0, 0))
            x0, y0 = int(top_left.x() * dpr), int(top_left.y() * dpr)
            sh, sw = min(shot.shape[0], h - y0), min(shot.shape[1], w - x0)
            arr[y0:y0 + sh, x0:x0 + sw] = shot[:sh, :sw]
        return arr

    def save_window_image(self, path: str | Path) -> Path:
        """Save :meth:`window_image` as a PNG (atomically)."""
        import io as _io

        from PIL import Image

        from faceedit.io.meshes import atomic_write_bytes

        buf = _io.BytesIO()
        Image.fromarray(self.window_image()).save(buf, format="PNG")
        return atomic_write_bytes(Path(path), buf.getvalue())

    # -- drag and drop, closing ----------------------------------------------------------------
    def dragEnterEvent(self, event) -> None:
        if event.mimeData().hasUrls() and any(u.isLocalFile() for u in event.mimeData().urls()):
            event.acceptProposedAction()

    def dropEvent(self, event) -> None:
        files = [u.toLocalFile() for u in event.mimeData().urls() if u.isLocalFile()]
        if files:
            event.acceptProposedAction()
            QTimer.singleShot(0, lambda: self.open_path(files[0]))

    def closeEvent(self, event) -> None:
        if not self._confirm_discard():
            event.ignore()
            return
        self.teardown()
        super().closeEvent(event)

    def teardown(self) -> None:
        """Stop background work and detach from the session (the window is going away)."""
        if self._torn_down:
            return
        self._torn_down = True
        ctrl = self.controller
        if ctrl is not None:
            ctrl.cancel()
            ctrl.runner.wait(20000)
            ctrl.session.changed.disconnect(self._on_session_changed)
            for sig, slot in ((ctrl.failed, self._on_failed), (ctrl.progress, self._on_progress),
                              (ctrl.busyChanged, self._on_busy), (ctrl.textureChanged, self._on_texture),
                              (ctrl.modifiedChanged, self._update_title),
                              (ctrl.undo_stack.indexChanged, self._update_actions),
                              (ctrl.projectPathChanged, self._update_title),
                              (ctrl.imageOpened, self._update_title)):
                try:
                    sig.disconnect(slot)
                except (RuntimeError, TypeError):
                    pass
        for hook in self.teardown_hooks:
            hook()
        self.installer.cancel()
        if self.mesh_view is not None:
            self.mesh_view.close_plotter()

    def showEvent(self, event) -> None:
        super().showEvent(event)
        if self.photo_view is not None and not getattr(self, "_split_done", False):
            QTimer.singleShot(0, self._share_width)

    def _share_width(self) -> None:
        """Split the width between photo and 3D view once, at the first show: half each, but the
        photo at least as wide as its toolbar (so no toggle hides behind the » extension) while
        the 3D view keeps 40 %."""
        self._split_done = True
        total = sum(self.splitter.sizes())
        if total <= 0:
            return
        need = self.photo_view.toolbar.sizeHint().width() + 4
        photo = int(min(max(total / 2, need), total * 0.6))
        self.splitter.setSizes([photo, total - photo])

    def sizeHint(self) -> QSize:
        return QSize(1500, 900)
