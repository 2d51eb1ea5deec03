"""fit_face on real annotated photos (../shared/data): contour error bounds set from measurement,
adaptive vs fixed at large yaw, the pose angle convention against AFLW2000-3D."""

from __future__ import annotations

import json

import numpy as np
import pytest

from faceedit.fit import fit_face
from faceedit.io.landmark_files import read_landmarks

from datapaths import shared_path

FIXTURES = ("breakingbad", "einstein", "lfpw_image_0010", "takeo")
# every 10th HELEN test face (sorted by name): 33 faces
HELEN_STEP = 10
# the HELEN test faces whose adaptive fit has |yaw| >= 30 (found by fitting all 330)
HELEN_LARGE_YAW = (
    "2982058191_1", "3016219064_1", "3035796193_1", "3038704879_2", "3039319098_1", "3067126321_1",
    "3071550860_1", "3073619793_1", "3081187199_1", "3187466455_1", "3187824420_2", "3213143311_1",
    "3213507763_1", "3219850974_1", "3241295295_1", "3247339235_1",
)


def contour_error(result, annotation: np.ndarray) -> float:
    """Mean distance of the 17 contour points (fitted projection vs annotation) / outer-eye distance."""
    d = np.linalg.norm(annotation[36] - annotation[45])
    return float(np.linalg.norm(result.landmarks_2d[:17] - annotation[:17], axis=1).mean() / d)


def test_fixtures_adaptive_contour_error(model):
    # measured: breakingbad 0.028 (yaw 44), einstein 0.034, lfpw_image_0010 0.015, takeo 0.016;
    # the fixed ICT vertices: 0.077, 0.059, 0.043, 0.031
    for name in FIXTURES:
        L = read_landmarks(shared_path("data", "fixtures", f"{name}.pts"))
        ra = fit_face(model, L, "adaptive")
        rf = fit_face(model, L, "fixed")
        assert contour_error(ra, L) < 0.045, name
        assert contour_error(ra, L) < contour_error(rf, L), name
        assert np.all(np.isfinite(ra.landmarks_2d))


def test_helen_sample_adaptive_contour_error(model):
    # measured on these 33 faces: mean 0.0158, 90th percentile 0.021, max 0.025
    files = sorted(shared_path("data", "helen-test").glob("*.pts"))[::HELEN_STEP]
    assert len(files) == 33
    errs = [contour_error(fit_face(model, read_landmarks(f), "adaptive"), read_landmarks(f)) for f in files]
    assert np.mean(errs) < 0.02
    assert np.max(errs) < 0.035


def test_helen_large_yaw_adaptive_beats_fixed(model):
    # measured: adaptive 0.012-0.035 (mean 0.022), fixed 0.030-0.074 (mean 0.058) on these 16
    ea, ef = [], []
    for name in HELEN_LARGE_YAW:
        L = read_landmarks(shared_path("data", "helen-test", f"{name}.pts"))
        ra = fit_face(model, L, "adaptive")
        rf = fit_face(model, L, "fixed")
        assert abs(ra.pose.yaw) >= 28.0, name  # the selection still holds
        ea.append(contour_error(ra, L))
        ef.append(contour_error(rf, L))
        assert ea[-1] < ef[-1], name
    assert np.mean(ea) < 0.6 * np.mean(ef)


def test_aflw_pose_convention_and_yaw_error(model):
    """The fitted yaw/pitch/roll follow AFLW2000-3D's pose.json convention. AFLW's contour follows
    the 3D convention (hidden jaw points), so it is fitted with the fixed ICT vertices.
    Measured yaw errors (deg, contour_weight 4): -0.5, 6.2, -6.9, 0.0, -2.3, -4.8, -5.3, 8.5 (weight 1:
    -0.3, 6.8, -7.8, 0.2, -2.5, -5.7, -5.4, 9.3; |yaw| over-estimated
    by ~15-20% at large yaw; weak perspective and the ICT face depth)."""
    root = shared_path("data", "aflw2000-subset")
    poses = json.loads((root / "pose.json").read_text())
    errs = []
    for p in poses:
        L = read_landmarks(root / f"{p['name']}.pts")
        r = fit_face(model, L, "fixed")
        for ours, theirs in ((r.pose.yaw, p["yaw_deg"]), (r.pose.pitch, p["pitch_deg"]), (r.pose.roll, p["roll_deg"])):
            if abs(theirs) >= 10:
                assert np.sign(ours) == np.sign(theirs), (p["name"], ours, theirs)
        errs.append(r.pose.yaw - p["yaw_deg"])
    by_name = {p["name"]: e + p["yaw_deg"] for p, e in zip(poses, errs)}
    assert by_name["image00251"] < -45 and by_name["image02616"] > 30
    assert np.max(np.abs(errs)) < 12.0
    assert np.mean(np.abs(errs)) < 6.0


@pytest.mark.parametrize("name", ["image00251", "image02616"])
def test_aflw_large_pose_adaptive_is_finite_and_close(model, name):
    root = shared_path("data", "aflw2000-subset")
    L = read_landmarks(root / f"{name}.pts")
    ra = fit_face(model, L, "adaptive")
    rf = fit_face(model, L, "fixed")
    assert np.all(np.isfinite(ra.landmarks_2d)) and abs(ra.pose.yaw - rf.pose.yaw) < 10.0
