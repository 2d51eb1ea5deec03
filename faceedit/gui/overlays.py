"""Geometry of the photo overlays, in numpy (image px, pixel centres at integer coordinates).
No drawing toolkit here except OpenCV for the wireframe raster."""

from __future__ import annotations

import numpy as np


class WireframeEdges:
    """The unique edges of a triangle set and which triangles share them.

    ``triangles`` (F,3) vertex ids.  ``edges`` (E,2) vertex ids; ``edge_triangles`` (E,2) the one
    or two triangles (row into ``triangles``) of each edge, -1 for a border edge's missing one.
    """

    def __init__(self, triangles: np.ndarray) -> None:
        t = np.asarray(triangles, np.int64)
        self.triangles = t
        e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
        owner = np.tile(np.arange(len(t)), 3)
        e.sort(axis=1)
        key = e[:, 0] * (int(t.max(initial=0)) + 1) + e[:, 1]
        order = np.argsort(key, kind="stable")
        key_s = key[order]
        start = np.r_[True, key_s[1:] != key_s[:-1]]
        first = np.flatnonzero(start)
        self.edges = e[order[first]]
        second = np.full(len(first), -1, np.int64)
        # an edge shared by two triangles has exactly one follower in the sorted run
        has_two = np.r_[first[1:], len(key_s)] - first >= 2
        second[has_two] = owner[order[first[has_two] + 1]]
        self.edge_triangles = np.stack([owner[order[first]], second], axis=1)

    def front_segments(self, xy: np.ndarray) -> np.ndarray:
        """Segments (K,2,2) px of the edges next to at least one triangle facing the camera,
        given the projected vertices ``xy`` (N,2) (image y down: facing = clockwise on screen)."""
        p = np.asarray(xy, np.float64)[self.triangles]
        area = (p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1]) - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0])
        facing = np.r_[area < 0, False]  # index -1 -> False
        et = self.edge_triangles
        keep = facing[et[:, 0]] | facing[et[:, 1]]
        xy = np.asarray(xy, np.float64)
        return np.stack([xy[self.edges[keep, 0]], xy[self.edges[keep, 1]]], axis=1)


def raster_segments(segments: np.ndarray, shape: tuple[int, int], scale: int = 2,
                    color: tuple[int, int, int, int] = (80, 220, 255, 170)) -> np.ndarray:
    """Draw anti-aliased segments (K,2,2) px on a transparent (H*scale, W*scale, 4) RGBA image.

    Overlay pixel (i, j) covers image px [j/scale - 0.5, (j+1)/scale - 0.5) (so place the image at
    (-0.5, -0.5) scaled by 1/scale)."""
    import cv2

    h, w = int(shape[0]) * scale, int(shape[1]) * scale
    img = np.zeros((h, w, 4), np.uint8)
    if len(segments):
        shift = 3
        pts = np.rint(((np.asarray(segments, np.float64) + 0.5) * scale - 0.5) * (1 << shift))
        pts = np.clip(pts, -(1 << 28), 1 << 28).astype(np.int32)
        cv2.polylines(img, pts, False, color, 1, cv2.LINE_AA, shift)
    return img


def residual_segments(targets: np.ndarray, fitted: np.ndarray) -> np.ndarray:
    """Segments (68,2,2) from each target landmark to its fitted projection."""
    return np.stack([np.asarray(targets, np.float64), np.asarray(fitted, np.float64)], axis=1)


def normal_segments(points: np.ndarray, normals: np.ndarray, length: float) -> np.ndarray:
    """Segments (k,2,2) from ``points`` (k,2) along unit ``normals`` (k,2) for ``length`` px."""
    p = np.asarray(points, np.float64).reshape(-1, 2)
    n = np.asarray(normals, np.float64).reshape(-1, 2)
    k = min(len(p), len(n))
    return np.stack([p[:k], p[:k] + length * n[:k]], axis=1)
