"""The result view: the PHOTO with the edited expression (``faceedit.expression.synthesize``), a
dock registered through ``gui/panels.py``, with File > Export > Result Image.

It observes the session and never changes the face (its options go to ``Session.view_options``
under ``"synthesis"``, saved in the project).  After every fit and expression change it asks for a
new image off the UI thread (``gui/workers.LatestTask``: a newer request cancels an older one that
barely began, else starts when it ends).  While an expression slider is held
(``controller.weight_dragging``) it renders ``quality="preview"``; on release
(``controller.weightDragEnded``), or ``FULL_AFTER_MS`` after the last preview, at full quality.
Requests made in one event-loop pass go as one (a click on a slider, move and release, is one
full-quality synthesis, not a preview cancelled by it).
The ``SynthesisCache`` of the (photo, fit) is reused, so a slider move only re-renders.  Only a
shown dock computes (a closed one, or a tab behind another, catches up when shown).

Options: the photo's own pose or frontal; after / before / split (before on the left of the split
line, after on the right); zoom to the face.  ``texture_hook`` (None) is passed to ``synthesize``
(where wrinkles plug in).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PySide6.QtCore import QCoreApplication, QEvent, Qt, QTimer
from PySide6.QtWidgets import QCheckBox, QComboBox, QSlider

from faceedit.errors import Cancelled, FaceEditError
from faceedit.gui.image_dock import ImageDock, add_export_action, export_image, export_path
from faceedit.gui.panels import PanelSpec, register_panel
from faceedit.gui.workers import LatestTask, Task
from faceedit.session import EXPRESSION, FIT, IMAGE, VIEW

MODES = (("photo", "Photo pose"), ("frontal", "Frontal"))
COMPARE = (("after", "After"), ("before", "Before"), ("split", "Split"))
DEFAULTS = {"mode": "photo", "compare": "after", "split": 0.5, "zoom": True}
OPTIONS_KEY = "synthesis"  # this view's entry in Session.view_options
_SEND = QEvent.Type(QEvent.registerEventType())  # the posted "send the request" of SynthesisView.request


def view_options(saved) -> dict:
    """The view's options from ``Session.view_options[OPTIONS_KEY]`` (anything unknown or of the
    wrong type falls back to ``DEFAULTS``)."""
    saved = saved if isinstance(saved, dict) else {}
    out = dict(DEFAULTS)
    if saved.get("mode") in dict(MODES):
        out["mode"] = saved["mode"]
    if saved.get("compare") in dict(COMPARE):
        out["compare"] = saved["compare"]
    split = saved.get("split")
    if isinstance(split, (int, float)) and not isinstance(split, bool) and 0.0 <= split <= 1.0:
        out["split"] = float(split)
    if isinstance(saved.get("zoom"), bool):
        out["zoom"] = saved["zoom"]
    return out


def face_crop(landmarks: np.ndarray, shape: tuple[int, int], margin: float = 0.45) -> tuple[int, int, int, int]:
    """A square (x0, y0, x1, y1) px around 68 landmarks (N,2) px, ``margin`` of their size added on
    each side (forehead, chin), clipped to an image of ``shape`` (h, w)."""
    lo, hi = landmarks.min(axis=0), landmarks.max(axis=0)
    c = (lo + hi) / 2
    half = max(hi - lo) * (0.5 + margin)
    h, w = shape
    x0, y0 = int(max(0, np.floor(c[0] - half))), int(max(0, np.floor(c[1] - half)))
    x1, y1 = int(min(w, np.ceil(c[0] + half))), int(min(h, np.ceil(c[1] + half)))
    return x0, y0, max(x1, x0 + 1), max(y1, y0 + 1)


def compose(before: np.ndarray, after: np.ndarray, compare: str, split: float) -> np.ndarray:
    """What the view shows -> (H,W,3) uint8: ``after``, ``before`` or a split (before left of
    ``split`` (fraction of the width), after right of it, a 2 px white line between)."""
    if compare == "before":
        return before
    if compare != "split":
        return after
    out = after.copy()
    x = int(round(split * after.shape[1]))
    out[:, :x] = before[:, :x]
    out[:, max(0, x - 1):x + 1] = 255
    return out


class SynthesisView(ImageDock):
    """The result dock.  ``resultChanged(SynthesisResult)`` fires when a new image is shown
    (``result``, its ``quality`` in ``shown_quality``, request-to-shown time in ``last_update_ms``;
    ``last_phases`` {"wait": request to the worker starting, "work": the worker's synthesis (wall;
    "work_cpu" its thread's CPU), "deliver": its end to the image shown} ms)."""

    FRONTAL_SIZE = 512    # the frontal synthesis shown and exported
    FULL_AFTER_MS = 250   # a preview not followed by a release is redone at full quality after this
    RESTART_S = 0.15

    def __init__(self, window) -> None:
        super().__init__(window, "synthesis-view", "synthesis")
        self.texture_hook = None
        self.before = None          # (key, image) of the "before" side for the current fit and mode
        self.shown_quality: str | None = None
        self.last_update_ms = float("nan")
        self.last_phases: dict[str, float] = {}
        self._cache = None          # (fit, SynthesisCache): reused while only the weights change
        self._latest = LatestTask(self.RESTART_S)
        self._requested_at = 0.0
        # requests wait for the end of the slot that made them, then go as one: a posted event (at
        # normal priority, so it runs before the repaints this pass asked for, which Qt posts at low
        # priority; a 0 ms timer ran after them and started the worker ~30 ms later)
        self._posted = False
        self._asked = ("full", False)
        self._full_timer = QTimer(self)
        self._full_timer.setSingleShot(True)
        self._full_timer.timeout.connect(lambda: self.request("full"))
        self.mode_box = self._combo("synthesis-mode", MODES)
        self.compare_box = self._combo("synthesis-compare", COMPARE)
        self.split_slider = QSlider(Qt.Horizontal)
        self.split_slider.setObjectName("synthesis-split")
        self.split_slider.setRange(0, 100)
        self.split_slider.setToolTip("Where the split line is: before on its left, after on its right")
        self.zoom_box = QCheckBox("Zoom to face")
        self.zoom_box.setObjectName("synthesis-zoom")
        self.add_options(self.mode_box, self.compare_box, self.split_slider, self.zoom_box)
        self._show_options(view_options(self.session.view_options.get(OPTIONS_KEY)))
        self.mode_box.currentIndexChanged.connect(lambda _i: self._options_changed(render=True))
        for sig in (self.compare_box.currentIndexChanged, self.split_slider.valueChanged, self.zoom_box.toggled):
            sig.connect(lambda *_: self._options_changed(render=False))
        self.session.changed.connect(self._on_session)
        self.controller.weightDragEnded.connect(self._drag_ended)
        window.teardown_hooks.append(self._teardown)
        if self.session.fit is not None:
            self.request()

    def _combo(self, name, items) -> QComboBox:
        box = QComboBox()
        box.setObjectName(name)
        for key, text in items:
            box.addItem(text, key)
        return box

    # -- options ----------------------------------------------------------------------------
    @property
    def options(self) -> dict:
        return {"mode": self.mode_box.currentData(), "compare": self.compare_box.currentData(),
                "split": self.split_slider.value() / 100.0, "zoom": self.zoom_box.isChecked()}

    @property
    def frontal(self) -> bool:
        return self.mode_box.currentData() == "frontal"

    def _show_options(self, opts: dict) -> None:
        widgets = (self.mode_box, self.compare_box, self.split_slider, self.zoom_box)
        for w in widgets:
            w.blockSignals(True)
        self.mode_box.setCurrentIndex(self.mode_box.findData(opts["mode"]))
        self.compare_box.setCurrentIndex(self.compare_box.findData(opts["compare"]))
        self.split_slider.setValue(int(round(100 * opts["split"])))
        self.zoom_box.setChecked(opts["zoom"])
        for w in widgets:
            w.blockSignals(False)
        self.split_slider.setVisible(opts["compare"] == "split")

    def _options_changed(self, render: bool) -> None:
        opts = self.options
        self.split_slider.setVisible(opts["compare"] == "split")
        self.session.set_view_options({**self.session.view_options, OPTIONS_KEY: opts})
        if render:
            self.request("full", supersede=True)
        else:
            self._show()

    # -- updates ----------------------------------------------------------------------------
    def _teardown(self) -> None:
        self.session.changed.disconnect(self._on_session)
        self._full_timer.stop()
        self._posted = False
        self._latest.cancel()

    def _on_session(self, kind, detail) -> None:
        if kind == IMAGE:
            self._posted = False
            self._latest.cancel()
            self._cache = None
            self.before = None
            self.show_message("No fit yet")
        elif kind == FIT:
            self.request(supersede=not self.controller.dragging)
        elif kind == EXPRESSION:
            self.request()
        elif kind == VIEW:
            opts = view_options(self.session.view_options.get(OPTIONS_KEY))
            if opts != self.options:
                mode_changed = opts["mode"] != self.options["mode"]
                self._show_options(opts)
                if mode_changed:
                    self.request("full", supersede=True)
                else:
                    self._show()

    def _drag_ended(self) -> None:
        if self.shown_quality == "preview" or self.busy:
            self.request("full", supersede=True)

    def request(self, quality: str | None = None, supersede: bool = False) -> None:
        """Synthesize the current fit and expression off the UI thread (``quality`` default: preview
        while an expression slider is held, else full)."""
        s = self.session
        if s.fit is None or s.image is None:
            return
        if self.skip_hidden():  # a closed dock or a tab behind another: catch up when shown
            return
        self.show_pending("Synthesizing the expression…")
        if quality is None:
            quality = "preview" if self.controller.weight_dragging else "full"
        self._full_timer.stop()
        if not self._posted:
            self._requested_at = time.perf_counter()
            self._asked = (quality, supersede)
            self._posted = True
            QCoreApplication.postEvent(self, QEvent(_SEND))
        else:  # several requests in one event-loop pass (a click: move and release) make one
            self._asked = ("full" if "full" in (quality, self._asked[0]) else "preview", supersede or self._asked[1])

    def customEvent(self, event) -> None:  # noqa: N802 - Qt API
        if event.type() == _SEND:
            self._send()
        else:
            super().customEvent(event)

    def _send(self) -> None:
        if not self._posted:  # withdrawn (a new photo, the window closing)
            return
        self._posted = False
        quality, supersede = self._asked
        self._latest.request(lambda: self._start(quality), supersede)

    def _cache_for(self, fit):
        """The SynthesisCache of ``fit`` (None before its first synthesis)."""
        return self._cache[1] if self._cache is not None and self._cache[0] is fit else None

    def _start(self, quality: str) -> Task:
        from faceedit.expression.synthesize import synthesize

        s = self.session
        fit, photo, model = s.fit, s.image, self.model
        expression, fitted = s.expression(), s.fitted_expression()
        frontal, size, hook = self.frontal, self.FRONTAL_SIZE, self.texture_hook
        cache = self._cache_for(fit)
        before_key = (id(fit), frontal, photo.shape)
        need_before = frontal and (self.before is None or self.before[0] != before_key)
        requested_at = self._requested_at
        phases: dict[str, float] = {}

        def work(report, should_cancel):
            phases["start"], cpu = time.perf_counter(), time.thread_time()
            report("Synthesizing the expression…", -1.0)
            r = synthesize(photo, model, fit, expression, frontal=frontal, size=size, cache=cache, quality=quality,
                           texture_hook=hook, cancel=should_cancel)
            before = None
            if need_before:
                before = synthesize(photo, model, fit, fitted, frontal=True, size=size, cache=r.cache,
                                    quality="full", texture_hook=hook, cancel=should_cancel).image
            phases["end"], phases["cpu"] = time.perf_counter(), (time.thread_time() - cpu) * 1000
            return r, before

        def done(out):
            started = self._latest.ended()
            r, before = out
            if self.session.image is not photo:
                return
            self._cache = (fit, r.cache)
            if before is not None:
                self.before = (before_key, before)
            self.result = r
            self.shown_quality = quality
            self.error = None
            self._show()
            now = time.perf_counter()
            self.last_update_ms = (now - requested_at) * 1000
            self._show_info()  # with this request's time to show (the image itself is on screen already)
            self.last_phases = {"wait": (phases["start"] - requested_at) * 1000,
                                "work": (phases["end"] - phases["start"]) * 1000, "work_cpu": phases["cpu"],
                                "deliver": (now - phases["end"]) * 1000}
            self.resultChanged.emit(r)
            if quality == "preview" and not started:
                self._full_timer.start(self.FULL_AFTER_MS)

        def failed(exc):
            if self._latest.ended() or isinstance(exc, Cancelled) or self.session.image is not photo:
                return
            self.show_message(str(exc) if isinstance(exc, FaceEditError) else f"synthesis failed: {exc}", error=True)

        return self.controller.runner.start(Task(work, "synthesize"), done, failed)

    @property
    def busy(self) -> bool:
        return self._latest.busy or self._posted

    # -- display ----------------------------------------------------------------------------
    def before_image(self) -> np.ndarray | None:
        """The "before" side: the photo (photo pose) or the frontal synthesis of the fitted expression."""
        if not self.frontal:
            return self.session.image
        return None if self.before is None else self.before[1]

    def displayed(self) -> np.ndarray | None:
        """The pixels the view shows (before the scaling to the label) -> (h,w,3) uint8."""
        r = self.result
        if r is None:
            return None
        after = r.image[:, :, :3]
        before = self.before_image()
        if before is None or before.shape[:2] != after.shape[:2]:
            before = after
        opts = self.options
        img = compose(before, after, opts["compare"], opts["split"])
        if opts["zoom"] and not self.frontal and self.session.fit is not None:
            x0, y0, x1, y1 = face_crop(np.asarray(self.session.fit.landmarks_2d), img.shape[:2])
            img = img[y0:y1, x0:x1]
        return np.ascontiguousarray(img)

    def _show(self) -> None:
        img = self.displayed()
        if img is None:
            return
        self.show_pixels(img)
        self._show_info()

    def _show_info(self) -> None:
        """The info line: quality, the synthesis's time, the last request's time to show (once known),
        warnings and the held sliders."""
        r = self.result
        total = sum(r.timings.values()) if r.timings else float("nan")
        text = f"{self.shown_quality} · {total:.0f} ms synthesis"
        if np.isfinite(self.last_update_ms):
            text += f" · {self.last_update_ms:.0f} ms to show"
        if r.warnings:
            text += " · " + "; ".join(r.warnings)
        held = self.held_text()
        if held:
            text += " · " + held
        self.info.setText(text)

    def held_text(self, most: int = 4) -> str:
        """What the info line says of sliders set below the person's own level (``held_weights``:
        the photo keeps at least that much of them), "" when none is."""
        from faceedit.expression.synthesize import held_weights

        fit = self.session.fit
        if fit is None:
            return ""
        held = held_weights(self.model, fit, self.session.expression())
        if not held:
            return ""
        names = ", ".join(f"{n} {v:.2f}" for n, v in list(held.items())[:most])
        more = f" and {len(held) - most} more" if len(held) > most else ""
        return f"kept at this face's own level: {names}{more} (the photo keeps at least this much)"

    def catch_up(self) -> None:
        self.request("full")

    # -- export -----------------------------------------------------------------------------
    def export_dialog(self) -> None:
        path = self.ask_export_path("Export result image", "_result.png",
                                    "PNG image (*.png);;JPEG image (*.jpg);;TIFF image (*.tif);;WebP image (*.webp)")
        if path:
            self.export_to(path)

    def export_to(self, path: str | Path) -> Task | None:
        """Write the synthesized image (full quality; the whole photo in the photo's pose, or the
        frontal image; neither split nor zoomed) atomically (``faceedit.io.images.save_image``),
        off the UI thread; ``exported(Path)`` fires when written.  None when there is nothing yet."""
        from faceedit.expression.synthesize import synthesize

        path = Path(path)
        s = self.session
        if self.result is None or s.fit is None:
            self.window_.dialogs.warning("Nothing to export", self.error or "There is no result image yet: open a photo first.")
            return None
        path = export_path(path)
        fit, photo, model, expression = s.fit, s.image, self.model, s.expression()
        frontal, size, hook = self.frontal, self.FRONTAL_SIZE, self.texture_hook
        cache = self._cache_for(fit)

        def render(should_cancel):
            r = synthesize(photo, model, fit, expression, frontal=frontal, size=size, cache=cache, quality="full",
                           texture_hook=hook, cancel=should_cancel)
            return np.ascontiguousarray(r.image[:, :, :3])

        return export_image(self, path, render, "result image")


def _make_synthesis_view(window) -> SynthesisView:
    view = SynthesisView(window)
    window.synthesis_view = view
    add_export_action(window, "export_result", "&Result Image…", view.export_dialog)
    return view


register_panel(PanelSpec("synthesis", "Result", _make_synthesis_view, Qt.RightDockWidgetArea, True, 25))

__all__ = ["SynthesisView", "compose", "face_crop", "view_options"]
