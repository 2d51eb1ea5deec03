"""The compiled kernels of faceedit.render (faceedit/render/_kernels.c) against their numpy
reference code, on real fits (fixtures from ../shared): the same pixels, texels and colours.
The numpy path is what runs with FACEEDIT_NO_KERNELS=1 (or where the extension is not built)."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path


@pytest.fixture(scope="module")
def fits(model):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    out = []
    for name in ("takeo", "lfpw_image_0010"):  # a near-frontal face and a turned one
        img = shared_path("data", "fixtures", f"{name}.jpg")
        out.append((load_image(img).rgb, fit_face(model, read_landmarks(img.with_suffix(".pts")))))
    return out


@pytest.fixture
def numpy_only(monkeypatch):
    """Run a block on the numpy reference code: call it with True, then False to restore."""
    def switch(on: bool):
        monkeypatch.setenv("FACEEDIT_NO_KERNELS", "1" if on else "0")
    return switch


def test_the_kernels_are_built():
    from faceedit.render import kernels

    if not kernels.AVAILABLE:
        pytest.skip("faceedit.render._kernels is not built (no C compiler at install?)")
    assert kernels.native() is not None


def _require_kernels():
    from faceedit.render import kernels

    if not kernels.AVAILABLE:
        pytest.skip("faceedit.render._kernels is not built")


def test_rasterizer_kernel_is_the_numpy_rasterizer(model, fits):
    from faceedit.render.frontalize import frontal_parts, frontal_pose
    from faceedit.render.raster import _rasterize_numpy, rasterize_fast
    from faceedit.render.texture import camera_points

    _require_kernels()
    tris = frontal_parts(model, 384).atlas.triangles
    for rgb, fit in fits:
        v = model.vertices(fit.identity, fit.expression)
        for pose, shape, box in ((fit.pose, rgb.shape[:2], None),
                                 (frontal_pose(model, v, fit, 512, True), (512, 512), (60, 40, 470, 500))):
            xy, z = camera_points(v, pose)
            for depth in (z, None):
                a = rasterize_fast(xy, tris, shape, depth, want_bary=True, box=box)
                b = _rasterize_numpy(xy, tris, shape, depth, want_bary=True, box=box)
                assert (a[0] >= 0).sum() > 10000  # the face is drawn
                np.testing.assert_array_equal(a[0], b[0])
                np.testing.assert_array_equal(a[1], b[1])
                np.testing.assert_array_equal(a[2], b[2])


def test_rasterizer_kernel_refuses_triangles_outside_the_points():
    from faceedit.render.raster import rasterize_fast

    _require_kernels()
    pts = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]])
    with pytest.raises(IndexError):
        rasterize_fast(pts, np.array([[0, 1, 3]]), (8, 8), np.zeros(3))
    with pytest.raises(ValueError):
        rasterize_fast(pts, np.array([[0, 1, 2]]), (8, 8), np.zeros(2))


def test_texture_fill_and_frontal_image_match_the_numpy_code(model, fits, numpy_only, monkeypatch):
    from faceedit.render import fill
    from faceedit.render.fill import symmetric_fill
    from faceedit.render.frontalize import frontal_parts, frontalize
    from faceedit.render.texture import texture_with_confidence

    _require_kernels()
    # the numpy code solves the Poisson correction exactly; the compiled default (the cascade) is
    # compared with that exact solve in tests/test_poisson_solver.py: here both solve it directly
    monkeypatch.setattr(fill, "POISSON_SOLVER", "direct")
    parts = frontal_parts(model, 384)
    for rgb, fit in fits:
        v = model.vertices(fit.identity, fit.expression)
        runs = {}
        for ref in (True, False):
            numpy_only(ref)
            tex = texture_with_confidence(rgb, v, fit.pose, parts.atlas, occluders=parts.occluders)
            filled = symmetric_fill(tex, parts.atlas.mirror)
            front = {bg: frontalize(rgb, model, fit, background=bg) for bg in ("none", "photo")}
            runs[ref] = tex, filled, front
        (t0, f0, r0), (t1, f1, r1) = runs[True], runs[False]
        assert t0.visible.sum() > 20000
        # (the facing cosines are float32 sums in another order: the same to a few ulp)
        assert (t1.visible != t0.visible).sum() <= 10
        same = t1.visible & t0.visible
        np.testing.assert_array_equal(t1.image[same], t0.image[same])
        np.testing.assert_allclose(t1.confidence, t0.confidence, atol=1e-5)
        np.testing.assert_array_equal(f1.source, f0.source)
        assert (f0.source == 1).sum() > 500  # the mirror filled something
        diff = np.abs(f1.image.astype(int) - f0.image.astype(int))
        assert diff.max() <= 2 and diff.mean() < 0.01
        for bg in ("none", "photo"):
            a, b = r1[bg], r0[bg]
            np.testing.assert_array_equal(a.coverage, b.coverage)
            np.testing.assert_array_equal(a.triangle, b.triangle)
            np.testing.assert_array_equal(a.source, b.source)
            np.testing.assert_allclose(a.confidence, b.confidence, atol=1e-5)
            d = np.abs(a.image.astype(int) - b.image.astype(int))
            assert d.max() <= 2 and d.mean() < 0.01


def test_poisson_kernel_matches_on_a_hand_checkable_case(numpy_only):
    """A constant source into a target that is a linear ramp: the blend of a constant source is
    the harmonic function with the target's border values, i.e. the ramp itself."""
    from faceedit.render.poisson import poisson_blend

    _require_kernels()
    h, w = 96, 128
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    target = np.dstack([2.0 * xx, 100 + 0.5 * yy, 50 + xx - yy]).astype(np.float32)
    source = np.full((h, w, 3), 77.0, np.float32)
    region = np.zeros((h, w), bool)
    region[20:76, 30:100] = True
    out = {}
    for ref in (True, False):
        numpy_only(ref)
        out[ref] = poisson_blend(target, source, region, factor=4)
    np.testing.assert_allclose(out[False], out[True], atol=1e-3)
    inner = region.copy()
    inner[:24], inner[72:], inner[:, :34], inner[:, 96:] = False, False, False, False
    err = np.abs(out[False][inner] - target[inner])  # the ramp, up to the coarse grid (4 px, slope up to 2/px)
    assert err.max() < 2.5 and err.mean() < 0.5
    np.testing.assert_array_equal(out[False][~region], target[~region])


def test_fill_from_visible_kernel_matches(numpy_only, fits, model):
    from faceedit.render.frontalize import frontal_parts
    from faceedit.render.texture import _fill_from_visible, texture_with_confidence

    _require_kernels()
    parts = frontal_parts(model, 384)
    rgb, fit = fits[1]
    tex = texture_with_confidence(rgb, model.vertices(fit.identity, fit.expression), fit.pose, parts.atlas,
                                  occluders=parts.occluders)
    out = {}
    for ref in (True, False):
        numpy_only(ref)
        img = tex.image.copy()
        _fill_from_visible(img, tex.visible)
        out[ref] = img
    np.testing.assert_array_equal(out[False][tex.visible], tex.image[tex.visible])  # seen texels untouched
    d = np.abs(out[False].astype(int) - out[True].astype(int))
    assert d.max() <= 1 and (d > 0).mean() < 0.01
