"""The renderer: a textured mesh drawn at any pose and scale into an image of any size.

No Qt.  The one way the product turns a fit into pixels (frontalization, and later expression
synthesis and wrinkles).  Rasterization by :func:`faceedit.render.raster.rasterize_fast` (the
vectorized rasterizer: chosen by measurement over the OpenCV painter's loop and VTK off-screen,
see docs/BENCHMARKS.md), texture lookup by ``cv2.remap`` (bilinear).  Only the bounding box of
the projected mesh (``box``) is scanned.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from faceedit.render.kernels import native
from faceedit.render.raster import _affine, rasterize_fast


@dataclass
class Render:
    """``image`` (H,W,3) uint8 colour (0 where empty; None before :func:`shade`); ``coverage`` (H,W) bool; ``triangle``
    (H,W) int32 row of the drawn triangle list or -1; ``depth`` (H,W) float64 px, larger is
    nearer (-inf where empty); ``texel`` (H,W,2) float32 texture px each pixel shows (-1 where
    empty); ``box`` (x0, y0, x1, y1) the scanned pixels; ``source`` (H,W,2) float32 or None: the
    position each pixel shows in a second corner set (``render_geometry(source_px=)``, -1 where empty)."""

    image: np.ndarray
    coverage: np.ndarray
    triangle: np.ndarray
    depth: np.ndarray
    texel: np.ndarray
    box: tuple[int, int, int, int]
    source: np.ndarray | None = None  # (H,W,2) float32 the same map for ``render_geometry(source_px=)``, else None

    @property
    def alpha(self) -> np.ndarray:
        """(H,W) uint8 coverage as alpha (255 covered)."""
        return self.coverage.astype(np.uint8) * 255


def bounding_box(xy: np.ndarray, shape: tuple[int, int], margin: int = 1) -> tuple[int, int, int, int]:
    """Pixel box (x0, y0, x1, y1) around points (N,2) px, clipped to ``shape`` (H, W)."""
    h, w = shape
    if xy.shape[0] == 0:
        return (0, 0, 0, 0)
    # per column (numpy's min over axis 0 of an (n,2) array is ~10x slower)
    lo = np.floor(np.array([xy[:, 0].min(), xy[:, 1].min()])).astype(int) - margin
    hi = np.ceil(np.array([xy[:, 0].max(), xy[:, 1].max()])).astype(int) + margin + 1
    return (max(0, lo[0]), max(0, lo[1]), min(w, hi[0]), min(h, hi[1]))


def texel_at(points: np.ndarray, corner_px: np.ndarray, triangle: np.ndarray, x: np.ndarray,
             y: np.ndarray) -> np.ndarray:
    """Texture px (n,2) float32 shown at pixels (``x``, ``y``) (n,) drawn by ``triangle`` (n,)
    rows of the projected triangles ``points`` (F,3,2) px whose corners sit at ``corner_px``
    (F,3,2) texture px: the per-triangle affine map image px -> texture px (the barycentric
    interpolation folded into 3 coefficients per axis, so only 6 values per pixel are gathered)."""
    coef = texel_coefficients(points, corner_px)
    out = np.empty((triangle.shape[0], 2), np.float32)
    xf = x.astype(np.float64)
    yf = y.astype(np.float64)
    for k in range(2):
        ax, cy, d = coef[:, 3 * k], coef[:, 3 * k + 1], coef[:, 3 * k + 2]
        out[:, k] = ax[triangle] * xf + cy[triangle] * yf + d[triangle]
    return out


def texel_coefficients(points: np.ndarray, corner_px: np.ndarray) -> np.ndarray:
    """(F,6) float64 per triangle: texture px = (ax*x + cy*y + d) for x then y, as
    (ax_x, cy_x, d_x, ax_y, cy_y, d_y), of triangles ``points`` (F,3,2) image px whose corners sit
    at ``corner_px`` (F,3,2) texture px (see :func:`texel_at`)."""
    f = points.shape[0]
    (a1, c1, d1), (a2, c2, d2), _, _ = _affine(points, np.zeros((f, 3)))
    e1 = corner_px[:, 1] - corner_px[:, 0]
    e2 = corner_px[:, 2] - corner_px[:, 0]
    coef = np.empty((f, 6))
    for k in range(2):
        coef[:, 3 * k] = e1[:, k] * a1 + e2[:, k] * a2
        coef[:, 3 * k + 1] = e1[:, k] * c1 + e2[:, k] * c2
        coef[:, 3 * k + 2] = corner_px[:, 0, k] + e1[:, k] * d1 + e2[:, k] * d2
    return coef


def render_textured(xy: np.ndarray, depth: np.ndarray, triangles: np.ndarray, corner_px: np.ndarray,
                    texture: np.ndarray, shape: tuple[int, int], cull: np.ndarray | None = None) -> Render:
    """Draw ``triangles`` (F,3) of the projected points ``xy`` (V,2) px with ``depth`` (V,)
    (larger is nearer), textured from ``texture`` (Ht,Wt,C) uint8 whose texel position of each
    triangle corner is ``corner_px`` (F,3,2), into an image of ``shape`` (H, W).
    ``cull`` (F,) bool: triangles to leave out (e.g. facing away).
    (= :func:`shade` of :func:`render_geometry`: the geometry does not need the texture, so a
    caller may compute it while the texture is being made.)"""
    return shade(render_geometry(xy, depth, triangles, corner_px, shape, cull), texture)


def render_geometry(xy: np.ndarray, depth: np.ndarray, triangles: np.ndarray, corner_px: np.ndarray,
                    shape: tuple[int, int], cull: np.ndarray | None = None, source_px: np.ndarray | None = None,
                    source_points: np.ndarray | None = None) -> Render:
    """The untextured part of :func:`render_textured` (same arguments but the texture): coverage,
    triangle, depth and texel of every pixel; ``image`` is None until :func:`shade`.
    ``source_px`` (F,3,2) optional second corner positions (e.g. where each corner was in another
    image): ``Render.source`` (H,W,2) is the position each pixel shows there (the same affine map per
    triangle as ``texel``); or ``source_points`` (V,2), the same for corners ``source_points[triangles]``
    (only the drawn triangles' corners are gathered)."""
    if source_px is None and source_points is not None and native() is None:
        source_px = np.asarray(source_points, np.float64)[np.asarray(triangles, np.int64)]
    h, w = int(shape[0]), int(shape[1])
    tris = np.asarray(triangles, np.int64)
    keep = np.arange(tris.shape[0]) if cull is None else np.flatnonzero(~np.asarray(cull, bool))
    sub = tris[keep]
    xy = np.asarray(xy, np.float64)
    used = np.zeros(xy.shape[0], bool)
    used[sub.reshape(-1)] = True
    box = bounding_box(xy[used], (h, w))
    tri_k, _, zbuf = rasterize_fast(xy, sub, (h, w), depth, box=box, want_bary=False)
    cov = tri_k >= 0
    tri = np.full((h, w), -1, np.int32)
    texel = np.full((h, w, 2), -1.0, np.float32)
    k = native()
    if k is not None:  # the same per-pixel triangle rows and texels, one compiled pass over the box
        coef = np.empty((sub.shape[0], 6))
        keep64 = np.ascontiguousarray(keep, np.int64)
        xyc, subc = np.ascontiguousarray(xy), np.ascontiguousarray(sub)
        k.texel_coefficients(xyc, subc, np.ascontiguousarray(corner_px, np.float64), keep64, coef)
        k.texel_map(tri_k, w, *box, keep64, coef, tri, texel)
        r = Render(image=None, coverage=cov, triangle=tri, depth=zbuf, texel=texel, box=box)
        if source_px is not None or source_points is not None:  # the second map, over the drawn triangles only
            r.source = np.full((h, w, 2), -1.0, np.float32)
            if source_px is not None:
                k.texel_coefficients(xyc, subc, np.ascontiguousarray(source_px, np.float64), keep64, coef)
            else:
                corners = np.ascontiguousarray(np.asarray(source_points, np.float64)[subc])
                k.texel_coefficients(xyc, subc, corners, np.arange(subc.shape[0], dtype=np.int64), coef)
            k.texel_map(tri_k, w, *box, keep64, coef, np.empty((h, w), np.int32), r.source)
        return r
    ys, xs = np.nonzero(cov)
    tk = tri_k[ys, xs]
    tri[ys, xs] = keep[tk]
    texel[ys, xs] = texel_at(xy[sub], np.asarray(corner_px, np.float64)[keep], tk, xs, ys)
    r = Render(image=None, coverage=cov, triangle=tri, depth=zbuf, texel=texel, box=box)
    if source_px is not None:
        r.source = retexel(r, xy, tris, source_px)
    return r


def retexel(render: Render, xy: np.ndarray, triangles: np.ndarray, corner_px: np.ndarray) -> np.ndarray:
    """The texel map of ``render`` (from :func:`render_geometry` of ``xy`` (V,2) px and ``triangles``
    (F,3)) for another texture whose triangle corners sit at ``corner_px`` (F,3,2) px -> (H,W,2)
    float32 (-1 where not covered).  E.g. ``corner_px`` = the photo px of the corners (the mesh
    projected with the fit's pose): the photo pixel each rendered pixel shows, for sampling the
    photo directly instead of through a texture."""
    h, w = render.coverage.shape
    tris = np.asarray(triangles, np.int64)
    cpx = np.ascontiguousarray(corner_px, np.float64)
    xy = np.ascontiguousarray(xy, np.float64)
    texel = np.full((h, w, 2), -1.0, np.float32)
    k = native()
    if k is not None:
        keep = np.arange(tris.shape[0], dtype=np.int64)
        coef = np.empty((tris.shape[0], 6))
        k.texel_coefficients(xy, np.ascontiguousarray(tris), cpx, keep, coef)
        k.texel_map(np.ascontiguousarray(render.triangle, np.int32), w, *render.box, keep, coef,
                    np.empty((h, w), np.int32), texel)
        return texel
    ys, xs = np.nonzero(render.coverage)
    texel[ys, xs] = texel_at(xy[tris], cpx, render.triangle[ys, xs].astype(np.int64), xs, ys)
    return texel


def shade(render: Render, texture: np.ndarray) -> Render:
    """``render`` (from :func:`render_geometry`) with its ``image`` (H,W,C) uint8: ``texture``
    (Ht,Wt,C) uint8 sampled bilinearly at each covered pixel's texel (0 elsewhere)."""
    import cv2

    cov, texel = render.coverage, render.texel
    h, w = cov.shape
    image = np.zeros((h, w, texture.shape[2]), np.uint8)
    x0, y0, x1, y1 = render.box
    if x1 > x0 and y1 > y0:
        sub = texel[y0:y1, x0:x1]
        looked = cv2.remap(np.ascontiguousarray(texture), np.ascontiguousarray(sub[:, :, 0]),
                           np.ascontiguousarray(sub[:, :, 1]), cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        if looked.ndim == 2:
            looked = looked[:, :, None]
        copy_where(image[y0:y1, x0:x1], looked, cov[y0:y1, x0:x1])
    return replace(render, image=image)


def copy_where(dst: np.ndarray, src: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``dst[mask] = src[mask]`` in place and -> ``dst``: (h,w,C) uint8 ``dst`` (a view into a larger
    image is fine) and ``src``, (h,w) bool ``mask`` (``cv2.copyTo``: ~30x faster than
    ``np.copyto(where=)`` or ``np.where`` over a face-sized box)."""
    import cv2

    out = cv2.copyTo(np.ascontiguousarray(src), np.ascontiguousarray(mask).view(np.uint8), dst)
    if out is not dst:  # (not expected: OpenCV writes into a dst of the right size and type)
        np.copyto(dst, out)
    return dst


def lookup(texel: np.ndarray, coverage: np.ndarray, values: np.ndarray, fill=0) -> np.ndarray:
    """Per-pixel values of a texture-shaped array ``values`` (Ht,Wt[,C]) at ``texel`` (H,W,2)
    px (nearest texel), ``fill`` where not ``coverage`` -> (H,W[,C])."""
    h, w = coverage.shape
    out = np.full((h, w) + values.shape[2:], fill, values.dtype)
    k = native()
    if k is not None and texel.shape == (h, w, 2) and texel.dtype == np.float32:
        vals = np.ascontiguousarray(values)
        cov = np.ascontiguousarray(coverage, bool)
        k.lookup_nearest(np.ascontiguousarray(texel), cov, vals.view(np.uint8).reshape(-1), vals.shape[0], vals.shape[1],
                         out.dtype.itemsize * int(np.prod(values.shape[2:], dtype=np.int64)), out.view(np.uint8).reshape(-1),
                         0, 0, w, h, w)
        return out
    tx = np.clip(np.rint(texel[coverage, 0]).astype(np.int64), 0, values.shape[1] - 1)
    ty = np.clip(np.rint(texel[coverage, 1]).astype(np.int64), 0, values.shape[0] - 1)
    out[coverage] = values[ty, tx]
    return out
