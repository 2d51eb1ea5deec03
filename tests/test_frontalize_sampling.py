"""frontalize(sample_photo=...): the pixels the photo saw come straight from the photo (one
resampling: output pixel -> surface point -> photo), the atlas only for filled pixels."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path


@pytest.fixture(scope="module")
def lfpw(model):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    img = shared_path("data", "fixtures", "lfpw_image_0010.jpg")   # yaw ~ +26
    return load_image(img).rgb, fit_face(model, read_landmarks(img.with_suffix(".pts")))


def test_retexel_with_the_render_own_corners_is_its_texel_map(model):
    """retexel() of the corners the render was made with gives back the render's own texel map;
    the compiled and the numpy path agree."""
    from faceedit.render import kernels
    from faceedit.render.atlas import atlas_for
    from faceedit.render.renderer import render_geometry, retexel
    from faceedit.render.texture import camera_points, facing_cosine
    from faceedit.fit import Pose

    atlas = atlas_for(model, skin_tiles=1, skin_tile=256)
    v = np.asarray(model.neutral, np.float64)
    pose = Pose.from_angles(20.0, 5.0, 0.0, 12.0, np.array([150.0, 160.0]))
    xy, z = camera_points(v, pose)
    cull = facing_cosine(np.asarray(v, np.float32), atlas.triangles, np.asarray(pose.rotation, np.float32)[2]) <= 0
    g = render_geometry(xy, z, atlas.triangles, atlas.corner_px, (320, 300), cull=cull)
    assert g.coverage.sum() > 20000
    t = retexel(g, xy, atlas.triangles, atlas.corner_px)
    np.testing.assert_allclose(t[g.coverage], g.texel[g.coverage], atol=1e-3)
    assert (t[~g.coverage] == -1).all()
    # another corner set: the photo positions (here a shifted and scaled copy of xy)
    other = 2.0 * xy + np.array([5.0, -3.0])
    t2 = retexel(g, xy, atlas.triangles, other[atlas.triangles])
    ys, xs = np.nonzero(g.coverage)
    np.testing.assert_allclose(t2[ys, xs], 2.0 * np.stack([xs, ys], 1) + np.array([5.0, -3.0]), atol=1e-2)
    assert kernels.native() is not None, "the compiled kernels are built by make install"
    import faceedit.render.renderer as R

    old, R.native = R.native, lambda: None  # the numpy path
    try:
        t3 = retexel(g, xy, atlas.triangles, other[atlas.triangles])
    finally:
        R.native = old
    np.testing.assert_allclose(t3[ys, xs], t2[ys, xs], atol=1e-3)


def _photo_at_surface(model, fit, r, rgb):
    """For each covered pixel the photo's colour at the same surface point (bilinear) -> (ys, xs, colours)."""
    import cv2

    from faceedit.render.texture import camera_points

    v = model.vertices(fit.identity, fit.expression)
    tris = np.asarray(model.triangles, np.int64)
    ys, xs = np.nonzero(r.visible)
    t = tris[r.triangle[ys, xs]]
    out = camera_points(v, r.pose)[0]
    a, b, c = out[t[:, 0]], out[t[:, 1]], out[t[:, 2]]
    d = (b[:, 1] - c[:, 1]) * (a[:, 0] - c[:, 0]) + (c[:, 0] - b[:, 0]) * (a[:, 1] - c[:, 1])
    w0 = ((b[:, 1] - c[:, 1]) * (xs - c[:, 0]) + (c[:, 0] - b[:, 0]) * (ys - c[:, 1])) / d
    w1 = ((c[:, 1] - a[:, 1]) * (xs - c[:, 0]) + (a[:, 0] - c[:, 0]) * (ys - c[:, 1])) / d
    w = np.stack([w0, w1, 1 - w0 - w1], 1)
    src = (camera_points(v, fit.pose)[0][t] * w[:, :, None]).sum(1).astype(np.float32)
    n = src.shape[0]
    pad = np.zeros((-n % 1024, 2), np.float32)
    grid = np.concatenate([src, pad]).reshape(-1, 1024, 2)  # remap wants fewer than 32767 rows
    want = cv2.remap(rgb, grid[..., 0], grid[..., 1], cv2.INTER_LINEAR).reshape(-1, 3)[:n].astype(np.float64)
    return ys, xs, want


def test_seen_pixels_are_the_photo_itself_and_sharper_than_through_the_atlas(model, lfpw):
    import cv2

    from faceedit.render.frontalize import frontalize

    rgb, fit = lfpw
    direct = frontalize(rgb, model, fit, sample_photo=True)
    atlas = frontalize(rgb, model, fit, sample_photo=False)
    np.testing.assert_array_equal(direct.coverage, atlas.coverage)
    ys, xs, want = _photo_at_surface(model, fit, direct, rgb)
    assert ys.size > 30000
    e_direct = np.abs(direct.image[ys, xs, :3] - want).mean(1)
    e_atlas = np.abs(atlas.image[ys, xs, :3] - want).mean(1)
    assert np.percentile(e_direct, 95) < 3.0          # exact up to rounding
    assert e_atlas.mean() > 2.0 * e_direct.mean()       # two resamplings blur
    # the filled pixels are the same (the atlas) either way
    f = direct.filled
    assert f.sum() > 1000
    np.testing.assert_array_equal(direct.image[f], atlas.image[f])

    def detail(img):  # mean |Laplacian| over the seen face
        grey = cv2.cvtColor(np.ascontiguousarray(img[:, :, :3]), cv2.COLOR_RGB2GRAY).astype(np.float32)
        inner = cv2.erode(direct.visible.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        return np.abs(cv2.Laplacian(grey, cv2.CV_32F))[inner].mean()

    assert detail(direct.image) > 1.1 * detail(atlas.image)


def test_a_callers_own_texture_is_what_shows(model, lfpw):
    """A texture passed in that is not frontalize's own (e.g. wrinkles painted on it) is drawn as
    it is by default (sample_photo=None); frontalize's own texture keeps the direct sampling."""
    from dataclasses import replace

    from faceedit.render.frontalize import frontalize

    rgb, fit = lfpw
    first = frontalize(rgb, model, fit)
    assert first.texture.plain
    again = frontalize(rgb, model, fit, texture=first.texture)
    np.testing.assert_array_equal(again.image, first.image)
    painted = replace(first.texture, image=np.full_like(first.texture.image, 200), plain=False)
    own = frontalize(rgb, model, fit, texture=painted)
    assert (own.image[own.coverage][:, :3] == 200).all()


def test_frontal_fill_keeps_more_of_what_the_photo_saw(model):
    """fill_keep (FILL_KEEP 0.3 for frontal images, fill.KEEP 0.5 elsewhere): a lower threshold keeps
    the photo's grazing-angle texels, so less of a turned face is filled from the mirror."""
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.render.fill import KEEP
    from faceedit.render.frontalize import FILL_KEEP, frontalize

    img = shared_path("data", "fixtures", "breakingbad.jpg")   # yaw ~ +45
    rgb = load_image(img).rgb
    fit = fit_face(model, read_landmarks(img.with_suffix(".pts")))
    assert FILL_KEEP < KEEP
    low, high = frontalize(rgb, model, fit), frontalize(rgb, model, fit, fill_keep=KEEP)
    np.testing.assert_array_equal(low.coverage, high.coverage)
    assert high.filled[~low.filled].sum() > 0 and not (low.filled & ~high.filled).any()
    assert low.filled_fraction < high.filled_fraction - 0.02
