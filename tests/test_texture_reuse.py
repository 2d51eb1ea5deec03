"""The 3D view's texture after a fit (``faceedit.fit.export.face_texture``) made with less work
gives the same picture: each shortcut checked against the plain recipe it replaces, on real
photos (London 001 at 1350 px, the takeo fixture), and the whole texture byte for byte."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path


@pytest.fixture(scope="module")
def fits(model):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.landmarks import detect_landmarks

    out = []
    london = shared_path("data", "london-set", "001_neutral.jpg")  # no .pts: dlib's 68 points
    rgb = load_image(london).rgb
    out.append((london.name, rgb, fit_face(model, detect_landmarks(rgb).landmarks)))
    takeo = shared_path("data", "fixtures", "takeo.jpg")
    out.append((takeo.name, load_image(takeo).rgb, fit_face(model, read_landmarks(takeo.with_suffix(".pts")))))
    return out


def _reference_vertex_colors(photo, vertices, triangles, pose, occluders, px_per_cm):
    """vertex_colors as it was: the z-buffer over the whole (scaled) photo, unit vertex normals,
    np.unique for the used vertices, two remap maps."""
    import cv2

    from faceedit.render.texture import (_visible_points, camera_points, depth_buffer, vertex_normals,
                                         zbuffer_factor)

    xy, z = camera_points(vertices, pose)
    f, zshape = zbuffer_factor(photo.shape, pose, px_per_cm)
    zbuf = depth_buffer(xy * f, z * f, occluders, zshape)
    facing = (vertex_normals(vertices, triangles) @ np.asarray(pose.rotation).T)[:, 2] > 0
    used = np.zeros(len(xy), bool)
    used[np.unique(triangles)] = True
    visible = facing & used & _visible_points(xy * f, z * f, zbuf, 0.3 * float(pose.scale) * f)
    pts = xy[visible].astype(np.float32)
    mx = np.ascontiguousarray(pts[:, 0]).reshape(1, -1)
    my = np.ascontiguousarray(pts[:, 1]).reshape(1, -1)
    colors = np.zeros((len(xy), 3), np.uint8)
    colors[visible] = cv2.remap(photo, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3)
    colors[~visible] = colors[visible].mean(0).astype(np.uint8)
    return colors, visible


def test_interior_colours_match_the_full_zbuffer_recipe(model, fits):
    from faceedit.fit.export import texture_triangles
    from faceedit.render.fill import INTERIOR_ZBUFFER_PX_PER_CM as ppc
    from faceedit.render.texture import vertex_colors

    interior, occ = texture_triangles(model)
    for name, rgb, fit in fits:
        v = fit.cached_mesh_vertices(model)
        ref_c, ref_vis = _reference_vertex_colors(rgb, v, interior, fit.pose, occ, ppc)
        got_c, got_vis = vertex_colors(rgb, v, interior, fit.pose, occluders=occ, zbuffer_px_per_cm=ppc)
        assert ref_vis.sum() > 500, name
        np.testing.assert_array_equal(got_vis, ref_vis, err_msg=name)
        np.testing.assert_array_equal(got_c, ref_c, err_msg=name)


def test_photo_samples_and_scatter_match_the_plain_numpy(fits, model):
    import cv2

    from faceedit.render.texture import _sample, _scatter_rows, camera_points

    name, rgb, fit = fits[0]
    xy = camera_points(fit.cached_mesh_vertices(model), fit.pose)[0]  # 26 719 points over the face, some outside
    pts = xy.astype(np.float32)
    ref = cv2.remap(rgb, np.ascontiguousarray(pts[:, 0]).reshape(1, -1), np.ascontiguousarray(pts[:, 1]).reshape(1, -1),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3)
    np.testing.assert_array_equal(_sample(rgb, xy), ref)
    image = np.zeros((300, 400, 3), np.uint8)
    idx = np.random.default_rng(0).choice(image.shape[0] * image.shape[1], len(ref), replace=False)
    _scatter_rows(image, idx, ref)
    want = np.zeros_like(image)
    want.reshape(-1, 3)[idx] = ref
    np.testing.assert_array_equal(image, want)


def test_the_fitted_mesh_is_computed_once_per_fit_and_shared_read_only(model, fits):
    _, _, fit = fits[0]
    v = fit.cached_mesh_vertices(model)
    # (summed on one BLAS thread: the order of the float32 sums may differ by an ulp, 1e-7 cm)
    np.testing.assert_allclose(v, model.vertices(fit.identity, fit.expression), rtol=0, atol=1e-5)
    assert fit.cached_mesh_vertices(model) is v
    assert not v.flags.writeable
    other = fits[1][2]
    assert other.cached_mesh_vertices(model) is not v


def test_poisson_blend_in_place_gives_the_same_result(model, fits):
    from faceedit.fit.export import texture_triangles
    from faceedit.precompute import texture_atlas
    from faceedit.render import fill
    from faceedit.render.poisson import poisson_blend
    from faceedit.render.texture import texture_with_confidence

    name, rgb, fit = fits[1]
    atlas = texture_atlas(model)
    tex = texture_with_confidence(rgb, fit.cached_mesh_vertices(model), fit.pose, atlas, occluders=texture_triangles(model)[1])
    seen = []
    original = fill.poisson_blend

    def capture(target, source, region, domain, factor, solver="direct", **options):
        seen.append((target.copy(), source.copy(), region.copy(), domain.copy(), factor, solver))
        return original(target, source, region, domain, factor, solver=solver, **options)

    fill.poisson_blend = capture
    try:
        fill.symmetric_fill(tex, atlas.mirror)
    finally:
        fill.poisson_blend = original
    target, source, region, domain, factor, solver = seen[0]
    assert region.sum() > 10_000, name
    kept = target.copy()
    copied = poisson_blend(target, source, region, domain, factor, solver=solver)
    np.testing.assert_array_equal(target, kept)  # not asked to: the target is left alone
    in_place = poisson_blend(target, source, region, domain, factor, solver=solver, overwrite_target=True)
    assert in_place is target
    np.testing.assert_array_equal(in_place, copied)


def test_face_texture_is_the_plain_recipe_byte_for_byte(model, fits):
    """The whole 3D-view texture against the recipe it replaced, assembled here from the plain
    steps (the model's triangles per call, model.vertices, the full-photo interior z-buffer):
    tolerance 0 grey levels on every atlas texel and interior vertex colour."""
    from faceedit.fit.export import face_texture
    from faceedit.precompute import texture_atlas
    from faceedit.render.atlas import interior_triangles, skin_triangles
    from faceedit.render.fill import INTERIOR_ZBUFFER_PX_PER_CM, PHOTO, symmetric_fill
    from faceedit.render.texture import texture_with_confidence

    atlas = texture_atlas(model)
    interior = model.triangles[interior_triangles(model)]
    occ = np.concatenate([model.triangles[skin_triangles(model)], interior])
    h, w = atlas.shape
    for name, rgb, fit in fits:
        v = model.vertices(fit.identity, fit.expression)
        filled = symmetric_fill(texture_with_confidence(rgb, v, fit.pose, atlas, occluders=occ), atlas.mirror)
        colors, _ = _reference_vertex_colors(rgb, v, interior, fit.pose, occ, INTERIOR_ZBUFFER_PX_PER_CM)
        for part in ("eyes", "mouth"):
            sl = atlas.part_slice(part)
            px = np.rint(atlas.corner_px[sl].reshape(-1, 2)).astype(np.int64)
            colors[atlas.triangles[sl].reshape(-1)] = filled.image[np.clip(px[:, 1], 0, h - 1), np.clip(px[:, 0], 0, w - 1)]
        skin_tex, got_colors = face_texture(model, fit, rgb)
        np.testing.assert_array_equal(skin_tex.image, atlas.crop(filled.image, "skin"), err_msg=name)
        np.testing.assert_array_equal(skin_tex.visible, atlas.crop(filled.source == PHOTO, "skin"), err_msg=name)
        np.testing.assert_array_equal(skin_tex.confidence, atlas.crop(filled.confidence, "skin"), err_msg=name)
        np.testing.assert_array_equal(got_colors, colors, err_msg=name)


def test_texel_confidence_is_the_grazing_fall_off_of_each_texels_triangle(model, fits):
    from faceedit.fit.export import texture_triangles
    from faceedit.precompute import texture_atlas
    from faceedit.render.texture import facing_cosine, grazing_confidence, texture_with_confidence

    atlas = texture_atlas(model)
    name, rgb, fit = fits[0]
    v = fit.cached_mesh_vertices(model)
    tex = texture_with_confidence(rgb, v, fit.pose, atlas, occluders=texture_triangles(model)[1])
    cos_t = facing_cosine(np.asarray(v, np.float32), atlas.triangles, np.asarray(fit.pose.rotation)[2].astype(np.float32))
    flat_vis = tex.visible.reshape(-1)[atlas.texel_index]
    assert flat_vis.sum() > 100_000, name
    want = grazing_confidence(cos_t[atlas.texel_triangle[flat_vis]])  # per texel, as before
    np.testing.assert_array_equal(tex.confidence.reshape(-1)[atlas.texel_index[flat_vis]], want)
