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
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QCheckBox, QComboBox

from faceedit.errors import Cancelled, FaceEditError
from faceedit.gui.image_dock import ImageDock, add_export_action, export_image, export_path
from faceedit.gui.panels import PanelSpec, register_panel
from faceedit.gui.workers import Task
from faceedit.session import EXPRESSION, FIT, IMAGE, VIEW

OPTIONS_KEY = "frontal"  # this dock's entry in Session.view_options (saved in the project)
SHOW_MODES = (("result", "Result"), ("filled", "Filled texels"), ("confidence", "Photo confidence"))


_BOARDS: dict = {}


def _checkerboard(shape: tuple[int, int]) -> np.ndarray:
    """(h,w,3) uint8 grey checkerboard of 16 px squares behind transparent pixels (made once per size)."""
    board = _BOARDS.get(shape)
    if board is None:
        h, w = shape
        yy, xx = np.mgrid[0:h, 0:w]
        board = np.repeat(np.where((yy // 16 + xx // 16) % 2 == 0, 200, 160).astype(np.uint8)[:, :, None], 3, axis=2)
        _BOARDS.clear()
        _BOARDS[shape] = board
    return board


def diagnostic_image(result, mode: str) -> np.ndarray:
    """What the view shows for ``mode`` -> (h,w,3) uint8: the frontal image on a checkerboard
    (RGBA) or as is; "filled": red over pixels from the mirror side, blue over smooth-filled
    ones; "confidence": the photo's confidence per pixel (grey)."""
    from faceedit.render.fill import MIRROR, SMOOTH

    img = result.image
    if img.shape[2] == 4:
        import cv2

        a = img[:, :, 3]
        board = _checkerboard(img.shape[:2])
        rgb = board.copy()
        cv2.copyTo(np.ascontiguousarray(img[:, :, :3]), (a == 255).view(np.uint8), rgb)
        part = (a > 0) & (a < 255)  # the coverage's soft edge only: blended
        if part.any():
            w = a[part].astype(np.float32)[:, None] / 255.0
            rgb[part] = (img[part][:, :3] * w + board[part] * (1 - w)).astype(np.uint8)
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


class ResultView(ImageDock):
    """The frontal result dock.  ``resultChanged(FrontalResult)`` fires when a new image is shown;
    ``result`` is the current one (None before the first), computed at ``SIZE`` px; the export
    renders at ``EXPORT_SIZE``.  ``last_phases`` of the last image shown, ms: "wait" (the request
    to the worker starting), "work" (the worker's wall time; "work_cpu" its thread's CPU),
    "deliver" (its end to the image shown)."""

    SIZE = 384          # shown in the dock (a smaller face tile: faster updates)
    EXPORT_SIZE = 512   # File > Export > Frontal Image
    RESTART_S = 0.15  # a newer request cancels a computation younger than this (else it waits for it)

    def __init__(self, window) -> None:
        super().__init__(window, "result-view", "frontal")
        self._task: Task | None = None
        self._pending = False
        self._texture = None  # (fit, FilledTexture) reused while the fit stays the same
        self._running_fit = None  # the fit the running task frontalizes
        self._started = 0.0
        self._requested_at = None  # when the inputs of the next image changed (for last_phases)
        self.last_phases: dict[str, float] = {}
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
        self.add_options(self.neutral_box, self.background_box, self.show_box)
        self._show_options(self.session.view_options.get(OPTIONS_KEY))
        self.neutral_box.toggled.connect(lambda _on: self._options_changed(True))
        self.background_box.currentIndexChanged.connect(lambda _i: self._options_changed(True))
        self.show_box.currentIndexChanged.connect(lambda _i: self._options_changed(False))
        # after the window's own views: the photo overlays are drawn at once (~10 ms), then the
        # worker starts and the UI thread stays idle until its image is shown (the 3D view's redraw
        # and texture wait for it: MainWindow.foreground_work); starting it first made it share
        # the interpreter lock with those repaints, several times slower
        self.session.changed.connect(self._on_session)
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

    @property
    def options(self) -> dict:
        """The options as saved in ``Session.view_options[OPTIONS_KEY]``."""
        return {"neutral": self.neutral, "background": self.background, "show": self.show_mode}

    def _show_options(self, saved) -> None:
        """Put the widgets where saved options say (anything unknown keeps the widget's value)."""
        saved = saved if isinstance(saved, dict) else {}
        for w in (self.neutral_box, self.background_box, self.show_box):
            w.blockSignals(True)
        if isinstance(saved.get("neutral"), bool):
            self.neutral_box.setChecked(saved["neutral"])
        for box, key in ((self.background_box, "background"), (self.show_box, "show")):
            i = box.findData(saved.get(key)) if isinstance(saved.get(key), str) else -1
            if i >= 0:
                box.setCurrentIndex(i)
        for w in (self.neutral_box, self.background_box, self.show_box):
            w.blockSignals(False)

    def _options_changed(self, render: bool) -> None:
        self.session.set_view_options({**self.session.view_options, OPTIONS_KEY: self.options})
        if render:
            self.request()
        else:
            self._show()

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
            self.show_message("No fit yet")
        elif kind == FIT:
            # a fit outside a drag (the drop's settling fit, an undo, a method change) supersedes
            # the one being frontalized: restart now instead of finishing a result nobody sees
            self.request(supersede=not self.controller.dragging)
        elif kind == EXPRESSION:
            self.request()
        elif kind == VIEW and self.session.view_options.get(OPTIONS_KEY) != self.options:
            before = self.options
            self._show_options(self.session.view_options.get(OPTIONS_KEY))
            if (before["neutral"], before["background"]) != (self.neutral, self.background):
                self.request()
            else:
                self._show()

    def request(self, supersede: bool = False) -> None:
        """Compute the frontal image for the current fit and sliders off the UI thread.  While one
        runs, newer requests collapse into one that starts with the newest inputs when it ends
        (so during a landmark drag the view keeps showing results instead of cancelling each);
        ``supersede``: the running one is for inputs that are gone: cancel it and start anew."""
        s = self.session
        if s.fit is None or s.image is None:
            return
        if self.skip_hidden():  # a closed dock or a tab behind another: catch up when shown
            return
        self.show_pending("Frontalizing…")
        if self._requested_at is None:
            self._requested_at = time.perf_counter()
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
        requested_at, self._requested_at = self._requested_at or time.perf_counter(), None
        phases: dict[str, float] = {}

        def work(report, should_cancel):
            phases["start"], cpu = time.perf_counter(), time.thread_time()
            report("Frontalizing…", -1.0)
            r = frontalize(photo, model, fit, neutral=neutral, size=size, background=background,
                           expression=expression, texture=texture, should_cancel=should_cancel)
            phases["end"], phases["cpu"] = time.perf_counter(), (time.thread_time() - cpu) * 1000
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
            now = time.perf_counter()
            self.last_phases = {"wait": (phases["start"] - requested_at) * 1000,
                                "work": (phases["end"] - phases["start"]) * 1000, "work_cpu": phases["cpu"],
                                "deliver": (now - phases["end"]) * 1000}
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
            self.show_message(str(exc) if isinstance(exc, FaceEditError) else f"frontalization failed: {exc}", error=True)

        self._started = time.perf_counter()
        self._task = self.controller.runner.start(Task(work, "frontalize"), done, failed)

    @property
    def busy(self) -> bool:
        return self._task is not None

    def _show(self) -> None:
        r = self.result
        if r is None:
            return
        self.show_pixels(diagnostic_image(r, self.show_mode), square=True)
        ms = r.work_ms
        text = f"{100 * r.filled_fraction:.0f}% of the face from the mirror side · {ms:.0f} ms"
        if r.warnings:
            text += " · " + "; ".join(r.warnings)
        self.info.setText(text)

    def catch_up(self) -> None:
        self.request()

    # -- export ---------------------------------------------------------------------------
    def export_dialog(self) -> None:
        path = self.ask_export_path("Export frontal image", "_frontal.png", "PNG image (*.png);;JPEG image (*.jpg)")
        if path:
            self.export_to(path)

    def export_to(self, path: str | Path):
        """Write the frontal image at ``EXPORT_SIZE`` px (RGBA PNG, or RGB for a photo background;
        atomic), computed off the UI thread with the view's options; ``exported(Path)`` fires when
        it is written.  Returns the Task (None when there is nothing to export)."""
        from faceedit.render.frontalize import frontalize

        path = Path(path)
        s = self.session
        if self.result is None or s.fit is None:
            self.window_.dialogs.warning("Nothing to export", self.error or "There is no frontal image yet: open a photo first.")
            return None
        path = export_path(path, alpha=self.background == "none")
        fit, photo, model, expression = s.fit, s.image, self.model, s.expression()
        neutral, background, size = self.neutral, self.background, self.EXPORT_SIZE

        def render(should_cancel):
            return frontalize(photo, model, fit, neutral=neutral, size=size, background=background,
                              expression=expression, should_cancel=should_cancel).image

        return export_image(self, path, render, "frontal image")


def _make_result_view(window) -> ResultView:
    view = ResultView(window)
    window.result_view = view
    add_export_action(window, "export_frontal", "&Frontal Image…", view.export_dialog)
    return view


register_panel(PanelSpec("frontal", "Frontal result", _make_result_view, Qt.RightDockWidgetArea, True, 30))
