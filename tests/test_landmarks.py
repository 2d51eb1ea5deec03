"""Face detection and 68 landmarks (faceedit.landmarks), overlay drawing
(faceedit.render.overlay), the demo photo and `faceedit landmarks`, on real photos."""

from __future__ import annotations

import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from datapaths import ROOT, shared_path
from faceedit.cli import main
from faceedit.errors import ImageError, NoFaceError
from faceedit.io import load_image, read_landmarks
from faceedit.io.landmark_files import parse_pts
from faceedit.landmarks import (
    IBUG_GROUPS, Detection, Face, detect_faces, detect_landmarks, face_box_from_landmarks,
    load_models, main_face, normalized_error, predict_landmarks,
)
from faceedit.landmarks.detect import DETECT_MAX_SIDE, box_iou, larger_near_misses
from faceedit.render.overlay import (
    GROUP_COLORS, draw_box, draw_points, draw_polyline, draw_segments, landmark_overlay,
)

FIXTURES = ("breakingbad", "einstein", "takeo", "lfpw_image_0010")
MAX_ERROR = 0.08  # normalized by the outer-eye-corner distance (iBUG 36-45)
HELEN_STEP = 15   # every 15th of the sorted HELEN test photos: 22 faces


def fixture(name: str):
    """(rgb, annotated (68, 2) points) of a fixture photo."""
    rgb = load_image(shared_path("data", "fixtures", f"{name}.jpg")).rgb
    return rgb, read_landmarks(shared_path("data", "fixtures", f"{name}.pts"))


def helen_sample():
    jpgs = sorted(shared_path("data", "helen-test").glob("*.jpg"))
    assert len(jpgs) == 330
    return jpgs[::HELEN_STEP]


def scaled(points, sx, sy):
    """Landmarks (pixel centres) of an image resized by sx, sy."""
    return np.c_[(points[:, 0] + 0.5) * sx - 0.5, (points[:, 1] + 0.5) * sy - 0.5]


# --------------------------------------------------------------------------- accuracy


def test_models_are_loaded_once():
    assert load_models() is load_models()


@pytest.mark.parametrize("name", FIXTURES)
def test_fixture_landmarks_match_the_annotation(name):
    rgb, truth = fixture(name)
    det = detect_landmarks(rgb, box=face_box_from_landmarks(truth))
    assert isinstance(det, Face) and det.source == "detector"
    assert det.landmarks.shape == (68, 2) and det.landmarks.dtype == np.float64
    err = normalized_error(det.landmarks, truth)
    print(f"{name}: normalized error {err:.4f} (upsample {det.upsample}, {det.n_faces} faces)")
    assert err < MAX_ERROR


def test_helen_sample_landmarks_match_the_annotation():
    errors = []
    for path in helen_sample():
        rgb = load_image(path).rgb
        truth = read_landmarks(path.with_suffix(".pts"))
        det = detect_landmarks(rgb, box=face_box_from_landmarks(truth))
        assert det.source == "detector", f"{path.name}: the annotated face was not detected"
        errors.append(normalized_error(det.landmarks, truth))
    errors = np.array(errors)
    print(f"HELEN sample of {len(errors)}: normalized error mean {errors.mean():.4f}, "
          f"median {np.median(errors):.4f}, max {errors.max():.4f}")
    assert len(errors) >= 20
    assert (errors < MAX_ERROR).all(), dict(zip([p.name for p in helen_sample()], errors.round(4)))


def test_single_face_photos_without_a_box():
    for name in ("einstein", "takeo", "lfpw_image_0010"):
        rgb, truth = fixture(name)
        det = detect_landmarks(rgb)
        assert det.n_faces == 1 and det.upsample_tried == (0,)
        assert normalized_error(det.landmarks, truth) < MAX_ERROR


def test_upsampling_only_when_level_0_finds_nothing():
    # level 1 finds a false face on the einstein photo with a higher score than the real one
    rgb, truth = fixture("einstein")
    up1 = detect_faces(rgb, upsample=1)
    assert up1 and normalized_error(up1[0].landmarks, truth) > 1.0
    det = detect_landmarks(rgb)
    assert det.upsample == 0 and det.upsample_tried == (0,)
    assert normalized_error(det.landmarks, truth) < MAX_ERROR


def test_small_face_is_found_by_upsampling():
    rgb, truth = fixture("takeo")
    small = cv2.resize(rgb, (75, 112), interpolation=cv2.INTER_AREA)  # face ~55 px < the 80 px window
    det = detect_landmarks(small)
    assert det.upsample_tried == (0, 1) and det.upsample == 1
    sx, sy = 75 / rgb.shape[1], 112 / rgb.shape[0]
    assert normalized_error(det.landmarks, scaled(truth, sx, sy)) < MAX_ERROR


def test_huge_photo_is_searched_downscaled_and_predicted_at_full_size():
    rgb, truth = fixture("lfpw_image_0010")  # 1024 x 819
    big = cv2.resize(rgb, (5120, 4095), interpolation=cv2.INTER_LINEAR)
    sx, sy = 5120 / rgb.shape[1], 4095 / rgb.shape[0]
    det = detect_landmarks(big)
    assert det.image_size == (5120, 4095) and max(det.detect_size) == DETECT_MAX_SIDE
    big_truth = scaled(truth, sx, sy)
    assert box_iou(det.box, face_box_from_landmarks(big_truth)) > 0.5
    assert normalized_error(det.landmarks, big_truth) < MAX_ERROR


def test_grey_photo():
    img = load_image(shared_path("data", "yale", "subject03.normal.png"))
    faces = detect_faces(img.rgb)
    assert len(faces) == 1
    x0, y0, x1, y1 = faces[0].box
    assert 60 < x1 - x0 < 200 and 0 <= x0 and x1 <= 320  # a face-sized box inside the photo
    eyes = faces[0].landmarks[[36, 45]]
    assert eyes[0, 0] < eyes[1, 0]  # subject's right eye on the image's left


# --------------------------------------------------------------------------- no face / several faces


@pytest.mark.parametrize("kind", ["uniform", "noise", "background"])
def test_no_face_gives_a_helpful_error(kind):
    if kind == "uniform":
        rgb = np.full((300, 400, 3), 128, np.uint8)
    elif kind == "noise":
        rgb = np.random.default_rng(0).integers(0, 256, (300, 400, 3), dtype=np.uint8)
    else:  # the car seats below the two faces of the breakingbad photo
        rgb = np.ascontiguousarray(fixture("breakingbad")[0][330:576, 520:1024])
    h, w = rgb.shape[:2]
    assert detect_faces(rgb) == []
    with pytest.raises(NoFaceError) as err:
        detect_landmarks(rgb)
    msg = str(err.value)
    assert f"{w}x{h}" in msg and "upsample levels 0, 1 and 2" in msg and ".pts" in msg


def test_no_face_message_of_a_large_image_mentions_the_copy():
    rgb = np.full((1500, 3000, 3), 90, np.uint8)
    with pytest.raises(NoFaceError, match=r"3000x1500 image \(searched on a 1024x512 copy\).*levels 0 and 1;"):
        detect_landmarks(rgb)


def two_faces():
    """lfpw (1024 x 819) and takeo scaled to the same height, side by side."""
    a, ta = fixture("lfpw_image_0010")
    b, tb = fixture("takeo")
    s = a.shape[0] / b.shape[0]
    b2 = cv2.resize(b, (round(b.shape[1] * s), a.shape[0]), interpolation=cv2.INTER_LINEAR)
    tb2 = scaled(tb, b2.shape[1] / b.shape[1], b2.shape[0] / b.shape[0]) + [a.shape[1], 0]
    return np.ascontiguousarray(np.hstack([a, b2])), ta, tb2, a.shape[1]


def test_several_faces_are_all_returned_best_first():
    rgb, left_truth, right_truth, split = two_faces()
    faces = detect_faces(rgb)
    assert len(faces) == 2
    scores = [f.score for f in faces]
    assert scores == sorted(scores, reverse=True)
    sides = sorted((f.box[2] <= split) for f in faces)
    assert sides == [False, True]  # one face in each half
    det = detect_landmarks(rgb)
    assert isinstance(det, Detection) and det.n_faces == 2
    largest = max(faces, key=lambda f: f.width * f.height)
    assert det.box == largest.box and det.score == largest.score  # the main subject
    # both faces have their own landmarks
    for truth in (left_truth, right_truth):
        best = min(normalized_error(f.landmarks, truth) for f in faces)
        assert best < MAX_ERROR


def test_the_main_subject_is_the_largest_face_not_the_highest_score():
    # breakingbad at upsample 1: the large annotated face scores 0.07, a smaller one 0.62
    rgb, truth = fixture("breakingbad")
    det = detect_landmarks(rgb, upsample=1)
    assert det.n_faces >= 2
    best_score = max(det.faces, key=lambda f: f.score)
    assert normalized_error(best_score.landmarks, truth) > 1  # the old rule: the wrong face
    assert det.score < best_score.score
    assert all(det.width * det.height >= f.width * f.height for f in det.faces)
    assert normalized_error(det.landmarks, truth) < MAX_ERROR  # the annotated face
    assert det.faces[main_face(det.faces)].box == det.box


def test_a_larger_near_miss_confirmed_by_the_cnn_is_the_main_subject():
    # breakingbad at level 0: the annotated face is turned and scores -0.12 (below the threshold),
    # three times the area of the confident one; the CNN detector confirms it, so it is chosen
    rgb, truth = fixture("breakingbad")
    det = detect_landmarks(rgb)
    assert det.upsample_tried == (0,) and det.n_faces == 2
    assert normalized_error(det.landmarks, truth) < MAX_ERROR
    assert det.score < 0 < max(f.score for f in det.faces)
    # the HOG detector alone keeps only the confident face
    assert normalized_error(detect_landmarks(rgb, detector="hog").landmarks, truth) > 1


def test_larger_near_misses_rule():
    conf, small_miss, big_miss, overlapping = ((0, 0, 100, 100), 0.6), ((300, 0, 350, 50), -0.1), \
        ((400, 0, 600, 200), -0.2), ((10, 10, 140, 140), -0.1)
    assert larger_near_misses([conf, small_miss, big_miss, overlapping]) == [big_miss]
    assert larger_near_misses([small_miss, big_miss]) == []  # no confident face: nothing to compare
    assert larger_near_misses([conf]) == []


def test_main_face_rule():
    lm = np.zeros((68, 2))
    small, big, big_better = (Face((0, 0, 50, 50), 2.0, lm), Face((100, 0, 200, 100), 0.1, lm),
                              Face((300, 0, 400, 100), 0.5, lm))
    assert main_face([small, big]) == 1
    assert main_face([small, big, big_better]) == 2  # same size: the higher score
    with pytest.raises(ValueError):
        main_face([])


def test_a_box_picks_the_face_it_overlaps():
    rgb, left_truth, right_truth, split = two_faces()
    for truth in (left_truth, right_truth):
        det = detect_landmarks(rgb, box=face_box_from_landmarks(truth))
        assert det.source == "detector" and det.n_faces == 2
        assert normalized_error(det.landmarks, truth) < MAX_ERROR


def test_a_box_continues_the_ladder_until_a_face_overlaps_it():
    # breakingbad with the HOG detector alone: level 0 finds only the front face; the annotated one
    # (turned) appears at level 1
    rgb, truth = fixture("breakingbad")
    assert box_iou(detect_landmarks(rgb, detector="hog").box, face_box_from_landmarks(truth)) == 0
    det = detect_landmarks(rgb, box=face_box_from_landmarks(truth), detector="hog")
    assert det.upsample_tried == (0, 1) and det.upsample == 1
    assert normalized_error(det.landmarks, truth) < MAX_ERROR


def test_box_fallback_runs_the_predictor_in_the_box():
    rgb, truth = fixture("lfpw_image_0010")
    box = face_box_from_landmarks(truth)
    points = predict_landmarks(rgb, box)
    assert normalized_error(points, truth) < MAX_ERROR
    # a box where the detector finds nothing: the predictor still answers, marked as such
    blank = np.full((400, 400, 3), 128, np.uint8)
    det = detect_landmarks(blank, box=(100, 100, 300, 300))
    assert det.source == "box" and math.isnan(det.score) and det.upsample is None and det.n_faces == 0
    assert det.landmarks.shape == (68, 2)
    assert (det.landmarks > 0).all() and (det.landmarks < 400).all()


def test_bad_input():
    rgb, _ = fixture("takeo")
    with pytest.raises(ImageError):
        detect_landmarks(rgb[:, :, 0])
    with pytest.raises(ImageError):
        detect_faces(rgb.astype(np.float32))
    with pytest.raises(NoFaceError, match="outside"):
        predict_landmarks(rgb, (1000, 1000, 1100, 1100))
    with pytest.raises(ValueError):
        detect_landmarks(rgb, box=(50, 50, 40, 60))
    with pytest.raises(ValueError):
        detect_faces(rgb, upsample=7)


def test_normalized_error_definition():
    _, truth = fixture("takeo")
    iod = np.linalg.norm(truth[36] - truth[45])
    assert normalized_error(truth, truth) == 0
    assert normalized_error(truth + [0.1 * iod, 0], truth) == pytest.approx(0.1)
    moved = truth.copy()
    moved[0] += [0, 68 * 0.05 * iod]  # one point off by 68 * 0.05 eye distances
    assert normalized_error(moved, truth) == pytest.approx(0.05)


def test_face_box_from_landmarks_matches_the_detector_box():
    rgb, truth = fixture("lfpw_image_0010")
    det = detect_landmarks(rgb)
    assert box_iou(face_box_from_landmarks(truth), det.box) > 0.7


# --------------------------------------------------------------------------- overlay


def blank(h=60, w=80):
    return np.zeros((h, w, 3), np.uint8)


def test_draw_points():
    canvas = blank()
    out = draw_points(canvas, np.array([[10.0, 20.0], [np.nan, 5.0], [70.0, 50.0]]),
                      np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]]), radius=3)
    assert out is canvas
    assert canvas[20, 10].tolist() == [255, 0, 0]
    assert canvas[50, 70].tolist() == [0, 0, 255]
    assert canvas[30, 40].tolist() == [0, 0, 0]
    assert not (canvas == [0, 255, 0]).all(axis=2).any()  # the NaN point is skipped
    assert (canvas[:, 30:60] == 0).all()


def test_draw_polyline_open_closed_and_split_by_nan():
    square = np.array([[10.0, 10.0], [50.0, 10.0], [50.0, 40.0], [10.0, 40.0]])
    open_ = draw_polyline(blank(), square, (255, 255, 255), antialias=False)
    closed = draw_polyline(blank(), square, (255, 255, 255), closed=True, antialias=False)
    assert open_[10, 30].any() and open_[40, 30].any() and not open_[25, 10].any()
    assert closed[25, 10].any()
    split = draw_polyline(blank(), np.array([[10.0, 10.0], [50.0, 10.0], [np.nan, 0], [50.0, 40.0],
                                             [10.0, 40.0]]), (255, 255, 255), antialias=False)
    assert split[10, 30].any() and split[40, 30].any() and not split[25, 50].any()


def test_draw_segments_and_box():
    c = draw_segments(blank(), np.array([[5.0, 5.0], [5.0, 50.0]]), np.array([[70.0, 5.0], [np.nan, 1.0]]),
                      (0, 255, 0), antialias=False)
    assert c[5, 40].tolist() == [0, 255, 0] and not c[50, 40].any()
    b = draw_box(blank(), (10, 20, 30, 50), (255, 0, 0))
    assert b[20, 20].tolist() == [255, 0, 0] and b[49, 20].tolist() == [255, 0, 0]
    assert b[35, 10].tolist() == [255, 0, 0] and b[35, 29].tolist() == [255, 0, 0]
    assert not b[35, 20].any() and not b[50, 20].any()
    with pytest.raises(ValueError):
        draw_points(np.zeros((10, 10), np.uint8), [[1, 1]])


def test_landmark_overlay_colours_the_groups():
    rgb, truth = fixture("lfpw_image_0010")
    before = rgb.copy()
    out = landmark_overlay(rgb, truth, box=face_box_from_landmarks(truth), lines=False)
    np.testing.assert_array_equal(rgb, before)  # the input is not drawn on
    for name in ("jaw", "right_eye", "outer_lips"):
        i = IBUG_GROUPS[name][len(IBUG_GROUPS[name]) // 2]
        x, y = np.rint(truth[i]).astype(int)
        assert out[y, x].tolist() == list(GROUP_COLORS[name]), name
    assert GROUP_COLORS["jaw"] not in [GROUP_COLORS[g] for g in IBUG_GROUPS if g != "jaw"]
    # far from the face nothing changes
    np.testing.assert_array_equal(out[-50:, :100], rgb[-50:, :100])


# --------------------------------------------------------------------------- demo photo


def test_demo_photo_is_cached_once(tmp_path, monkeypatch):
    from skimage import data

    from faceedit.demo import demo_image, demo_image_path

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    path = demo_image_path()
    assert path == tmp_path / "faceedit" / "demo-astronaut.png" and path.is_file()
    stamp = path.stat().st_mtime_ns
    assert demo_image_path() == path and path.stat().st_mtime_ns == stamp
    np.testing.assert_array_equal(demo_image(), data.astronaut())
    assert [p.name for p in path.parent.iterdir()] == [path.name]
    det = detect_landmarks(demo_image())
    assert det.n_faces == 1 and box_iou(det.box, (179, 83, 267, 171)) > 0.6


# --------------------------------------------------------------------------- CLI


def test_cli_writes_pts_and_overlay(tmp_path, capsys):
    image = shared_path("data", "fixtures", "lfpw_image_0010.jpg")
    pts, png = tmp_path / "x.pts", tmp_path / "x.png"
    assert main(["landmarks", str(image), "--out", str(pts), "--overlay", str(png)]) == 0
    out = capsys.readouterr().out
    assert "1 face found" in out and "score" in out and "box x0=" in out
    assert str(pts) in out and str(png) in out
    truth = read_landmarks(image.with_suffix(".pts"))
    assert pts.read_text().startswith("version: 1\nn_points: 68\n{")
    assert normalized_error(read_landmarks(pts), truth) < MAX_ERROR
    rgb = load_image(image).rgb
    drawn = load_image(png).rgb
    assert drawn.shape == rgb.shape
    changed = (drawn != rgb).any(axis=2)
    ys, xs = np.nonzero(changed)
    x0, y0, x1, y1 = face_box_from_landmarks(truth)
    assert changed.sum() > 500
    assert xs.min() > x0 - 60 and xs.max() < x1 + 60 and ys.min() > y0 - 80 and ys.max() < y1 + 60


def test_cli_json_and_several_faces(tmp_path, capsys):
    from faceedit.io.images import save_image

    rgb, _, _, _ = two_faces()
    photo = save_image(tmp_path / "two.png", rgb)
    out_json = tmp_path / "two.json"
    assert main(["landmarks", str(photo), "--out", str(out_json)]) == 0
    out = capsys.readouterr().out
    assert "2 faces found, using the largest (the main subject)" in out
    import json

    doc = json.loads(out_json.read_text())
    assert doc["image"] == {"path": str(photo), "width": rgb.shape[1], "height": rgb.shape[0]}
    assert read_landmarks(out_json).shape == (68, 2)


def test_cli_all_lists_every_face_and_draws_them(tmp_path, capsys):
    import json

    image = shared_path("data", "fixtures", "breakingbad.jpg")
    truth = read_landmarks(image.with_suffix(".pts"))
    over = tmp_path / "all.png"
    assert main(["landmarks", str(image), "--upsample", "1", "--all", "--overlay", str(over)]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    faces = doc["faces"]
    assert len(faces) == 3 and sum(f["main"] for f in faces) == 1
    main_entry = next(f for f in faces if f["main"])
    np.testing.assert_allclose(main_entry["points"], doc["points"], atol=1e-3)
    assert normalized_error(np.asarray(doc["points"]), truth) < MAX_ERROR
    assert all(len(f["box"]) == 4 and np.asarray(f["points"]).shape == (68, 2) and f["score"] > 0 for f in faces)
    assert "3 faces found" in captured.err and captured.err.count("  face ") == 3
    # the file form reads back as the main face; .pts cannot hold several faces
    out = tmp_path / "all.json"
    assert main(["landmarks", str(image), "--upsample", "1", "--all", "--out", str(out)]) == 0
    np.testing.assert_allclose(read_landmarks(out), doc["points"], atol=1e-3)
    capsys.readouterr()
    assert main(["landmarks", str(image), "--all", "--out", str(tmp_path / "all.pts")]) == 1
    assert ".json" in capsys.readouterr().err and not (tmp_path / "all.pts").exists()
    # the overlay draws every face's landmarks, each in its own box
    src, drawn = load_image(image).rgb.astype(int), load_image(over).rgb.astype(int)
    changed = np.abs(drawn - src).sum(axis=2) > 60
    for f in faces:
        x0, y0, x1, y1 = (int(round(v)) for v in f["box"])
        inner = changed[y0 + 3:y1 - 3, x0 + 3:x1 - 3]  # inside the box outline: the landmarks
        assert inner.sum() > 100, f["box"]


def test_cli_prints_the_points_without_out(capsys):
    image = shared_path("data", "fixtures", "takeo.jpg")
    assert main(["landmarks", str(image)]) == 0
    captured = capsys.readouterr()
    points = parse_pts(captured.out)
    assert points.shape == (68, 2)
    assert normalized_error(points, read_landmarks(image.with_suffix(".pts"))) < MAX_ERROR
    assert "1 face found" in captured.err


def test_cli_demo(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert main(["landmarks", "demo", "--out", str(tmp_path / "d.pts")]) == 0
    assert "demo-astronaut.png" in capsys.readouterr().out


def test_cli_errors(tmp_path, capsys):
    assert main(["landmarks", str(tmp_path / "missing.jpg")]) == 1
    assert "no such file" in capsys.readouterr().err
    image = shared_path("data", "fixtures", "takeo.jpg")
    assert main(["landmarks", str(image), "--out", str(tmp_path / "x.txt")]) == 1
    assert ".pts" in capsys.readouterr().err and not (tmp_path / "x.txt").exists()
    assert main(["landmarks", str(image), "--overlay", str(tmp_path / "x.gifx")]) == 1
    capsys.readouterr()
    from faceedit.io.images import save_image

    grey = save_image(tmp_path / "grey.png", np.full((300, 300, 3), 128, np.uint8))
    assert main(["landmarks", str(grey)]) == 1
    assert "no face found" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["landmarks", str(image), "--box", "1,2,3"])


def test_cli_box_and_upsample(tmp_path, capsys):
    image = shared_path("data", "fixtures", "breakingbad.jpg")
    truth = read_landmarks(image.with_suffix(".pts"))
    box = ",".join(f"{v:.1f}" for v in face_box_from_landmarks(truth))
    pts = tmp_path / "walter.pts"
    assert main(["landmarks", str(image), "--box", box, "--upsample", "1", "--out", str(pts)]) == 0
    out = capsys.readouterr().out
    assert "overlapping --box most" in out
    assert normalized_error(read_landmarks(pts), truth) < MAX_ERROR


def test_entry_point_runs(tmp_path):
    image = shared_path("data", "fixtures", "takeo.jpg")
    result = subprocess.run([sys.executable, "-m", "faceedit", "landmarks", str(image), "--out",
                             str(tmp_path / "t.pts")], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "1 face found" in result.stdout
    assert read_landmarks(tmp_path / "t.pts").shape == (68, 2)


# --------------------------------------------------------------------------- marker size (issue 7, item 11)


def test_marker_size_follows_the_face_and_the_zoom():
    from faceedit.render.overlay import MIN_MARKER_RADIUS, face_size, marker_size

    _, truth = fixture("lfpw_image_0010")
    size = face_size(truth)
    assert size == pytest.approx(float(np.ptp(truth, axis=0).max()))
    big, half = marker_size(size), marker_size(size / 2)
    assert big.radius == pytest.approx(2 * half.radius) and big.line_width >= half.line_width >= 1
    assert marker_size(size, zoom=0.5).radius == pytest.approx(half.radius)
    assert marker_size(size, zoom=4, max_radius=6).radius == 6
    assert marker_size(5.0).radius == MIN_MARKER_RADIUS  # still visible on a tiny face
    with pytest.raises(ValueError):
        marker_size(size, zoom=0)

