"""A vectorized triangle rasterizer with a depth test (numpy, no Qt, no OpenGL).

Same contract as :func:`faceedit.render.texture.rasterize` (the OpenCV painter's loop): pixel
centres at integer coordinates, ``points`` (V,2) px (x, y), ``depth`` (V,) larger is nearer.
Scanline spans, all triangles at once: one entry per (triangle, pixel row) whose span
``[x_left, x_right]`` comes from the three affine edge functions, then one entry per covered
pixel (so the work is proportional to rows + fragments, with no per-triangle Python loop and no
candidate pixels outside the triangles); the depth test is one ``np.maximum.at`` over the
fragments (no sort).  Ties between equal depths go to the later
triangle.  Measured against the painter's loop and VTK in ``benchmarks/bench_frontalize.py``
(docs/BENCHMARKS.md).  Where the compiled kernels are built (``faceedit.render.kernels``) the same
rules run in C, triangle by triangle (~10x faster); the numpy code here is their reference.
"""

from __future__ import annotations

import numpy as np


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


def _outputs(shape, want_bary: bool, box):
    """(h, w, the box clipped to the image, empty flat outputs: triangle -1, depth -inf, bary 0)."""
    h, w = int(shape[0]), int(shape[1])
    clipped = (0, 0, w, h) if box is None else (max(0, int(box[0])), max(0, int(box[1])),
                                                min(w, int(box[2])), min(h, int(box[3])))
    bary = np.zeros((h * w, 3), np.float32) if want_bary else None
    return h, w, clipped, np.full(h * w, -1, np.int32), np.full(h * w, -np.inf), bary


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
    from faceedit.render.kernels import native

    k = native()
    if k is None:
        return _rasterize_numpy(points, triangles, shape, depth, want_bary, box)
    h, w, (bx0, by0, bx1, by1), tri_img, zbuf, bary_img = _outputs(shape, want_bary, box)
    tris = np.ascontiguousarray(triangles, dtype=np.int64).reshape(-1, 3)
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    dep = None if depth is None else np.ascontiguousarray(depth, np.float64).reshape(-1)
    if dep is not None and dep.shape[0] != pts.shape[0]:
        raise ValueError(f"depth has {dep.shape[0]} values for {pts.shape[0]} points")
    k.raster(pts, tris, dep, h, w, bx0, by0, bx1, by1, tri_img, zbuf, bary_img)
    return tri_img.reshape(h, w), None if bary_img is None else bary_img.reshape(h, w, 3), zbuf.reshape(h, w)


def _rasterize_numpy(points: np.ndarray, triangles: np.ndarray, shape: tuple[int, int],
                     depth: np.ndarray | None = None, want_bary: bool = True,
                     box: tuple[int, int, int, int] | None = None):
    """:func:`rasterize_fast` in numpy (the reference of the compiled kernel, and its fall-back)."""
    h, w, (bx0, by0, bx1, by1), tri_img, zbuf, bary_img = _outputs(shape, want_bary, box)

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
    px_, py_ = p[:, :, 0], p[:, :, 1]
    y0 = np.maximum(np.ceil(py_.min(1)), by0).astype(np.int64)
    y1 = np.minimum(np.floor(py_.max(1)), by1 - 1).astype(np.int64)
    xmin = np.maximum(np.ceil(px_.min(1)), bx0)
    xmax = np.minimum(np.floor(px_.max(1)), bx1 - 1)
    (a1, c1, d1), (a2, c2, d2), (az, cz, dz), det = _affine(p, zc)
    ok = np.flatnonzero((y1 >= y0) & (xmax >= xmin) & (np.abs(det) > 1e-12))
    if ok.size == 0:
        return result()
    # the three edge functions b1, b2, b0 = 1 - b1 - b2, each a*x + c*y + d >= 0 (one 1-D array
    # per coefficient: reductions over a short last axis are slow in numpy)
    edges = ((a1[ok], c1[ok], d1[ok]), (a2[ok], c2[ok], d2[ok]),
             (-(a1[ok] + a2[ok]), -(c1[ok] + c2[ok]), 1.0 - (d1[ok] + d2[ok])))
    nrow = (y1 - y0 + 1)[ok]
    # one entry per (triangle, row)
    t = np.repeat(np.arange(ok.size), nrow)
    y = (np.repeat(y0[ok] - np.cumsum(nrow) + nrow, nrow) + np.arange(t.size)).astype(np.float64)
    eps = 1e-9
    lo = xmin[ok][t] - 1e-9
    hi = xmax[ok][t] + 1e-9
    out_row = np.zeros(t.size, bool)
    for ea, ec, ed in edges:
        at = ea[t]
        rhs = -(ec[t] * y + ed[t])  # a*x >= rhs
        pos, neg = at > eps, at < -eps
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = rhs / at
        lo = np.where(pos, np.maximum(lo, bound), lo)
        hi = np.where(neg, np.minimum(hi, bound), hi)
        out_row |= ~pos & ~neg & (rhs > 1e-9)  # edge parallel to x: the row is in or out as a whole
    xl = np.ceil(lo - 1e-9)
    xr = np.floor(hi + 1e-9)
    n = np.where(out_row, 0, xr - xl + 1).astype(np.int64)
    n = np.maximum(n, 0)
    if n.sum() == 0:
        return result()
    keep = n > 0
    # one entry per fragment: its row and its offset along the row's span
    rows = np.flatnonzero(keep)
    n = n[rows]
    t, y, xl = t[rows], y[rows], xl[rows]
    tri_rows = ok[t]
    az_r = az[tri_rows]
    z0 = az_r * xl + cz[tri_rows] * y + dz[tri_rows]
    pix0 = y.astype(np.int64) * w + xl.astype(np.int64)
    total = int(n.sum())
    rowid = np.repeat(np.arange(rows.size, dtype=np.int32), n)
    off = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(n) - n, n)
    pix = pix0[rowid] + off
    z = z0[rowid] + az_r[rowid] * off
    np.maximum.at(zbuf, pix, z)
    win = np.flatnonzero(z >= zbuf[pix])
    pw = pix[win]
    rw = rowid[win]
    tw = tri_rows[rw]
    tri_img[pw] = tw
    if bary_img is not None:
        fxw = xl[rw] + off[win]
        fyw = y[rw]
        b1 = a1[tw] * fxw + c1[tw] * fyw + d1[tw]
        b2 = a2[tw] * fxw + c2[tw] * fyw + d2[tw]
        bary_img[pw, 0] = 1.0 - b1 - b2
        bary_img[pw, 1] = b1
        bary_img[pw, 2] = b2
    return result()


def fast_depth_buffer(xy: np.ndarray, depth: np.ndarray, triangles: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Nearest depth per pixel (H,W) float64 of the projected triangles (-inf where empty)."""
    return rasterize_fast(xy, triangles, shape, depth, want_bary=False)[2]
