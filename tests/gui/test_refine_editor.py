"""The editor's detection is refined by default, and detecting again (e.g. refined after a single
prediction) never overwrites locked or user-dragged landmarks."""

from __future__ import annotations

import numpy as np
import pytest
from gui_helpers import drag_landmark, wait_settled

from faceedit.landmarks.detect import detect_landmarks
from faceedit.landmarks.refine import DEFAULT_VARIANTS

pytestmark = pytest.mark.gui


def test_refined_detection_keeps_locked_and_dragged_landmarks(make_window, fixture_photo, qtbot):
    win = make_window()
    ctrl = win.controller
    s = ctrl.session
    assert ctrl.detect_variants is None  # the editor uses the measured default
    ctrl.detect_variants = 1
    assert win.open_path(fixture_photo)
    wait_settled(qtbot, win, 90000)
    rgb = s.image
    plain = s.landmarks.copy()
    np.testing.assert_array_equal(plain, detect_landmarks(rgb, variants=1).landmarks)

    ctrl.toggle_lock(36)
    drag_landmark(qtbot, win, 48, (12.0, 6.0), steps=3, pause_ms=20)   # real mouse drag
    wait_settled(qtbot, win)
    dragged = s.landmarks[48].copy()
    assert np.linalg.norm(dragged - plain[48]) > 5
    ctrl.move_landmarks([8], [plain[8] + (5.0, 3.0)])                   # a move by command
    wait_settled(qtbot, win)

    ctrl.detect_variants = None
    win.actions_by_name["detect"].trigger()                             # Fit > Detect Landmarks Again
    ctrl.move_landmarks([10], [plain[10] + (-4.0, 2.0)])                # moved while it runs
    wait_settled(qtbot, win, 90000)

    refined = detect_landmarks(rgb).landmarks
    assert DEFAULT_VARIANTS > 1
    np.testing.assert_allclose(s.detected, refined)
    np.testing.assert_array_equal(s.landmarks[36], plain[36])
    np.testing.assert_array_equal(s.landmarks[48], dragged)
    np.testing.assert_array_equal(s.landmarks[8], plain[8] + (5.0, 3.0))
    np.testing.assert_array_equal(s.landmarks[10], plain[10] + (-4.0, 2.0))
    others = np.setdiff1d(np.arange(68), [8, 10, 36, 48])
    np.testing.assert_allclose(s.landmarks[others], refined[others])
    assert np.abs(refined[others] - plain[others]).max() > 0.5
    # the fit follows the new landmarks
    np.testing.assert_allclose(s.fit.target_landmarks, s.landmarks)
