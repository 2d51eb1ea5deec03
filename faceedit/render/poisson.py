"""Poisson (gradient-domain) blending on a masked grid, solved only where it is needed.

No Qt.  Pérez et al. 2003: inside ``region`` the result keeps the gradients of ``source`` and
meets ``target`` on the region's border.  Writing the result as ``source + h``, the correction
``h`` is harmonic in the region with ``h = target - source`` on its border; texels outside
``domain`` (e.g. outside every UV chart) are a free (Neumann) border.  ``h`` is smooth (it
carries the lighting and skin-tone difference, not detail), so it can be solved on a grid
``factor`` times coarser and upsampled: a sparse direct solve over the region's pixels only
(never the whole image), ~``(region pixels / factor^2)`` unknowns.  ``factor=1`` is the exact
discrete solution.  Measured against ``cv2.seamlessClone`` in ``benchmarks/bench_frontalize.py``.
"""

from __future__ import annotations

import numpy as np

from faceedit.render.kernels import native

_SCREEN = 1e-6  # a tiny screening term: a region part that touches no target keeps h = 0 there


def harmonic_correction(boundary: np.ndarray, known: np.ndarray, region: np.ndarray,
                        domain: np.ndarray) -> np.ndarray:
    """Solve for h (H,W,C) float32: harmonic on ``region`` (H,W) bool, equal to ``boundary``
    (H,W,C) on ``known`` pixels (H,W) bool next to it; 4-neighbours outside ``domain`` (H,W) bool
    are left out (Neumann).  Returns h on the region, ``boundary`` on known, 0 elsewhere."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.linalg import splu

    h, w = region.shape
    c = boundary.shape[2]
    out = np.zeros((h, w, c), np.float32)
    out[known] = boundary[known]
    ys, xs = np.nonzero(region)
    n = ys.size
    if n == 0:
        return out
    k = native()
    if k is not None:  # the same matrix and right-hand side, built in one compiled pass
        from scipy.sparse import csc_matrix

        index = np.empty((h, w), np.int64)
        indptr = np.empty(n + 1, np.int64)
        indices = np.empty(5 * n, np.int32)
        data = np.empty(5 * n)
        rhs = np.empty((n, c))
        nnz = k.laplacian_system(np.ascontiguousarray(boundary, np.float32), np.ascontiguousarray(known, bool),
                                 np.ascontiguousarray(region, bool), np.ascontiguousarray(domain, bool), h, w, c, _SCREEN,
                                 index, indptr, indices, data, rhs)
        a = csc_matrix((data[:nnz], indices[:nnz], indptr), shape=(n, n))  # symmetric: CSR = CSC
        sol = splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}).solve(rhs)
        out[ys, xs] = sol.astype(np.float32)
        return out
    index = np.full((h, w), -1, np.int64)
    index[ys, xs] = np.arange(n)
    diag = np.full(n, _SCREEN)
    rows, cols = [], []
    rhs = np.zeros((n, c))
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        qy, qx = ys + dy, xs + dx
        inside = (qy >= 0) & (qy < h) & (qx >= 0) & (qx < w)
        qy_c, qx_c = np.where(inside, qy, 0), np.where(inside, qx, 0)
        in_dom = inside & domain[qy_c, qx_c]
        diag += in_dom
        unk = in_dom & region[qy_c, qx_c]
        rows.append(np.flatnonzero(unk))
        cols.append(index[qy_c[unk], qx_c[unk]])
        kn = in_dom & known[qy_c, qx_c]
        rhs[kn] += boundary[qy_c[kn], qx_c[kn]]
    r = np.concatenate(rows + [np.arange(n)])
    k = np.concatenate(cols + [np.arange(n)])
    data = np.concatenate([-np.ones(r.size - n), diag])
    a = csr_matrix((data, (r, k)), shape=(n, n)).tocsc()
    # minimum degree on A+A^T: the matrix is symmetric; ~1.5x faster than the default COLAMD here.
    # It is also diagonally dominant (diag = in-domain neighbours + screening >= the -1s of its
    # row), so LU needs no pivoting: symmetric mode without the pivot search, ~1.7x faster again
    # (same solution to 1e-12)
    sol = splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}).solve(rhs)
    out[ys, xs] = sol.astype(np.float32)
    return out


def _coarse_correction(kf: np.ndarray, rf: np.ndarray, dsum: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The correction on the coarse grid from its block means of known ``kf`` (h,w), region ``rf``
    (h,w) and (target - source) * known ``dsum`` (h,w,C): a cell is known when at least half of
    its existing pixels are -> (h (h,w,C) float32, weight (h,w) float32: 1 on solved cells)."""
    k_small = kf >= 0.5 * np.maximum(kf + rf, 1e-9)
    k_small &= kf > 0
    r_small = (rf > 0) & ~k_small
    d_small = np.zeros_like(dsum)
    d_small[k_small] = dsum[k_small] / kf[k_small][:, None]
    h_small = harmonic_correction(d_small, k_small, r_small, k_small | r_small)
    return h_small, (k_small | r_small).astype(np.float32)


def poisson_blend(target: np.ndarray, source: np.ndarray, region: np.ndarray, domain: np.ndarray | None = None,
                  factor: int = 1) -> np.ndarray:
    """``target`` (H,W,C) with ``region`` (H,W) bool replaced by ``source`` (H,W,C) blended in
    the gradient domain -> (H,W,C) float32 (``source + h`` on the region, ``target`` elsewhere).

    ``domain`` (H,W) bool: the pixels that exist (default all); the region's border values are
    taken from target pixels in the domain.  ``factor``: solve h on a grid that many times
    coarser (block averages), then upsample it (bilinear, normalised over the solved cells).
    """
    import cv2

    t = np.asarray(target, np.float32)
    s = np.asarray(source, np.float32)
    if t.ndim == 2:
        return poisson_blend(t[:, :, None], s[:, :, None], region, domain, factor)[:, :, 0]
    region = np.asarray(region, bool)
    domain = np.ones(region.shape, bool) if domain is None else (np.asarray(domain, bool) | region)
    known = domain & ~region
    out = t.copy()
    if not region.any():
        return out
    ys, xs = np.nonzero(region)
    f = max(1, int(factor))
    pad = 2 * f
    y0, y1 = max(0, ys.min() - pad), min(region.shape[0], ys.max() + pad + 1)
    x0, x1 = max(0, xs.min() - pad), min(region.shape[1], xs.max() + pad + 1)
    reg, dom, kn = region[y0:y1, x0:x1], domain[y0:y1, x0:x1], known[y0:y1, x0:x1]
    if f == 1:
        hcorr = harmonic_correction(t[y0:y1, x0:x1] - s[y0:y1, x0:x1], kn, reg, dom)
    elif native() is not None and t.flags.c_contiguous and s.flags.c_contiguous:
        # the same coarse grid and upsampling, in two compiled passes over the box
        k = native()
        big_h, big_w, c = t.shape
        bh, bw = reg.shape
        sh, sw = -(-bh // f), -(-bw // f)
        kf = np.empty((sh, sw), np.float32)
        rf = np.empty((sh, sw), np.float32)
        dsum = np.empty((sh, sw, c), np.float32)
        region_c = np.ascontiguousarray(region)
        k.poisson_blocks(t, s, region_c, np.ascontiguousarray(known), big_h, big_w, c, y0, x0, bh, bw, f, kf, rf, dsum)
        h_small, wgt = _coarse_correction(kf, rf, dsum)
        k.poisson_upsample(np.ascontiguousarray(h_small, np.float32), wgt, sh, sw, f, s, region_c, big_h, big_w, c,
                           y0, x0, bh, bw, out)
        return out
    else:
        d = t[y0:y1, x0:x1] - s[y0:y1, x0:x1]
        bh, bw = reg.shape
        sh, sw = -(-bh // f), -(-bw // f)
        ph, pw = sh * f - bh, sw * f - bw

        def blocks(a):  # block means (exact: the padded size is a multiple of f)
            a = np.pad(a.astype(np.float32), ((0, ph), (0, pw)) + ((0, 0),) * (a.ndim - 2))
            out = cv2.resize(a, (sw, sh), interpolation=cv2.INTER_AREA)
            return out if out.ndim == a.ndim else out[:, :, None]

        kf = blocks(kn.astype(np.float32))
        rf = blocks(reg.astype(np.float32))
        dsum = blocks(d * kn[:, :, None])
        h_small, wgt = _coarse_correction(kf, rf, dsum)
        up = cv2.resize(h_small * wgt[:, :, None], (sw * f, sh * f), interpolation=cv2.INTER_LINEAR)
        upw = cv2.resize(wgt, (sw * f, sh * f), interpolation=cv2.INTER_LINEAR)
        if up.ndim == 2:
            up = up[:, :, None]
        hcorr = (up / np.maximum(upw, 1e-6)[:, :, None])[:bh, :bw]
    block = out[y0:y1, x0:x1]
    np.copyto(block, s[y0:y1, x0:x1] + hcorr, where=reg[:, :, None])
    return out
