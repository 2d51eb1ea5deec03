"""What the result docks share (the frontal result, ``gui/result_view.py``, and the synthesized
photo, ``gui/synthesis_view.py``): a row of options over an image scaled to the dock and an info
line, computing only while shown (``panels.ShownOnly``), and their File > Export entries written
off the UI thread."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QAction, QImage, QPixmap
from PySide6.QtWidgets import QFileDialog, QHBoxLayout, QLabel, QSizePolicy, QVBoxLayout, QWidget

from faceedit.errors import Cancelled
from faceedit.gui.panels import ShownOnly
from faceedit.gui.workers import Task


class ImageDock(ShownOnly, QWidget):
    """``resultChanged(result)`` when a new image is shown (None after an error), ``exported(Path)``
    when an export is written.  ``image_label``, ``info``; ``shown_image`` the (h,w,3) uint8 shown
    before scaling.  Subclasses add their options (:meth:`add_options`) and implement ``_show``."""

    resultChanged = Signal(object)
    exported = Signal(object)

    def __init__(self, window, name: str, prefix: str) -> None:
        super().__init__()
        self.setObjectName(name)
        self.window_ = window
        self.controller = window.controller
        self.session = self.controller.session
        self.model = window.model
        self.result = None
        self.error: str | None = None
        self.shown_image: np.ndarray | None = None
        lay = QVBoxLayout(self)
        self._options = QHBoxLayout()
        self._options.addStretch(1)
        lay.addLayout(self._options)
        self.image_label = QLabel("No fit yet")
        self.image_label.setObjectName(f"{prefix}-image")
        self.image_label.setAlignment(Qt.AlignCenter)
        self.image_label.setMinimumSize(256, 256)
        self.image_label.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Expanding)
        lay.addWidget(self.image_label, 1)
        # the 3D view's redraw and texture wait while this dock computes (MainWindow.foreground_work)
        getattr(window, "foreground_work", []).append(lambda: self.busy)
        self.info = QLabel("")
        self.info.setObjectName(f"{prefix}-info")
        self.info.setWordWrap(True)
        lay.addWidget(self.info)

    def add_options(self, *widgets: QWidget) -> None:
        for w in widgets:
            self._options.insertWidget(self._options.count() - 1, w)

    def _show(self) -> None:  # the subclass's: show self.result
        raise NotImplementedError

    def show_pixels(self, img: np.ndarray, square: bool = False) -> None:
        """Show ``img`` (h,w,3) uint8, scaled to the label (``square``: to its shorter side)."""
        img = np.ascontiguousarray(img)
        h, w = img.shape[:2]
        self.shown_image = img
        pm = QPixmap.fromImage(QImage(img.data, w, h, 3 * w, QImage.Format_RGB888).copy())
        lw, lh = max(64, self.image_label.width()), max(64, self.image_label.height())
        if square:
            lw = lh = min(lw, lh)
        self.image_label.setPixmap(pm.scaled(lw, lh, Qt.KeepAspectRatio, Qt.SmoothTransformation))

    def show_message(self, text: str, error: bool = False) -> None:
        """No image: ``text`` in its place ("No fit yet", or an error: ``resultChanged(None)``)."""
        self.result = self.shown_image = None
        self.image_label.setPixmap(QPixmap())
        self.image_label.setText(text)
        self.info.setText("")
        if error:
            self.error = text
            self.resultChanged.emit(None)

    def show_pending(self, text: str) -> None:
        """A result is being computed: ``text`` in the image's place while none is shown yet (else the
        last image stays until the new one replaces it)."""
        if self.shown_image is None:
            self.image_label.setText(text)

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        if self.result is not None:
            self._show()

    def ask_export_path(self, title: str, suffix: str, filters: str) -> str | None:
        """A save dialog starting beside the photo with PHOTO_STEM``suffix`` -> the path or None."""
        s = self.session
        stem = Path(s.image_path).stem if s.image_path else "face"
        start = Path(s.image_path).parent if s.image_path else Path.home()
        path, _ = QFileDialog.getSaveFileName(self, title, str(start / f"{stem}{suffix}"), filters)
        return path or None


EXPORT_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".webp")


def export_path(path: str | Path, alpha: bool = False) -> Path:
    """Where an image export of the result docks goes: ``path`` as given when its suffix is an image
    format they write, else with ".png" added (``face.v2`` -> ``face.v2.png``, nothing of the name is
    dropped); ``alpha`` (a transparent image): a JPEG name becomes .png (JPEG has no alpha)."""
    path = Path(path)
    if path.suffix.lower() not in EXPORT_SUFFIXES:
        return path.with_name(path.name + ".png")
    if alpha and path.suffix.lower() in (".jpg", ".jpeg"):
        return path.with_suffix(".png")
    return path


def export_image(view: ImageDock, path: Path, render, what: str) -> Task:
    """Write ``render(should_cancel) -> (h,w,3|4) uint8`` to ``path`` off the UI thread (atomic,
    ``faceedit.io.images.save_image``): the window's status says so and ``view.exported(Path)``
    fires; errors go to the window's dialogs.  ``what`` e.g. "frontal image"."""
    from faceedit.io.images import save_image

    def work(report, should_cancel):
        report(f"Exporting the {what}…", -1.0)
        return save_image(path, render(should_cancel))

    def done(written):
        view.window_.status_label.setText(f"Exported {written}")
        view.exported.emit(Path(written))

    def failed(exc):
        if not isinstance(exc, Cancelled):
            view.window_.dialogs.exception(exc, f"export the {what}")

    return view.controller.runner.start(Task(work, f"export {what}"), done, failed)


def add_export_action(window, name: str, text: str, slot) -> QAction:
    """Add ``text`` to File > Export, next to the other exports (found through their action), as
    ``window.actions_by_name[name]``."""
    anchor = getattr(window, "actions_by_name", {}).get("export_overlay")
    act = QAction(text, window)
    act.setObjectName(name)
    act.triggered.connect(slot)
    menus = [m for m in (anchor.associatedObjects() if anchor is not None else []) if hasattr(m, "addAction")]
    if menus:
        menus[0].addAction(act)
    window.actions_by_name[name] = act
    return act
