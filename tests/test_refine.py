"""Refined landmarks (faceedit.landmarks.refine) and the iBUG mirror map, on real photos."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.evaluation.metrics import contour_error
from faceedit.io import load_image, read_landmarks
from faceedit.landmarks import (
    IBUG_GROUPS, IBUG_MIRROR, detect_faces, detect_landmarks, face_box_from_landmarks, mirror_landmarks,
    normalized_error, predict_landmarks, refine_face,
)
from faceedit.landmarks.detect import _predict, load_models
from faceedit.landmarks.refine import (
    DEFAULT_VARIANTS, MAX_VARIANTS, VARIANTS, Variant, check_variants, predict_variants, variant_box,
)


def fixture(name: str):
    rgb = load_image(shared_path("data", "fixtures", f"{name}.jpg")).rgb
    return rgb, read_landmarks(shared_path("data", "fixtures", f"{name}.pts"))


def predictor():
    _, p = load_models()
    return lambda im, b: _predict(p, im, b)


# --------------------------------------------------------------------------- the mirror map


def test_mirror_map_pairs_the_ibug_points():
    m = IBUG_MIRROR
    assert sorted(m) == list(range(68))
    assert all(m[m[i]] == i for i in range(68))  # an involution
    for a, b in ((36, 45), (39, 42), (48, 54), (0, 16), (7, 9), (17, 26), (31, 35), (60, 64), (65, 67)):
        assert m[a] == b and m[b] == a
    for i in (8, 27, 28, 29, 30, 33, 51, 57, 62, 66):
        assert m[i] == i
    # groups map onto their mirrored group
    assert {m[i] for i in IBUG_GROUPS["right_eye"]} == set(IBUG_GROUPS["left_eye"])
    assert {m[i] for i in IBUG_GROUPS["right_eyebrow"]} == set(IBUG_GROUPS["left_eyebrow"])
    for g in ("jaw", "nose_bridge", "nose_lower", "outer_lips", "inner_lips"):
        assert {m[i] for i in IBUG_GROUPS[g]} == set(IBUG_GROUPS[g])


def test_mirror_map_agrees_with_the_face_models_symmetry(model):
    # an independent check: ICT's landmark vertices mirrored by the geometric symmetry map
    lv = np.asarray(model.landmark_vertices)
    assert np.array_equal(np.asarray(model.symmetry)[lv], lv[list(IBUG_MIRROR)])


def test_mirror_landmarks_maps_an_annotation_onto_the_mirrored_photo():
    rgb, truth = fixture("lfpw_image_0010")
    w = rgb.shape[1]
    flipped = np.ascontiguousarray(rgb[:, ::-1])
    mirrored_truth = mirror_landmarks(truth, w)
    np.testing.assert_allclose(mirror_landmarks(mirrored_truth, w), truth)
    # the subject's right eye corner (36) lands where the left one (45) was, mirrored
    np.testing.assert_allclose(mirrored_truth[36], [w - 1 - truth[45, 0], truth[45, 1]])
    # dlib on the mirrored photo finds the mirrored annotation
    det = detect_landmarks(flipped, box=face_box_from_landmarks(mirrored_truth), variants=1)
    assert normalized_error(det.landmarks, mirrored_truth) < 0.08
    with pytest.raises(ValueError, match="68, 2"):
        mirror_landmarks(truth[:60], w)


# --------------------------------------------------------------------------- variants


def test_variant_boxes():
    box = (100.0, 50.0, 200.0, 170.0)  # 100 x 120
    assert variant_box(box, Variant(), 640) == pytest.approx(box)
    assert variant_box(box, Variant(mirror=True), 640) == pytest.approx((440.0, 50.0, 540.0, 170.0))
    assert variant_box(box, Variant(dx=0.03), 640) == pytest.approx((103.0, 50.0, 203.0, 170.0))
    assert variant_box(box, Variant(dy=-0.03), 640) == pytest.approx((100.0, 46.4, 200.0, 166.4))
    assert variant_box(box, Variant(scale=1.05), 640) == pytest.approx((97.5, 47.0, 202.5, 173.0))
    assert VARIANTS[0] == Variant() and VARIANTS[1] == Variant(mirror=True) and len(VARIANTS) == MAX_VARIANTS
    assert len(set(VARIANTS)) == len(VARIANTS)
    assert check_variants(None) == DEFAULT_VARIANTS
    for bad in (0, MAX_VARIANTS + 1, 2.5, True, "4"):
        with pytest.raises(ValueError, match="variants"):
            check_variants(bad)


def test_variants_one_is_the_single_prediction_and_first_is_reused():
    rgb, truth = fixture("takeo")
    det = detect_landmarks(rgb, box=face_box_from_landmarks(truth), variants=1)
    assert det.variants == 1
    np.testing.assert_array_equal(predict_landmarks(rgb, det.box, variants=1), det.landmarks)
    stack = predict_variants(predictor(), rgb, det.box, 4)
    assert stack.shape == (4, 68, 2)
    np.testing.assert_array_equal(stack[0], det.landmarks)
    # each variant is a different prediction of the same face
    assert all(normalized_error(stack[k], truth) < 0.1 for k in range(4))
    assert all(np.abs(stack[k] - stack[0]).max() > 0 for k in range(1, 4))
    calls = []

    def counting(im, b):
        calls.append(b)
        return predictor()(im, b)

    again = predict_variants(counting, rgb, det.box, 4, first=det.landmarks)
    assert len(calls) == 3
    np.testing.assert_array_equal(again, stack)
    np.testing.assert_allclose(predict_landmarks(rgb, det.box, variants=4), stack.mean(0))


def test_detection_is_refined_by_default():
    rgb, truth = fixture("lfpw_image_0010")
    det = detect_landmarks(rgb)
    assert det.variants == DEFAULT_VARIANTS > 1
    plain = detect_landmarks(rgb, variants=1)
    np.testing.assert_allclose(det.landmarks, predict_landmarks(rgb, plain.box, DEFAULT_VARIANTS))
    assert np.abs(det.landmarks - plain.landmarks).max() > 0.1
    # the chosen face in .faces is the refined one; refining twice changes nothing
    assert any(f.landmarks is det.landmarks for f in det.faces)
    assert refine_face(rgb, det.face) is not None
    np.testing.assert_array_equal(refine_face(rgb, det.face).landmarks, det.landmarks)
    faces = detect_faces(rgb, variants=2)
    assert faces and all(f.variants == 2 for f in faces)
    np.testing.assert_allclose(faces[0].landmarks, predict_landmarks(rgb, faces[0].box, 2))
    # a given box where nothing is detected is refined too
    blank = np.full((400, 400, 3), 128, np.uint8)
    boxed = detect_landmarks(blank, box=(100, 100, 300, 300), variants=3)
    assert boxed.source == "box" and boxed.variants == 3 and np.isfinite(boxed.landmarks).all()
    with pytest.raises(ValueError, match="variants"):
        detect_landmarks(rgb, variants=0)


def test_refinement_lowers_the_contour_error_on_helen():
    """The odd-indexed images of the first 40 HELEN test faces (sorted by name; the default was
    chosen on the even-indexed images of the whole set): the refined contour error and NME68 are
    below the single prediction's."""
    jpgs = sorted(shared_path("data", "helen-test").glob("*.jpg"))[1:40:2]
    plain_c, ref_c, plain_n, ref_n = [], [], [], []
    for jpg in jpgs:
        rgb = load_image(jpg).rgb
        truth = read_landmarks(jpg.with_suffix(".pts"))
        det = detect_landmarks(rgb, box=face_box_from_landmarks(truth), variants=1)
        ref = refine_face(rgb, det.face)
        plain_c.append(contour_error(det.landmarks, truth))
        ref_c.append(contour_error(ref.landmarks, truth))
        plain_n.append(normalized_error(det.landmarks, truth))
        ref_n.append(normalized_error(ref.landmarks, truth))
    assert np.mean(ref_c) < np.mean(plain_c), (np.mean(ref_c), np.mean(plain_c))
    assert np.mean(ref_n) < np.mean(plain_n), (np.mean(ref_n), np.mean(plain_n))


# --------------------------------------------------------------------------- command line


def test_cli_variants_option(tmp_path, capsys, model_path, monkeypatch):
    import json

    from faceedit.cli import main

    image = shared_path("data", "fixtures", "takeo.jpg")
    rgb = load_image(image).rgb
    one, default = tmp_path / "one.pts", tmp_path / "default.pts"
    assert main(["landmarks", str(image), "--variants", "1", "--out", str(one)]) == 0
    assert "landmarks: a single prediction" in capsys.readouterr().out
    assert main(["landmarks", str(image), "--out", str(default)]) == 0
    assert f"landmarks: mean of {DEFAULT_VARIANTS} predictions" in capsys.readouterr().out
    np.testing.assert_allclose(read_landmarks(one), detect_landmarks(rgb, variants=1).landmarks, atol=1e-3)
    np.testing.assert_allclose(read_landmarks(default), detect_landmarks(rgb).landmarks, atol=1e-3)
    with pytest.raises(SystemExit):
        main(["landmarks", str(image), "--variants", str(MAX_VARIANTS + 1)])
    capsys.readouterr()
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    targets = {}
    for n in (1, 4):
        out = tmp_path / f"fit{n}.json"
        assert main(["fit", str(image), "--variants", str(n), "--json", str(out)]) == 0
        targets[n] = np.asarray(json.loads(out.read_text())["target_landmarks"])
    np.testing.assert_allclose(targets[1], detect_landmarks(rgb, variants=1).landmarks, atol=1e-6)
    np.testing.assert_allclose(targets[4], detect_landmarks(rgb, variants=4).landmarks, atol=1e-6)
