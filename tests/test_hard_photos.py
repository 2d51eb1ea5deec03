"""Issue 11: the CNN face detector fallback, the unreliable-landmarks check and manual pins,
on real photos (AFLW2000-3D image00251, yaw -55, which dlib's HOG detector misses)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from faceedit.cli import main
from faceedit.errors import LandmarkFileError, NoFaceError
from faceedit.evaluation.metrics import all_points_error
from faceedit.fit import fit_face
from faceedit.fit.pins import landmarks_from_pins, parse_pins, pins_argument, pins_from_landmarks, pose_from_pins
from faceedit.fit.reliability import WARNING, assess_landmarks, jaw_ratio
from faceedit.io import load_image, read_landmarks
from faceedit.landmarks import mirror_landmarks
from faceedit.landmarks.detect import box_iou, detect_landmarks, face_box_from_landmarks

from datapaths import shared_path


@pytest.fixture(scope="module")
def turned():
    """image00251: (rgb, annotation, ground-truth yaw)."""
    rgb = load_image(shared_path("data", "aflw2000-subset", "image00251.jpg")).rgb
    pts = read_landmarks(shared_path("data", "aflw2000-subset", "image00251.pts"))
    yaw = {p["name"]: p["yaw_deg"] for p in json.loads(shared_path("data", "aflw2000-subset", "pose.json").read_text())}
    return rgb, pts, yaw["image00251"]


@pytest.fixture(scope="module")
def cnn_detection(turned):
    return detect_landmarks(turned[0], variants=1)


def test_hog_alone_misses_the_turned_face(turned):
    with pytest.raises(NoFaceError, match="HOG"):
        detect_landmarks(turned[0], variants=1, detector="hog")


def test_cnn_fallback_finds_and_fits_the_turned_face(turned, cnn_detection, model):
    rgb, pts, _ = turned
    det = cnn_detection
    assert det.detector == "cnn" and det.source == "detector"
    assert det.upsample_tried == (0, 1, 2) and det.cnn_ms > 0  # HOG tried its whole ladder first
    assert box_iou(det.box, face_box_from_landmarks(pts)) > 0.4  # the annotated face
    assert "CNN" in det.summary() and "fallback" in det.summary()
    fit = fit_face(model, det.landmarks)
    assert np.isfinite(fit.energy) and fit.residuals.mean() < 10
    check = assess_landmarks(fit, det.detector)
    assert check.unreliable and check.cnn_only and check.message.startswith(WARNING)


def test_summary_names_the_hog_detector():
    rgb = load_image(shared_path("data", "fixtures", "takeo.jpg")).rgb
    det = detect_landmarks(rgb, variants=1)
    assert det.detector == "hog" and det.cnn_ms is None
    assert det.summary() == "face found by the dlib HOG detector (upsample 0)"
    with pytest.raises(ValueError, match="detector"):
        detect_landmarks(rgb, detector="mtcnn")


def test_frontal_fit_is_not_flagged(model):
    rgb = load_image(shared_path("data", "fixtures", "takeo.jpg")).rgb
    det = detect_landmarks(rgb, variants=1)
    check = assess_landmarks(fit_face(model, det.landmarks), det.detector)
    assert not check.unreliable and check.message == ""
    assert check.yaw_deg < 20 and check.jaw_ratio > 0.5


def test_jaw_ratio_is_mirror_symmetric_and_sees_a_collapsed_side():
    pts = read_landmarks(shared_path("data", "fixtures", "takeo.pts"))
    assert jaw_ratio(pts) == pytest.approx(jaw_ratio(mirror_landmarks(pts, 1000)), rel=1e-9)
    collapsed = pts.copy()
    nose_x = pts[30, 0]
    collapsed[0:6, 0] = nose_x + 0.05 * (pts[0:6, 0] - nose_x)  # the right half pushed onto the nose
    assert jaw_ratio(collapsed) < 0.19 < jaw_ratio(pts)


def test_pins_give_the_mean_face_near_the_annotation(model):
    for name in ("takeo", "lfpw_image_0010"):
        pts = read_landmarks(shared_path("data", "fixtures", f"{name}.pts"))
        start = landmarks_from_pins(model, pins_from_landmarks(pts))
        assert start.shape == (68, 2)
        assert all_points_error(start, pts) < 0.12  # the mean face, not the person, but in place
        # a user clicks within a few px: the start barely moves
        jitter = pins_from_landmarks(pts) + np.random.default_rng(0).normal(0, 2, (5, 2))
        assert np.abs(landmarks_from_pins(model, jitter) - start).max() < 25


def test_pins_start_a_fit_on_a_photo_without_a_detectable_face(turned, model):
    rgb, pts, gt_yaw = turned
    pins = pins_from_landmarks(pts)
    pose = pose_from_pins(model, pins)
    assert pose.yaw < -35 and abs(pose.yaw - gt_yaw) < 20  # turned the right way, roughly as far
    fit = fit_face(model, landmarks_from_pins(model, pins))
    assert fit.pose.yaw < -35
    assert all_points_error(fit.landmarks_2d, pts) < all_points_error(
        detect_landmarks(rgb, variants=1).landmarks, pts) / 3  # far better than the predictor there


def test_bad_pins_are_refused_in_the_users_terms(tmp_path, model):
    pts = read_landmarks(shared_path("data", "fixtures", "takeo.pts"))
    pins = pins_from_landmarks(pts)
    with pytest.raises(LandmarkFileError, match="mirrored order"):
        landmarks_from_pins(model, pins[[1, 0, 2, 4, 3]])
    with pytest.raises(LandmarkFileError, match="expected 5 pins.*got 4"):
        parse_pins("1,2;3,4;5,6;7,8")
    with pytest.raises(LandmarkFileError, match="not a pair of numbers"):
        parse_pins("1,2;3,x;5,6;7,8;9,9")
    with pytest.raises(LandmarkFileError, match="mouth is not below the eyes"):
        landmarks_from_pins(model, [[0, 0], [10, 0], [20, 0], [30, 0], [40, 0.0]])  # all on one line
    f = tmp_path / "pins.txt"
    f.write_text("# right eye, left eye, nose, mouth corners\n" + "\n".join(f"{x} {y}" for x, y in pins))
    assert np.allclose(pins_argument(str(f)), pins)
    with pytest.raises(LandmarkFileError, match="does not exist"):
        pins_argument(str(tmp_path / "missing.txt"))


def test_cli_fit_finds_the_turned_face_and_warns(model_path, monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "aflw2000-subset", "image00251.jpg")
    out = tmp_path / "fit.json"
    assert main(["fit", str(img), "--variants", "1", "--json", str(out)]) == 0
    cap = capsys.readouterr()
    assert "found by the dlib CNN (MMOD) detector" in cap.out
    assert WARNING in cap.err
    d = json.loads(out.read_text())
    assert d["reliability"]["unreliable"] and "CNN" in d["landmarks_source"]


def test_cli_fit_with_pins(model_path, monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "aflw2000-subset", "image00251.jpg")
    pins = pins_from_landmarks(read_landmarks(shared_path("data", "aflw2000-subset", "image00251.pts")))
    text = ";".join(f"{x:.1f},{y:.1f}" for x, y in pins)
    out = tmp_path / "fit.json"
    assert main(["fit", str(img), "--pins", text, "--json", str(out)]) == 0
    cap = capsys.readouterr()
    assert "five pins" in cap.out and "CNN" not in cap.out
    assert json.loads(out.read_text())["pose"]["yaw"] < -35
    assert main(["fit", str(img), "--pins", "1,1;2,2"]) == 1
    assert "expected 5 pins" in capsys.readouterr().err
    assert main(["fit", str(img), "--pins", "10,10;30,10;20,20;12,30;9999,30"]) == 1
    assert "outside the 450x450 photo" in capsys.readouterr().err
