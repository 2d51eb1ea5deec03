"""Synthetic ground truth for the fitter: faces drawn from the model, posed, with 68 landmarks
placed the way 300-W annotators place them (the contour on the visible outline of the face).

The inner landmarks (iBUG 17-67) are the projected ICT landmark vertices. Each contour landmark
(iBUG 0-16) starts at the projection ``q_k`` of its ICT landmark vertex and is moved, along its
outward direction in the face's own frame (the normal of the ICT jaw line seen from the front,
projected into the image: sideways for the cheeks, down for the chin, as in HPEN's landmark
marching along horizontal lines), to the outermost point where that line leaves the *visible
face*: a raster image of the front-facing triangles of the face area. The face area is the
fitter's definition (:func:`faceedit.fit.contour.contour_region`: ``narrow_face`` below the brows,
down to 1 cm under the ICT jaw line, without the nose/lips column; the 1 cm was measured on
HELEN) -- what counts as "the face" is a convention both must share. On the side turned away from
the camera the outline is the occluding contour of the cheek, where 300-W annotates (unlike the
3D convention of AFLW2000-3D); on the side facing the camera and at the chin it is the edge of
the face area.

This is a different mechanism from the fitter's Algorithm 1: a rasterized, non-convex silhouette
of the whole true mesh instead of the convex hull of projected candidate vertices, normals of the
clean contour instead of the noisy targets, continuous outline points instead of mesh vertices,
no vertex visibility test, directions fixed in the face frame instead of normals of the noisy
target polyline. So testing the fitter against it does not test it against itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from faceedit.fit import contour as C
from faceedit.fit.camera import Pose, project


@dataclass(frozen=True)
class SyntheticFace:
    """``landmarks`` (68,2) px with noise; ``clean`` (68,2) px without; ``identity`` (K_id,);
    ``expression`` (K_exp,); ``pose``; ``semantic`` (68,2) px the projected ICT landmark vertices;
    ``moved`` (17,) px how far each contour landmark was moved to the outline."""

    landmarks: np.ndarray
    clean: np.ndarray
    identity: np.ndarray
    expression: np.ndarray
    pose: Pose
    semantic: np.ndarray
    moved: np.ndarray


def random_shape(model, rng: np.random.Generator, identity_std: float = 1.0, n_expressions: int = 3,
                 max_expression: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """Identity ~ N(0, identity_std^2) std units and ``n_expressions`` random expression weights in
    [0, max_expression] -> ((K_id,), (K_exp,))."""
    identity = rng.standard_normal(model.n_identity) * identity_std
    expression = np.zeros(model.n_expression)
    idx = rng.choice(model.n_expression, n_expressions, replace=False)
    expression[idx] = rng.uniform(0.0, max_expression, n_expressions)
    return identity, expression


def face_area_triangles(model) -> np.ndarray:
    """Triangles (F',3) of the face area whose outline 300-W annotates: all three vertices in
    :func:`faceedit.fit.contour.contour_region` (default parameters)."""
    ids = C.contour_region(model)
    keep = np.zeros(model.n_vertices, bool)
    keep[ids] = True
    tri = np.asarray(model.triangles, np.int64)
    return tri[keep[tri].all(axis=1)]


def visible_face_mask(vertices: np.ndarray, triangles: np.ndarray, pose: Pose,
                      shape: tuple[int, int]) -> np.ndarray:
    """Raster (H,W) bool of the front-facing ``triangles`` of the posed mesh ``vertices`` (N,3)."""
    import cv2

    v = np.asarray(vertices, np.float64)
    t = np.asarray(triangles, np.int64)
    normal_z = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]) @ pose.rotation[2]
    t = t[normal_z > 0]
    p = project(v, pose)
    shift = 4
    polys = np.round(p[t] * (1 << shift)).astype(np.int32)  # (F,3,2) fixed point
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, list(polys), 1, lineType=cv2.LINE_8, shift=shift)
    return mask.astype(bool)


def outline_along(mask: np.ndarray, points: np.ndarray, normals: np.ndarray, step: float = 0.25,
                  reach: float = 400.0, last: bool = True) -> np.ndarray:
    """For each point (n,2) px the point where the line ``p + tau * n`` leaves the mask outward.

    Walking outward (0 <= tau < reach) from p: with ``last`` the last exit from the mask, i.e.
    the outermost outline point on that line (a hidden landmark vertex projects onto the visible
    face, maybe into a hole of the face area such as the excluded nose column; the outline lies
    beyond); without ``last`` the first exit, and the point stays where it is when the line is
    still inside at ``reach``. A line that never meets the mask outward takes the nearest mask
    sample inward (the landmark vertex lies outside the visible face, e.g. under the chin); a line
    that meets no mask at all leaves the point where it is.
    """
    h, w = mask.shape
    taus = np.arange(0.0, reach, step)
    out = np.array(points, np.float64, copy=True)

    def inside(q):
        x = np.round(q[:, 0]).astype(np.int64)
        y = np.round(q[:, 1]).astype(np.int64)
        ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        res = np.zeros(q.shape[0], bool)
        res[ok] = mask[y[ok], x[ok]]
        return res

    for k, (p, n) in enumerate(zip(np.asarray(points, np.float64), np.asarray(normals, np.float64))):
        fwd = inside(p + taus[:, None] * n)
        hits = np.flatnonzero(fwd)
        if hits.size:
            if last:
                out[k] = p + (taus[hits[-1]] + 0.5 * step) * n
            else:
                exits = np.flatnonzero(~fwd[hits[0]:])
                if exits.size:
                    out[k] = p + (taus[hits[0] + exits[0]] - 0.5 * step) * n
            continue
        back = np.flatnonzero(inside(p - taus[:, None] * n))
        if back.size:
            out[k] = p - taus[back[0]] * n
    return out


def hidden_free(model, vertices: np.ndarray, pose: Pose) -> np.ndarray:
    """Which contour landmark vertices (17,) face the camera (vertex normal of the posed true mesh)."""
    lv = np.asarray(model.landmark_vertices[:17], np.int64)
    tri = np.asarray(model.triangles, np.int64)
    near = tri[np.isin(tri, lv).any(axis=1)]
    ids = np.unique(near)
    local = np.searchsorted(ids, near)
    n = C.vertex_normals(np.asarray(vertices, np.float64)[ids], local)
    return C.visible_mask(n[np.searchsorted(ids, lv)], pose.rotation)


def outward_directions(model, pose: Pose) -> np.ndarray:
    """Image directions (17,2) in which the contour landmarks move to the outline: the outward
    normals of the neutral ICT jaw line seen from the front, as 3D directions in the face's frontal
    plane, rotated and projected with ``pose`` and normalized."""
    jaw = model.neutral[np.asarray(model.landmark_vertices[:17])].astype(np.float64)
    n2 = C.contour_normals(jaw[:, :2] * [1.0, -1.0])  # frontal view, image axes (y down)
    n3 = np.stack([n2[:, 0], -n2[:, 1], np.zeros(17)], axis=1)
    u = n3 @ pose.camera_matrix.T
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def synthesize(model, rng: np.random.Generator, yaw: float, pitch: float = 0.0, roll: float = 0.0,
               noise_px: float = 0.0, scale: float = 25.0, identity_std: float = 1.0,
               n_expressions: int = 3) -> SyntheticFace:
    """A random face from the model at the given pose (degrees, AFLW convention; ``scale`` px/cm)
    in a 1000x1000 image, with 68 landmarks as 300-W annotates them plus Gaussian noise of
    ``noise_px`` px per coordinate."""
    identity, expression = random_shape(model, rng, identity_std, n_expressions)
    verts = model.vertices(identity, expression).astype(np.float64)
    lv = np.asarray(model.landmark_vertices, np.int64)
    pose0 = Pose.from_angles(yaw, pitch, roll, scale, (0.0, 0.0))
    t = np.array([500.0, 500.0]) - project(verts[lv], pose0).mean(0)
    pose = Pose(scale, pose0.rotation, t)
    semantic = project(verts[lv], pose)
    mask = visible_face_mask(verts, face_area_triangles(model), pose, (1000, 1000))
    clean = semantic.copy()
    hidden = ~hidden_free(model, verts, pose)
    u = outward_directions(model, pose)
    far = outline_along(mask, semantic[:17], u, reach=8.0 * scale, last=True)
    near = outline_along(mask, semantic[:17], u, reach=8.0 * scale, last=False)
    clean[:17] = np.where(hidden[:, None], far, near)
    noisy = clean + rng.standard_normal(clean.shape) * noise_px
    moved = np.linalg.norm(clean[:17] - semantic[:17], axis=1)
    return SyntheticFace(noisy, clean, identity, expression, pose, semantic, moved)
