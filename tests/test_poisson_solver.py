"""The Poisson correction's coarse-to-fine solver (``poisson_blend(solver="cascade")``, the symmetric
fill's default with the compiled kernels) against the exact sparse LU (``solver="direct"``): on
hand-checkable cases and on the fills of real photos.  Its settings (``poisson.SOR_*``) were chosen
on the four fixtures; these checks use HELEN test photos, which they were not chosen on."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path


def _require_kernels():
    from faceedit.render import kernels

    if not kernels.AVAILABLE:
        pytest.skip("faceedit.render._kernels is not built")


def test_cascade_finds_the_ramp_of_a_constant_source():
    """A constant source into a linear-ramp target: the blend is the harmonic function with the
    ramp's border values, the ramp itself.  The region is large enough (~2300 unknowns on the 4x
    grid) that the cascade runs two coarser levels."""
    from faceedit.render import poisson
    from faceedit.render.poisson import poisson_blend

    _require_kernels()
    h, w = 256, 256
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    target = np.dstack([0.8 * xx, 30 + 0.5 * yy, 200 - 0.4 * xx - 0.3 * yy]).astype(np.float32)
    source = np.full((h, w, 3), 77.0, np.float32)
    region = np.zeros((h, w), bool)
    region[40:230, 30:226] = True
    stats: list = []
    kf, rf, dsum = _blocks(target, source, region, 4)
    poisson._cascade(kf, rf, dsum, stats)
    assert [s[1] for s in stats][0] == "direct" and len(stats) >= 2 and all(isinstance(s[1], int) for s in stats[1:])
    fast = poisson_blend(target, source, region, factor=4, solver="cascade")
    exact = poisson_blend(target, source, region, factor=4, solver="direct")
    assert np.abs(fast - exact)[region].max() < 0.1
    inner = np.zeros_like(region)
    inner[48:222, 38:218] = True
    assert np.abs(fast[inner] - target[inner]).max() < 1.5  # the ramp, up to the 4 px grid
    np.testing.assert_array_equal(fast[~region], target[~region])


def _blocks(target, source, region, f):
    """poisson_blend's coarse-grid block means over the whole image (numpy)."""
    h, w = region.shape
    sh, sw = h // f, w // f

    def means(a):
        return a.reshape(sh, f, sw, f, *a.shape[2:]).mean(axis=(1, 3)).astype(np.float32)

    known = ~region
    return means(known.astype(np.float32)), means(region.astype(np.float32)), means((target - source) * known[:, :, None])


def test_a_part_that_touches_no_known_pixel_keeps_the_source():
    """An island of the region walled off by pixels outside the domain has no border values: the
    direct solve leaves its correction 0 (the screening term) and so must the cascade."""
    from faceedit.render.poisson import poisson_blend

    _require_kernels()
    h, w = 256, 256
    target = np.full((h, w, 3), 120.0, np.float32)
    source = np.full((h, w, 3), 40.0, np.float32)
    region = np.zeros((h, w), bool)
    region[20:200, 20:236] = True          # a large part with a border: the cascade path
    domain = np.ones((h, w), bool)
    domain[204:256, 0:80] = False           # a wall around the island (and the image edge)
    region[216:248, 12:60] = True           # the island, inside the wall
    domain[216:248, 12:60] = True
    for solver in ("direct", "cascade"):
        out = poisson_blend(target, source, region, domain, factor=4, solver=solver)
        np.testing.assert_allclose(out[224:240, 20:52], 40.0, atol=1e-3)   # the source, untouched
        np.testing.assert_allclose(out[60:160, 60:200], 120.0, atol=0.05)  # the big part takes the target


@pytest.fixture(scope="module")
def helen_fills(model):
    """The Poisson inputs of the symmetric fill of two HELEN test photos (the first and the most
    turned of the first eight): (name, yaw, target, source, region, covered, factor)."""
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.render import fill
    from faceedit.render.frontalize import FILL_KEEP, frontal_parts
    from faceedit.render.texture import texture_with_confidence

    parts = frontal_parts(model, 384)
    photos = sorted(shared_path("data", "helen-test").glob("*.jpg"))[:8]
    fits = [(p, load_image(p).rgb, fit_face(model, read_landmarks(p.with_suffix(".pts")))) for p in photos]
    chosen = [fits[0], max(fits[1:], key=lambda f: abs(f[2].pose.yaw))]
    out = []
    seen = []
    original = fill.poisson_blend

    def capture(target, source, region, domain, factor, solver="direct", **options):
        seen.append((target.copy(), source.copy(), region.copy(), domain.copy(), factor))
        return original(target, source, region, domain, factor, solver=solver, **options)

    fill.poisson_blend = capture
    try:
        for path, rgb, fit in chosen:
            seen.clear()
            tex = texture_with_confidence(rgb, model.vertices(fit.identity, fit.expression), fit.pose, parts.atlas,
                                          occluders=parts.occluders)
            fill.symmetric_fill(tex, parts.atlas.mirror, keep=FILL_KEEP)
            out.append((path.name, float(fit.pose.yaw)) + seen[0])
    finally:
        fill.poisson_blend = original
    return out


def test_cascade_matches_the_exact_solve_on_real_fills(helen_fills):
    """Grey levels between the two solvers' blends: where the filled texels meet the seen ones (what
    hides the seam) and over every filled texel, a fraction of a grey level (measured: at most 0.11)."""
    import cv2

    from faceedit.render.poisson import poisson_blend

    _require_kernels()
    assert any(abs(f[1]) > 15 for f in helen_fills)  # a turned face among them
    for name, yaw, target, source, region, covered, factor in helen_fills:
        assert region.sum() > 20000, name
        exact = poisson_blend(target, source, region, covered, factor, solver="direct")
        fast = poisson_blend(target, source, region, covered, factor, solver="cascade")
        diff = np.abs(fast - exact).max(axis=2)
        known = (covered & ~region).astype(np.uint8)
        near = region & (cv2.dilate(known, np.ones((17, 17), np.uint8)) > 0)  # within 8 texels of a seen one
        assert near.sum() > 2000, name
        assert diff[near].mean() < 0.05 and np.percentile(diff[near], 99) < 0.3, (name, yaw, diff[near].mean())
        assert diff[region].mean() < 0.1 and diff[region].max() < 1.0, (name, yaw, diff[region].mean(), diff[region].max())
        np.testing.assert_array_equal(fast[~region], exact[~region])


def test_filled_texture_is_the_same_with_either_solver(model, helen_fills):
    """The bytes of the filled texture (what the renderer samples) with the default solver and with
    the exact one: the same bytes almost everywhere, nowhere more than one grey level apart."""
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.render.fill import MIRROR, symmetric_fill
    from faceedit.render.frontalize import FILL_KEEP, frontal_parts
    from faceedit.render.texture import texture_with_confidence

    _require_kernels()
    parts = frontal_parts(model, 384)
    path = shared_path("data", "helen-test", helen_fills[1][0])
    rgb = load_image(path).rgb
    fit = fit_face(model, read_landmarks(path.with_suffix(".pts")))
    tex = texture_with_confidence(rgb, model.vertices(fit.identity, fit.expression), fit.pose, parts.atlas,
                                  occluders=parts.occluders)
    a = symmetric_fill(tex, parts.atlas.mirror, keep=FILL_KEEP)
    b = symmetric_fill(tex, parts.atlas.mirror, keep=FILL_KEEP, solver="direct")
    np.testing.assert_array_equal(a.source, b.source)
    d = np.abs(a.image.astype(int) - b.image.astype(int)).max(axis=2)
    mirror = a.source == MIRROR
    assert mirror.sum() > 1000
    assert d.max() <= 1 and np.mean(d[mirror] == 0) > 0.95 and d.mean() < 0.05
