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
    h, w = region.shape
    c = boundary.shape[2]
    out = np.zeros((h, w, c), np.float32)
    out[known] = boundary[known]
    system = _system(boundary, known, region, domain)
    if system is None:
        return out
    a, rhs, ys, xs = system
    out[ys, xs] = _factorize(a).solve(rhs).astype(np.float32)
    return out


def _factorize(a):
    """The sparse LU of a :func:`_system` matrix.  Minimum degree on A+A^T: the matrix is symmetric;
    ~1.5x faster than the default COLAMD here.  It is also diagonally dominant (diag = in-domain
    neighbours + screening >= the -1s of its row), so LU needs no pivoting: symmetric mode without
    the pivot search, ~1.7x faster again (same solution to 1e-12)."""
    from scipy.sparse.linalg import splu

    return splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})


def _system(boundary: np.ndarray, known: np.ndarray, region: np.ndarray, domain: np.ndarray):
    """:func:`harmonic_correction`'s sparse system -> (A (n,n) CSC, rhs (n,C) float64, ys, xs (n,) the
    unknowns' pixels in row-major order), or None without unknowns."""
    from scipy.sparse import csc_matrix, csr_matrix

    h, w = region.shape
    c = boundary.shape[2]
    ys, xs = np.nonzero(region)
    n = ys.size
    if n == 0:
        return None
    k = native()
    if k is not None:  # the same matrix and right-hand side, built in one compiled pass
        index = np.empty((h, w), np.int64)
        indptr = np.empty(n + 1, np.int64)
        indices = np.empty(5 * n, np.int32)
        data = np.empty(5 * n)
        rhs = np.empty((n, c))
        nnz = k.laplacian_system(np.ascontiguousarray(boundary, np.float32), np.ascontiguousarray(known, bool),
                                 np.ascontiguousarray(region, bool), np.ascontiguousarray(domain, bool), h, w, c, _SCREEN,
                                 index, indptr, indices, data, rhs)
        return csc_matrix((data[:nnz], indices[:nnz], indptr), shape=(n, n)), rhs, ys, xs  # symmetric: CSR = CSC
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
    kk = np.concatenate(cols + [np.arange(n)])
    data = np.concatenate([-np.ones(r.size - n), diag])
    return csr_matrix((data, (r, kk)), shape=(n, n)).tocsc(), rhs, ys, xs


def _coarse_problem(kf: np.ndarray, rf: np.ndarray, dsum: np.ndarray):
    """The coarse grid's problem from its block means of known ``kf`` (h,w), region ``rf`` (h,w) and
    (target - source) * known ``dsum`` (h,w,C): a cell is known when at least half of its existing
    pixels are -> (boundary values (h,w,C) float32, known (h,w) bool, unknown (h,w) bool)."""
    k_small = kf >= 0.5 * np.maximum(kf + rf, 1e-9)
    k_small &= kf > 0
    r_small = (rf > 0) & ~k_small
    d_small = np.zeros_like(dsum)
    d_small[k_small] = dsum[k_small] / kf[k_small][:, None]
    return d_small, k_small, r_small


#: the iterative solver of the coarse correction (``poisson_blend(solver="cascade")``, the symmetric
#: fill's with the compiled kernels): the grid twice coarser solved directly, upsampled, then SOR sweeps
COARSEST_UNKNOWNS = 600  # a grid with at most this many unknowns is solved directly
SOR_TOL = 0.005      # grey levels: the sweeps stop when no value changes more than this in one
SOR_MAX_SWEEPS = 120


def sor_omega(shape: tuple[int, int]) -> float:
    """The over-relaxation of the sweeps on a grid of ``shape`` cells: the optimum of red-black SOR for
    the Laplacian on a square of that side (2 / (1 + sin(pi / n)), n the longer side; 1.95 for 128)."""
    n = max(2, int(max(shape)))
    return float(2.0 / (1.0 + np.sin(np.pi / n)))


def _half_means(a: np.ndarray) -> np.ndarray:
    """2x2 block means of a coarse grid (h,w[,C]) zero-padded to even sizes -> (ceil(h/2), ceil(w/2)[,C]):
    block means of block means are the block means of the twice larger blocks."""
    h, w = a.shape[:2]
    ph, pw = h % 2, w % 2
    if ph or pw:
        a = np.pad(a, ((0, ph), (0, pw)) + ((0, 0),) * (a.ndim - 2))
    h2, w2 = a.shape[0] // 2, a.shape[1] // 2
    return a.reshape(h2, 2, w2, 2, *a.shape[2:]).mean(axis=(1, 3), dtype=np.float32).astype(np.float32)


def _upsample2(values: np.ndarray, weight: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A coarse grid's ``values`` (h,w,C) twice finer (bilinear, normalised by ``weight`` (h,w): 1 where
    a value exists), cut to ``shape`` -> (shape + (C,)) float32."""
    import cv2

    size = (2 * values.shape[1], 2 * values.shape[0])
    up = cv2.resize(np.ascontiguousarray(values * weight[:, :, None], np.float32), size, interpolation=cv2.INTER_LINEAR)
    upw = cv2.resize(np.ascontiguousarray(weight, np.float32), size, interpolation=cv2.INTER_LINEAR)
    if up.ndim == 2:
        up = up[:, :, None]
    sh, sw = shape
    return up[:sh, :sw] / np.maximum(upw[:sh, :sw], 1e-6)[:, :, None]


def _isolated(unknown: np.ndarray, known: np.ndarray) -> np.ndarray:
    """(h,w) bool: the unknown cells whose 4-connected part of ``unknown`` touches no ``known`` cell
    (there the exact solution is 0: only the screening term holds it)."""
    import cv2

    n, labels = cv2.connectedComponents(unknown.astype(np.uint8), connectivity=4)
    if n <= 1:
        return np.zeros_like(unknown)
    near = cv2.dilate(known.astype(np.uint8), np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8),
                      borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
    touching = np.zeros(n, bool)
    touching[labels[near & unknown]] = True
    touching[0] = True
    return ~touching[labels] & unknown


def _cascade(kf: np.ndarray, rf: np.ndarray, dsum: np.ndarray, stats: list | None = None,
             finest: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The coarse correction solved coarse-to-fine: the same problem on a grid twice coarser (its
    block means, :func:`_half_means`; a quarter of the unknowns) solved first (recursively; directly
    at :data:`COARSEST_UNKNOWNS` or fewer), upsampled as the initial guess (bilinear over the solved
    cells), then red-black SOR sweeps of this grid's own system (the compiled ``harmonic_sor``) until
    no value moves more than :data:`SOR_TOL` in a sweep (at most :data:`SOR_MAX_SWEEPS`); parts of the
    region that touch no known cell are 0, as in the direct solve.  Close to
    :func:`harmonic_correction` on this grid (tests/test_poisson_solver.py), ~2x faster
    -> (h (h,w,C) float32, weight (h,w) float32: 1 on solved cells)."""
    d, known, unknown = _coarse_problem(kf, rf, dsum)
    if finest:  # (on the coarser levels, which only make the initial guess, they may stay as they are)
        unknown &= ~_isolated(unknown, known)
    solved = known | unknown
    n = int(np.count_nonzero(unknown))
    if n <= COARSEST_UNKNOWNS or min(kf.shape) < 8:
        if stats is not None:
            stats.append((n, "direct"))
        return harmonic_correction(d, known, unknown, solved), solved.astype(np.float32)
    hc, wc = _cascade(_half_means(kf), _half_means(rf), _half_means(dsum), stats, finest=False)
    sh, sw = kf.shape
    values = np.where(unknown[:, :, None], _upsample2(hc, wc, (sh, sw)), d)
    values = np.ascontiguousarray(values * solved[:, :, None], np.float32)
    kind = known.astype(np.uint8) + 2 * unknown.astype(np.uint8)
    sweeps = native().harmonic_sor(values, kind, sh, sw, values.shape[2], _SCREEN, sor_omega(kf.shape), SOR_TOL, SOR_MAX_SWEEPS)
    if stats is not None:
        stats.append((n, sweeps))
    return values, solved.astype(np.float32)


def _coarse_correction(kf: np.ndarray, rf: np.ndarray, dsum: np.ndarray, solver: str = "direct") -> tuple[np.ndarray, np.ndarray]:
    """The correction on the coarse grid from its block means (see :func:`_coarse_problem`) ->
    (h (h,w,C) float32, weight (h,w) float32: 1 on solved cells).  ``solver``: "direct" (a sparse
    LU, :func:`harmonic_correction`) or "cascade" (:func:`_cascade`; needs the compiled kernels, else "direct")."""
    if solver == "cascade" and native() is not None and min(kf.shape) >= 4:
        return _cascade(kf, rf, dsum)
    d_small, k_small, r_small = _coarse_problem(kf, rf, dsum)
    h_small = harmonic_correction(d_small, k_small, r_small, k_small | r_small)
    return h_small, (k_small | r_small).astype(np.float32)


def poisson_blend(target: np.ndarray, source: np.ndarray, region: np.ndarray, domain: np.ndarray | None = None,
                  factor: int = 1, solver: str = "direct", overwrite_target: bool = False) -> np.ndarray:
    """``target`` (H,W,C) with ``region`` (H,W) bool replaced by ``source`` (H,W,C) blended in
    the gradient domain -> (H,W,C) float32 (``source + h`` on the region, ``target`` elsewhere).

    ``domain`` (H,W) bool: the pixels that exist (default all); the region's border values are
    taken from target pixels in the domain.  ``factor``: solve h on a grid that many times
    coarser (block averages), then upsample it (bilinear, normalised over the solved cells).
    ``solver`` of that coarse grid's correction: "direct" (sparse LU, the exact discrete solution) or
    "cascade" (coarse-to-fine SOR, :func:`_cascade`: within a fraction of a grey level of it where the
    region meets the known pixels, ~2x faster; "direct" without the compiled kernels).
    ``overwrite_target``: the result may be written into ``target`` itself when it is a float32
    array (saves a copy of the whole image; the caller no longer needs its values).
    """
    import cv2

    t = np.asarray(target, np.float32)
    s = np.asarray(source, np.float32)
    if t.ndim == 2:
        return poisson_blend(t[:, :, None], s[:, :, None], region, domain, factor, solver)[:, :, 0]
    region = np.asarray(region, bool)
    domain = np.ones(region.shape, bool) if domain is None else (np.asarray(domain, bool) | region)
    known = domain & ~region
    out = t if overwrite_target and t is target and t.flags.writeable else t.copy()
    if not region.any():
        return out
    rows, cols = np.flatnonzero(region.any(1)), np.flatnonzero(region.any(0))  # the region's box
    f = max(1, int(factor))
    pad = 2 * f
    y0, y1 = max(0, rows[0] - pad), min(region.shape[0], rows[-1] + pad + 1)
    x0, x1 = max(0, cols[0] - pad), min(region.shape[1], cols[-1] + pad + 1)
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
        h_small, wgt = _coarse_correction(kf, rf, dsum, solver)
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
        h_small, wgt = _coarse_correction(kf, rf, dsum, solver)
        up = cv2.resize(h_small * wgt[:, :, None], (sw * f, sh * f), interpolation=cv2.INTER_LINEAR)
        upw = cv2.resize(wgt, (sw * f, sh * f), interpolation=cv2.INTER_LINEAR)
        if up.ndim == 2:
            up = up[:, :, None]
        hcorr = (up / np.maximum(upw, 1e-6)[:, :, None])[:bh, :bw]
    block = out[y0:y1, x0:x1]
    np.copyto(block, s[y0:y1, x0:x1] + hcorr, where=reg[:, :, None])
    return out
