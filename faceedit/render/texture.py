"""Project the photo onto the fitted mesh: a UV texture (or per-vertex colours) and what the photo saw.

No Qt.  Camera: the weak perspective of ``faceedit.fit``: a model point v (cm) lands at
``s * P R v + t`` px with ``P = [[1,0,0],[0,-1,0]]``; its depth toward the viewer is
``s * (R v)_z`` px (larger = nearer).  Pixel centres are at integer coordinates.

UV space: the ICT model's UVs are tiled along u (tile k covers ``k <= u < k+1``: 0 face and
eyeballs, 1 head/neck and sockets, 2 gums, 3 teeth, ...).  A :class:`ProjectedTexture` covers a
run of consecutive tiles side by side; texel row 0 is ``v = 1`` (image convention of OBJ/glTF).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from faceedit.render.kernels import native


def camera_points(vertices: np.ndarray, pose) -> tuple[np.ndarray, np.ndarray]:
    """Model points (N,3) cm -> (image points (N,2) px, depth (N,) px, larger is nearer)."""
    v = np.asarray(vertices, dtype=np.float64)
    r = np.asarray(pose.rotation, dtype=np.float64)
    cam = v @ r.T
    s = float(pose.scale)
    t = np.asarray(pose.translation, dtype=np.float64).reshape(2)
    xy = np.empty((v.shape[0], 2))
    xy[:, 0] = s * cam[:, 0] + t[0]
    xy[:, 1] = -s * cam[:, 1] + t[1]
    return xy, s * cam[:, 2]


def face_normals(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Unnormalised triangle normals (F,3) (outward for the ICT winding)."""
    v = np.asarray(vertices, dtype=np.float64)
    a, b, c = v[triangles[:, 0]], v[triangles[:, 1]], v[triangles[:, 2]]
    return np.cross(b - a, c - a)


def vertex_normals(vertices: np.ndarray, triangles: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Area-weighted unit vertex normals (N,3) float32; vertices in no triangle get (0,0,1)."""
    v = np.asarray(vertices, dtype=np.float32)
    fn = np.cross(v[triangles[:, 1]] - v[triangles[:, 0]], v[triangles[:, 2]] - v[triangles[:, 0]])
    n = np.zeros((v.shape[0], 3), dtype=np.float32)
    for k in range(3):
        for d in range(3):
            n[:, d] += np.bincount(triangles[:, k], weights=fn[:, d], minlength=v.shape[0]).astype(np.float32)
    length = np.linalg.norm(n, axis=1)
    empty = length < 1e-12
    n[empty] = (0.0, 0.0, 1.0)
    length[empty] = 1.0
    n /= length[:, None]
    if out is not None:
        out[...] = n
        return out
    return n


def rasterize(points: np.ndarray, triangles: np.ndarray, shape: tuple[int, int],
              depth: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scan-convert 2-D triangles onto a pixel grid (pixel centres at integer coordinates).

    ``points`` (V,2) px (x, y), ``triangles`` (F,3) ids into them, ``shape`` (H, W),
    ``depth`` (V,) (larger is nearer; None: triangles are assumed not to overlap).
    Returns ``tri`` (H,W) int32 triangle index or -1, ``bary`` (H,W,3) float32 barycentric
    weights of the three corners and ``zbuf`` (H,W) float64 (-inf where empty).

    The triangles are painted with OpenCV (1/16 px precision) far to near, so where they
    overlap the nearest wins (painter's order by mean depth: exact for the small triangles
    of a face mesh).
    """
    import cv2

    h, w = int(shape[0]), int(shape[1])
    pts = np.asarray(points, dtype=np.float64)
    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    if tris.shape[0] >= (1 << 24) - 1:
        raise ValueError("too many triangles to rasterize (at most 2**24 - 2)")
    ids_img = np.zeros((h, w, 3), np.uint8)
    p = pts[tris]  # F,3,2
    e1 = p[:, 1] - p[:, 0]
    e2 = p[:, 2] - p[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    lo, hi = p.min(1), p.max(1)
    ok = (np.abs(det) > 1e-12) & (hi[:, 0] >= -0.5) & (hi[:, 1] >= -0.5) & (lo[:, 0] <= w - 0.5) & (lo[:, 1] <= h - 0.5)
    order = np.flatnonzero(ok)
    if depth is not None and order.size:
        z = np.asarray(depth, dtype=np.float64)[tris[order]].mean(1)
        order = order[np.argsort(z, kind="stable")]
    fixed = np.rint(p[order] * 16.0).clip(-(1 << 26), 1 << 26).astype(np.int32)
    code = order + 1
    colors = np.stack([code & 255, (code >> 8) & 255, (code >> 16) & 255], axis=1).tolist()
    fill = cv2.fillConvexPoly
    for poly, color in zip(fixed, colors):
        fill(ids_img, poly, color, 8, 4)
    code_img = ids_img[:, :, 0].astype(np.int32) | (ids_img[:, :, 1].astype(np.int32) << 8) | (
        ids_img[:, :, 2].astype(np.int32) << 16)
    tri_out = code_img - 1
    bary_out = np.zeros((h, w, 3), dtype=np.float32)
    zbuf = np.full((h, w), -np.inf)
    yy, xx = np.nonzero(tri_out >= 0)
    if yy.size:
        t = tri_out[yy, xx]
        dx = xx - p[t, 0, 0]
        dy = yy - p[t, 0, 1]
        inv = 1.0 / det[t]
        b1 = (dx * e2[t, 1] - dy * e2[t, 0]) * inv
        b2 = (e1[t, 0] * dy - e1[t, 1] * dx) * inv
        b0 = 1.0 - b1 - b2
        out = (b0 < 0) | (b1 < 0) | (b2 < 0)
        if out.any():  # pixels OpenCV drew along an edge: use the nearest point of the triangle
            b0[out], b1[out], b2[out] = _nearest_on_triangle(p[t[out]], np.stack([xx[out], yy[out]], 1))
        bary_out[yy, xx, 0] = b0
        bary_out[yy, xx, 1] = b1
        bary_out[yy, xx, 2] = b2
        if depth is not None:
            tz = np.asarray(depth, dtype=np.float64)[tris[t]]
            zbuf[yy, xx] = b0 * tz[:, 0] + b1 * tz[:, 1] + b2 * tz[:, 2]
    return tri_out, bary_out, zbuf


def _nearest_on_triangle(tri: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Barycentric weights (b0, b1, b2) of the point of each triangle (M,3,2) on its boundary
    nearest to the points q (M,2) (for points just outside)."""
    best_d = np.full(len(q), np.inf)
    bary = np.zeros((len(q), 3))
    for i, j in ((0, 1), (1, 2), (2, 0)):
        a, b = tri[:, i], tri[:, j]
        ab = b - a
        denom = np.maximum((ab * ab).sum(1), 1e-18)
        s = np.clip(((q - a) * ab).sum(1) / denom, 0.0, 1.0)
        d = np.linalg.norm(a + ab * s[:, None] - q, axis=1)
        better = d < best_d
        best_d[better] = d[better]
        bary[better] = 0.0
        bary[better, i] = 1.0 - s[better]
        bary[better, j] = s[better]
    return bary[:, 0], bary[:, 1], bary[:, 2]


def depth_buffer(xy: np.ndarray, depth: np.ndarray, triangles: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Nearest depth per pixel (H,W) float64 of the projected triangles (-inf where empty)
    (the vectorized :func:`faceedit.render.raster.rasterize_fast`, faster than :func:`rasterize`)."""
    from faceedit.render.raster import rasterize_fast

    return rasterize_fast(xy, triangles, shape, depth, want_bary=False)[2]


def _visible_points(xy: np.ndarray, z: np.ndarray, zbuf: np.ndarray, tol: float) -> np.ndarray:
    """Which points (M,) pass the depth test against ``zbuf`` (and fall inside the image)."""
    h, w = zbuf.shape
    xi = np.rint(xy[:, 0]).astype(np.int64)
    yi = np.rint(xy[:, 1]).astype(np.int64)
    inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
    out = np.zeros(xy.shape[0], dtype=bool)
    ref = zbuf[yi[inside], xi[inside]]
    out[inside] = z[inside] >= ref - tol
    return out


def _sample(photo: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bilinear colours (M,3) uint8 of ``photo`` at points (M,2) px (clamped to the border)."""
    import cv2

    n = xy.shape[0]
    if n == 0:
        return np.zeros((0, 3), np.uint8)
    width = 4096  # cv2.remap wants maps narrower and shorter than 32767
    rows = -(-n // width)
    m = np.empty((rows * width, 2), np.float32)  # one two-channel map (the same result as two maps)
    m[:n] = xy
    m[n:] = 0.0
    out = cv2.remap(np.ascontiguousarray(photo), m.reshape(rows, width, 2), None, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1, 3)[:n]


def _scatter_rows(image: np.ndarray, index: np.ndarray, rows: np.ndarray) -> None:
    """``image.reshape(-1, C)[index] = rows`` for a C-contiguous uint8 (H,W,C) ``image`` and (M,C)
    uint8 ``rows``: the same bytes, each texel moved as one C-byte item (~2x faster than rows)."""
    c = image.shape[-1]
    if image.dtype == np.uint8 and image.flags.c_contiguous and rows.dtype == np.uint8:
        dst = image.reshape(-1, c).view(f"V{c}").reshape(-1)
        dst[index] = np.ascontiguousarray(rows).view(f"V{c}").reshape(-1)
    else:
        image.reshape(-1, c)[index] = rows


def zbuffer_factor(photo_shape: tuple[int, ...], pose, px_per_cm: float | None) -> tuple[float, tuple[int, int]]:
    """The scale ``f`` (<= 1) and (H, W) of a z-buffer drawn at most ``px_per_cm`` px per cm of the
    face (None: the photo's own resolution) -> ``(f, shape)``."""
    f = 1.0
    if px_per_cm is not None and float(pose.scale) > px_per_cm:
        f = px_per_cm / float(pose.scale)
    return f, (max(1, int(np.ceil(photo_shape[0] * f))), max(1, int(np.ceil(photo_shape[1] * f))))


def _used_vertices(triangles: np.ndarray, n: int) -> np.ndarray:
    """(n,) bool: the vertices some row of ``triangles`` (F,3) uses."""
    used = np.zeros(n, bool)
    used[np.asarray(triangles).reshape(-1)] = True
    return used


def _facing_vertices(vertices: np.ndarray, triangles: np.ndarray, view: np.ndarray) -> np.ndarray:
    """(N,) bool: the vertices whose area-weighted normal over ``triangles`` (F,3) (as
    :func:`vertex_normals`) points toward ``view`` (3,) (the sign of its dot product with the
    summed triangle normals: no normalisation needed)."""
    v = np.asarray(vertices, dtype=np.float32)
    t = _int64_rows(np.asarray(triangles))
    d = facing_cosine(v, t, np.asarray(view, np.float64).reshape(3), normalize=False)  # (F,) normal . view
    acc = np.zeros(v.shape[0], np.float64)
    for k in range(3):
        acc += np.bincount(t[:, k], weights=d, minlength=v.shape[0])
    return acc > 0


def _pixel_box(points: np.ndarray, shape: tuple[int, int], pad: int = 2) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) pixels of an (H,W) grid around ``points`` (M,2) px (``pad`` px more each
    side, clipped; an empty box when there are none)."""
    h, w = int(shape[0]), int(shape[1])
    if points.shape[0] == 0:
        return 0, 0, 0, 0
    lo = np.floor(points.min(0)).astype(np.int64) - pad
    hi = np.ceil(points.max(0)).astype(np.int64) + pad + 1
    return (int(np.clip(lo[0], 0, w)), int(np.clip(lo[1], 0, h)), int(np.clip(hi[0], 0, w)), int(np.clip(hi[1], 0, h)))


def vertex_colors(photo: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, pose,
                  occluders: np.ndarray | None = None, tol_cm: float = 0.3,
                  zbuffer_px_per_cm: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex photo colours -> (colors (N,3) uint8, visible (N,) bool).

    A vertex is visible when it faces the camera, lies in the photo and no triangle of
    ``occluders`` (F',3) (default ``triangles``) is nearer than ``tol_cm``; invisible ones get
    the mean visible colour.  ``zbuffer_px_per_cm``: draw the z-buffer at most at that scale (as
    :func:`texture_with_confidence`; None: at the photo's resolution).
    """
    from faceedit.render.raster import rasterize_fast

    photo = np.asarray(photo)
    xy, z = camera_points(vertices, pose)
    occ = triangles if occluders is None else occluders
    f, zshape = zbuffer_factor(photo.shape, pose, zbuffer_px_per_cm)
    r = np.asarray(pose.rotation, dtype=np.float64)
    candidates = _used_vertices(triangles, len(xy)) & _facing_vertices(vertices, triangles, r[2])
    # the z-buffer is only read at the candidates: draw it in their box (the same depths there)
    box = _pixel_box(xy[candidates] * f, zshape)
    zbuf = rasterize_fast(xy * f, occ, zshape, z * f, want_bary=False, box=box)[2]
    visible = candidates & _visible_points(xy * f, z * f, zbuf, tol_cm * float(pose.scale) * f)
    colors = np.zeros((len(xy), 3), np.uint8)
    colors[visible] = _sample(photo, xy[visible])
    if visible.any():
        colors[~visible] = colors[visible].mean(0).astype(np.uint8)
    return colors, visible


@dataclass
class TextureLayout:
    """Which mesh triangle and where in it each texel of a UV texture lies (depends only on the UVs,
    so it is built once per model and reused for every fit).

    ``triangles`` (F,3) vertex ids of the textured triangles; ``first``, ``count``: the run of UV
    tiles the texture covers side by side; ``shape`` (H, W) = (tile_size, tile_size * count);
    ``texel_index`` (M,) flat indices of the covered texels, ``texel_triangle`` (M,) their row in
    ``triangles`` and ``texel_bary`` (M,3) float32 their barycentric weights; ``corner_px``
    (F,3,2) float64 where each triangle corner lies in the texture (texel px, x right, y down).
    """

    triangles: np.ndarray
    first: int
    count: int
    shape: tuple[int, int]
    texel_index: np.ndarray
    texel_triangle: np.ndarray
    texel_bary: np.ndarray
    corner_px: np.ndarray | None = None

    @property
    def texel_corners(self) -> np.ndarray:
        """(M,3) vertex ids of each covered texel's triangle corners (cached)."""
        c = self.__dict__.get("_corners")
        if c is None:
            c = self.__dict__["_corners"] = self.triangles[self.texel_triangle]
        return c

    @classmethod
    def build(cls, triangles: np.ndarray, uv_coords: np.ndarray, triangle_uvs: np.ndarray,
              first_tile: int = 0, tile_count: int = 2, tile_size: int = 512) -> TextureLayout:
        """Rasterize the UV layout of ``triangles`` (F,3) whose corners use ``triangle_uvs`` (F,3)
        ids into ``uv_coords`` (T,2); triangles outside the tile run are left out."""
        tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        tuv = np.asarray(triangle_uvs, dtype=np.int64).reshape(-1, 3)
        uv = np.asarray(uv_coords, dtype=np.float64)
        th, tw = int(tile_size), int(tile_size) * int(tile_count)
        tile = np.floor(uv[tuv][:, :, 0].mean(1)).astype(np.int64)
        keep = (tile >= first_tile) & (tile < first_tile + tile_count)
        tris, tuv = tris[keep], tuv[keep]
        corner_uv = uv[tuv]  # F,3,2
        tpts = np.empty((tris.shape[0] * 3, 2))
        tpts[:, 0] = ((corner_uv[:, :, 0] - first_tile) / tile_count * tw - 0.5).reshape(-1)
        tpts[:, 1] = ((1.0 - corner_uv[:, :, 1]) * th - 0.5).reshape(-1)
        local = np.arange(tris.shape[0] * 3, dtype=np.int64).reshape(-1, 3)
        tri_id, bary, _ = rasterize(tpts, local, (th, tw))
        flat = tri_id.ravel()
        idx = np.flatnonzero(flat >= 0)
        return cls(triangles=tris, first=int(first_tile), count=int(tile_count), shape=(th, tw),
                   texel_index=idx, texel_triangle=flat[idx].astype(np.int64),
                   texel_bary=bary.reshape(-1, 3)[idx], corner_px=tpts.reshape(-1, 3, 2))

    def strip_uv(self, uv: np.ndarray) -> np.ndarray:
        """Model UVs (T,2) (tiled u) -> UVs (T,2) in [0,1] of this layout's texture image."""
        uv = np.asarray(uv, dtype=np.float64)
        out = uv.copy()
        out[:, 0] = (uv[:, 0] - self.first) / self.count
        return out


@dataclass
class ProjectedTexture:
    """A UV texture made from the photo.

    ``image`` (H, W, 3) uint8 with the layout's tiles side by side; ``visible`` (H, W) bool:
    texels the photo saw; ``covered`` (H, W) bool: texels inside some triangle;
    ``confidence`` (H, W) float32 in [0, 1]: how well the photo saw each texel (0 where not
    visible, falling off toward grazing angles, see :func:`grazing_confidence`).  Unless made
    with ``fill=False``, texels the photo did not see are filled from the nearest seen ones (so
    seams and hidden parts take plausible colours).
    """

    image: np.ndarray
    visible: np.ndarray
    covered: np.ndarray
    layout: TextureLayout
    confidence: np.ndarray | None = None

    def strip_uv(self, uv: np.ndarray) -> np.ndarray:
        return self.layout.strip_uv(uv)

    @property
    def visible_fraction(self) -> float:
        """Share of covered texels the photo saw."""
        c = int(self.covered.sum())
        return float((self.visible & self.covered).sum()) / c if c else 0.0


# grazing-angle fall-off of the texture confidence: cos(angle to the camera) at which it is 0 and 1
GRAZING_COS = (0.10, 0.55)


def grazing_confidence(cos_angle: np.ndarray, lo: float = GRAZING_COS[0], hi: float = GRAZING_COS[1]) -> np.ndarray:
    """Confidence (same shape) float32 in [0,1] from the cosine between a surface normal and the
    direction to the camera: 0 at or below ``lo`` (grazing), 1 at or above ``hi``, smoothstep
    between (a texel seen at a grazing angle is stretched over few photo pixels)."""
    x = np.clip((np.asarray(cos_angle, np.float32) - lo) / (hi - lo), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def texel_columns(layout) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """The covered texels of ``layout`` (a TextureLayout or an Atlas) as per-corner columns,
    cached on the layout (they depend on the model only): ((3 x (M,) int32 vertex ids),
    (3 x (M,) float32 barycentric weights)).  One contiguous 1-D gather per corner is ~2x faster
    than gathering (M,3) rows."""
    hit = layout.__dict__.get("_texel_columns")
    if hit is None:
        corners = np.asarray(layout.texel_corners)
        bary = np.asarray(layout.texel_bary, np.float32)
        hit = (tuple(np.ascontiguousarray(corners[:, k], dtype=np.int32) for k in range(3)),
               tuple(np.ascontiguousarray(bary[:, k]) for k in range(3)))
        layout.__dict__["_texel_columns"] = hit
    return hit


def _covered_mask(layout) -> np.ndarray:
    """(H,W) bool texels inside some triangle of ``layout`` (cached on it: it depends on the model only)."""
    hit = layout.__dict__.get("_covered_mask")
    if hit is None:
        hit = np.zeros(layout.shape, bool)
        hit.reshape(-1)[layout.texel_index] = True
        hit.flags.writeable = False
        layout.__dict__["_covered_mask"] = hit
    return hit


def _texel_triangle(layout) -> np.ndarray:
    """``layout.texel_triangle`` as contiguous int64 (cached on the layout)."""
    hit = layout.__dict__.get("_texel_triangle64")
    if hit is None:
        hit = layout.__dict__["_texel_triangle64"] = np.ascontiguousarray(layout.texel_triangle, np.int64)
    return hit


_INT64_ROWS: dict[int, tuple] = {}


def _int64_rows(triangles: np.ndarray) -> np.ndarray:
    """``triangles`` as a contiguous int64 array, converted once per array object (the model's and
    the atlas's triangle lists are long-lived; others are converted each call)."""
    if triangles.dtype == np.int64 and triangles.flags.c_contiguous:
        return triangles
    hit = _INT64_ROWS.get(id(triangles))
    if hit is not None and hit[0] is triangles:
        return hit[1]
    out = np.ascontiguousarray(triangles, np.int64)
    if len(_INT64_ROWS) > 32:
        _INT64_ROWS.clear()
    _INT64_ROWS[id(triangles)] = (triangles, out)
    return out


def facing_cosine(v32: np.ndarray, triangles: np.ndarray, view: np.ndarray, normalize: bool = True) -> np.ndarray:
    """(F,) float32: cosine between each triangle's normal (``v32`` (N,3) float32 vertices) and
    the unit ``view`` direction (3,) toward the camera (``normalize`` False: the unnormalised dot
    product, enough for its sign)."""
    k = native()
    if k is not None and triangles.ndim == 2 and triangles.shape[1] == 3:
        out = np.empty(triangles.shape[0], np.float32)
        vw = np.asarray(view, np.float64).reshape(3)
        k.facing_cosine(np.ascontiguousarray(v32, np.float32), _int64_rows(triangles), float(vw[0]), float(vw[1]),
                        float(vw[2]), bool(normalize), out)
        return out
    a = v32[triangles[:, 0]]
    e1 = v32[triangles[:, 1]] - a
    e2 = v32[triangles[:, 2]] - a
    n = np.cross(e1, e2)
    d = n @ view
    if not normalize:
        return d
    return d / np.maximum(np.sqrt(np.einsum("ij,ij->i", n, n)), 1e-12)


def texture_with_confidence(photo: np.ndarray, vertices: np.ndarray, pose, layout: TextureLayout,
                            occluders: np.ndarray | None = None, tol_cm: float = 0.3,
                            zbuffer_px_per_cm: float | None = 8.0) -> ProjectedTexture:
    """Project ``photo`` (H,W,3) uint8 onto the mesh ``vertices`` (N,3) cm seen with ``pose`` and
    unwrap it into the UV texture of ``layout``, with per-texel visibility and confidence.

    ``occluders`` (F',3): triangles that can hide others in the photo (default the layout's).
    A texel is visible when its triangle faces the camera, it lies inside the photo and no
    occluder is nearer than ``tol_cm`` (z-buffer of the occluders that face the camera, drawn by
    :func:`faceedit.render.raster.rasterize_fast`; when the photo shows the face larger than
    ``zbuffer_px_per_cm``, the z-buffer is drawn at that scale (the visible texels then agree
    with a full-resolution z-buffer to ~1%, see tests/test_frontalize_synthetic.py); None: full
    resolution).  Its confidence is
    :func:`grazing_confidence` of its triangle's normal (0 where not visible).  Texels not seen
    stay black (``image``), see :func:`project_texture` for a filled texture.
    """
    from faceedit.render.raster import rasterize_fast

    photo = np.ascontiguousarray(photo)
    tris = layout.triangles
    th, tw = layout.shape
    xy, z = camera_points(vertices, pose)
    r = np.asarray(pose.rotation, dtype=np.float64)
    v32 = np.asarray(vertices, np.float32)
    view = r[2].astype(np.float32)
    cos_tri = facing_cosine(v32, tris, view)
    f, zshape = zbuffer_factor(photo.shape, pose, zbuffer_px_per_cm)
    occ = tris if occluders is None else np.asarray(occluders, dtype=np.int64)
    occ_front = occ[facing_cosine(v32, occ, view, normalize=False) >= 0.0]  # a closed surface's back faces are never nearest
    zbuf = rasterize_fast(xy * f, occ_front, zshape, z * f, want_bary=False)[2]
    tol = tol_cm * float(pose.scale) * f
    corner_cols, bary_cols = texel_columns(layout)
    k = native()
    if k is not None:  # the same texels and positions, in one compiled pass
        m = layout.texel_triangle.shape[0]
        vis = np.empty(m, np.int64)
        seen_xy = np.empty((m, 2), np.float32)
        n = k.project_texels(*(np.ascontiguousarray(c, np.float32) for c in (xy[:, 0] * f, xy[:, 1] * f, z * f)),
                             *corner_cols, *bary_cols, _texel_triangle(layout), np.ascontiguousarray(cos_tri, np.float32),
                             zbuf, zbuf.shape[0], zbuf.shape[1], tol, vis, seen_xy)
        vis, seen_xy = vis[:n], seen_xy[:n]
        tri_vis = _texel_triangle(layout)[vis]
    else:
        cos_t = cos_tri[layout.texel_triangle]
        facing = np.flatnonzero(cos_t > 0)  # only these can be seen: interpolate their positions only
        c0, c1, c2 = (c[facing] for c in corner_cols)
        b0, b1, b2 = (b[facing] for b in bary_cols)
        txy = np.empty((facing.size, 2), np.float32)
        for j, comp in enumerate((xy[:, 0] * f, xy[:, 1] * f)):
            comp = comp.astype(np.float32)
            txy[:, j] = comp[c0] * b0 + comp[c1] * b1 + comp[c2] * b2
        z32 = (z * f).astype(np.float32)
        tz = z32[c0] * b0 + z32[c1] * b1 + z32[c2] * b2
        ok = _visible_points(txy, tz, zbuf, tol)
        vis = facing[ok]
        seen_xy = txy[ok]
        tri_vis = layout.texel_triangle[vis]
    image = np.zeros((th, tw, 3), np.uint8)
    visible = np.zeros((th, tw), bool)
    covered = np.zeros((th, tw), bool)
    confidence = np.zeros((th, tw), np.float32)
    covered[...] = _covered_mask(layout)
    seen = layout.texel_index[vis]
    _scatter_rows(image, seen, _sample(photo, seen_xy / f))
    visible.reshape(-1)[seen] = True
    confidence.reshape(-1)[seen] = grazing_confidence(cos_tri)[tri_vis]  # per triangle, then per texel: the same values
    return ProjectedTexture(image=image, visible=visible, covered=covered, layout=layout, confidence=confidence)


def project_texture(photo: np.ndarray, vertices: np.ndarray, pose, layout: TextureLayout,
                    occluders: np.ndarray | None = None, tol_cm: float = 0.3,
                    fill: bool = True) -> ProjectedTexture:
    """:func:`texture_with_confidence`, then (``fill``) texels the photo did not see take the
    colour of the nearest seen ones.  (``faceedit.render.fill.symmetric_fill`` fills from the
    mirror side instead.)"""
    tex = texture_with_confidence(photo, vertices, pose, layout, occluders, tol_cm)
    if fill:
        _fill_from_visible(tex.image, tex.visible)
    return tex


def _fill_from_visible(image: np.ndarray, visible: np.ndarray, factor: int = 4, float_copy: np.ndarray | None = None) -> None:
    """Fill texels not in ``visible`` in place with the colour of the nearest visible texel
    (computed on a ``factor``-times smaller grid, then scaled up).  ``float_copy`` (H,W,C) float32:
    those texels' new bytes are written into it too (as floats)."""
    import cv2
    from scipy import ndimage

    if visible.all() or not visible.any():
        if not visible.any():
            image[...] = 128
            if float_copy is not None:
                float_copy[...] = 128
        return
    h, w = visible.shape
    sh, sw = max(1, h // factor), max(1, w // factor)
    k = native()
    fast = (k is not None and h % factor == 0 and w % factor == 0 and image.ndim == 3 and image.dtype == np.uint8
            and image.flags.c_contiguous)
    if fast:  # the same block means and upsampling, compiled
        c = image.shape[2]
        vis = np.ascontiguousarray(visible, bool)
        num = np.empty((sh, sw, c), np.float32)
        den = np.empty((sh, sw), np.float32)
        k.block_mean_masked(image, vis, h, w, c, factor, num, den)
    else:
        m = visible.astype(np.float32)
        num = cv2.resize(image.astype(np.float32) * m[:, :, None], (sw, sh), interpolation=cv2.INTER_AREA)
        den = cv2.resize(m, (sw, sh), interpolation=cv2.INTER_AREA)
    small_vis = den > 1e-3
    small = np.zeros((sh, sw, 3), np.float32)
    small[small_vis] = num[small_vis] / den[small_vis][:, None]
    if not small_vis.all():
        idx = ndimage.distance_transform_edt(~small_vis, return_distances=False, return_indices=True)
        small = small[idx[0], idx[1]]
    fast_copy = float_copy is None or (float_copy.dtype == np.float32 and float_copy.flags.c_contiguous
                                       and float_copy.shape == image.shape)
    if fast and fast_copy:
        k.upsample_fill(np.ascontiguousarray(small, np.float32), sh, sw, image.shape[2], factor, vis, h, w, image, float_copy)
        return
    if fast:
        k.upsample_fill(np.ascontiguousarray(small, np.float32), sh, sw, image.shape[2], factor, vis, h, w, image)
    else:
        big = cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
        np.copyto(image, np.clip(big, 0, 255).astype(np.uint8), where=~visible[:, :, None])
    if float_copy is not None:
        np.copyto(float_copy, image, where=~visible[:, :, None])


def unweld_uv(triangles: np.ndarray, triangle_uvs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split vertices along UV seams so every point has one texture coordinate.

    ``triangles`` (F,3) vertex ids, ``triangle_uvs`` (F,3) uv ids.  Returns ``vertex_ids`` (M,)
    and ``uv_ids`` (M,) of the M distinct (vertex, uv) corners and ``new_triangles`` (F,3) ids
    into them, so the split mesh is ``vertices[vertex_ids]`` with ``uv[uv_ids]``.
    """
    t = np.asarray(triangles, np.int64).ravel()
    u = np.asarray(triangle_uvs, np.int64).ravel()
    key = t * (int(u.max(initial=0)) + 1) + u
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return t[first], u[first], inverse.reshape(-1, 3).astype(np.int64)
