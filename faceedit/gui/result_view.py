"""The frontal result view: the fitted face rendered frontal (``faceedit.render.frontalize``),
a dock registered through ``gui/panels.py``, with File > Export > Frontal Image.

It observes the session and never changes it.  After every fit, landmark drag (live fits) and
slider change it asks for a new frontal image; the work runs off the UI thread
(``gui/workers.py``), a newer request cancels an older one, and the filled texture is reused
while only the expression sliders or the view options change (then only the render runs).
Toggles: neutral geometry, background (none/photo), and what to show: the result, the
"filled texels" overlay (red: colour from the mirror side, blue: smooth fill where neither side
was seen) or the photo's confidence (white: seen face-on, black: not seen), so a bad
frontalization shows whether the fit, the visibility or the fill went wrong.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QAction, QImage, QPixmap
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QSizePolicy,
    QVBoxLayout,
    QWidget,
)

from faceedit.errors import Cancelled, FaceEditError
from faceedit.gui.panels import PanelSpec, register_panel
from faceedit.gui.workers import Task
from faceedit.session import EXPRESSION, FIT, IMAGE

SHOW_MODES = (("result", "Result"), ("filled", "Filled texels"), ("confidence", "Photo confidence"))


def diagnostic_image(result, mode: str) -> np.ndarray:
    """What the view shows for ``mode`` -> (h,w,3) uint8: the frontal image on a checkerboard
    (RGBA) or as is; "filled": red over pixels from the mirror side, blue over smooth-filled
    ones; "confidence": the photo's confidence per pixel (grey)."""
    from faceedit.render.fill import MIRROR, SMOOTH

    img = result.image
    if img.shape[2] == 4:
        h, w = img.shape[:2]
        yy, xx = np.mgrid[0:h, 0:w]
        board = np.where(((yy // 16 + xx // 16) % 2)[:, :, None] == 0, 200, 160).astype(np.float32)
        a = img[:, :, 3:4].astype(np.float32) / 255.0
        rgb = (img[:, :, :3] * a + board * (1 - a)).astype(np.uint8)
    else:
        rgb = img.copy()
    if mode == "filled":
        out = rgb.astype(np.float32)
        for c, colour in ((MIRROR, (255, 40, 40)), (SMOOTH, (40, 80, 255))):
            m = result.source == c
            out[m] = 0.45 * out[m] + 0.55 * np.array(colour, np.float32)
        return np.clip(out, 0, 255).astype(np.uint8)
    if mode == "confidence":
        c = (np.clip(result.confidence, 0, 1) * 255).astype(np.uint8)
        out = np.repeat(c[:, :, None], 3, axis=2)
        out[~result.coverage] = (60, 0, 60)
        return out
    return rgb


class ResultView(QWidget):
    """The frontal result dock.  ``resultChanged(FrontalResult)`` fires when a new image is shown;
    ``result`` is the current one (None before the first), computed at ``SIZE`` px; the export
    renders at ``EXPORT_SIZE``."""

    resultChanged = Signal(object)
    exported = Signal(object)  # the Path written by export_to

    SIZE = 384          # shown in the dock (a smaller face tile: faster updates)
    EXPORT_SIZE = 512   # File > Export > Frontal Image
    RESTART_S = 0.15  # a newer request cancels a computation younger than this (else it waits for it)

    def __init__(self, window) -> None:
        super().__init__()
        self.setObjectName("result-view")
        self.window_ = window
        self.controller = window.controller
        self.session = self.controller.session
        self.model = window.model
        self.result = None
        self.error: str | None = None
        self._task: Task | None = None
        self._pending = False
        self._texture = None  # (fit, FilledTexture) reused while the fit stays the same
        self._running_fit = None  # the fit the running task frontalizes
        self._started = 0.0
        lay = QVBoxLayout(self)
        opts = QHBoxLayout()
        self.neutral_box = QCheckBox("Neutral geometry")
        self.neutral_box.setObjectName("frontal-neutral")
        self.background_box = QComboBox()
        self.background_box.setObjectName("frontal-background")
        self.background_box.addItem("No background", "none")
        self.background_box.addItem("Photo background", "photo")
        self.show_box = QComboBox()
        self.show_box.setObjectName("frontal-show")
        for key, text in SHOW_MODES:
            self.show_box.addItem(text, key)
        for wdg in (self.neutral_box, self.background_box, self.show_box):
            opts.addWidget(wdg)
        opts.addStretch(1)
        lay.addLayout(opts)
        self.image_label = QLabel("No fit yet")
        self.image_label.setObjectName("frontal-image")
        self.image_label.setAlignment(Qt.AlignCenter)
        self.image_label.setMinimumSize(256, 256)
        self.image_label.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Expanding)
        lay.addWidget(self.image_label, 1)
        self.info = QLabel("")
        self.info.setObjectName("frontal-info")
        self.info.setWordWrap(True)
        lay.addWidget(self.info)
        self.neutral_box.toggled.connect(lambda _on: self.request())
        self.background_box.currentIndexChanged.connect(lambda _i: self.request())
        self.show_box.currentIndexChanged.connect(lambda _i: self._show())
        # first: a new fit starts the frontal task before the other views redraw (the 3D view's
        # software-GL render holds the UI thread for tens of ms)
        self.session.changed.connect(self._on_session, first=True)
        window.teardown_hooks.append(self._teardown)
        if self.session.fit is not None:
            self.request()

    # -- options --------------------------------------------------------------------------
    @property
    def neutral(self) -> bool:
        return self.neutral_box.isChecked()

    @property
    def background(self) -> str:
        return self.background_box.currentData()

    @property
    def show_mode(self) -> str:
        return self.show_box.currentData()

    # -- updates --------------------------------------------------------------------------
    def _teardown(self) -> None:
        self.session.changed.disconnect(self._on_session)
        if self._task is not None:
            self._task.cancel()

    def _on_session(self, kind, detail) -> None:
        if kind == IMAGE:
            if self._task is not None:
                self._task.cancel()  # its result is for the old photo
            self._pending = False
            self._texture = None
            self.result = None
            self.image_label.setPixmap(QPixmap())
            self.image_label.setText("No fit yet")
        elif kind == FIT:
            # a fit outside a drag (the drop's settling fit, an undo, a method change) supersedes
            # the one being frontalized: restart now instead of finishing a result nobody sees
            self.request(supersede=not self.controller.dragging)
        elif kind == EXPRESSION:
            self.request()

    def request(self, supersede: bool = False) -> None:
        """Compute the frontal image for the current fit and sliders off the UI thread.  While one
        runs, newer requests collapse into one that starts with the newest inputs when it ends
        (so during a landmark drag the view keeps showing results instead of cancelling each);
        ``supersede``: the running one is for inputs that are gone: cancel it and start anew."""
        s = self.session
        if s.fit is None or s.image is None:
            return
        if self._task is not None:
            self._pending = True
            if (supersede and self._running_fit is not s.fit) or time.perf_counter() - self._started < self.RESTART_S:
                self._task.cancel()  # it has barely begun: restart with the newest inputs now
            return
        self._start()

    def _start(self) -> None:
        from faceedit.render.frontalize import frontalize

        s = self.session
        fit, photo, model = s.fit, s.image, self.model
        expression = s.expression()
        texture = self._texture[1] if self._texture is not None and self._texture[0] is fit else None
        neutral, background, size = self.neutral, self.background, self.SIZE
        self._running_fit = fit

        def work(report, should_cancel):
            report("Frontalizing…", -1.0)
            r = frontalize(photo, model, fit, neutral=neutral, size=size, background=background,
                           expression=expression, texture=texture, should_cancel=should_cancel)
            return fit, r

        def done(out):
            self._task = None
            fit_used, r = out
            if self.session.image is not photo:
                return
            self._texture = (fit_used, r.texture)
            self.result = r
            self.error = None
            self._show()
            self.resultChanged.emit(r)
            if self._pending:
                self._pending = False
                self._start()

        def failed(exc):
            self._task = None
            if self._pending:
                self._pending = False
                self._start()
                return
            if isinstance(exc, Cancelled) or self.session.image is not photo:
                return
            self.result = None
            self.error = str(exc) if isinstance(exc, FaceEditError) else f"frontalization failed: {exc}"
            self.image_label.setPixmap(QPixmap())
            self.image_label.setText(self.error)
            self.info.setText("")
            self.resultChanged.emit(None)

        self._started = time.perf_counter()
        self._task = self.controller.runner.start(Task(work, "frontalize"), done, failed)

    @property
    def busy(self) -> bool:
        return self._task is not None

    def _show(self) -> None:
        r = self.result
        if r is None:
            return
        img = np.ascontiguousarray(diagnostic_image(r, self.show_mode))
        h, w = img.shape[:2]
        qimg = QImage(img.data, w, h, 3 * w, QImage.Format_RGB888).copy()
        self.shown_image = img
        pm = QPixmap.fromImage(qimg)
        side = max(64, min(self.image_label.width(), self.image_label.height()))
        self.image_label.setPixmap(pm.scaled(side, side, Qt.KeepAspectRatio, Qt.SmoothTransformation))
        ms = r.work_ms
        text = f"{100 * r.filled_fraction:.0f}% of the face from the mirror side · {ms:.0f} ms"
        if r.warnings:
            text += " · " + "; ".join(r.warnings)
        self.info.setText(text)

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        self._show()

    # -- export ---------------------------------------------------------------------------
    def export_dialog(self) -> None:
        s = self.session
        stem = Path(s.image_path).stem if s.image_path else "face"
        start = Path(s.image_path).parent if s.image_path else Path.home()
        path, _ = QFileDialog.getSaveFileName(self, "Export frontal image", str(start / f"{stem}_frontal.png"),
                                              "PNG image (*.png);;JPEG image (*.jpg)")
        if path:
            self.export_to(path)

    def export_to(self, path: str | Path):
        """Write the frontal image at ``EXPORT_SIZE`` px (RGBA PNG, or RGB for a photo background;
        atomic), computed off the UI thread with the view's options; ``exported(Path)`` fires when
        it is written.  Returns the Task (None when there is nothing to export)."""
        from faceedit.io.images import save_image
        from faceedit.render.frontalize import frontalize

        path = Path(path)
        s = self.session
        if self.result is None or s.fit is None:
            self.window_.dialogs.warning("Nothing to export", self.error or "There is no frontal image yet: open a photo first.")
            return None
        if self.background == "none" and path.suffix.lower() in (".jpg", ".jpeg"):
            path = path.with_suffix(".png")
        if path.suffix.lower() not in (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".webp"):
            path = path.with_suffix(".png")
        fit, photo, model, expression = s.fit, s.image, self.model, s.expression()
        neutral, background, size = self.neutral, self.background, self.EXPORT_SIZE

        def work(report, should_cancel):
            report("Exporting the frontal image…", -1.0)
            r = frontalize(photo, model, fit, neutral=neutral, size=size, background=background,
                           expression=expression, should_cancel=should_cancel)
            return save_image(path, r.image)

        def done(written):
            self.window_.status_label.setText(f"Exported {written}")
            self.exported.emit(Path(written))

        def failed(exc):
            if not isinstance(exc, Cancelled):
                self.window_.dialogs.exception(exc, "export the frontal image")

        return self.controller.runner.start(Task(work, "export frontal image"), done, failed)


def _make_result_view(window) -> ResultView:
    view = ResultView(window)
    window.result_view = view
    _add_export_action(window, view)
    return view


def _add_export_action(window, view: ResultView) -> None:
    """File > Export > Frontal Image…, next to the other exports (found through their action)."""
    anchor = getattr(window, "actions_by_name", {}).get("export_overlay")
    act = QAction("&Frontal Image…", window)
    act.setObjectName("export_frontal")
    act.triggered.connect(view.export_dialog)
    menus = [m for m in (anchor.associatedObjects() if anchor is not None else []) if hasattr(m, "addAction")]
    if menus:
        menus[0].addAction(act)
    window.actions_by_name["export_frontal"] = act


register_panel(PanelSpec("frontal", "Frontal result", _make_result_view, Qt.RightDockWidgetArea, True, 30))
