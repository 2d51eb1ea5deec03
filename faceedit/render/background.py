"""The area around a re-posed face (hair, ears, neck, background) follows the head through an
image-plane mesh anchored on the face outline and the image border (as HPEN meshes the whole
image), so the warped photo has no holes and meets the rendered face without a seam.

No Qt.
"""

from __future__ import annotations

import numpy as np


def outline_loop(triangles: np.ndarray) -> np.ndarray:
    """The vertex ids (K,) of the longest boundary loop of the triangle patch (F,3) (the outer
    outline of the face, not the eye or mouth holes), in order along the loop."""
    t = np.asarray(triangles, np.int64)
    edges = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    key = np.sort(edges, 1)
    _, inv, count = np.unique(key[:, 0] * (int(t.max()) + 1) + key[:, 1], return_inverse=True, return_counts=True)
    boundary = edges[count[inv] == 1]  # directed boundary edges
    nxt = {int(a): int(b) for a, b in boundary}
    seen: set[int] = set()
    best: list[int] = []
    for start in nxt:
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen and v in nxt:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        if len(loop) > len(best):
            best = loop
    return np.asarray(best, np.int64)


def border_points(shape: tuple[int, int], per_side: int = 8) -> np.ndarray:
    """Points (4*per_side, 2) px evenly along the border of an image of ``shape`` (H, W)."""
    h, w = shape
    s = np.linspace(0.0, 1.0, per_side, endpoint=False)
    x1, y1 = w - 1.0, h - 1.0
    return np.concatenate([np.stack([s * x1, 0 * s], 1), np.stack([x1 + 0 * s, s * y1], 1),
                           np.stack([x1 - s * x1, y1 + 0 * s], 1), np.stack([0 * s, y1 - s * y1], 1)])


def similarity(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares 2-D similarity (2,3) mapping points ``src`` (K,2) onto ``dst`` (K,2)."""
    import cv2

    m, _ = cv2.estimateAffinePartial2D(src.astype(np.float32), dst.astype(np.float32), method=cv2.LMEDS)
    if m is None:
        raise ValueError("degenerate anchors")
    return m.astype(np.float64)


def warp_background(photo: np.ndarray, src: np.ndarray, dst: np.ndarray, shape: tuple[int, int],
                    per_side: int = 8, border: str = "similarity") -> np.ndarray:
    """Warp ``photo`` (H,W,3) so the anchors ``src`` (K,2) px (the face outline in the photo)
    land on ``dst`` (K,2) px (the outline in the output of ``shape`` (Ho, Wo)); the output border
    follows the similarity that best maps src onto dst (``border="fixed"``: the border stays where it
    is, so a crop warped this way meets the rest of the photo exactly).  Piecewise-affine over the Delaunay
    triangulation of the output anchors -> (Ho,Wo,3) uint8, every pixel defined."""
    import cv2
    from scipy.spatial import Delaunay

    from faceedit.render.raster import rasterize_fast

    ho, wo = shape
    border_dst = border_points((ho, wo), per_side)
    if border == "fixed":
        border_src = border_dst
    else:
        m = similarity(src, dst)
        a, t = m[:, :2], m[:, 2]
        border_src = (border_dst - t) @ np.linalg.inv(a).T
    d_all = np.concatenate([dst, border_dst])
    s_all = np.concatenate([src, border_src])
    # the output corners must be inside the triangulation: they are anchors themselves
    tri = Delaunay(d_all).simplices
    # the map is continuous and piecewise affine: computed on a grid ``step`` px apart, then
    # interpolated (exact inside the triangles, within a pixel along their edges)
    step = 4
    gh, gw = -(-ho // step) + 1, -(-wo // step) + 1
    tid, bary, _ = rasterize_fast(d_all / step, tri, (gh, gw))
    hole = tid < 0
    if hole.any():  # grid points outside the hull (beyond the last row/column): nearest inside
        from scipy import ndimage

        idx = ndimage.distance_transform_edt(hole, return_distances=False, return_indices=True)
        tid = tid[idx[0], idx[1]]
        bary = bary[idx[0], idx[1]]
    corners = s_all[tri[tid]]  # gh,gw,3,2
    grid = (corners * bary[:, :, :, None]).sum(2).astype(np.float32)
    smap = cv2.resize(grid, ((gw - 1) * step + 1, (gh - 1) * step + 1), interpolation=cv2.INTER_LINEAR)
    smap = np.ascontiguousarray(smap[:ho, :wo])
    return cv2.remap(np.ascontiguousarray(photo), smap[:, :, 0], smap[:, :, 1], cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REFLECT)
