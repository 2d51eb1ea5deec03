"""Adaptive contour correspondences (Hong et al. 2020, Algorithm 1), one function per step.

Each round of the adaptive fit, for the current pose and shape:

1. project the candidate contour vertices (:func:`contour_candidates`) -> (n,2) px;
2. :func:`convex_hull` of those points -> hull polygon (H,2), counter-clockwise in the image;
3. :func:`contour_normals` of the 17 target contour landmarks (iBUG 0-16) along their polyline,
   pointing away from the face -> (17,2) unit vectors;
4. :func:`contact_points`: where each landmark's normal line meets the hull -> (17,2) px;
5. :func:`visible_mask`: candidates whose vertex normal (:func:`vertex_normals`) faces the camera;
6. :func:`nearest_visible`: the visible candidate projected nearest each contact point is the
   landmark's new model vertex -> (17,) vertex ids.

The baseline ``candidates`` method (eos-style) is :func:`nearest_jawline_candidates`.
All image quantities are px (origin top-left, y down); model quantities cm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from faceedit.errors import FitError
from faceedit.fit.kernels import native

N_CONTOUR = 17
CHIN = 8
RIGHT_CONTOUR = np.arange(0, 8)  # subject's right side (model x < 0), image left in a frontal photo
LEFT_CONTOUR = np.arange(9, 17)

# Candidate region for the silhouette (see contour_region): narrow_face vertices below this
# height (cm, model y; the eyebrow landmarks are at y 5.2-6.3) ...
CANDIDATE_MAX_Y = 4.5
# ... outside the central column |x| < CENTER_X cm above CENTER_MIN_Y cm (nose, lips: at large yaw
# they stick out beyond the cheek outline, but 300-W never puts the contour on them; the
# mouth corners are at |x| = 2.5, the lower lip at y = -4.4, the chin landmark at y = -7.6)
CENTER_X = 3.0
CENTER_MIN_Y = -5.5
# ... and not more than JAW_MARGIN cm below the ICT jaw line seen from the front (the submental
# and under-jaw surface below that faces the camera in frontal views, but 300-W puts the jaw on
# the mandible's edge). Measured on the 330 HELEN test faces + 4 fixtures (annotated contour vs
# adaptive fit, mean over iBUG 0-16 / outer-eye distance): no cut 0.0198, 0 cm 0.0204,
# 0.5 cm 0.0189, 0.75 cm 0.0163, 1.0 cm 0.0163, 1.25 cm 0.0168.
JAW_MARGIN = 1.0


# -- candidate set --------------------------------------------------------------------------

@dataclass(frozen=True)
class CandidateSet:
    """Model vertices that may carry a contour landmark, with what their normals need.

    ``ids`` (n,) model vertex ids; ``stencil_ids`` (m,) the vertices of their adjacent
    triangles (``ids`` first, so ``stencil[:n]`` are the candidates); ``stencil_triangles``
    (f,3) those triangles as indices into ``stencil_ids``.
    """

    ids: np.ndarray
    stencil_ids: np.ndarray
    stencil_triangles: np.ndarray


def jaw_line_height(model, x: np.ndarray) -> np.ndarray:
    """Height y (n,) cm of the model's jaw line seen from the front at model x (n,) cm: the
    piecewise-linear curve through the neutral landmark vertices iBUG 0-16 (clamped at the ends)."""
    pts = model.neutral[np.asarray(model.landmark_vertices[:17])].astype(np.float64)
    order = np.argsort(pts[:, 0], kind="stable")
    return np.interp(np.asarray(x, np.float64), pts[order, 0], pts[order, 1])


def jaw_line_half_width(model, y: np.ndarray) -> np.ndarray:
    """Half width |x| (n,) cm of the model's jaw line seen from the front at height y (n,) cm:
    the mean of both sides' piecewise-linear |x|(y) through iBUG 0-8 and 8-16 (clamped)."""
    pts = model.neutral[np.asarray(model.landmark_vertices[:17])].astype(np.float64)
    out = np.zeros(np.shape(y))
    for side in (pts[:9], pts[8:]):
        order = np.argsort(side[:, 1], kind="stable")
        out += np.interp(np.asarray(y, np.float64), side[order, 1], np.abs(side[order, 0]))
    return out / 2.0


def contour_region(model, region: str = "narrow_face", max_y: float = CANDIDATE_MAX_Y,
                   center_x: float = CENTER_X, center_min_y: float = CENTER_MIN_Y,
                   jaw_margin: float | None = JAW_MARGIN, lateral_margin: float | None = None) -> np.ndarray:
    """Model vertex ids (sorted) of the face area that carries the contour: ``region`` vertices
    with neutral height y < ``max_y`` cm, except the central column ``|x| < center_x`` above
    ``y = center_min_y`` (nose and lips), and, when ``jaw_margin`` is given, except what lies
    more than ``jaw_margin`` cm below the jaw line seen from the front (:func:`jaw_line_height`:
    the under-jaw and submental surface), and, when ``lateral_margin`` is given, except what lies
    more than that many cm outside the jaw line sideways (:func:`jaw_line_half_width`: the cheek
    behind the jaw toward the ear).

    The hull of all mesh vertices is the head/ear/neck outline, not the face contour that 300-W
    annotates; ``narrow_face`` spans the cheeks in front of the ears and the jaw down to just under
    the chin, and cutting it below the eyebrows keeps the forehead/temples out of the hull at the
    contour's upper end (iBUG 0 and 16 sit at y ~ 3.7 cm).
    """
    try:
        mask = np.asarray(model.vertex_masks[region], bool) & (model.neutral[:, 1] < max_y)
        mask &= ~((np.abs(model.neutral[:, 0]) < center_x) & (model.neutral[:, 1] > center_min_y))
        if jaw_margin is not None:
            mask &= model.neutral[:, 1] >= jaw_line_height(model, model.neutral[:, 0]) - jaw_margin
        if lateral_margin is not None:
            mask &= np.abs(model.neutral[:, 0]) <= jaw_line_half_width(model, model.neutral[:, 1]) + lateral_margin
    except KeyError:
        raise FitError(f"the model has no vertex region {region!r}") from None
    ids = np.flatnonzero(mask)
    if ids.size < 4:
        raise FitError(f"the model's {region!r} region has no contour candidates below y = {max_y} cm")
    return ids


def mesh_neighbors(triangles: np.ndarray, n_vertices: int):
    """Vertex adjacency of a triangle mesh as a scipy CSR matrix (n_vertices, n_vertices) of bools."""
    from scipy.sparse import coo_matrix

    t = np.asarray(triangles, np.int64)
    i = np.concatenate([t[:, 0], t[:, 1], t[:, 2], t[:, 1], t[:, 2], t[:, 0]])
    j = np.concatenate([t[:, 1], t[:, 2], t[:, 0], t[:, 0], t[:, 1], t[:, 2]])
    return coo_matrix((np.ones(i.size, bool), (i, j)), shape=(n_vertices, n_vertices)).tocsr()


def silhouette_vertices(model, region_ids: np.ndarray, n_samples: int = 12, rings: int = 2, seed: int = 0) -> np.ndarray:
    """The region vertices that can lie on the projected convex hull, plus ``rings`` rings around.

    Under an orthographic camera the 2D hull of the projected points is the projection of some
    vertices of their 3D convex hull, for every view direction. So it suffices to keep the 3D hull
    vertices of the region, taken for the mean face and ``n_samples`` faces drawn from the model
    prior (identity ~ N(0, 1) std units, 4 random expressions with weights in [0, 1]; fixed seed, so
    the set is deterministic), and, for the nearest-visible-vertex step and for shapes between the
    samples, their ``rings``-ring neighbourhood within the region. Returns sorted vertex ids.
    """
    region_ids = np.asarray(region_ids, np.int64)
    rng = np.random.default_rng(seed)
    keep = np.zeros(model.n_vertices, bool)
    basis = model.restrict(region_ids)
    id_basis = np.ascontiguousarray(basis.identity)
    ex_basis = np.ascontiguousarray(basis.expression)
    for k in range(n_samples + 1):
        wid = np.zeros(model.n_identity)
        wex = np.zeros(model.n_expression)
        if k:
            wid = rng.standard_normal(model.n_identity)
            wex[rng.choice(model.n_expression, 4, replace=False)] = rng.uniform(0.0, 1.0, 4)
        pts = basis.neutral + np.tensordot(wid, id_basis, axes=1) + np.tensordot(wex, ex_basis, axes=1)
        try:
            keep[region_ids[ConvexHull(pts).vertices]] = True
        except QhullError:
            raise FitError("the contour region of the model is flat; cannot find its silhouette") from None
    in_region = np.zeros(model.n_vertices, bool)
    in_region[region_ids] = True
    adj = mesh_neighbors(model.triangles, model.n_vertices)
    for _ in range(rings):
        keep |= (adj @ keep.astype(np.float64) > 0) & in_region
    return np.flatnonzero(keep)


def contour_candidates(model, region: str = "narrow_face", max_y: float = CANDIDATE_MAX_Y,
                       center_x: float = CENTER_X, center_min_y: float = CENTER_MIN_Y,
                       jaw_margin: float | None = JAW_MARGIN, lateral_margin: float | None = None,
                       rings: int = 2) -> CandidateSet:
    """The contour candidates of Algorithm 1: :func:`silhouette_vertices` of :func:`contour_region`,
    with the triangles their normals need. Cached on the model."""
    key = candidates_key(region, max_y, center_x, center_min_y, jaw_margin, lateral_margin, rings)
    cache = getattr(model, "_cache", None)
    if cache is not None and key in cache:
        return cache[key]
    ids = silhouette_vertices(model, contour_region(model, region, max_y, center_x, center_min_y, jaw_margin, lateral_margin),
                               rings=rings)
    stencil = candidate_stencil(model.triangles, ids, model.n_vertices)
    if cache is not None:
        cache[key] = stencil
    return stencil


def candidates_key(region: str, max_y: float, center_x: float, center_min_y: float, jaw_margin: float | None,
                   lateral_margin: float | None, rings: int) -> tuple:
    """The key of :func:`contour_candidates`' result in the model's cache (its arguments)."""
    return ("fit.contour_candidates", region, float(max_y), float(center_x), float(center_min_y), jaw_margin,
            lateral_margin, int(rings))


def candidate_stencil(triangles: np.ndarray, ids: np.ndarray, n_vertices: int) -> CandidateSet:
    """Triangles adjacent to ``ids`` (n,) re-indexed into a small vertex list (candidates first)."""
    tri = np.asarray(triangles, np.int64)
    ids = np.asarray(ids, np.int64)
    is_cand = np.zeros(n_vertices, bool)
    is_cand[ids] = True
    adj = tri[is_cand[tri].any(axis=1)]
    others = np.setdiff1d(np.unique(adj), ids)
    stencil_ids = np.concatenate([ids, others])
    local = np.full(n_vertices, -1, np.int64)
    local[stencil_ids] = np.arange(stencil_ids.size)
    return CandidateSet(ids=ids, stencil_ids=stencil_ids, stencil_triangles=local[adj])


# -- step 5 helpers: normals and visibility ---------------------------------------------------

def vertex_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unit vertex normals (V,3) of a triangle mesh: area-weighted sum of adjacent face normals.

    ``vertices`` (V,3), ``triangles`` (F,3) counter-clockwise seen from outside. Vertices with
    no (or only degenerate) triangles get the zero vector.
    """
    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    k = native()
    if k is not None and v.ndim == 2 and v.shape[1] == 3 and t.ndim == 2 and t.shape[1] == 3:
        out = np.empty_like(v)
        k.vertex_normals(np.ascontiguousarray(v), np.ascontiguousarray(t), out)
        return out
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])  # (F,3), |fn| = 2 area
    idx = t.T.ravel()  # corner k of every face, k = 0, 1, 2
    n = np.stack([np.bincount(idx, weights=np.tile(fn[:, j], 3), minlength=v.shape[0]) for j in range(3)], axis=1)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def visible_mask(normals: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Which vertices face the camera: z of the rotated normal ``(R @ n)_z > 0`` -> (V,) bool.

    ``normals`` (V,3) model space, ``rotation`` (3,3); the camera looks along -z.
    """
    return np.asarray(normals, np.float64) @ np.asarray(rotation, np.float64)[2] > 0.0


# -- step 2: hull -----------------------------------------------------------------------------

def convex_hull(points: np.ndarray) -> np.ndarray:
    """Indices (H,) of the 2D convex hull of ``points`` (n,2), counter-clockwise in image axes
    (x right, y down as drawn on screen this runs clockwise). Raises FitError when degenerate.
    scipy's qhull is the reference; the compiled kernel (:mod:`faceedit.fit.kernels`, ~10x faster)
    gives the same cycle of vertices, starting at the smallest x."""
    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 3 or not np.all(np.isfinite(pts)):
        raise FitError("the convex hull needs at least 3 finite 2D points")
    k = native()
    if k is not None:  # the same vertices in the same cyclic order, from the smallest x
        out = np.empty(pts.shape[0], np.int64)
        h = k.convex_hull(np.ascontiguousarray(pts), out)
        if h < 3:
            raise FitError("the projected face has no area (all contour candidates are collinear)")
        return out[:h]
    try:
        hull = ConvexHull(pts)
    except QhullError:
        raise FitError("the projected face has no area (all contour candidates are collinear)") from None
    return np.asarray(hull.vertices, np.int64)


# -- step 3: contour normals ------------------------------------------------------------------

def contour_normals(polyline: np.ndarray, center: np.ndarray | None = None) -> np.ndarray:
    """Outward unit normals (n,2) of the contour polyline (n,2) px at its points.

    The tangent at point k is ``(p[k+1] - p[k-1]) + (p[k+2] - p[k-2])`` (indices clipped to the
    ends), the central differences over one and two neighbours: on a side turned away the
    annotated points crowd together and the wider chord keeps annotation noise from turning the
    normal. The iBUG contour runs from the subject's right temple (0) over the chin (8) to the
    left temple (16), counter-clockwise on screen, so the outward normal of a tangent (tx, ty) in
    image axes (y down) is (-ty, tx) at any pose. Where the tangent vanishes (repeated points) the
    direction away from ``center`` (2,) (e.g. the centroid of the inner landmarks) is used;
    without a center that is a FitError.
    """
    pts = np.asarray(polyline, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
        raise FitError("a contour needs at least 2 points")
    n = pts.shape[0]
    k = np.arange(n)
    tang = np.zeros_like(pts)
    for step in (1, 2):
        tang += pts[np.minimum(k + step, n - 1)] - pts[np.maximum(k - step, 0)]
    nrm = np.stack([-tang[:, 1], tang[:, 0]], axis=1)
    length = np.linalg.norm(nrm, axis=1)
    bad = length <= 1e-9 * max(1.0, float(np.abs(pts).max()))
    if bad.any():
        if center is None:
            raise FitError("contour landmarks coincide with their neighbours; their normals are undefined")
        nrm[bad] = pts[bad] - np.asarray(center, np.float64).reshape(2)
        length = np.linalg.norm(nrm, axis=1)
        if np.any(length <= 0):
            raise FitError("a contour landmark coincides with its neighbours and the face center")
    return nrm / length[:, None]


# -- step 4: contact points -------------------------------------------------------------------

def point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Whether points (n,2) lie inside a convex polygon (H,2) (either orientation) -> (n,) bool."""
    p = np.asarray(points, np.float64)
    a = np.asarray(polygon, np.float64)
    b = np.roll(a, -1, axis=0)
    e = b - a  # (H,2)
    cross = e[None, :, 0] * (p[:, None, 1] - a[None, :, 1]) - e[None, :, 1] * (p[:, None, 0] - a[None, :, 0])
    return np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)


def nearest_on_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """The nearest point (n,2) on the boundary of a polygon (H,2) to each of points (n,2)."""
    p = np.asarray(points, np.float64)
    a = np.asarray(polygon, np.float64)
    e = np.roll(a, -1, axis=0) - a
    ee = np.maximum(np.sum(e * e, axis=1), 1e-300)
    mu = np.clip(np.einsum("nhk,hk->nh", p[:, None, :] - a[None], e) / ee, 0.0, 1.0)
    q = a[None] + mu[..., None] * e[None]  # (n,H,2)
    d = np.sum((q - p[:, None]) ** 2, axis=2)
    return q[np.arange(p.shape[0]), np.argmin(d, axis=1)]


def contact_points(points: np.ndarray, normals: np.ndarray, polygon: np.ndarray,
                   max_distance: float | None = None) -> np.ndarray:
    """Where the normal line of each landmark meets a convex polygon -> (n,2) px.

    ``points`` (n,2) landmarks, ``normals`` (n,2) unit outward normals, ``polygon`` (H,2) the hull.
    The line ``p + tau * n`` is intersected with every hull edge. A landmark inside the hull takes
    the outward hit (tau > 0); one outside takes the hit nearest to it (smallest |tau|, i.e. where
    the inward line enters the hull); a line that misses the hull, or meets it farther than
    ``max_distance`` px from the landmark (a normal turned across the face), takes the nearest
    boundary point.
    """
    p = np.asarray(points, np.float64)
    n = np.asarray(normals, np.float64)
    a = np.asarray(polygon, np.float64)
    k = native()
    if k is not None and p.ndim == 2 and p.shape[1] == 2 and n.shape == p.shape and a.ndim == 2 and a.shape[1] == 2 and len(a):
        out = np.empty_like(p)  # the same bits as the numpy code below
        k.contact_points(np.ascontiguousarray(p), np.ascontiguousarray(n), np.ascontiguousarray(a),
                         np.nan if max_distance is None else float(max_distance), out)
        return out
    e = np.roll(a, -1, axis=0) - a  # (H,2) edges a_h -> a_h+1
    # solve p + tau n = a + mu e  for every (landmark, edge)
    w = a[None] - p[:, None]  # (n,H,2)
    den = n[:, None, 0] * (-e[None, :, 1]) - n[:, None, 1] * (-e[None, :, 0])  # det [n, -e]
    ok = np.abs(den) > 1e-12
    safe = np.where(ok, den, 1.0)
    tau = (w[..., 0] * (-e[None, :, 1]) - w[..., 1] * (-e[None, :, 0])) / safe
    mu = (n[:, None, 0] * w[..., 1] - n[:, None, 1] * w[..., 0]) / safe
    hit = ok & (mu >= -1e-9) & (mu <= 1.0 + 1e-9)
    inside = point_in_polygon(p, a)
    key = np.where(inside[:, None], np.where(tau > 0, tau, np.inf), np.abs(tau))
    key = np.where(hit, key, np.inf)
    best = np.argmin(key, axis=1)
    rows = np.arange(p.shape[0])
    found = np.isfinite(key[rows, best])
    if max_distance is not None:
        found &= np.abs(np.where(found, tau[rows, best], 0.0)) <= max_distance
    out = p + tau[rows, best][:, None] * n
    if not np.all(found):
        out[~found] = nearest_on_polygon(p[~found], a)
    return out


# -- step 6: reassignment ---------------------------------------------------------------------

def nearest_visible(contacts: np.ndarray, projected: np.ndarray, visible: np.ndarray) -> np.ndarray:
    """For each contact point (k,2) the index (k,) into ``projected`` (n,2) of the nearest point
    whose ``visible`` (n,) flag is set. Raises FitError when no point is visible."""
    k = native()
    if k is not None:
        c = np.ascontiguousarray(contacts, np.float64).reshape(-1, 2)
        out = np.empty(c.shape[0], np.int64)
        if k.nearest_visible(c, np.ascontiguousarray(projected, np.float64), np.ascontiguousarray(visible, bool), out) == 0:
            raise FitError("no contour candidate faces the camera in this pose")
        return out
    vis = np.flatnonzero(np.asarray(visible, bool))
    if vis.size == 0:
        raise FitError("no contour candidate faces the camera in this pose")
    q = np.asarray(projected, np.float64)[vis]
    c = np.asarray(contacts, np.float64)
    d = (c[:, None, 0] - q[None, :, 0]) ** 2 + (c[:, None, 1] - q[None, :, 1]) ** 2
    return vis[np.argmin(d, axis=1)]


# -- baseline: eos-style jawline candidates ---------------------------------------------------

def nearest_jawline_candidates(
    targets: np.ndarray, right_projected: np.ndarray, left_projected: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """eos-style contour correspondences: each target contour landmark (17,2) px picks the
    candidate of its side whose projection is nearest.

    ``right_projected`` (a,2): projections of the subject's right jawline candidates (model
    x < 0) for iBUG 0-7; ``left_projected`` (b,2) for iBUG 9-16. Returns (index into right (8,),
    index into left (8,)); the chin (iBUG 8) keeps its fixed vertex.
    """
    t = np.asarray(targets, np.float64)

    def nearest(tt, cand):
        d = np.sum((tt[:, None] - np.asarray(cand, np.float64)[None]) ** 2, axis=2)
        return np.argmin(d, axis=1)

    return nearest(t[RIGHT_CONTOUR], right_projected), nearest(t[LEFT_CONTOUR], left_projected)
