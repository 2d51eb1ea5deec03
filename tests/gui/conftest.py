"""GUI tests: pytest-qt under a real X display (Xvfb), QT_QPA_PLATFORM=xcb.

`offscreen` draws Qt widgets but leaves the VTK view empty, so these tests need an X server:
run them as ``xvfb-run -a -s "-screen 0 1600x1000x24" pytest tests/gui``.  Without DISPLAY
every test here fails with that advice (it does not skip).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ["QT_QPA_PLATFORM"] = "xcb"

FIXTURES = ("data", "fixtures")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if "tests/gui/" in str(item.fspath).replace(os.sep, "/"):
            item.add_marker(pytest.mark.gui)


@pytest.fixture(scope="session", autouse=True)
def _display():
    if not os.environ.get("DISPLAY"):
        pytest.fail("the GUI tests need an X display: run them under Xvfb, e.g. "
                    "`xvfb-run -a -s \"-screen 0 1600x1000x24\" pytest tests/gui` (QT_QPA_PLATFORM=xcb)")


@pytest.fixture(autouse=True)
def _isolated_config(tmp_path, monkeypatch):
    """Recent files and other settings go to a temporary XDG config folder."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path / "config"))


class DialogRecorder:
    """Answers the window's dialogs (instead of modal boxes) and records them."""

    def __init__(self, answer: bool = True) -> None:
        self.answer = answer
        self.seen: list[tuple[str, str, str]] = []

    def __call__(self, kind, title, text) -> bool:
        self.seen.append((kind, title, text))
        return self.answer

    def kinds(self, kind: str) -> list[tuple[str, str, str]]:
        return [d for d in self.seen if d[0] == kind]


@pytest.fixture
def make_window(qtbot, model, model_path, monkeypatch):
    """Factory of main windows around the test model (dialogs recorded, closed at the end)."""
    from faceedit.gui.app import make_app
    from faceedit.gui.main_window import MainWindow

    make_app()
    made = []

    def make(**kw):
        win = MainWindow(model=kw.pop("model", model), **kw)
        win.dialogs.responder = DialogRecorder()
        qtbot.addWidget(win)
        win.resize(1400, 850)
        win.show()
        qtbot.waitExposed(win)
        made.append(win)
        return win

    yield make
    for win in made:
        win.dialogs.responder = DialogRecorder()
        if win.controller is not None:
            win.controller.cancel()
            win.controller.runner.wait(20000)


def wait_settled(qtbot, win, timeout=60000):
    qtbot.waitUntil(lambda: win.controller.settled, timeout=timeout)


def shared_file(shared, *parts):
    """A file under ../shared that must exist (fail, not skip)."""
    p = shared.joinpath(*parts)
    if not p.exists():
        pytest.fail(f"test data missing: {p} (the tests need ../shared beside the checkout)")
    return p


@pytest.fixture
def fixture_photo(shared):
    return shared_file(shared, *FIXTURES, "lfpw_image_0010.jpg")


@pytest.fixture
def fitted_window(make_window, fixture_photo, qtbot):
    """A window with the fixture photo opened (detected and fitted) and settled."""
    win = make_window()
    assert win.open_path(fixture_photo)
    wait_settled(qtbot, win)
    return win


def mesh_screenshot(win) -> np.ndarray:
    return win.mesh_view.screenshot()
