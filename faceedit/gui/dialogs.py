"""Every message the editor shows goes through :class:`Dialogs`, so each says what to do and
tests can watch them: ``history`` records (kind, title, text) and a ``responder`` callable, when
set, answers instead of a modal QMessageBox (for the Save / Discard / Cancel question it may
answer "save", "discard" or "cancel"; True counts as "discard", False as "cancel")."""

from __future__ import annotations

from collections.abc import Callable

from PySide6.QtWidgets import QMessageBox, QWidget

from faceedit.errors import (
    Cancelled,
    FaceEditError,
    FitError,
    ImageError,
    LandmarkFileError,
    ModelError,
    ModelNotInstalledError,
    NoFaceError,
)

# what to do after each kind of error (shown under the error's own message)
ADVICE = {
    ImageError: "Choose a JPEG, PNG, BMP, TIFF or WebP photo of a face.",
    NoFaceError: ("Place five pins yourself with Edit > Place Five Pins (Ctrl+Shift+P): both eyes, the nose "
                  "tip and both mouth corners, and the fit starts from them. Or try a photo where the face "
                  "is larger, sharper and closer to frontal, or import 68 landmarks with "
                  "File > Import Landmarks (.pts)."),
    LandmarkFileError: "Choose a 68-point .pts file in the 300-W format (version/n_points header).",
    ModelNotInstalledError: ("Import the ICT-FaceKit model (a folder, .zip or .tar.xz of its FaceXModel files) "
                             "with File > Import Face Model, or run `faceedit model install PATH`."),
    ModelError: "Import the ICT-FaceKit model again with File > Import Face Model.",
    FitError: "Move the landmarks so they outline the face (eyes above the mouth, jaw around it) and fit again.",
}


def advice_for(exc: BaseException) -> str:
    """The what-to-do sentence for an error, or ''."""
    for cls in type(exc).__mro__:
        if cls in ADVICE:
            return ADVICE[cls]
    return ""


def describe(exc: BaseException, action: str) -> tuple[str, str]:
    """(title, text) of a message about ``exc`` raised while doing ``action`` (e.g. 'open the photo')."""
    if isinstance(exc, Cancelled):
        return "Cancelled", f"Could not {action}: it was cancelled."
    if isinstance(exc, FaceEditError):
        text = str(exc)
    elif isinstance(exc, MemoryError):
        text = "FaceEdit ran out of memory. Close other programs or use a smaller photo."
    elif isinstance(exc, OSError):
        text = f"{exc.strerror or exc}" + (f": {exc.filename}" if getattr(exc, "filename", None) else "")
    else:
        text = f"An unexpected error happened ({type(exc).__name__}: {exc}). Please report it with the photo used."
    advice = advice_for(exc)
    title = {NoFaceError: "No face found", ImageError: "Cannot read the photo",
             ModelNotInstalledError: "No face model installed"}.get(type(exc), f"Could not {action}")
    return title, f"Could not {action}.\n\n{text}" + (f"\n\n{advice}" if advice else "")


UNSAVED_CHOICES = ("save", "discard", "cancel")


class Dialogs:
    """Message boxes of one window.  ``responder(kind, title, text) -> bool`` (or a choice string
    for :meth:`unsaved_changes`) replaces them when set."""

    #: the responder new windows start with (``faceedit editor --screenshot`` sets it before the
    #: window is built, so a message while building it — a panel that failed — is printed, not a
    #: modal box nobody closes)
    default_responder: Callable[[str, str, str], bool] | None = None

    def __init__(self, parent: QWidget | None = None) -> None:
        self.parent = parent
        self.history: list[tuple[str, str, str]] = []
        self.responder: Callable[[str, str, str], bool] | None = Dialogs.default_responder

    def _show(self, kind: str, title: str, text: str) -> bool:
        self.history.append((kind, title, text))
        if self.responder is not None:
            return bool(self.responder(kind, title, text))
        return self._box(kind, title, text).exec() in (QMessageBox.Yes, QMessageBox.Ok)

    def _box(self, kind: str, title: str, text: str) -> QMessageBox:
        icon = {"error": QMessageBox.Critical, "warning": QMessageBox.Warning,
                "info": QMessageBox.Information, "question": QMessageBox.Question}[kind]
        box = QMessageBox(icon, title, text, parent=self.parent)
        box.setObjectName(f"faceedit-{kind}")
        if kind == "question":
            box.setStandardButtons(QMessageBox.Yes | QMessageBox.No)
            box.setDefaultButton(QMessageBox.Yes)
        return box

    def error(self, title: str, text: str) -> None:
        self._show("error", title, text)

    def warning(self, title: str, text: str) -> None:
        self._show("warning", title, text)

    def info(self, title: str, text: str) -> None:
        self._show("info", title, text)

    def question(self, title: str, text: str) -> bool:
        return self._show("question", title, text)

    def ask_text(self, title: str, text: str, default: str = "") -> str | None:
        """Ask for one line of text (e.g. a preset's name) -> the text, or None when cancelled.
        A responder may answer the text itself (a str), True (take ``default``) or False (cancel)."""
        self.history.append(("text", title, text))
        if self.responder is not None:
            answer = self.responder("text", title, text)
            if isinstance(answer, str):
                return answer
            return default if answer else None
        from PySide6.QtWidgets import QInputDialog

        value, ok = QInputDialog.getText(self.parent, title, text, text=default)
        return value if ok else None

    def unsaved_changes(self, title: str, text: str) -> str:
        """Ask Save / Discard / Cancel about unsaved edits -> "save", "discard" or "cancel"
        (closing the box, or Esc, is "cancel")."""
        kind = "unsaved"
        self.history.append((kind, title, text))
        if self.responder is not None:
            answer = self.responder(kind, title, text)
            if isinstance(answer, str):
                if answer not in UNSAVED_CHOICES:
                    raise ValueError(f"answer one of {UNSAVED_CHOICES}, not {answer!r}")
                return answer
            return "discard" if answer else "cancel"
        box = QMessageBox(QMessageBox.Warning, title, text, parent=self.parent)
        box.setObjectName("faceedit-unsaved")
        box.setStandardButtons(QMessageBox.Save | QMessageBox.Discard | QMessageBox.Cancel)
        box.setDefaultButton(QMessageBox.Save)
        box.setEscapeButton(QMessageBox.Cancel)
        return {QMessageBox.Save: "save", QMessageBox.Discard: "discard"}.get(box.exec(), "cancel")

    def exception(self, exc: BaseException, action: str) -> None:
        """Show ``exc`` raised while trying to ``action`` as an error that says what to do."""
        if isinstance(exc, Cancelled):
            return
        self.error(*describe(exc, action))
