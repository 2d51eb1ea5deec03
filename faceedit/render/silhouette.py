"""The photo's face outline as a limit on what the photo saw of the side turned away.

On the half of the face turned away from the camera, the fitted mesh's silhouette rarely lies
exactly on the real one: where the mesh reaches past the real cheek or jaw, the texels there take
the colour of what is beside the face in the photo (hair, collar, background), and frontal they
are drawn as dark streaks across the far cheek and eye.  The landmark detector's jaw contour
(iBUG 0-16) is the photo's own evidence of where the face ends.  :func:`silhouette_weight` is a
per-texel factor in [0, 1] on the texture's confidence: 0 for far-side texels whose photo
position lies outside that contour (extended straight up past the brows), rising to 1 at
``inset_px`` inside it; the near half keeps 1.  The symmetric fill then takes these texels from the
mirror side (:func:`faceedit.render.fill.symmetric_fill`).

No Qt.
"""

from __future__ import annotations

import numpy as np


def outline_polygon(landmarks: np.ndarray) -> np.ndarray:
    """The photo's face region from 68 iBUG ``landmarks`` (68,2) px -> polygon (19,2) px: the jaw
    contour 0-16, closed by its two ends raised along the chin-to-brows direction by twice the
    chin-to-brows distance (so the forehead and temples are inside)."""
    lm = np.asarray(landmarks, np.float64)
    chin = lm[8]
    brows = lm[17:27].mean(0)
    up = brows - chin
    length = float(np.linalg.norm(up))
    up = up / max(length, 1e-6)
    return np.concatenate([[lm[0] + 2.0 * length * up], lm[:17], [lm[16] + 2.0 * length * up]])


def inside_distance(points: np.ndarray, polygon: np.ndarray, max_px: int = 256) -> np.ndarray:
    """Distance (N,) px of each of ``points`` (N,2) px inside ``polygon`` (K,2) px (0 outside):
    a distance transform of the filled polygon drawn at most ``max_px`` px across the box of the
    polygon and the points, sampled at the nearest pixel."""
    import cv2

    poly = np.asarray(polygon, np.float64)
    pts = np.asarray(points, np.float64)
    lo = np.floor(np.minimum(poly.min(0), pts.min(0) if pts.size else poly.min(0))) - 2
    hi = np.ceil(np.maximum(poly.max(0), pts.max(0) if pts.size else poly.max(0))) + 2
    span = float(max(hi - lo))
    f = min(1.0, max_px / max(span, 1.0))
    w, h = (int(np.ceil((hi - lo)[0] * f)) + 1, int(np.ceil((hi - lo)[1] * f)) + 1)
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.rint((poly - lo) * f).astype(np.int32)], 1)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 3)
    ij = np.rint((pts - lo) * f).astype(np.int64)
    ij[:, 0] = np.clip(ij[:, 0], 0, w - 1)
    ij[:, 1] = np.clip(ij[:, 1], 0, h - 1)
    return dist[ij[:, 1], ij[:, 0]].astype(np.float32) / f


def far_side(vertices: np.ndarray, pose, landmark_vertices: np.ndarray) -> np.ndarray:
    """(N,) bool vertices on the half of the face turned away from the camera: the side (model x
    sign) of whichever jaw end (iBUG 0 or 16) lies farther from the camera."""
    from faceedit.render.texture import camera_points

    v = np.asarray(vertices, np.float64)
    lmv = np.asarray(landmark_vertices, np.int64)
    z = camera_points(v[[lmv[0], lmv[16]]], pose)[1]
    far_x = v[lmv[0] if z[0] < z[1] else lmv[16], 0]
    return np.sign(v[:, 0]) == np.sign(far_x)


def silhouette_weight(layout, vertices: np.ndarray, pose, landmark_vertices: np.ndarray, landmarks: np.ndarray,
                      inset_px: float) -> np.ndarray:
    """Per-texel factor (H,W) float32 in [0,1] of ``layout`` (a TextureLayout or Atlas) for the
    texture's confidence: far-side texels (:func:`far_side`) whose photo position (``vertices``
    (N,3) cm seen with ``pose``) lies outside the photo's face outline (:func:`outline_polygon` of
    the detected ``landmarks`` (68,2) px) get 0, rising linearly to 1 at ``inset_px`` px inside it;
    everything else 1."""
    from faceedit.render.texture import camera_points, texel_columns

    xy = camera_points(vertices, pose)[0]
    far = far_side(vertices, pose, landmark_vertices)
    wv = np.ones(xy.shape[0], np.float32)
    if far.any():
        d = inside_distance(xy[far], outline_polygon(landmarks))
        wv[far] = np.clip(d / max(float(inset_px), 1e-6), 0.0, 1.0)
    (c0, c1, c2), (b0, b1, b2) = texel_columns(layout)
    per_texel = wv[c0] * b0 + wv[c1] * b1 + wv[c2] * b2
    out = np.ones(layout.shape, np.float32)
    out.reshape(-1)[layout.texel_index] = np.clip(per_texel, 0.0, 1.0)
    return out


__all__ = ["far_side", "inside_distance", "outline_polygon", "silhouette_weight"]
