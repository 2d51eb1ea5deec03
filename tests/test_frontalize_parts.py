"""The steps of frontalization, each alone: rasterizer, Poisson blend (hand-checkable cases),
mirror map and symmetric fill (a texture with a known left/right pattern), the reduced
z-buffer, and the synthetic round trip (model drawn with a known texture at yaw 45, frontalized,
compared with its frontal render)."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path


# -- rasterizer -------------------------------------------------------------------------------
def test_rasterizer_fills_a_square_and_the_nearest_triangle_wins():
    from faceedit.render.raster import rasterize_fast

    pts = np.array([[2.0, 2.0], [12.0, 2.0], [12.0, 12.0], [2.0, 12.0],   # square 2..12
                    [0.0, 0.0], [8.0, 0.0], [0.0, 8.0]])                  # a triangle over its corner
    tris = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    depth = np.array([0.0, 0, 0, 0, 5.0, 5.0, 5.0])
    tri, bary, z = rasterize_fast(pts, tris, (16, 16), depth)
    square = tri[2:13, 2:13]
    covered_by_square = np.isin(square, [0, 1]) | (square == 2)
    assert covered_by_square.all()                     # 11 x 11 pixel centres, no holes on the diagonal
    assert tri[3, 3] == 2 and z[3, 3] == 5.0           # the nearer triangle hides the square there
    assert tri[10, 10] in (0, 1) and z[10, 10] == 0.0
    assert (tri[13:, :] == -1).all() and (tri[:, 13:] == -1).all()
    np.testing.assert_allclose(bary[tri >= 0].sum(1), 1.0, atol=1e-5)
    # the barycentrics reproduce the pixel position
    yy, xx = np.nonzero(tri >= 0)
    p = (pts[tris[tri[yy, xx]]] * bary[yy, xx][:, :, None]).sum(1)
    np.testing.assert_allclose(p, np.stack([xx, yy], 1), atol=1e-4)
    # a crop box leaves the rest empty
    tri_box = rasterize_fast(pts, tris, (16, 16), depth, box=(5, 5, 9, 9))[0]
    assert (tri_box[5:9, 5:9] >= 0).all() and (tri_box >= 0).sum() == 16


def test_rasterizer_agrees_with_the_painters_loop_on_the_face(model):
    from faceedit.fit import Pose
    from faceedit.render.raster import rasterize_fast
    from faceedit.render.texture import camera_points, rasterize

    pose = Pose.from_angles(25.0, 5.0, 0.0, 12.0, np.array([200.0, 220.0]))
    xy, z = camera_points(model.neutral, pose)
    tris = model.triangles[model.vertex_masks["face"][model.triangles].all(1)]
    a = rasterize(xy, tris, (420, 400), z)
    b = rasterize_fast(xy, tris, (420, 400), z)
    ca, cb = a[0] >= 0, b[0] >= 0
    # OpenCV also paints pixels whose centre lies just outside an edge (1/16 px): ~1% at the outline
    assert (ca ^ cb).sum() < 0.02 * ca.sum()
    both = ca & cb
    assert np.median(np.abs(a[2][both] - b[2][both])) < 0.05


def test_texel_map_of_the_renderer_equals_barycentric_interpolation(model):
    """renderer.texel_at (the per-triangle affine map image px -> texture px) gives the same
    texture position as interpolating the corners' texture px with the rasterizer's barycentrics."""
    from faceedit.fit import Pose
    from faceedit.render.frontalize import frontal_parts
    from faceedit.render.raster import rasterize_fast
    from faceedit.render.renderer import texel_at
    from faceedit.render.texture import camera_points

    atlas = frontal_parts(model, 256).atlas
    pose = Pose.from_angles(10.0, -5.0, 0.0, 14.0, np.array([250.0, 260.0]))
    xy, z = camera_points(model.neutral, pose)
    tris = atlas.triangles[atlas.part_slice("skin")]
    cpx = atlas.corner_px[atlas.part_slice("skin")]
    tri, bary, _ = rasterize_fast(xy, tris, (500, 500), z)
    ys, xs = np.nonzero(tri >= 0)
    assert ys.size > 50_000
    t = tri[ys, xs]
    want = (cpx[t] * bary[ys, xs][:, :, None]).sum(1)
    got = texel_at(xy[tris], cpx, t, xs, ys)
    assert got.dtype == np.float32 and got.shape == (ys.size, 2)
    np.testing.assert_allclose(got, want, atol=2e-3)


def test_texel_columns_and_facing_cosine(model):
    """The cached per-corner texel columns are the layout's corners and barycentrics; the float32
    facing cosine agrees with the float64 normals."""
    from faceedit.fit import Pose
    from faceedit.render.frontalize import frontal_parts
    from faceedit.render.texture import facing_cosine, face_normals, texel_columns

    atlas = frontal_parts(model, 256).atlas
    (c0, c1, c2), (b0, b1, b2) = texel_columns(atlas)
    assert texel_columns(atlas)[0][0] is c0  # cached on the layout
    np.testing.assert_array_equal(np.stack([c0, c1, c2], 1), atlas.texel_corners)
    np.testing.assert_array_equal(np.stack([b0, b1, b2], 1), atlas.texel_bary)
    view = Pose.from_angles(30.0, 10.0, 0.0, 1.0, np.zeros(2)).rotation[2]
    fn = face_normals(model.neutral, atlas.triangles)
    want = (fn @ view) / np.maximum(np.linalg.norm(fn, axis=1), 1e-12)
    got = facing_cosine(np.asarray(model.neutral, np.float32), atlas.triangles, view.astype(np.float32))
    big = np.linalg.norm(fn, axis=1) > 1e-6
    np.testing.assert_allclose(got[big], want[big], atol=1e-3)
    assert 0.2 < (got > 0).mean() < 0.9


# -- Poisson ----------------------------------------------------------------------------------
def test_poisson_blend_keeps_gradients_and_meets_the_border():
    from faceedit.render.poisson import poisson_blend

    h, w = 40, 50
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    region = np.zeros((h, w), bool)
    region[10:30, 12:40] = True
    # source = target + 30 everywhere: the blend removes the offset exactly
    target = (20 + 2 * xx + yy)[:, :, None]
    out = poisson_blend(target, target + 30.0, region)
    np.testing.assert_allclose(out, target, atol=1e-2)
    # a flat source in a linear target: the result is the linear ramp (harmonic) inside
    out = poisson_blend(target, np.zeros_like(target), region)
    np.testing.assert_allclose(out[region], target[region], atol=1e-2)
    # a source with detail (a checkerboard away from the border) keeps it on top of the target
    detail = np.zeros((h, w, 1), np.float32)
    detail[15:25, 18:34, 0] = 5 * ((xx[15:25, 18:34] // 3 + yy[15:25, 18:34] // 3) % 2)
    out = poisson_blend(target, 100 + detail, region)
    np.testing.assert_allclose(out, target + detail, atol=1e-2)
    # pixels outside the domain are a free border: a constant target on the left edge only
    # (the right half of the image does not exist) -> the region takes that constant
    domain = np.ones((h, w), bool)
    domain[:, 40:] = False
    flat = np.full((h, w, 1), 50.0, np.float32)
    wide = np.zeros((h, w), bool)
    wide[5:35, 10:40] = True
    out = poisson_blend(flat, np.zeros_like(flat), wide, domain)
    np.testing.assert_allclose(out[wide], 50.0, atol=1e-2)
    # solved on a 4x coarser grid: close to the exact solution
    detail = (5 * ((xx // 3 + yy // 3) % 2))[:, :, None]
    coarse = poisson_blend(target, 100 + detail, region, factor=4)
    exact = poisson_blend(target, 100 + detail, region, factor=1)
    assert np.abs(coarse - exact)[region].mean() < 0.5


# -- mirror map and symmetric fill --------------------------------------------------------------
def _coded_symmetric_texture(model):
    """Each texel coloured by (|x|, y, z) of its point on the neutral mesh: left/right symmetric."""
    from faceedit.evaluation.frontal_synthetic import frontal_parts_for

    atlas = frontal_parts_for(model, 256).atlas
    v = np.asarray(model.neutral, np.float64)
    p = (v[atlas.texel_corners] * atlas.texel_bary[:, :, None]).sum(1)
    h, w = atlas.shape
    tex = np.zeros((h * w, 3), np.float32)
    tex[atlas.texel_index] = np.stack([np.abs(p[:, 0]) * 25, (p[:, 1] + 12) * 8, (p[:, 2] + 8) * 10], 1)
    return atlas, np.clip(tex, 0, 255).astype(np.uint8).reshape(h, w, 3)


def test_symmetric_fill_copies_the_mirror_texel(model):
    from faceedit.evaluation.frontal_synthetic import render_photo
    from faceedit.fit import Pose
    from faceedit.render.fill import MIRROR, PHOTO, symmetric_fill
    from faceedit.render.texture import texture_with_confidence

    atlas, truth = _coded_symmetric_texture(model)
    pose = Pose.from_angles(50.0, 0.0, 0.0, 14.0, np.array([250.0, 250.0]))
    photo = render_photo(model, truth, model.neutral, pose, (500, 500))
    tex = texture_with_confidence(photo, model.neutral, pose, atlas)
    filled = symmetric_fill(tex, atlas.mirror)
    mirror = filled.source == MIRROR
    assert 0.2 < filled.fraction(MIRROR) < 0.6
    err = np.abs(filled.image.astype(int) - truth.astype(int))
    assert np.median(err[mirror]) <= 3 and np.percentile(err[mirror], 90) <= 12
    assert np.median(err[filled.source == PHOTO]) <= 2
    # the filled texels are on the subject's right (x < 0: turned away at yaw +50)
    v = np.asarray(model.neutral, np.float64)
    p = (v[atlas.texel_corners] * atlas.texel_bary[:, :, None]).sum(1)
    is_mirror = mirror.reshape(-1)[atlas.texel_index]
    assert np.mean(p[is_mirror, 0] < 0) > 0.9


def test_reduced_zbuffer_sees_what_the_full_one_sees(model):
    from faceedit.evaluation.frontal_synthetic import render_photo
    from faceedit.fit import Pose
    from faceedit.render.texture import texture_with_confidence

    atlas, truth = _coded_symmetric_texture(model)
    pose = Pose.from_angles(30.0, 0.0, 0.0, 20.0, np.array([300.0, 300.0]))
    photo = render_photo(model, truth, model.neutral, pose, (600, 600))
    full = texture_with_confidence(photo, model.neutral, pose, atlas, zbuffer_px_per_cm=None)
    small = texture_with_confidence(photo, model.neutral, pose, atlas, zbuffer_px_per_cm=8.0)
    assert abs(full.visible_fraction - small.visible_fraction) < 0.02
    assert (full.visible ^ small.visible).sum() < 0.03 * full.visible.sum()


def test_reduced_zbuffer_sees_the_same_interior_vertices(model):
    """vertex_colors with the reduced z-buffer the editor's texture uses (fill.INTERIOR_ZBUFFER_PX_PER_CM)
    on real fits: the same visible vertices as at the photo's resolution, give or take 3 %."""
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.landmarks import detect_landmarks
    from faceedit.render.atlas import interior_triangles, skin_triangles
    from faceedit.render.texture import vertex_colors
    from faceedit.render.fill import INTERIOR_ZBUFFER_PX_PER_CM as ppc

    interior = model.triangles[interior_triangles(model)]
    occ = np.concatenate([model.triangles[skin_triangles(model)], interior])
    for name in ("001_neutral.jpg", "002_smiling.jpg"):  # 1350 px photos, faces at ~30 px/cm
        img = shared_path("data", "london-set", name)
        rgb = load_image(img).rgb
        fit = fit_face(model, detect_landmarks(rgb).landmarks)
        assert fit.pose.scale > ppc  # the reduced buffer is smaller here
        v = model.vertices(fit.identity, fit.expression)
        full_c, full = vertex_colors(rgb, v, interior, fit.pose, occluders=occ)
        small_c, small = vertex_colors(rgb, v, interior, fit.pose, occluders=occ, zbuffer_px_per_cm=ppc)
        assert full.sum() > 500
        assert (full ^ small).sum() < 0.03 * full.sum(), img.name
        both = full & small
        np.testing.assert_array_equal(full_c[both], small_c[both])  # seen alike: the same photo colour


# -- synthetic round trip ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def takeo_texture(model):
    from faceedit.evaluation.frontal_synthetic import known_texture
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    img = shared_path("data", "fixtures", "takeo.jpg")
    fit = fit_face(model, read_landmarks(img.with_suffix(".pts")))
    return known_texture(model, load_image(img).rgb, fit), fit


def test_synthetic_round_trip_fill_wins_on_the_hidden_half(model, takeo_texture):
    from faceedit.evaluation.frontal_synthetic import round_trip, symmetrized

    tex, fit = takeo_texture
    sym = round_trip(model, symmetrized(model, tex), 45.0, identity=fit.identity, size=192, photo_px=320)
    assert sym.unseen_fraction > 0.25
    h = sym.hidden_half
    assert h["symmetric"] > h["nearest"] + 6 and h["symmetric"] > h["none"] + 10
    # the two sides lit differently: the Poisson blend hides it, pasting does not
    lit = round_trip(model, symmetrized(model, tex, lighting=0.25), 45.0, identity=fit.identity, size=192,
                     photo_px=320)
    assert lit.hidden_half["symmetric"] > lit.hidden_half["mirror_paste"] + 2
    assert lit.hidden_half["symmetric"] > lit.hidden_half["nearest"] + 3
    # the seen half is reproduced
    assert sym.face["symmetric"] > 24


def test_editor_texture_is_filled_and_the_eyes_are_not_milky(model):
    """What the 3D view and the mesh exports show (fill.filled_skin_and_interior) on a turned face."""
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.render.atlas import atlas_for, interior_triangles, skin_triangles
    from faceedit.render.fill import filled_skin_and_interior
    from faceedit.render.texture import project_texture

    img = shared_path("data", "fixtures", "breakingbad.jpg")
    rgb = load_image(img).rgb
    fit = fit_face(model, read_landmarks(img.with_suffix(".pts")))
    atlas = atlas_for(model, skin_tiles=2, skin_tile=256)
    v = model.vertices(fit.identity, fit.expression)
    interior = model.triangles[interior_triangles(model)]
    occ = np.concatenate([model.triangles[skin_triangles(model)], interior])
    tex, colors = filled_skin_and_interior(rgb, v, fit.pose, atlas, interior, occ)
    assert tex.image.shape == (256, 512, 3) and tex.covered.any()
    assert 0.2 < tex.visible_fraction < 0.9
    # the hidden side is filled from the mirror, not from the nearest seen colour: it keeps detail
    old = project_texture(rgb, v, fit.pose, atlas.part("skin").layout, occluders=occ)
    import cv2

    hidden = cv2.erode((tex.covered & ~tex.visible).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0

    def detail(img):  # mean |Laplacian| of the grey texture over the hidden texels
        return np.abs(cv2.Laplacian(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(np.float32), cv2.CV_32F))[hidden].mean()

    assert detail(tex.image) > 1.5 * detail(old.image)
    # eyes: the part seen through the eyelids shows dark iris and light whites, not one milky colour
    # (the ICT iris sits behind the cornea, which is what the photo sees and what is drawn)
    m = model.vertex_masks
    from faceedit.render.atlas import eyeball_front

    tris = model.triangles[eyeball_front(model, "eyeball_left") | eyeball_front(model, "eyeball_right")]
    front = np.unique(tris[(np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])
                            @ fit.pose.rotation[2]) > 0])
    lm = model.landmark_vertices
    # eyeball vertices inside the eye openings' boxes in the photo
    from faceedit.render.texture import camera_points

    xy = camera_points(v, fit.pose)[0]
    inside = np.zeros(len(v), bool)
    for g in (slice(36, 42), slice(42, 48)):
        lo, hi = xy[lm[g]].min(0), xy[lm[g]].max(0)
        inside |= np.all((xy >= lo) & (xy <= hi), axis=1)
    shown = front[inside[front]]
    from faceedit.render.texture import vertex_colors
    _, vis = vertex_colors(rgb, v, interior, fit.pose, occluders=occ)
    grey = colors[shown].mean(1)
    assert shown.size > 50 and np.percentile(grey, 90) - np.percentile(grey, 10) > 40
    # the ones the photo did not see (the far eye behind the nose) come from the other eye,
    # not one mean colour (the milky eyes the per-vertex photo colours gave)
    unseen = shown[~vis[shown]]
    g = colors[unseen].mean(1)
    assert unseen.size > 20 and np.percentile(g, 90) - np.percentile(g, 10) > 40
