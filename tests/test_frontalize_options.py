"""frontalize()'s geometry and confidence options (frontid2): the fit's pitch kept, the drawn
identity shrunk toward the mean shape, the far side limited by the photo's jaw contour
(faceedit.render.silhouette)."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path


def _fit(model, name):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    img = shared_path("data", "fixtures", name + ".jpg")
    return load_image(img).rgb, fit_face(model, read_landmarks(img.with_suffix(".pts")))


@pytest.fixture(scope="module")
def turned(model):
    return _fit(model, "breakingbad")   # yaw ~ +45


def _eyes(model, identity, fit, pose):
    from faceedit.render.texture import camera_points

    v = model.vertices(identity, fit.expression)
    lm = camera_points(v[fit.landmark_vertices], pose)[0]
    return np.stack([lm[36:42].mean(0), lm[42:48].mean(0)])


def test_keep_pitch_keeps_only_the_fits_pitch_and_the_canonical_eyes(model, turned):
    from faceedit.render.frontalize import EYE_DISTANCE, EYE_Y, frontalize

    rgb, fit = turned
    assert abs(fit.pose.pitch) > 1.0
    r = frontalize(rgb, model, fit, size=256, keep_pitch=True, fill_keep=0.3)
    yaw, pitch, roll = r.pose.angles
    assert abs(yaw) < 1e-6 and abs(roll) < 1e-6
    assert pitch == pytest.approx(fit.pose.pitch, abs=1e-6)
    eyes = _eyes(model, fit.identity, fit, r.pose)
    np.testing.assert_allclose(eyes[:, 1], EYE_Y * 256, atol=1.0)
    np.testing.assert_allclose(eyes[1, 0] - eyes[0, 0], EYE_DISTANCE * 256, atol=1.0)
    flat = frontalize(rgb, model, fit, size=256, keep_pitch=False, fill_keep=0.3)
    assert np.allclose(flat.pose.rotation, np.eye(3))
    # the pitched face is drawn differently (a pitch of several degrees moves the nose and chin)
    assert (r.coverage != flat.coverage).mean() > 0.002
    assert np.isfinite(r.image.astype(float)).all()


def test_identity_weight_draws_the_mean_shape_with_the_photos_colours(model, turned):
    from faceedit.render.frontalize import EYE_DISTANCE, frontalize

    rgb, fit = turned
    base = frontalize(rgb, model, fit, size=256, background="photo")
    same = frontalize(rgb, model, fit, size=256, background="photo", identity_weight=1.0)
    np.testing.assert_array_equal(base.image, same.image)
    mean = frontalize(rgb, model, fit, size=256, background="photo", identity_weight=0.0)
    # the mean shape's eyes are placed canonically (the pose is computed from the drawn geometry)
    eyes = _eyes(model, np.zeros_like(fit.identity), fit, mean.pose)
    np.testing.assert_allclose(eyes[1, 0] - eyes[0, 0], EYE_DISTANCE * 256, atol=1.0)
    assert (mean.coverage != base.coverage).mean() > 0.002
    # the colours are the same photo's: the mean over the common face pixels stays close
    both = mean.coverage & base.coverage
    assert abs(mean.image[both].astype(float).mean() - base.image[both].astype(float).mean()) < 12


def test_outline_polygon_and_inside_distance_on_a_hand_checked_square():
    from faceedit.render.silhouette import inside_distance, outline_polygon

    sq = np.array([[0, 0], [100, 0], [100, 100], [0, 100]], float)
    d = inside_distance(np.array([[50.0, 50.0], [10.0, 50.0], [150.0, 50.0], [50.0, 98.0]]), sq)
    assert d[0] == pytest.approx(50.0, abs=2.0)
    assert d[1] == pytest.approx(10.0, abs=1.5)
    assert d[2] == 0.0
    assert d[3] == pytest.approx(2.0, abs=1.5)
    # 68 landmarks: the jaw 0-16 and the brows; the polygon's ends are raised above the brows
    lm = np.zeros((68, 2))
    t = np.linspace(np.pi, 0, 17)
    lm[:17] = np.stack([100 + 80 * np.cos(t), 100 + 80 * np.sin(t)], 1)  # a half circle below y=100
    lm[17:27] = np.stack([np.linspace(40, 160, 10), np.full(10, 60.0)], 1)
    poly = outline_polygon(lm)
    assert poly.shape == (19, 2)
    assert poly[0, 1] < 60 and poly[-1, 1] < 60       # above the brows
    inside = inside_distance(np.array([[100.0, 40.0], [100.0, 170.0], [100.0, 190.0]]), poly)
    assert inside[0] > 0 and inside[1] > 0 and inside[2] == 0.0


def test_silhouette_weight_limits_only_the_far_side(model, turned):
    from faceedit.render.frontalize import frontal_parts, frontalize
    from faceedit.render.silhouette import far_side, silhouette_weight

    rgb, fit = turned
    v = model.vertices(fit.identity, fit.expression)
    far = far_side(v, fit.pose, fit.landmark_vertices)
    # yaw > 0: the subject's right (model x < 0, image left in the frontal view) is turned away
    assert fit.pose.yaw > 30 and far.mean() > 0.3
    assert np.all(np.sign(v[far, 0]) == np.sign(v[np.asarray(fit.landmark_vertices)[0], 0]))
    atlas = frontal_parts(model, 256).atlas
    w = silhouette_weight(atlas, v, fit.pose, fit.landmark_vertices, fit.target_landmarks, 1.0 * fit.pose.scale)
    assert w.shape == atlas.shape and w.dtype == np.float32
    assert 0.0 <= w.min() and w.max() <= 1.0
    assert (w < 0.5).sum() > 500          # far-side texels beyond the detected jaw contour
    r0 = frontalize(rgb, model, fit, size=256, fill_keep=0.3)
    r1 = frontalize(rgb, model, fit, size=256, fill_keep=0.3, silhouette_cm=1.0)
    assert r1.filled_fraction > r0.filled_fraction
    # what became filled lies on the far side (image left for yaw > 0)
    new = r1.filled & ~r0.filled
    assert new.any() and np.mean(np.nonzero(new)[1] < 128) > 0.9
    assert np.isfinite(r1.image.astype(float)).all()
