"""GUI tests: pytest-qt under a real X display (Xvfb), QT_QPA_PLATFORM=xcb.

`offscreen` draws Qt widgets but leaves the VTK view empty, so these tests need an X server:
run them as ``xvfb-run -a -s "-screen 0 1600x1000x24" pytest tests/gui``.  Without DISPLAY
every test here fails with that advice (it does not skip).

To keep the run short, the tests of one module share a window with the fixture photo fitted
(``fitted_window``); between tests its undo stack is unwound, so each test starts from the
detected landmarks and their fit.
"""

from __future__ import annotations

import os

import pytest

os.environ["QT_QPA_PLATFORM"] = "xcb"  # before anything imports Qt

from gui_helpers import close_window, new_window, reset_window, shared_file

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


@pytest.fixture(scope="session")
def _config_home(tmp_path_factory):
    """Recent files and other settings go to a temporary XDG config folder."""
    path = tmp_path_factory.mktemp("config")
    old = os.environ.get("XDG_CONFIG_HOME")
    os.environ["XDG_CONFIG_HOME"] = str(path)
    yield path
    if old is None:
        os.environ.pop("XDG_CONFIG_HOME", None)
    else:
        os.environ["XDG_CONFIG_HOME"] = old


@pytest.fixture(scope="session")
def fixture_photo(shared):
    return shared_file(shared, *FIXTURES, "lfpw_image_0010.jpg")


@pytest.fixture
def make_window(qtbot, model, _config_home):
    """Factory of fresh main windows around the test model (dialogs recorded, closed at the end)."""
    made = []

    def make(**kw):
        win = new_window(kw.pop("model", model), **kw)
        qtbot.waitExposed(win)
        made.append(win)
        return win

    yield make
    for win in made:
        close_window(win)


@pytest.fixture(scope="module")
def _module_window(model, fixture_photo, _config_home):
    from faceedit.gui.app import make_app

    make_app()
    win = new_window(model)
    assert win.open_path(fixture_photo)
    assert win.controller.wait_settled(90), "the fixture photo did not fit"
    win.controller.undo_stack.setClean()
    yield win
    close_window(win)


@pytest.fixture
def fitted_window(_module_window, qtbot):
    """The module's window with the fixture photo detected, fitted and settled, no edits."""
    win = _module_window
    yield win
    reset_window(win, qtbot)
