"""frontalize(): real photos (a frontal and a turned face), options, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.errors import FrontalizeError


def _fit(model, name):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    img = shared_path("data", "fixtures", name + ".jpg")
    rgb = load_image(img).rgb
    return rgb, fit_face(model, read_landmarks(img.with_suffix(".pts")))


@pytest.fixture(scope="module")
def turned(model):
    return _fit(model, "breakingbad")   # yaw ~ +45


@pytest.fixture(scope="module")
def frontal(model):
    return _fit(model, "takeo")   # yaw ~ -8


def test_frontalize_turned_face_rgba_with_filled_hidden_half(model, turned):
    from faceedit.render.frontalize import EYE_DISTANCE, EYE_Y, frontalize

    rgb, fit = turned
    assert fit.pose.yaw > 30
    r = frontalize(rgb, model, fit)
    assert r.image.shape == (512, 512, 4) and r.image.dtype == np.uint8
    alpha = r.image[:, :, 3]
    assert set(np.unique(alpha)) <= {0, 255}
    np.testing.assert_array_equal(alpha > 0, r.coverage)
    assert 0.25 < r.coverage_fraction < 0.8
    # yaw and roll 0, the fit's pitch kept (KEEP_PITCH)
    yaw, pitch, roll = r.pose.angles
    assert abs(yaw) < 1e-6 and abs(roll) < 1e-6 and pitch == pytest.approx(fit.pose.pitch, abs=1e-6)
    # eyes at the canonical places
    from faceedit.render.texture import camera_points

    v = model.vertices(fit.identity, fit.expression)
    lm = camera_points(v[fit.landmark_vertices], r.pose)[0]
    eyes = np.stack([lm[36:42].mean(0), lm[42:48].mean(0)])
    np.testing.assert_allclose(eyes[:, 1], EYE_Y * 512, atol=1.0)
    np.testing.assert_allclose(eyes[1, 0] - eyes[0, 0], EYE_DISTANCE * 512, atol=1.0)
    # the subject turned to their right (yaw > 0): their right half (image left) is filled
    ys, xs = np.nonzero(r.filled)
    assert r.filled_fraction > 0.15
    assert np.mean(xs < 256) > 0.8
    # the face is not black where filled, and the seen half shows the photo's colours
    face = r.image[:, :, :3][r.coverage].astype(float)
    assert face.mean() > 60
    assert r.image[:, :, :3][r.filled].mean() > 40
    assert set(r.timings) >= {"texture", "fill", "render"}


def test_frontal_face_needs_little_fill_and_photo_background_has_no_holes(model, frontal):
    from faceedit.render.frontalize import frontalize

    rgb, fit = frontal
    assert abs(fit.pose.yaw) < 20
    r = frontalize(rgb, model, fit, background="photo", size=300)
    assert r.image.shape == (300, 300, 3)
    assert r.filled_fraction < 0.25
    # every pixel of the background comes from the photo (no black holes around the face)
    outside = ~r.coverage
    dark = (r.image[outside].max(1) < 8).mean()
    assert dark < 0.02


def test_neutral_closes_an_open_mouth_and_keeps_the_photo_frame(model, frontal):
    from faceedit.render.frontalize import frontalize

    rgb, fit = frontal
    a = frontalize(rgb, model, fit, canonical=False)
    assert a.image.shape == rgb.shape[:2] + (4,)
    assert np.isclose(a.pose.scale, fit.pose.scale)
    b = frontalize(rgb, model, fit, neutral=True, canonical=False)
    assert not np.array_equal(a.coverage, b.coverage) or not np.array_equal(a.image, b.image)


def test_bad_input_gives_clear_errors(model, turned):
    from faceedit.fit import Pose
    from faceedit.render.frontalize import frontalize

    rgb, fit = turned
    with pytest.raises(FrontalizeError, match="another size"):
        frontalize(rgb[: rgb.shape[0] // 3, : rgb.shape[1] // 3], model, fit)
    other = type(fit)(**{**fit.__dict__, "identity": fit.identity[:50]})
    with pytest.raises(FrontalizeError, match="another face model"):
        frontalize(rgb, model, other)
    p = fit.pose
    far = type(fit)(**{**fit.__dict__, "pose": Pose.from_angles(80.0, 0.0, 0.0, p.scale, p.translation)})
    with pytest.raises(FrontalizeError, match="80 degrees"):
        frontalize(rgb, model, far)
    with pytest.raises(FrontalizeError, match="background"):
        frontalize(rgb, model, fit, background="white")
    # between 60 and 75 degrees: frontalized, with a warning, no empty or NaN-looking image
    turned = type(fit)(**{**fit.__dict__, "pose": Pose.from_angles(66.0, 0.0, 0.0, p.scale, p.translation)})
    r = frontalize(rgb, model, turned, size=128)
    assert r.warnings and "66 degrees" in r.warnings[0]
    assert r.coverage.any() and r.image.dtype == np.uint8
