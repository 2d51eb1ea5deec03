"""Starting the editor: ``run_editor(path)`` makes the QApplication and the main window,
opens ``path`` (a photo or project; default the demo photo) and runs the event loop."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from faceedit.startup_log import STARTUP

START = time.perf_counter()


def make_app(argv: list[str] | None = None):
    """The QApplication (created once)."""
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    if app is None:
        t = time.perf_counter()
        app = QApplication(list(argv) if argv is not None else sys.argv[:1])
        app.setApplicationName("FaceEdit")
        app.setOrganizationName("FaceEdit")
        app.setApplicationDisplayName("FaceEdit")
        STARTUP.step("Qt application", time.perf_counter() - t)
    return app


def create_window(model_path: str | Path | None = None, recent=None):
    """The main window, with the installed (or given) model, or in the "no model" state
    when it is missing or damaged."""
    from faceedit.errors import ModelError
    from faceedit.model import load_model

    t = time.perf_counter()
    try:
        model = load_model(model_path)
        error = None
    except ModelError as exc:
        model, error = None, exc
    STARTUP.step("load the compiled model", time.perf_counter() - t)
    t = time.perf_counter()
    from faceedit.gui.main_window import MainWindow

    window = MainWindow(model=model, model_error=error, recent=recent)
    STARTUP.step("build the window (Qt widgets; the 3D view is built after it shows)", time.perf_counter() - t)
    return window


def demo_path() -> Path | None:
    """The demo photo, or None when it is not available."""
    try:
        from faceedit.demo import demo_image_path

        return Path(demo_image_path())
    except Exception:  # noqa: BLE001 - the editor starts empty then
        return None


def run_editor(path: str | Path | None = None, landmarks: str | Path | None = None, method: str | None = None,
               model_path: str | Path | None = None, demo: bool = True,
               screenshot: str | Path | None = None) -> int:
    """Run the editor until its window closes -> exit status.  ``screenshot``: save a picture of
    the window to this PNG once the photo is fitted, then quit (status 1 if that failed)."""
    app = make_app()
    failures: list = []
    if screenshot is not None:  # before the window is built: a message then is printed, not a modal box
        from faceedit.gui.dialogs import Dialogs

        Dialogs.default_responder = lambda kind, title, text: (failures.append((kind, title, text)) or
                                                               print(f"faceedit: {title}: {text}", file=sys.stderr)
                                                               or True)
    window = create_window(model_path)
    window.show()
    STARTUP.mark("window shown")
    if window.controller is not None:
        if method:
            window.controller.session.set_method(method)
            window.facs_panel and window.facs_panel.show_method(method)
        target = Path(path) if path is not None else (demo_path() if demo else None)
        from faceedit.gui.inspector import is_report, open_report

        if target is not None and is_report(target):  # `faceedit REPORT_DIR`: the failure inspector
            open_report(window, target)
            target = None
        if target is not None:
            if landmarks is not None and target.suffix.lower() != ".faceedit":
                from faceedit.io.landmark_files import read_landmarks

                try:
                    lm = read_landmarks(landmarks)
                except Exception as exc:  # noqa: BLE001 - reported
                    window.dialogs.exception(exc, f"read the landmarks {Path(landmarks).name}")
                    lm = None
                if window.controller.open_image(target, landmarks=lm):
                    window.recent.add(target)
            else:
                window.open_path(target)
        else:
            window.controller.warm_up()  # ready for the first photo dropped on the window
    if screenshot is not None:
        status = _screenshot_and_quit(app, window, Path(screenshot), failures)
    else:
        status = app.exec()
    _join_background_imports()
    return status


#: threads that import or prepare VTK (gui/mesh_view.py); the process must not end while they run
_VTK_THREADS = ("faceedit-import-pyvista", "faceedit-3d-view")


def _join_background_imports(timeout_s: float = 60.0) -> None:
    """Wait for the 3D view's background import/preparation: an editor that quits at once (a bad
    file in ``--screenshot`` mode) would otherwise end the interpreter while VTK is being imported
    in a daemon thread, and the C++ runtime aborts the process ("terminate called without an
    active exception")."""
    import threading

    for t in threading.enumerate():
        if t.name in _VTK_THREADS and t.is_alive():
            t.join(timeout_s)


def _screenshot_and_quit(app, window, path: Path, failures: list, timeout_s: float = 120.0) -> int:
    """Wait for the fit and the images it brings (the result docks' and the 3D view's redraw; or a
    failure: ``failures`` collects the dialogs shown), save the window picture, close."""
    from PySide6.QtCore import QTimer

    status = {"code": 1}
    start = time.monotonic()

    def poll():
        ctrl = window.controller
        shown = ctrl is not None and ctrl.settled and not window.foreground_busy() and not getattr(
            window.mesh_view, "redraw_pending", False)
        done = ctrl is None or shown or any(k == "error" for k, _, _ in failures)
        broken = any(t == "Panel unavailable" for _, t, _ in failures)  # a smoke test must see it
        if done or time.monotonic() - start > timeout_s:
            if ctrl is not None and ctrl.settled:
                app.processEvents()
                window.save_window_image(path)
                print(f"saved {path}")
                status["code"] = 1 if broken else 0
            window.close()
            app.quit()
            return
        QTimer.singleShot(50, poll)

    QTimer.singleShot(50, poll)
    app.exec()
    return status["code"]
