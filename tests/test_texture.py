"""Projecting the photo onto the fitted mesh (faceedit.render.texture)."""

from __future__ import annotations

import numpy as np
import pytest

from faceedit.fit import Pose, project
from faceedit.render import texture as T


def brute_force_cover(points, tris, shape):
    """Which triangle covers each pixel centre (-1 none), by testing every pixel (slow, exact)."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    out = np.full((h, w), -1)
    for k, (a, b, c) in enumerate(points[tris]):
        d = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        l1 = ((xx - a[0]) * (c[1] - a[1]) - (yy - a[1]) * (c[0] - a[0])) / d
        l2 = ((b[0] - a[0]) * (yy - a[1]) - (b[1] - a[1]) * (xx - a[0])) / d
        inside = (l1 >= 0) & (l2 >= 0) & (l1 + l2 <= 1)
        out[inside] = k
    return out


def test_rasterize_covers_the_triangles_and_interpolates_exactly():
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 60, (30, 2))
    tris = rng.integers(0, 30, (12, 3))
    tri, bary, _ = T.rasterize(pts, tris, (64, 64))
    ref = brute_force_cover(pts, tris, (64, 64))
    # conservative coverage: every pixel centre inside a triangle is covered; the extra pixels
    # (OpenCV fills the outline too) are next to their triangle (checked with ``err`` below)
    assert not np.any((ref >= 0) & (tri < 0))
    assert np.mean(tri >= 0) < 1.15 * np.mean(ref >= 0)
    # where a pixel is covered, its barycentric weights reproduce the pixel centre
    yy, xx = np.nonzero(tri >= 0)
    corners = pts[tris[tri[yy, xx]]]
    rebuilt = (corners * bary[yy, xx][:, :, None]).sum(1)
    err = np.linalg.norm(rebuilt - np.stack([xx, yy], 1), axis=1)
    inner = ref[yy, xx] >= 0
    assert np.median(err[inner]) < 1e-4 and err.max() < 1.5
    np.testing.assert_allclose(bary[yy, xx].sum(1), 1.0, atol=1e-5)


def test_rasterize_keeps_the_nearest_triangle():
    pts = np.array([[0, 0], [40, 0], [0, 40], [5, 5], [45, 5], [5, 45]], float)
    tris = np.array([[0, 1, 2], [3, 4, 5]])
    for near in (0, 1):
        depth = np.array([1, 1, 1, 2, 2, 2], float) if near == 1 else np.array([2, 2, 2, 1, 1, 1], float)
        tri, _, z = T.rasterize(pts, tris, (50, 50), depth)
        assert tri[10, 10] == near  # both triangles cover (10, 10)
        assert z[10, 10] == pytest.approx(2.0)
        assert tri[2, 2] == 0 and tri[40, 8] == 1
    assert np.isneginf(z[49, 49])


def test_vertex_normals_of_a_sphere_point_outward():
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=3)
    n = T.vertex_normals(sphere.vertices, sphere.faces)
    radial = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)
    assert np.min((n * radial).sum(1)) > 0.99
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)


def test_unweld_uv_gives_one_uv_per_point(model):
    vid, uvid, new = T.unweld_uv(model.triangles, model.triangle_uvs)
    assert len(vid) == len(uvid) >= model.n_vertices - 100  # the mesh has seams: at least as many points
    np.testing.assert_array_equal(vid[new], model.triangles)
    np.testing.assert_array_equal(uvid[new], model.triangle_uvs)


@pytest.fixture(scope="module")
def coded_photo():
    """A photo whose colour says where it was sampled: R, G = x, y in 4-px steps, B = 128."""
    h, w = 700, 600
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.stack([(xx // 4) % 256, (yy // 4) % 256, np.full_like(xx, 128)], axis=2).astype(np.uint8)
    return img


def skin(model):
    m = model.vertex_masks
    return np.flatnonzero((m["face"] | m["head_neck"])[model.triangles].all(1))


@pytest.fixture(scope="module")
def layout(model):
    tri = skin(model)
    return T.TextureLayout.build(model.triangles[tri], model.uv_coords, model.triangle_uvs[tri], 0, 2, 256)


def test_texture_texels_show_the_photo_where_their_surface_projects(model, coded_photo, layout):
    v = model.neutral
    pose = Pose.from_angles(20.0, 5.0, -3.0, 14.0, np.array([300.0, 330.0]))
    tex = T.project_texture(coded_photo, v, pose, layout, fill=False)
    assert tex.image.shape == (256, 512, 3)
    assert 0.2 < tex.visible_fraction < 0.8
    # for every visible texel, the photo colour decodes to where its 3-D point projects
    vis = tex.visible.ravel()[layout.texel_index]
    corners = layout.triangles[layout.texel_triangle[vis]]
    b = layout.texel_bary[vis].astype(np.float64)
    p3 = (v[corners] * b[:, :, None]).sum(1)
    xy = project(p3, pose)
    got = tex.image.reshape(-1, 3)[layout.texel_index[vis]].astype(np.float64)
    ok = (xy[:, 0] < 1000) & (xy[:, 1] < 1000)
    assert np.median(np.abs(got[ok, 0] - xy[ok, 0] / 4)) <= 0.5 + 1e-9
    assert np.median(np.abs(got[ok, 1] - xy[ok, 1] / 4)) <= 0.5 + 1e-9
    assert np.all(got[:, 2] == 128)
    # projection and camera_points agree with faceedit.fit.project
    np.testing.assert_allclose(T.camera_points(v, pose)[0], project(v, pose), atol=1e-9)


def test_visibility_follows_the_pose(model, coded_photo, layout):
    v = model.neutral
    tris = model.triangles[skin(model)]
    nose = int(model.landmark_vertices[30])
    right_cheek = int(model.landmark_vertices[2])   # subject's right (x < 0)
    left_cheek = int(model.landmark_vertices[14])
    back = int(np.argmin(np.where((model.vertex_masks["head_neck"]), v[:, 2], np.inf)))
    front = Pose.from_angles(0.0, 0.0, 0.0, 12.0, np.array([300.0, 330.0]))
    _, vis = T.vertex_colors(coded_photo, v, tris, front)
    assert vis[nose] and vis[right_cheek] and vis[left_cheek] and not vis[back]
    # turned far: one cheek is hidden, the other faces the camera
    for yaw, hidden, seen in ((60.0, right_cheek, left_cheek), (-60.0, left_cheek, right_cheek)):
        turned = Pose.from_angles(yaw, 0.0, 0.0, 12.0, np.array([300.0, 330.0]))
        _, vis = T.vertex_colors(coded_photo, v, tris, turned)
        assert vis[seen] and not vis[hidden], yaw
    # more of the texture is seen from the front than from the side
    side = T.project_texture(coded_photo, v, Pose.from_angles(70.0, 0, 0, 12.0, np.array([300.0, 330.0])), layout)
    frontal = T.project_texture(coded_photo, v, front, layout)
    assert frontal.visible_fraction > side.visible_fraction


def test_fill_gives_unseen_texels_nearby_colours(model, coded_photo, layout):
    pose = Pose.from_angles(0.0, 0.0, 0.0, 12.0, np.array([300.0, 330.0]))
    tex = T.project_texture(coded_photo, model.neutral, pose, layout, fill=True)
    unseen = tex.covered & ~tex.visible
    assert unseen.any()
    assert np.all(tex.image[:, :, 2][unseen] > 100)  # filled from seen texels (B = 128), not black
    np.testing.assert_allclose(tex.strip_uv(np.array([[1.5, 0.25]])), [[0.75, 0.25]])
