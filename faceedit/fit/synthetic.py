"""Synthetic ground truth for the fitter: faces drawn from the model, posed, with 68 landmarks
placed the way 300-W annotators place them (the contour on the visible outline of the face).

The inner landmarks (iBUG 17-67) are the projected ICT landmark vertices. Each contour landmark
(iBUG 0-16) starts at the projection ``q_k`` of its ICT landmark vertex and is moved, along the
outward normal of the clean projected landmark contour, to where that line leaves the *visible
face*: a raster image of the front-facing triangles of the face area (``narrow_face`` above the
ICT jaw line, without the nose/lips column). On the side turned away from the camera that is the
occluding contour of the cheek, where 300-W annotates (unlike the 3D convention of AFLW2000-3D);
on the side facing the camera and at the chin the landmark vertex is already on the edge of the
face area and hardly moves.

This is a different mechanism from the fitter's Algorithm 1: a rasterized, non-convex silhouette
of the whole true mesh instead of the convex hull of projected candidate vertices, normals of the
clean contour instead of the noisy targets, continuous outline points instead of mesh vertices,
no vertex visibility test. So testing the fitter against it does not test it against itself.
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
    ``narrow_face``, on or above the ICT jaw line seen from the front, outside the nose/lips column."""
    ids = C.contour_region(model, "narrow_face", max_y=np.inf, jaw_margin=0.0)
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
                  reach: float = 400.0) -> np.ndarray:
    """For each point (n,2) px the point where the line ``p + tau * n`` leaves the mask outward:
    the first outside sample for tau > 0 when p is inside, the nearest inside sample (either
    direction) when p is outside. Points whose line never meets the mask stay where they are."""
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
        if fwd[0]:
            first_out = np.flatnonzero(~fwd)
            if first_out.size:
                out[k] = p + (taus[first_out[0]] - 0.5 * step) * n
            continue
        back = inside(p - taus[:, None] * n)
        cand = [(taus[i], -1.0) for i in np.flatnonzero(back)[:1]] + [(taus[i], 1.0) for i in np.flatnonzero(fwd)[:1]]
        if cand:
            tau, sgn = min(cand)
            out[k] = p + sgn * tau * n
    return out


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
    normals = C.contour_normals(semantic[:17])
    clean = semantic.copy()
    clean[:17] = outline_along(mask, semantic[:17], normals)
    noisy = clean + rng.standard_normal(clean.shape) * noise_px
    moved = np.linalg.norm(clean[:17] - semantic[:17], axis=1)
    return SyntheticFace(noisy, clean, identity, expression, pose, semantic, moved)
