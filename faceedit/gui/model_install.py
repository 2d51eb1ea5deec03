"""Getting the face model from inside the editor: the page shown when none is installed
(:class:`NoModelPage`) and the installer behind File > Import Face Model and its buttons
(:class:`ModelInstaller`: ``faceedit.model.install`` in the background, with progress and
Cancel in the window's status bar).  The main window only owns one of each.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QFont
from PySide6.QtWidgets import QFileDialog, QFrame, QHBoxLayout, QLabel, QPushButton, QScrollArea, QVBoxLayout, QWidget

ARCHIVE_FILTER = "Model archives (*.zip *.tar *.tar.gz *.tgz *.tar.xz *.tar.bz2);;All files (*)"


def no_model_message(error: BaseException | None) -> str:
    """What the no-model page says is missing, for a GUI user: where FaceEdit looks for the model
    when none is installed (the error's own text tells a terminal user what to type), else the
    error (e.g. a damaged model file)."""
    from faceedit.errors import ModelNotInstalledError
    from faceedit.paths import compiled_model_path

    if error is None or isinstance(error, ModelNotInstalledError):
        return f"No face model was found at {compiled_model_path()}."
    return str(error)


def _centred(widget: QWidget) -> QHBoxLayout:
    """``widget`` centred between two stretches (a wrapped label keeps its height for its width)."""
    row = QHBoxLayout()
    row.addStretch(1)
    row.addWidget(widget, 100)
    row.addStretch(1)
    return row


class NoModelPage(QScrollArea):
    """Shown when no face model is installed: what is missing, and the two ways to get it as
    buttons (import a downloaded copy, or let FaceEdit download it); the command line only as a
    hint.  The page wraps its text and scrolls, so nothing is cut at any window size."""

    def __init__(self, window, message: str) -> None:
        super().__init__()
        self.setObjectName("no-model-page")
        self.setWidgetResizable(True)
        self.setFrameShape(QFrame.NoFrame)
        body = QWidget()
        lay = QVBoxLayout(body)
        lay.setContentsMargins(24, 24, 24, 24)
        lay.addStretch(1)
        self.title = QLabel("<h2>No face model installed</h2>")
        self.title.setAlignment(Qt.AlignCenter)
        self.title.setWordWrap(True)
        self.text = QLabel(
            f"{message}<br><br>FaceEdit needs the ICT-FaceKit face model (MIT licence, "
            "<a href='https://github.com/ICT-VGL/ICT-FaceKit'>github.com/ICT-VGL/ICT-FaceKit</a>). "
            "Download it here (about 60 MB), or import a copy you downloaded: the .zip, a .tar.xz, "
            "or a folder holding FaceXModel/.")
        self.text.setObjectName("no-model-text")
        self.text.setWordWrap(True)
        self.text.setOpenExternalLinks(True)
        self.text.setAlignment(Qt.AlignCenter)
        self.text.setTextInteractionFlags(Qt.TextBrowserInteraction)
        self.text.setMaximumWidth(640)
        self.download_button = QPushButton("Download Face Model")
        self.download_button.setObjectName("download-model")
        self.download_button.setToolTip("Download the ICT-FaceKit model from GitHub and install it "
                                        "(progress in the status bar; Cancel stops it)")
        self.download_button.clicked.connect(window.download_model)
        self.button = QPushButton("Import Face Model…")
        self.button.setObjectName("import-model")
        self.button.setToolTip("Install the model from a downloaded .zip or .tar.xz")
        self.button.clicked.connect(window.import_model_dialog)
        self.folder_button = QPushButton("Import Face Model Folder…")
        self.folder_button.setToolTip("Install the model from a folder holding FaceXModel/")
        self.folder_button.clicked.connect(lambda: window.import_model_dialog(folder=True))
        for b in (self.download_button, self.button):
            b.setDefault(True)
            b.setMinimumHeight(34)
        self.hint = QLabel("From a terminal: <code>faceedit model install</code> (download) or "
                           "<code>faceedit model install PATH</code> (a downloaded copy).")
        self.hint.setObjectName("no-model-cli-hint")
        self.hint.setWordWrap(True)
        self.hint.setAlignment(Qt.AlignCenter)
        self.hint.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.hint.setMaximumWidth(640)
        small = QFont(self.hint.font())
        small.setPointSizeF(max(7.0, small.pointSizeF() * 0.9))
        self.hint.setFont(small)
        buttons = QHBoxLayout()
        buttons.addStretch(1)
        buttons.addWidget(self.download_button)
        buttons.addWidget(self.button)
        buttons.addStretch(1)
        lay.addWidget(self.title)
        lay.addLayout(_centred(self.text))  # (not addWidget(..., AlignHCenter): that breaks the wrapping)
        lay.addSpacing(8)
        lay.addLayout(buttons)
        lay.addWidget(self.folder_button, 0, Qt.AlignHCenter)
        lay.addSpacing(16)
        lay.addLayout(_centred(self.hint))
        lay.addStretch(2)
        self.setWidget(body)

    def set_busy(self, busy: bool) -> None:
        for b in (self.download_button, self.button, self.folder_button):
            b.setEnabled(not busy)


class ModelInstaller:
    """Installs the face model for ``window`` (a MainWindow: its dialogs, status label, progress
    bar, Cancel button, ``set_model`` and, while shown, ``no_model_page``), one install at a time,
    off the UI thread (``faceedit.gui.workers``)."""

    def __init__(self, window) -> None:
        self.window = window
        self.task = None
        self._runner = None

    @property
    def busy(self) -> bool:
        return self.task is not None

    def cancel(self) -> None:
        if self.task is not None:
            self.task.cancel()

    def ask(self, folder: bool = False) -> None:
        """The file (or folder) dialog, then :meth:`install` of the chosen archive or folder."""
        w = self.window
        if folder:
            path = QFileDialog.getExistingDirectory(w, "Choose the ICT-FaceKit folder (holding FaceXModel/)")
        else:
            path, _ = QFileDialog.getOpenFileName(w, "Import the ICT-FaceKit face model", str(Path.home()), ARCHIVE_FILTER)
        if path:
            self.install(Path(path))

    def install(self, source: Path | None) -> None:
        """Install from ``source`` (an archive or folder), or download it when None."""
        from faceedit.gui.workers import Task, TaskRunner

        if self.task is not None:
            return
        what = "download" if source is None else "import"
        w = self.window

        def work(report, should_cancel):
            from faceedit.errors import Cancelled
            from faceedit.model.install import install_model
            from faceedit.precompute import build_caches

            def progress(done, total, name):
                if should_cancel():
                    raise Cancelled(f"model {what} cancelled")
                report(f"Importing the face model: {name}", done / total if total else -1.0)

            def download_progress(done, total, name):
                if should_cancel():
                    raise Cancelled("model download cancelled")
                size = f"{done / 1e6:.1f} of {total / 1e6:.0f} MB" if total else f"{done / 1e6:.1f} MB"
                report(f"Downloading the face model: {size}", done / total if total else -1.0)

            return install_model(source, progress=progress, download_progress=download_progress,
                                 caches=build_caches)

        def done(result):
            self.task = None
            self._show_busy(False)
            if result.warnings:
                w.dialogs.warning("Face model imported with warnings", "\n".join(result.warnings))
            if w.controller is None:
                w.set_model(result.model)
                w.status_label.setText(f"Face model installed at {result.path}. Open a photo to start.")
            else:
                w.status_label.setText(f"Face model installed at {result.path}.")
                w.dialogs.info("Face model imported",
                               f"The face model was installed at {result.path}. It is used the next time FaceEdit starts.")

        def failed(exc):
            from faceedit.errors import Cancelled

            self.task = None
            self._show_busy(False)
            if isinstance(exc, Cancelled):
                w.status_label.setText(f"Face model {what} cancelled.")
                return
            action = "download the face model" if source is None else "import the face model"
            w.status_label.setText(f"Could not {action}: the {what} failed.")
            w.dialogs.exception(exc, action)

        self._runner = self._runner or TaskRunner()
        self.task = Task(work, f"model {what}")
        self._show_busy(True)
        w.status_label.setText("Downloading the face model…" if source is None else
                               f"Importing the face model from {source.name}…")
        self._runner.start(self.task, done, failed, w._on_progress)

    def _show_busy(self, busy: bool) -> None:
        w = self.window
        w.progress_bar.setVisible(busy)
        w.cancel_button.setVisible(busy)
        w.cancel_button.setEnabled(busy)
        if busy:
            w.progress_bar.setRange(0, 0)
        page = getattr(w, "no_model_page", None)
        if page is not None:
            page.set_busy(busy)


__all__ = ["ModelInstaller", "NoModelPage", "no_model_message"]
