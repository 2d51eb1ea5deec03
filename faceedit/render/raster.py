"""A vectorized triangle rasterizer with a depth test (numpy, no Qt, no OpenGL).

Same contract as :func:`faceedit.render.texture.rasterize` (the OpenCV painter's loop): pixel
centres at integer coordinates, ``points`` (V,2) px (x, y), ``depth`` (V,) larger is nearer.
Triangles are grouped by the size of their bounding box (s = 2, 4, 8, 16 px, then the rest) and
each group tests an s x s grid of candidate pixels per triangle by broadcasting the triangle's
affine edge and depth functions, so there is no per-triangle Python loop; the depth test is one
``np.maximum.at`` over the covered pixels (no sort).  Ties between equal depths go to the later
triangle.  Measured against the painter's loop and VTK in ``benchmarks/bench_frontalize.py``
(docs/BENCHMARKS.md).
"""

from __future__ import annotations

import numpy as np

_CLASSES = (2, 4, 8, 16)   # bounding-box sizes handled by broadcasting
_BATCH = 1 << 20           # candidates per batch in the general path (bounds the memory)


def _affine(p: np.ndarray, z: np.ndarray):
    """Per triangle (F,3,2) px with corner depths (F,3): coefficients (F,3) of
    b1(x,y), b2(x,y), depth(x,y) = a*x + c*y + d, and the determinant (F,)."""
    e1 = p[:, 1] - p[:, 0]
    e2 = p[:, 2] - p[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    inv = 1.0 / np.where(np.abs(det) > 1e-12, det, 1.0)
    a1, c1 = e2[:, 1] * inv, -e2[:, 0] * inv
    d1 = -(a1 * p[:, 0, 0] + c1 * p[:, 0, 1])
    a2, c2 = -e1[:, 1] * inv, e1[:, 0] * inv
    d2 = -(a2 * p[:, 0, 0] + c2 * p[:, 0, 1])
    dz1, dz2 = z[:, 1] - z[:, 0], z[:, 2] - z[:, 0]
    az, cz = dz1 * a1 + dz2 * a2, dz1 * c1 + dz2 * c2
    dzc = z[:, 0] + dz1 * d1 + dz2 * d2
    return (a1, c1, d1), (a2, c2, d2), (az, cz, dzc), det


def rasterize_fast(points: np.ndarray, triangles: np.ndarray, shape: tuple[int, int],
                   depth: np.ndarray | None = None, want_bary: bool = True,
                   box: tuple[int, int, int, int] | None = None) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """Scan-convert triangles ``triangles`` (F,3) of ``points`` (V,2) px onto an (H,W) grid.

    ``depth`` (V,) (larger is nearer; None: later triangles win where they overlap).
    ``box`` (x0, y0, x1, y1): only pixels with x0 <= x < x1, y0 <= y < y1 are drawn (the rest
    stay empty), to render a crop.  Returns ``tri`` (H,W) int32 triangle row or -1,
    ``bary`` (H,W,3) float32 barycentric weights (None when ``want_bary`` is False) and
    ``zbuf`` (H,W) float64 interpolated depth (-inf where empty; the triangle row when
    ``depth`` is None).
    """
    h, w = int(shape[0]), int(shape[1])
    bx0, by0, bx1, by1 = (0, 0, w, h) if box is None else (max(0, int(box[0])), max(0, int(box[1])),
                                                           min(w, int(box[2])), min(h, int(box[3])))
    tri_img = np.full(h * w, -1, np.int32)
    zbuf = np.full(h * w, -np.inf)
    bary_img = np.zeros((h * w, 3), np.float32) if want_bary else None

    def result():
        return tri_img.reshape(h, w), None if bary_img is None else bary_img.reshape(h, w, 3), zbuf.reshape(h, w)

    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if tris.shape[0] == 0 or bx1 <= bx0 or by1 <= by0:
        return result()
    pts = np.asarray(points, dtype=np.float64)
    p = pts[tris]  # F,3,2
    if depth is None:
        zc = np.repeat(np.arange(tris.shape[0], dtype=np.float64)[:, None], 3, 1)
    else:
        zc = np.asarray(depth, np.float64)[tris]
    x0 = np.maximum(np.ceil(p[:, :, 0].min(1)), bx0).astype(np.int64)
    x1 = np.minimum(np.floor(p[:, :, 0].max(1)), bx1 - 1).astype(np.int64)
    y0 = np.maximum(np.ceil(p[:, :, 1].min(1)), by0).astype(np.int64)
    y1 = np.minimum(np.floor(p[:, :, 1].max(1)), by1 - 1).astype(np.int64)
    bw = x1 - x0 + 1
    bh = y1 - y0 + 1
    (a1, c1, d1), (a2, c2, d2), (az, cz, dz), det = _affine(p, zc)
    ok = (bw > 0) & (bh > 0) & (np.abs(det) > 1e-12)
    size = np.maximum(bw, bh)
    frags = []  # (triangle, pixel, depth, b1, b2)
    lower = 0
    for s in _CLASSES:
        sel = np.flatnonzero(ok & (size > lower) & (size <= s))
        lower = s
        if sel.size == 0:
            continue
        oy, ox = np.divmod(np.arange(s * s), s)
        # in batches of triangles so a class never holds more than ~_BATCH candidates
        step = max(1, _BATCH // (s * s))
        for a in range(0, sel.size, step):
            k = sel[a:a + step]
            X = (x0[k][:, None] + ox[None, :]).astype(np.float64)
            Y = (y0[k][:, None] + oy[None, :]).astype(np.float64)
            B1 = a1[k][:, None] * X + c1[k][:, None] * Y + d1[k][:, None]
            B2 = a2[k][:, None] * X + c2[k][:, None] * Y + d2[k][:, None]
            eps = -1e-9
            m = (B1 >= eps) & (B2 >= eps) & (B1 + B2 <= 1.0 - eps)
            m &= (ox[None, :] < bw[k][:, None]) & (oy[None, :] < bh[k][:, None])
            r, q = np.nonzero(m)
            t = k[r]
            Xm, Ym = X[r, q], Y[r, q]
            z = az[t] * Xm + cz[t] * Ym + dz[t]
            pix = (Ym.astype(np.int64) * w + Xm.astype(np.int64))
            frags.append((t, pix, z, B1[r, q], B2[r, q]))
    big = np.flatnonzero(ok & (size > lower))
    if big.size:  # the few large triangles: every pixel of the bounding box, in batches
        n = bw[big] * bh[big]
        ends = np.cumsum(n)
        a = 0
        while a < big.size:
            b = max(a + 1, int(np.searchsorted(ends, (ends[a - 1] if a else 0) + _BATCH, side="right")))
            k, nk = big[a:b], n[a:b]
            t = np.repeat(k, nk)
            local = np.arange(int(nk.sum()), dtype=np.int64) - np.repeat(np.cumsum(nk) - nk, nk)
            Y = (y0[t] + local // bw[t]).astype(np.float64)
            X = (x0[t] + local % bw[t]).astype(np.float64)
            B1 = a1[t] * X + c1[t] * Y + d1[t]
            B2 = a2[t] * X + c2[t] * Y + d2[t]
            eps = -1e-9
            m = (B1 >= eps) & (B2 >= eps) & (B1 + B2 <= 1.0 - eps)
            t, X, Y, B1, B2 = t[m], X[m], Y[m], B1[m], B2[m]
            z = az[t] * X + cz[t] * Y + dz[t]
            frags.append((t, Y.astype(np.int64) * w + X.astype(np.int64), z, B1, B2))
            a = b
    for t, pix, z, _, _ in frags:
        np.maximum.at(zbuf, pix, z)
    for t, pix, z, b1, b2 in frags:
        win = z >= zbuf[pix]
        pw = pix[win]
        tri_img[pw] = t[win]
        if bary_img is not None:
            b1w, b2w = b1[win], b2[win]
            bary_img[pw, 0] = 1.0 - b1w - b2w
            bary_img[pw, 1] = b1w
            bary_img[pw, 2] = b2w
    return result()


def fast_depth_buffer(xy: np.ndarray, depth: np.ndarray, triangles: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Nearest depth per pixel (H,W) float64 of the projected triangles (-inf where empty)."""
    return rasterize_fast(xy, triangles, shape, depth, want_bary=False)[2]
