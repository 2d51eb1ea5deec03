"""`faceedit IMAGE` starts the editor (a real process on the test display)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from gui_helpers import shared_file
from PIL import Image

pytestmark = pytest.mark.gui


def test_bare_image_argument_opens_the_editor_fits_and_saves_a_window_picture(shared, tmp_path, model_path):
    photo = shared_file(shared, "data", "fixtures", "takeo.jpg")
    out = tmp_path / "window.png"
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "cfg"), FACEEDIT_MODEL=str(model_path),
               QT_QPA_PLATFORM="xcb")
    proc = subprocess.run([sys.executable, "-m", "faceedit", str(photo), "--screenshot", str(out)],
                          capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[0] > 500 and img.shape[1] > 900
    # the 3D view (right of the photo view) is not an empty background
    right = img[100:-100, img.shape[1] // 2: int(img.shape[1] * 0.7)]
    assert right.std() > 20
    # the photo was remembered in the recent list of that config folder
    assert str(photo.resolve()) in (tmp_path / "cfg" / "faceedit" / "recent.json").read_text()


def test_help_lists_the_editor_command():
    proc = subprocess.run([sys.executable, "-m", "faceedit", "editor", "--help"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0
    assert "--screenshot" in proc.stdout and "--landmarks" in proc.stdout


def test_screenshot_mode_reports_a_broken_panel_instead_of_hanging(shared, tmp_path, model_path):
    """A panel that fails while the window is built shows a warning; in --screenshot mode (the
    bundle's smoke test) it is printed and the run fails, not a modal box nobody closes."""
    photo = shared_file(shared, "data", "fixtures", "takeo.jpg")
    out = tmp_path / "window.png"
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "cfg"), FACEEDIT_MODEL=str(model_path),
               QT_QPA_PLATFORM="xcb")
    code = ("import sys\n"
            "from faceedit.gui.panels import PanelSpec, register_panel\n"
            "def broken(window): raise RuntimeError('no resources here')\n"
            "register_panel(PanelSpec('broken', 'Broken', broken))\n"
            "from faceedit.cli import main\n"
            f"sys.exit(main([{str(photo)!r}, '--screenshot', {str(out)!r}]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 1, (proc.returncode, proc.stderr[-3000:])
    assert "Panel unavailable" in proc.stderr and "no resources here" in proc.stderr
