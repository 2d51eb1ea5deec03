"""Landmarks that do not belong to the photo (faceedit.landmarks.validate, `faceedit fit --landmarks`),
on the fixtures: each photo's own .pts, and another photo's."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.cli import main
from faceedit.errors import LandmarkFileError
from faceedit.io import load_image, read_landmarks
from faceedit.landmarks.detect import detect_faces
from faceedit.landmarks.validate import AGREE_IOU, check_landmarks, detector_agreement, points_inside


def photo(name):
    image = load_image(shared_path("data", "fixtures", f"{name}.jpg"))
    return image, [f.box for f in detect_faces(image.rgb)]


def pts(name):
    return read_landmarks(shared_path("data", "fixtures", f"{name}.pts"))


@pytest.mark.parametrize("name", ["einstein", "takeo", "lfpw_image_0010"])
def test_a_photos_own_landmarks_pass(name):
    image, boxes = photo(name)
    assert check_landmarks(pts(name), image.size, boxes) == []
    assert detector_agreement(pts(name), boxes) >= AGREE_IOU


def test_another_photos_landmarks_inside_the_photo_are_warned_about():
    image, boxes = photo("einstein")  # 817x1024; takeo's points (150x225 photo) land top-left
    warnings = check_landmarks(pts("takeo"), image.size, boxes, source="takeo.pts", photo="einstein.jpg")
    assert len(warnings) == 1
    assert "takeo.pts" in warnings[0] and "einstein.jpg" in warnings[0] and "detector" in warnings[0]
    assert detector_agreement(pts("takeo"), boxes) < AGREE_IOU


def test_no_point_inside_the_photo_is_refused():
    image, boxes = photo("takeo")  # 150x225; einstein's face is at x 360-450 px
    with pytest.raises(LandmarkFileError) as err:
        check_landmarks(pts("einstein"), image.size, boxes, source="einstein.pts", photo="takeo.jpg")
    msg = str(err.value)
    assert "einstein.pts" in msg and "none of its 68 points lies inside takeo.jpg" in msg and "150x225" in msg


def test_points_partly_outside_are_counted():
    image, boxes = photo("takeo")
    shifted = pts("takeo") + [image.width * 0.5, 0]  # the right half of the face leaves the photo
    inside = points_inside(shifted, image.size)
    assert 0 < inside.sum() < 68
    warnings = check_landmarks(shifted, image.size, None)
    assert len(warnings) == 1 and f"{68 - inside.sum()} of its 68 points lie outside" in warnings[0]
    # the pixel-centre convention: the image spans [-0.5, W - 0.5]
    assert points_inside(np.array([[-0.5, 0], [image.width - 0.5, 0], [image.width - 0.4, 0]]),
                         image.size).tolist() == [True, True, False]


def test_fit_warns_about_and_refuses_landmarks_of_another_photo(model_path, monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    einstein, takeo = (shared_path("data", "fixtures", f"{n}.jpg") for n in ("einstein", "takeo"))
    rc = main(["fit", str(einstein), "--landmarks", str(takeo.with_suffix(".pts"))])
    out = capsys.readouterr()
    assert rc == 0 and "faceedit: warning:" in out.err and "takeo.pts" in out.err and "yaw" in out.out
    rc = main(["fit", str(takeo), "--landmarks", str(einstein.with_suffix(".pts")), "--json", str(tmp_path / "f.json")])
    out = capsys.readouterr()
    assert rc == 1 and "none of its 68 points lies inside" in out.err and "einstein.pts" in out.err
    assert "yaw" not in out.out and not (tmp_path / "f.json").exists()
    rc = main(["fit", str(takeo), "--landmarks", str(takeo.with_suffix(".pts"))])
    out = capsys.readouterr()
    assert rc == 0 and "warning" not in out.err
