"""The editor's controller: owns the :class:`~faceedit.session.Session`, the undo stack and the
background work (detection, fitting, texture projection), and turns user intents into
undoable commands.  Views observe ``session.changed`` and the signals here; they never change
the session themselves.

Fit scheduling: at most one fit runs at a time.  A change of the fit inputs while one runs
marks a pending refit, started with the newest inputs (warm-started from the current fit via
``init=``) as soon as the running one ends.  During a landmark drag, fits are "live" (fewer
rounds and iterations, see ``LIVE_OPTIONS``) and their results are shown even when the drag
has moved on; after the drop a full fit settles.  Fits are remembered per input
(``Session.cached_fit``), so undo/redo shows the earlier fit at once.

The 3D view's texture (the photo projected onto a new fit, ~150-250 ms of CPU) waits while
``defer_texture()`` is true (the window's result docks computing the new fit's image, which the
user waits for), at most ``TEXTURE_DEFER_MS``: on two cores the two used to slow each other down.
A new photo's first fit is the other way round: its worker projects the texture right after the
fit (no round trip through the UI thread) and the fit is shown with its texture, so the 3D view
draws once and the docks, which start on the new fit, do not compete with the projection.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from pathlib import Path
from typing import ClassVar

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoStack

from faceedit.errors import Cancelled, FaceEditError
from faceedit.gui import commands as C
from faceedit.gui.workers import Deferred, Task, TaskRunner
from faceedit.precompute import TEXTURE_TILE
from faceedit.render.atlas import interior_triangles, skin_triangles
from faceedit.startup_log import STARTUP
from faceedit.session import (
    EXPRESSION,
    FIT,
    IMAGE,
    METHOD,
    VIEW,
    Session,
    load_project,
    save_project,
)

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp", ".pgm", ".ppm")


def matching_face_index(faces, box, min_iou: float = 0.3) -> int | None:
    """Index of the face (``.box``) of ``faces`` whose box overlaps ``box`` most (IoU >= ``min_iou``), else None."""
    from faceedit.landmarks.detect import box_iou

    ious = [box_iou(tuple(f.box), tuple(box)) for f in faces]
    if not ious or max(ious) < min_iou:
        return None
    return int(np.argmax(ious))


class TextureResult:
    """A photo projection for one fit: ``texture`` (ProjectedTexture of the skin, tiles 0-1) and
    ``interior_colors`` (N,3) uint8 per-vertex colours for the eyes and mouth."""

    def __init__(self, fit, texture, interior_colors) -> None:
        self.fit = fit
        self.texture = texture
        self.interior_colors = interior_colors


class EditorController(QObject):
    """See the module docstring.  ``model`` is a FaceModel (required for everything but the
    "no model installed" state, where the window does not build a controller)."""

    busyChanged = Signal(bool)
    progress = Signal(str, float)          # status text, fraction (-1: unknown)
    failed = Signal(object, str)           # exception, what was being done ("open the photo")
    warned = Signal(str, str)              # title, text: a warning for the user (e.g. imported landmarks)
    textureChanged = Signal(object)        # TextureResult or None
    imageOpened = Signal(object)           # Path or None
    projectPathChanged = Signal(object)    # Path or None
    idle = Signal()                        # nothing is running any more
    weightDragEnded = Signal()             # an expression slider was released (end_weight_drag)
    modifiedChanged = Signal(bool)         # ``modified`` changed

    TEXTURE_TILE = TEXTURE_TILE  # px per UV tile of the skin texture (faceedit.precompute)
    #: predictions the detected landmarks average (faceedit.landmarks.refine; None = its default)
    detect_variants: int | None = None
    LIVE_OPTIONS: ClassVar[dict] = {"max_rounds": 1, "refit_iter": 12, "max_iter": 60}  # FitOptions while dragging
    TEXTURE_DEFER_MS = 1000.0  # the texture projection waits at most this long for defer_texture()

    def __init__(self, model, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self.session = Session(model.expression_names)
        self.undo_stack = QUndoStack(self)
        self.runner = TaskRunner()
        self.project_path: Path | None = None
        self.texture: TextureResult | None = None
        self._textures: OrderedDict[int, TextureResult] = OrderedDict()
        self._fit_task: Task | None = None
        self._fit_live = False
        self._pending = False
        self._pending_live = False
        self._open_task: Task | None = None
        self._texture_task: Task | None = None
        #: () -> bool: while true, a new fit's texture projection waits (see the module docstring)
        self.defer_texture = None
        self._texture_later = Deferred(self._texture_due,
                                       lambda: self.defer_texture is not None and self.defer_texture(),
                                       self.TEXTURE_DEFER_MS, 10, self)
        self._dragging = False
        self._warm: threading.Thread | None = None
        self._prepare_lock = threading.Lock()
        self._prepared = False
        self._dlib_loaded = False
        self._first_texture_logged = False
        self._skin = skin_triangles(model)
        self._interior = interior_triangles(model)
        self.last_fit_ms = 0.0
        self.project_warnings: list[str] = []
        self.detect_level: int | None = None  # the last detector upsample level run on this photo
        self._cold_pending = False
        self._user_cancel = False
        #: an expression slider moves (set_weight / a merged set_expression) and was not released yet
        self.weight_dragging = False
        self._view_modified = False  # the result docks' options changed since the last save or open
        self.session.changed.connect(self._on_session_changed)
        self.undo_stack.cleanChanged.connect(self._clean_changed)

    # -- state ----------------------------------------------------------------------------
    @property
    def face_boxes(self) -> list:
        """(x0, y0, x1, y1) px of every face the detection found in the photo (the session's)."""
        return [f.box for f in self.session.faces]

    @property
    def busy(self) -> bool:
        return (any(t is not None for t in (self._fit_task, self._open_task, self._texture_task))
                or self._texture_later.pending)

    @property
    def settled(self) -> bool:
        """True when the fit and texture are up to date with the inputs and nothing runs."""
        s = self.session
        return (not self.busy and not self._pending and s.fit is not None and s.cached_fit() is s.fit
                and self.texture is not None and self.texture.fit is s.fit)

    def _notify_busy(self) -> None:
        busy = self.busy
        if not busy and self._user_cancel:
            self._user_cancel = False
            self.progress.emit("Cancelled.", 0.0)
        self.busyChanged.emit(busy)
        if not busy:
            self.idle.emit()

    @property
    def modified(self) -> bool:
        """Something the project saves changed since it was saved or opened: an edit (the undo
        stack is not clean) or a result dock's options (``Session.view_options``: saved in the
        project, not undo steps)."""
        return not self.undo_stack.isClean() or self._view_modified

    def _clean_changed(self, _clean: bool) -> None:
        try:
            self.modifiedChanged.emit(self.modified)
        except RuntimeError:  # the window and its controller are going away
            pass

    def _set_view_modified(self, on: bool) -> None:
        if on != self._view_modified:
            self._view_modified = on
            self.modifiedChanged.emit(self.modified)

    def _on_session_changed(self, kind, detail) -> None:
        if kind == VIEW:
            self._set_view_modified(True)
        if kind == IMAGE:
            self.texture = None
            self._textures.clear()
            self.textureChanged.emit(None)
        elif kind == FIT:
            fit = self.session.fit
            tex = self._textures.get(id(fit)) if fit is not None else None
            if tex is not None and tex.fit is fit:
                self._show_texture(tex)

    # -- start-up ---------------------------------------------------------------------------
    def prepare_engine(self, dlib: bool = True) -> None:
        """Once per controller (thread-safe; call it off the UI thread): the fitter's caches and the
        texture layout (read from the model file when stored, ``faceedit.precompute.prepare_model``;
        a file without current caches is brought up to date), then (``dlib``) dlib's models.  Each
        step's time goes to the start-up log (``faceedit.startup_log.STARTUP``, shown in About).
        The detection task runs it first and a fit without detection the first part, so the first
        photo's fit and texture pay none of it and nothing competes with the detection."""
        state = None
        with self._prepare_lock:
            if not self._prepared:
                from faceedit.precompute import prepare_model

                state = prepare_model(self.model, STARTUP.step)
                self._prepared = True
            if dlib and not self._dlib_loaded:
                from faceedit.errors import FaceEditError
                from faceedit.landmarks.detect import load_models

                try:
                    t = time.perf_counter()
                    load_models()
                    STARTUP.step("dlib models", time.perf_counter() - t)
                    from faceedit.landmarks.detect import convert_models_in_background

                    if convert_models_in_background():  # dlib's slow loader ran: fast next time
                        STARTUP.mark("landmark model conversion started in the background")
                except FaceEditError:
                    pass  # the detection reports it
                self._dlib_loaded = True
        if state not in (None, "stored"):
            from faceedit.precompute import ensure_cached_file

            ensure_cached_file(self.model, STARTUP.mark)

    def warm_up(self) -> threading.Thread:
        """:meth:`prepare_engine` in a background thread (the editor starts it when it opens
        without a photo, so the first one dropped on it is fitted at once)."""
        if self._warm is None:
            def work():
                try:
                    self.prepare_engine()
                except Exception:  # noqa: BLE001 - the detection and the fit build what they need
                    import logging

                    logging.getLogger("faceedit.startup").exception("warm-up failed")

            self._warm = threading.Thread(target=work, name="faceedit-warm-up", daemon=True)
            self._warm.start()
        return self._warm

    # -- opening ----------------------------------------------------------------------------
    def open_image(self, path: str | Path, landmarks: np.ndarray | None = None) -> bool:
        """Load a photo (errors go to ``failed``) and start detection + fit in the background.
        ``landmarks`` (68,2) px skips detection.  Returns False when the photo cannot be read."""
        from faceedit.io.images import load_image

        path = Path(path)
        self.cancel(by_user=False)
        try:
            loaded = load_image(path)
        except Exception as exc:  # noqa: BLE001 - reported to the user
            self.failed.emit(exc, f"open {path.name}")
            return False
        self.undo_stack.clear()
        self._set_view_modified(False)  # a new document (the view options stay as they are)
        self.project_path = None
        self.projectPathChanged.emit(None)
        self.session.set_image(np.ascontiguousarray(loaded.rgb), path)
        self.detect_level = None
        self.imageOpened.emit(path)
        if landmarks is not None:
            self.session.set_detected(landmarks)
            self.inputs_changed()
        else:
            self.detect()
        return True

    def detect(self) -> None:
        """Find the faces in the photo (background; refined landmarks, ``detect_variants``) and edit
        the main one (the largest, or on a new detection of the same photo the one edited before): the
        landmarks still at the previous detection move to the new one, locked landmarks and the ones
        the user moved stay (``Session.set_detected``), also when moved during the detection."""
        s = self.session
        if s.image is None:
            return
        rgb = s.image
        variants = self.detect_variants

        def work(report, should_cancel):
            from faceedit.landmarks.detect import detect_landmarks, refine_face

            report("Finding the face…", -1.0)
            self.prepare_engine()
            det = detect_landmarks(rgb, variants=variants)
            found = det.faces if det.faces else (det.face,)
            # every face refined alike, so a click on another box gets landmarks as good as the first
            found = [f if f.variants == det.variants else refine_face(rgb, f, variants) for f in found]
            return found, det.upsample_tried

        def done(result):
            faces, tried = result
            self._open_task = None
            if self.session.image is rgb:
                self.detect_level = max(tried)
                self.apply_detection(faces)
            self._notify_busy()

        def failed(exc):
            self._open_task = None
            if not isinstance(exc, Cancelled):
                self.failed.emit(exc, "find a face in the photo")
            self.progress.emit("", 0.0)
            self._notify_busy()

        self._open_task = self.runner.start(Task(work, "detection"), done, failed, self.progress.emit)
        self._notify_busy()

    #: the highest detector upsample level "Find More Faces" goes to (level 2 on a 1024 px photo
    #: takes seconds; level 3 is an 8k x 8k search)
    MAX_FIND_LEVEL = 2

    def can_find_more_faces(self) -> bool:
        s = self.session
        return s.image is not None and s.landmarks is not None and (self.detect_level or 0) < self.MAX_FIND_LEVEL

    def find_more_faces(self) -> bool:
        """Search the photo again at the next detector upsample level (background; slower, finds
        smaller and harder faces, and more false ones) and add the faces not found before to
        ``session.faces``.  The face being edited and its landmarks stay as they are; the new boxes
        can be clicked.  False when there is nothing to do (no landmarks, highest level reached)."""
        if not self.can_find_more_faces() or self._open_task is not None:
            return False
        s = self.session
        rgb = s.image
        level = (self.detect_level or 0) + 1

        def work(report, should_cancel):
            from faceedit.landmarks.detect import detect_faces

            report(f"Looking for more faces (detector upsample level {level}, slower)…", -1.0)
            return detect_faces(rgb, upsample=level)

        def done(found):
            self._open_task = None
            cur = self.session
            if cur.image is rgb:
                self.detect_level = level
                known = list(cur.faces)
                new = [f for f in found if matching_face_index(known, f.box) is None]
                cur.set_faces(known + new, cur.face_index)
                self.progress.emit(f"{len(new)} more face{'s' if len(new) != 1 else ''} found at upsample level {level}"
                                   + (": click a box to fit that face." if new else "."), 1.0)
            self._notify_busy()

        def failed(exc):
            self._open_task = None
            if not isinstance(exc, Cancelled):
                self.failed.emit(exc, "look for more faces in the photo")
            self._notify_busy()

        self._open_task = self.runner.start(Task(work, "face search"), done, failed, self.progress.emit)
        self._notify_busy()
        return True

    def apply_detection(self, faces, keep_choice: bool = True) -> None:
        """Take detected faces (``landmarks.detect.Face`` objects, at least one) for the photo shown: with
        ``keep_choice`` the one edited before when a box matches it, else the largest; unlocked
        landmarks move to it.  Not an undo step (like the first detection)."""
        s = self.session
        faces = list(faces)
        index = None
        if keep_choice and s.face_index is not None and s.face_index < len(s.faces):
            index = matching_face_index(faces, s.faces[s.face_index].box)
        if index is None:
            from faceedit.landmarks.detect import main_face

            index = main_face(faces)  # the main subject: the largest face
        s.set_faces(faces, index)
        s.set_detected(faces[index].landmarks)
        self.inputs_changed()

    def choose_face(self, index: int) -> None:
        """Fit another of the detected faces (one undo step); nothing when it is the current one."""
        s = self.session
        index = int(index)
        if s.landmarks is None or not 0 <= index < len(s.faces) or index == s.face_index:
            return
        if self._open_task is not None:
            self._open_task.cancel()
        self.undo_stack.push(C.ChooseFaceCommand(self, index))

    def open_project(self, path: str | Path) -> bool:
        """Replace the session with a saved project; False (and ``failed``) when it cannot be read."""
        path = Path(path)
        self.cancel(by_user=False)
        try:
            loaded, info = load_project(path, self.model.expression_names)
        except Exception as exc:  # noqa: BLE001 - reported to the user
            self.failed.emit(exc, f"open the project {path.name}")
            return False
        self.undo_stack.clear()
        self.session.assign(loaded)
        self._set_view_modified(False)
        self.detect_level = None
        self.project_path = path
        self.projectPathChanged.emit(path)
        self.imageOpened.emit(self.session.image_path)
        for w in info.warnings:
            self.progress.emit(w, -1.0)
        self.project_warnings = info.warnings
        if self.session.landmarks is not None:
            self.inputs_changed()
        elif self.session.image is not None:
            self.detect()
        return True

    def save_project(self, path: str | Path, embed_image: bool | None = None) -> Path:
        """Write the session (raises FaceEditError/OSError for the caller to report)."""
        written = save_project(self.session, path, embed_image)
        self.project_path = written
        self.undo_stack.setClean()
        self._set_view_modified(False)
        self.projectPathChanged.emit(written)
        return written

    # -- fitting -------------------------------------------------------------------------------
    def inputs_changed(self, live: bool = False) -> None:
        """The landmarks or the method changed: show a cached fit or (re)fit in the background."""
        s = self.session
        if s.landmarks is None:
            return
        cached = s.cached_fit()
        if cached is not None:
            if s.fit is not cached:
                s.set_fit(cached, cache=False)
            self._pending = False
            if self._fit_task is not None and not self._dragging:
                self._fit_task.cancel()
            self._ensure_texture()
            self._notify_busy()
            return
        if self._fit_task is not None:
            if not self._dragging and not self._fit_live:
                self._fit_task.cancel()  # its inputs are gone; the pending fit replaces it
            self._pending_live = live if not self._pending else (self._pending_live and live)
            self._pending = True
            return
        self._start_fit(live)

    def refit(self) -> None:
        """Fit again from scratch (no warm start), replacing the remembered fit."""
        s = self.session
        if s.landmarks is None:
            return
        if self._fit_task is not None:
            self._fit_task.cancel()
            self._pending = True
            self._pending_live = False
            self._cold_pending = True
            return
        self._start_fit(False, cold=True)

    def _start_fit(self, live: bool, cold: bool = False) -> None:
        from faceedit.fit import FitOptions, fit_face

        s = self.session
        landmarks = s.landmarks.copy()
        method = s.method
        revision = s.input_revision
        init = None if cold else s.fit
        options = FitOptions(**self.LIVE_OPTIONS) if live else None
        model = self.model
        # a new photo's first fit (nothing of it in the 3D view yet) brings its texture along
        photo = s.image if not live and self.texture is None else None

        def work(report, should_cancel):
            def progress(k, energy):
                report(f"Fitting ({method}): round {k}, energy {energy:.4g}", -1.0)

            if not live:
                report(f"Fitting ({method})…", -1.0)
            self.prepare_engine(dlib=False)
            fit = fit_face(model, landmarks, method, options=options, init=init, progress=progress,
                           should_cancel=should_cancel)
            texture = None
            if photo is not None and not should_cancel():
                try:
                    texture = self._project(model, fit, photo, report)
                except Exception:  # noqa: BLE001 - the texture task runs again and reports it
                    texture = None
            return fit, texture

        def done(out):
            fit, texture = out
            self._fit_task = None
            if texture is not None and self.session.image is photo:
                self._texture_ready(texture)
            self.last_fit_ms = fit.fit_ms
            cur = self.session
            if cur.input_revision == revision:
                cur.set_fit(fit, cache=not live)
                if not live:
                    self._ensure_texture()
            elif self._dragging:
                cur.set_fit(fit, cache=False)  # a drag is on: close to its inputs, show it meanwhile
            self._next_fit()
            self._notify_busy()

        def failed(exc):
            self._fit_task = None
            if not isinstance(exc, Cancelled) and self.session.input_revision == revision:
                self.failed.emit(exc, "fit the face model")
                self.progress.emit("", 0.0)
            self._next_fit()
            self._notify_busy()

        self._fit_live = live
        self._fit_task = self.runner.start(Task(work, "fit"), done, failed, self.progress.emit)
        self._notify_busy()

    def _next_fit(self) -> None:
        cold = self._cold_pending
        self._cold_pending = False
        if self._pending and self.session.landmarks is not None:
            self._pending = False
            if not cold and self.session.cached_fit() is not None:
                self.inputs_changed()
                return
            self._start_fit(self._pending_live and self._dragging, cold=cold)

    def cancel(self, by_user: bool = True) -> None:
        """Cancel detection, fit and texture work (their results are dropped); ``by_user``: say
        "Cancelled." in the status when the work has stopped."""
        self._pending = False
        self._user_cancel = by_user and self.busy
        for t in (self._open_task, self._fit_task, self._texture_task):
            if t is not None:
                t.cancel()
        self._texture_later.cancel()

    # -- texture -------------------------------------------------------------------------------
    def texture_layout(self):
        """The skin's UV texture layout (tiles 0-1; the skin part of the texture atlas)."""
        return self.texture_atlas().part("skin").layout

    def texture_atlas(self):
        """The texture atlas (skin tiles 0-1, eyeballs, mouth) with its mirror map (from the model
        file when stored, else built once: ``faceedit.precompute.texture_atlas``)."""
        from faceedit.precompute import texture_atlas

        return texture_atlas(self.model)

    def _texture_due(self) -> None:
        self._ensure_texture(now=True)
        if not self.busy:  # nothing to project any more (the fit or the photo went)
            self._notify_busy()

    def _ensure_texture(self, now: bool = False) -> None:
        """Project the photo onto the current fit for the 3D view (background), unless it is done
        or remembered; a refit's waits while ``defer_texture()`` (``now``: the wait is over)."""
        fit = self.session.fit
        if fit is None:
            return
        if self.texture is not None and self.texture.fit is fit:
            return
        tex = self._textures.get(id(fit))
        if tex is not None and tex.fit is fit:
            self.texture = tex
            self.textureChanged.emit(tex)
            return
        if self._texture_task is not None:
            if getattr(self._texture_task, "fit", None) is fit:
                return  # already being projected
            self._texture_task.cancel()
            self._texture_task = None
        # a refit's texture waits for the result docks (the 3D view shows the last one meanwhile); a
        # new photo's first texture does not: the 3D view has none of this photo yet
        if not now and self.texture is not None and self.defer_texture is not None and self.defer_texture():
            self._texture_later.request()
            return
        self._texture_later.cancel()
        photo = self.session.image
        model = self.model

        def work(report, should_cancel):
            return self._project(model, fit, photo, report)

        def done(result):
            if self._texture_task is task:
                self._texture_task = None
            self._texture_ready(result)
            self._notify_busy()

        def failed(exc):
            if self._texture_task is task:
                self._texture_task = None
            if not isinstance(exc, Cancelled):
                self.failed.emit(exc, "project the photo onto the mesh")
            self._notify_busy()

        task = Task(work, "texture")
        task.fit = fit
        self._texture_task = task
        self.runner.start(task, done, failed, self.progress.emit)
        self._notify_busy()

    @staticmethod
    def _project(model, fit, photo, report) -> TextureResult:
        """(worker thread) The photo projected onto ``fit`` for the 3D view."""
        from faceedit.fit.export import face_texture

        report("Projecting the photo onto the mesh…", -1.0)
        tex, colors = face_texture(model, fit, photo)
        return TextureResult(fit, tex, colors)

    def _texture_ready(self, result: TextureResult) -> None:
        """Remember a projection; show it when its fit is the current one (or becomes it)."""
        self._textures[id(result.fit)] = result
        while len(self._textures) > 8:
            self._textures.popitem(last=False)
        if self.session.fit is result.fit:
            self._show_texture(result)

    def _show_texture(self, result: TextureResult) -> None:
        self.texture = result
        self.textureChanged.emit(result)
        self.progress.emit("Ready", 1.0)
        if not self._first_texture_logged:
            self._first_texture_logged = True
            STARTUP.mark(f"first photo detected, fitted ({result.fit.fit_ms:.0f} ms) and textured")

    # -- edits (undoable) --------------------------------------------------------------------
    @property
    def dragging(self) -> bool:
        """A landmark drag is on (its fits are live previews; the drop brings the settling fit)."""
        return self._dragging

    def begin_drag(self, index: int) -> bool:
        """A landmark drag starts; False when it is locked (the view must not move it)."""
        s = self.session
        if s.landmarks is None or s.locked[int(index)]:
            return False
        self._dragging = True
        self._drag_start = (int(index), s.landmarks[int(index)].copy())
        return True

    def preview_landmark(self, index: int, xy) -> None:
        """During a drag: move the landmark without an undo step; the fit follows (throttled)."""
        s = self.session
        if s.landmarks is None or s.locked[int(index)]:
            return
        s.move_landmark(int(index), xy)
        self.inputs_changed(live=True)

    def end_drag(self, index: int, xy) -> None:
        """The drop: one undoable move from where the drag started, then a settling fit."""
        index = int(index)
        start = getattr(self, "_drag_start", None)
        self._dragging = False
        s = self.session
        if s.landmarks is None or s.locked[index]:
            return
        old = start[1] if start is not None and start[0] == index else s.landmarks[index].copy()
        new = np.asarray(xy, np.float64).reshape(2)
        if np.allclose(old, new):
            s.move_landmark(index, old)
            self.inputs_changed()
            return
        self.undo_stack.push(C.MoveLandmarksCommand(self, [index], [old], [new]))

    def move_landmarks(self, indices, positions, text: str | None = None) -> None:
        """Move unlocked landmarks ``indices`` (k,) to ``positions`` (k,2) px in one undo step."""
        s = self.session
        if s.landmarks is None:
            return
        idx = [int(i) for i in np.atleast_1d(indices) if not s.locked[int(i)]]
        if not idx:
            return
        pos = np.asarray(positions, np.float64).reshape(-1, 2)
        pos = pos[[k for k, i in enumerate(np.atleast_1d(indices)) if not s.locked[int(i)]]]
        old = s.landmarks[idx].copy()
        if np.allclose(old, pos):
            return
        self.undo_stack.push(C.MoveLandmarksCommand(self, idx, old, pos, text))

    def reset_landmarks(self, indices=None) -> None:
        """Move unlocked landmarks (default all) back to the detected positions."""
        s = self.session
        if s.landmarks is None or s.detected is None:
            return
        idx = np.arange(68) if indices is None else np.atleast_1d(indices)
        text = "Reset landmarks" if indices is None or len(idx) > 1 else f"Reset landmark {int(idx[0])}"
        self.move_landmarks(idx, s.detected[idx], text)

    def set_locked(self, indices, locked: bool) -> None:
        s = self.session
        new = s.locked.copy()
        new[np.atleast_1d(indices).astype(int)] = bool(locked)
        if np.array_equal(new, s.locked):
            return
        n = len(np.atleast_1d(indices))
        what = f"landmark {int(np.atleast_1d(indices)[0])}" if n == 1 else f"{n} landmarks"
        self.undo_stack.push(C.SetLocksCommand(self, s.locked, new, ("Lock " if locked else "Unlock ") + what))

    def toggle_lock(self, index: int) -> None:
        self.set_locked([index], not bool(self.session.locked[int(index)]))

    def set_weight(self, name: str, value: float | None) -> None:
        """Set one expression slider (consecutive moves of one slider merge into one undo step)."""
        s = self.session
        old = s.overrides.get(name)
        if value is not None and old is not None and abs(old - value) < 1e-9:
            return
        self.weight_dragging = True
        self.undo_stack.push(C.SetWeightCommand(self, name, old, value))

    def end_weight_drag(self) -> None:
        """The slider was released: the next move starts a new undo step; views that show a
        preview during the drag hear ``weightDragEnded``."""
        top = self.undo_stack.command(self.undo_stack.index() - 1) if self.undo_stack.index() > 0 else None
        if isinstance(top, (C.SetWeightCommand, C.SetExpressionCommand)):
            top.close()
        self.weight_dragging = False
        self.weightDragEnded.emit()

    def reset_weights(self) -> None:
        """Give every slider back to the fit (and forget the preset or transfer they came from)."""
        s = self.session
        if s.overrides or s.expression_source is not None:
            self.set_expression({}, None, "Reset expression")

    def set_expression(self, overrides: dict, source: dict | None, text: str, merge: str | None = None) -> None:
        """Replace the overrides and their ``Session.expression_source`` in one undo step (``merge``:
        consecutive calls with that key, e.g. an intensity drag, merge until :meth:`end_weight_drag`)."""
        new = (dict(overrides), source)
        if new == self.session.expression_state():
            return
        self.weight_dragging = merge is not None
        self.undo_stack.push(C.SetExpressionCommand(self, self.session.expression_state(), new, text, merge))

    def set_overrides(self, overrides: dict, text: str = "Set expression") -> None:
        """Replace the slider overrides in one undo step (keeping where the expression came from)."""
        self.set_expression(overrides, self.session.expression_source, text)

    def set_method(self, method: str) -> None:
        s = self.session
        if method != s.method:
            self.undo_stack.push(C.SetMethodCommand(self, s.method, method))

    def import_landmarks(self, path: str | Path) -> bool:
        """Read a .pts file for the current photo (undoable when landmarks exist).  Points that
        do not belong to the photo are refused (none inside it) or imported with a ``warned``
        message (some outside, a face box the detector disagrees with)."""
        from faceedit.io.landmark_files import read_landmarks
        from faceedit.landmarks.validate import check_landmarks

        s = self.session
        if s.image is None:
            self.failed.emit(FaceEditError("Open a photo first; the landmarks belong to a photo."), "import landmarks")
            return False
        h, w = s.image.shape[:2]
        try:
            lm = np.asarray(read_landmarks(path), np.float64).reshape(68, 2)
            warnings = check_landmarks(lm, (w, h), self.face_boxes, source=str(path),
                                       photo=f"the photo {Path(s.image_path).name}" if s.image_path else "the photo")
        except Exception as exc:  # noqa: BLE001 - reported
            self.failed.emit(exc, f"import the landmarks {Path(path).name}")
            return False
        if warnings:
            self.warned.emit("Landmarks may not belong to this photo", "\n\n".join(warnings))
        if self._open_task is not None:
            self._open_task.cancel()
        if s.landmarks is None:
            s.set_detected(lm)
            self.inputs_changed()
        else:
            self.undo_stack.push(C.MoveLandmarksCommand(self, np.arange(68), s.landmarks.copy(), lm,
                                                        "Import landmarks"))
        return True

    # -- the mesh shown --------------------------------------------------------------------
    def displayed_vertices(self) -> np.ndarray | None:
        """The mesh as shown (fitted identity, expression with the slider edits) (N,3) cm."""
        fit = self.session.fit
        if fit is None:
            return None
        return self.model.vertices(fit.identity, self.session.expression())

    def wait_settled(self, timeout_s: float = 60.0) -> bool:
        """Process events until :attr:`settled` (scripts and benchmarks; the GUI never blocks).
        False on timeout, or as soon as nothing runs any more without a settled fit (a failure)."""
        from PySide6.QtCore import QCoreApplication

        end = time.monotonic() + timeout_s
        idle_since = None
        while time.monotonic() < end:
            QCoreApplication.processEvents()
            if self.settled:
                return True
            if self.busy or self._pending:
                idle_since = None
            elif idle_since is None:
                idle_since = time.monotonic()
            elif time.monotonic() - idle_since > 0.5:
                return False
            time.sleep(0.002)
        return False


__all__ = ["EXPRESSION", "IMAGE_SUFFIXES", "METHOD", "EditorController", "interior_triangles", "matching_face_index",
           "skin_triangles"]
