"""Algorithm 1 step by step on cases that can be checked by hand, plus the candidate set."""

from __future__ import annotations

import numpy as np
import pytest

from faceedit.errors import FitError
from faceedit.fit import contour as C
from faceedit.fit.camera import Pose, project, rotation_from_angles


# -- hull --------------------------------------------------------------------------------------

def test_hull_of_a_square_with_inner_points_is_its_corners_in_order():
    rng = np.random.default_rng(0)
    corners = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    inner = rng.uniform(1.0, 9.0, size=(50, 2))
    edge_mid = np.array([[5.0, 0.0], [10.0, 5.0]])  # on the boundary but not corners
    pts = np.concatenate([inner, corners, edge_mid])
    idx = C.convex_hull(pts)
    hull = pts[idx]
    assert sorted(map(tuple, hull.tolist())) == sorted(map(tuple, corners.tolist()))
    # consecutive corners are adjacent (a polygon, not a scrambled set): every edge has length 10
    assert np.allclose(np.linalg.norm(np.roll(hull, -1, axis=0) - hull, axis=1), 10.0)
    # counter-clockwise in (x, y) coordinates: positive signed area
    x, y = hull[:, 0], hull[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) == pytest.approx(100.0)


@pytest.mark.parametrize("pts", [np.zeros((5, 2)), np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]),
                                 np.array([[0.0, 0.0], [1.0, np.nan], [2.0, 0.0]]), np.zeros((2, 2))])
def test_hull_of_degenerate_points_is_a_fit_error(pts):
    with pytest.raises(FitError):
        C.convex_hull(pts)


# -- contour normals ---------------------------------------------------------------------------

def test_normals_of_a_straight_polyline_are_perpendicular_and_point_outward():
    # the subject's right side of a frontal face: the contour runs straight down the image
    line = np.stack([np.full(7, 100.0), np.linspace(50.0, 350.0, 7)], axis=1)
    n = C.contour_normals(line)
    assert np.allclose(n, [[-1.0, 0.0]] * 7)  # outward = image left
    # the chin running to the right: outward is down (image y grows downward)
    chin = np.stack([np.linspace(0.0, 60.0, 5), np.full(5, 400.0)], axis=1)
    assert np.allclose(C.contour_normals(chin), [[0.0, 1.0]] * 5)


def test_normals_of_a_circular_contour_are_radial():
    # iBUG-like order: from the left of the circle through the bottom to the right (screen CCW)
    center = np.array([200.0, 150.0])
    ang = np.linspace(np.pi, 0.0, 17)  # y = +sin: below the center in image axes
    pts = center + 80.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    n = C.contour_normals(pts)
    radial = (pts - center) / 80.0
    # where both chords (k +- 1, k +- 2) exist they are symmetric about the radius: exact
    assert np.allclose(n[2:-2], radial[2:-2], atol=1e-12)
    # near the ends the clipped chords tilt the normal by less than one angular step
    step = np.pi / 16
    assert np.all(np.sum(n * radial, axis=1) > np.cos(step))
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)


def test_normals_resist_crowded_noisy_points():
    """Crowded points (a side turned away) with 1 px noise: the two-neighbour chord keeps the
    normal within 20 degrees where the one-neighbour difference would turn it sideways."""
    rng = np.random.default_rng(1)
    line = np.stack([np.full(17, 100.0), np.linspace(0.0, 48.0, 17)], axis=1)  # 3 px apart
    noisy = line + rng.normal(size=line.shape) * 1.0
    n = C.contour_normals(noisy)
    assert np.all(n[:, 0] < -np.cos(np.radians(35)))
    assert np.mean(n[:, 0] < -np.cos(np.radians(20))) > 0.8


def test_normals_of_repeated_points_use_the_center_or_fail():
    pts = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    with pytest.raises(FitError):
        C.contour_normals(pts)
    n = C.contour_normals(pts + [[10.0, 0.0]], center=np.array([0.0, 0.0]))
    assert np.allclose(n, [[1.0, 0.0]] * 3)


# -- contact points ----------------------------------------------------------------------------

SQUARE = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])


def test_contact_point_of_a_ray_from_inside_is_the_outward_hit():
    p = np.array([[3.0, 4.0], [5.0, 5.0]])
    n = np.array([[-1.0, 0.0], [np.sqrt(0.5), np.sqrt(0.5)]])
    c = C.contact_points(p, n, SQUARE)
    assert np.allclose(c, [[0.0, 4.0], [10.0, 10.0]])


def test_contact_point_of_a_landmark_outside_is_where_the_line_enters():
    # 2 px left of the square with an outward (leftward) normal: the line enters at x = 0
    c = C.contact_points(np.array([[-2.0, 7.0]]), np.array([[-1.0, 0.0]]), SQUARE)
    assert np.allclose(c, [[0.0, 7.0]])


def test_contact_point_of_a_line_missing_the_hull_is_the_nearest_boundary_point():
    c = C.contact_points(np.array([[-3.0, 15.0]]), np.array([[0.0, 1.0]]), SQUARE)
    assert np.allclose(c, [[0.0, 10.0]])


def test_contact_point_on_a_triangle_hull():
    tri = np.array([[0.0, 0.0], [8.0, 0.0], [0.0, 8.0]])
    c = C.contact_points(np.array([[1.0, 1.0]]), np.array([[np.sqrt(0.5), np.sqrt(0.5)]]), tri)
    assert np.allclose(c, [[4.0, 4.0]])  # the hypotenuse x + y = 8


def test_point_in_polygon_either_orientation():
    pts = np.array([[5.0, 5.0], [11.0, 5.0], [0.0, 0.0]])
    assert C.point_in_polygon(pts, SQUARE).tolist() == [True, False, True]
    assert C.point_in_polygon(pts, SQUARE[::-1]).tolist() == [True, False, True]


# -- normals and visibility --------------------------------------------------------------------

def cube():
    """Unit cube centred at the origin, 8 vertices, 12 outward (counter-clockwise) triangles."""
    v = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (-1.0, 1.0) for z in (-1.0, 1.0)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, c, d in quads:
        tris += [(a, b, c), (a, c, d)]
    tris = np.array(tris)
    # make every triangle face outward (normal along the centroid direction)
    cen = v[tris].mean(axis=1)
    nrm = np.cross(v[tris[:, 1]] - v[tris[:, 0]], v[tris[:, 2]] - v[tris[:, 0]])
    flip = np.sum(nrm * cen, axis=1) < 0
    tris[flip] = tris[flip][:, ::-1]
    return v, tris


def octahedron():
    v = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0], [0, 0, 1.0], [0, 0, -1.0]])
    tris = []
    for a in (0, 1):
        for b in (2, 3):
            for c in (4, 5):
                t = [a, b, c]
                nrm = np.cross(v[b] - v[a], v[c] - v[a])
                tris.append(t if nrm @ (v[a] + v[b] + v[c]) > 0 else t[::-1])
    return v, np.array(tris)


def test_vertex_normals_of_an_octahedron_are_its_axes():
    v, t = octahedron()
    assert np.allclose(C.vertex_normals(v, t), v, atol=1e-12)


def test_vertex_normals_of_a_cube_point_into_their_octant():
    v, t = cube()
    n = C.vertex_normals(v, t)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.array_equal(np.sign(n), np.sign(v))  # each face pushes along its own axis


def test_vertex_normals_of_an_unused_vertex_are_zero():
    v, t = octahedron()
    v = np.vstack([v, [5.0, 5.0, 5.0]])
    assert np.allclose(C.vertex_normals(v, t)[-1], 0.0)


def test_visibility_of_a_cube():
    v, _ = cube()
    n = v / np.sqrt(3.0)  # corner normals along the diagonals
    # frontal: the 4 corners with z = +1 face the camera (it looks along -z)
    assert np.array_equal(C.visible_mask(n, np.eye(3)), v[:, 2] > 0)
    # yaw +90 (AFLW convention): R = Ry(90) maps x to z, so the subject's left side (x > 0) faces the camera
    R = rotation_from_angles(90.0, 0.0, 0.0)
    assert np.allclose(R @ [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    assert np.array_equal(C.visible_mask(n, R), v[:, 0] > 0)
    # a rotation that brings the (1,1,1) diagonal to +z: visible iff x + y + z > 0 (4 corners)
    view = np.array([1.0, 1.0, 1.0]) / np.sqrt(3.0)
    k = np.cross(view, [0.0, 0.0, 1.0])
    k /= np.linalg.norm(k)
    ang = np.arccos(view[2])
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    Rd = np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K
    assert np.allclose(Rd @ view, [0.0, 0.0, 1.0])
    assert np.array_equal(C.visible_mask(n, Rd), v.sum(axis=1) > 0)


def test_nearest_visible_skips_hidden_points():
    proj = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 0.0]])
    vis = np.array([False, True, True])
    assert C.nearest_visible(np.array([[0.1, 0.0], [4.0, 0.0]]), proj, vis).tolist() == [1, 2]
    with pytest.raises(FitError):
        C.nearest_visible(np.zeros((1, 2)), proj, np.zeros(3, bool))


def test_nearest_jawline_candidates_picks_per_side():
    targets = np.zeros((17, 2))
    targets[:8, 0] = np.arange(8) * 10.0
    targets[9:, 0] = 100.0 + np.arange(8) * 10.0
    right = np.stack([np.arange(0, 80, 5.0), np.zeros(16)], axis=1)  # 16 candidates every 5 px
    left = np.stack([100.0 + np.arange(0, 80, 5.0), np.zeros(16)], axis=1)
    ir, il = C.nearest_jawline_candidates(targets, right, left)
    assert ir.tolist() == [0, 2, 4, 6, 8, 10, 12, 14]
    assert il.tolist() == [0, 2, 4, 6, 8, 10, 12, 14]


# -- the candidate set on the real model ---------------------------------------------------------

def test_candidates_are_face_area_vertices_below_the_brows(model):
    cand = C.contour_candidates(model)
    ids = cand.ids
    assert np.all(model.vertex_masks["narrow_face"][ids])
    assert np.all(model.neutral[ids, 1] < C.CANDIDATE_MAX_Y)
    assert not np.any((np.abs(model.neutral[ids, 0]) < C.CENTER_X) & (model.neutral[ids, 1] > C.CENTER_MIN_Y))
    # the stencil starts with the candidates and its triangles index into it
    assert np.array_equal(cand.stencil_ids[: ids.size], ids)
    assert cand.stencil_triangles.max() < cand.stencil_ids.size
    # the chin landmark vertex can carry the contour
    assert model.landmark_vertices[8] in set(ids.tolist())


def test_silhouette_vertices_hold_every_projected_hull_vertex(model):
    """The reduced candidate set loses no 2D hull vertex of the full region for random views."""
    region = C.contour_region(model)
    cand = set(C.contour_candidates(model).ids.tolist())
    rng = np.random.default_rng(7)
    for _ in range(12):
        wid = rng.standard_normal(model.n_identity) * 0.7
        verts = model.vertices(wid, None, region)
        pose = Pose.from_angles(rng.uniform(-80, 80), rng.uniform(-40, 40), rng.uniform(-30, 30), 20.0, (0, 0))
        hull = region[C.convex_hull(project(verts, pose))]
        assert set(hull.tolist()) <= cand
