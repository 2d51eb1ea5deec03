"""The texture atlas the renderer draws from: the mesh's parts (skin, eyeballs, mouth) each
unwrapped by a :class:`~faceedit.render.texture.TextureLayout` and stacked into one image,
and the model's left-right symmetry carried into that image (the mirror texel of each texel).

No Qt.  Atlas rows: the skin layout (UV tiles 0-1, face and head/neck) on top; below it the
two eyeballs' outer shells (both in UV tile 0 of the model, so each gets its own square; the
hidden inner iris spheres, which share the shells' UVs, are left out: :func:`eye_shell`) and the mouth
(gums/tongue tile 2, teeth tile 3) side by side.  Built once per model (~0.5 s) and cached.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass, field

import numpy as np

from faceedit.render.texture import TextureLayout


def skin_triangles(model) -> np.ndarray:
    """Rows of ``model.triangles`` whose corners are all skin (face + head_neck masks)."""
    m = model.vertex_masks
    skin = m["face"] | m["head_neck"]
    return np.flatnonzero(skin[model.triangles].all(1))


def interior_triangles(model) -> np.ndarray:
    """Rows of ``model.triangles`` of the eyeballs and the mouth interior (teeth, gums, tongue,
    mouth socket).  The back of each eyeball (facing away from +z by more than ~107 degrees in
    the neutral mesh, never seen through the eyelids even when the eyes turn) is left out: it
    costs render time and is always hidden."""
    m = model.vertex_masks
    tris = model.triangles
    mouth = np.zeros(model.n_vertices, bool)
    for name in ("teeth", "gums_tongue", "mouth_socket"):
        if name in m:
            mouth |= m[name]
    keep = mouth[tris].all(1)
    for name in ("eyeball_left", "eyeball_right"):
        keep |= eyeball_front(model, name)
    return np.flatnonzero(keep)


def eyeball_front(model, name: str, shell_only: bool = False) -> np.ndarray:
    """(F,) bool: triangles of the eyeball ``name`` that can ever be seen (facing within ~107
    degrees of +z in the neutral mesh).  ``shell_only``: only the outer (sclera) shell's, see
    :func:`eye_shell`."""
    m = model.vertex_masks
    if name not in m:
        return np.zeros(model.n_triangles, bool)
    tris = model.triangles
    out = m[name][tris].all(1)
    if shell_only:
        out &= eye_shell(model, name)
    t = tris[out]  # the normals of this eyeball's triangles only (a start-up cost on the whole mesh)
    v = np.asarray(model.neutral, np.float64)
    fn = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    out[out] = fn[:, 2] / np.maximum(np.linalg.norm(fn, axis=1), 1e-12) > -0.3
    return out


def eye_shell(model, name: str) -> np.ndarray:
    """(F,) bool: the triangles of eyeball ``name`` ("eyeball_left"/"eyeball_right") that a photo
    can show.  ICT's eyeball is two closed meshes: the sclera shell (with the cornea bulge; the
    photo's iris and pupil are painted on it) and an inner iris sphere 1-2 mm behind it, hidden
    everywhere, whose UVs cover the same texels as the shell's.  Unwrapped together the two
    overwrite each other's texels (the photo seen on the shell, the colour of whatever the inner
    sphere's point projects to), which smeared the frontal eyes; so only the shell is unwrapped.
    A model that names no sclera/iris parts: the whole eyeball."""
    m = model.vertex_masks
    side = name.rsplit("_", 1)[-1]
    inner = m.get(f"iris_{side}")
    if inner is None or f"sclera_{side}" not in m:
        return np.ones(model.n_triangles, bool)
    return ~inner[model.triangles].any(1)


@dataclass
class AtlasPart:
    """One part of the atlas: ``name``, ``rows`` (F_k,) its rows in ``model.triangles``, its
    ``layout`` and where that layout's texture sits in the atlas (``offset`` (x, y) px)."""

    name: str
    rows: np.ndarray
    layout: TextureLayout
    offset: tuple[int, int]


@dataclass
class Atlas:
    """Duck-types a :class:`TextureLayout` (``triangles``, ``shape``, ``texel_index``,
    ``texel_triangle``, ``texel_bary``, ``texel_corners``, ``corner_px``) over all parts, so
    :func:`faceedit.render.texture.texture_with_confidence` fills the whole atlas in one call.

    ``triangles`` (F,3) vertex ids (parts concatenated), ``rows`` (F,) their rows in
    ``model.triangles``, ``corner_px`` (F,3,2) atlas px of each corner, ``shape`` (H, W),
    ``texel_*`` the covered texels (flat atlas indices, their triangle, barycentrics),
    ``mirror`` (H,W,2) float32 atlas px of each texel's mirror texel (-1 where it has none).
    """

    triangles: np.ndarray
    rows: np.ndarray
    corner_px: np.ndarray
    shape: tuple[int, int]
    texel_index: np.ndarray
    texel_triangle: np.ndarray
    texel_bary: np.ndarray
    parts: list[AtlasPart]
    mirror: np.ndarray | None = None
    _corners: np.ndarray | None = field(default=None, repr=False)

    @property
    def texel_corners(self) -> np.ndarray:
        if self._corners is None:
            self._corners = self.triangles[self.texel_triangle]
        return self._corners

    def part(self, name: str) -> AtlasPart:
        return next(p for p in self.parts if p.name == name)

    def part_slice(self, name: str) -> slice:
        """Rows of ``triangles`` that belong to part ``name``."""
        start = 0
        for p in self.parts:
            if p.name == name:
                return slice(start, start + p.rows.size)
            start += p.rows.size
        raise KeyError(name)

    def crop(self, image: np.ndarray, name: str) -> np.ndarray:
        """The part ``name`` of an atlas-shaped image (H,W,...) -> its layout-shaped view."""
        p = self.part(name)
        h, w = p.layout.shape
        x, y = p.offset
        return image[y:y + h, x:x + w]


def build_atlas(model, skin_tile: int = 512, eye_tile: int = 128, mouth_tile: int = 128,
                skin_tiles: int = 2) -> Atlas:
    """Unwrap skin, eyeballs and mouth interior of ``model`` into one atlas and compute its
    mirror map (see :class:`Atlas`).  ``skin_tiles``: 2 = face and head/neck (UV tiles 0-1,
    the editor's 3D view and exports), 1 = the face only (tile 0: what a frontal render shows)."""
    tris, tuv, uv = model.triangles, model.triangle_uvs, np.asarray(model.uv_coords, np.float64)
    n_uv = uv.shape[0]
    # the right eyeball's UVs moved one tile to the right, so both eyeballs unwrap side by side
    uv2 = np.concatenate([uv, uv + np.array([1.0, 0.0])])
    eye_l = np.flatnonzero(eyeball_front(model, "eyeball_left", shell_only=True))
    eye_r = np.flatnonzero(eyeball_front(model, "eyeball_right", shell_only=True))
    m = model.vertex_masks
    mouth_mask = np.zeros(model.n_vertices, bool)
    for name in ("teeth", "gums_tongue"):
        if name in m:
            mouth_mask |= m[name]
    mouth = np.flatnonzero(mouth_mask[tris].all(1))
    skin = skin_triangles(model)
    specs = [
        ("skin", skin, uv, tuv[skin], 0, skin_tiles, skin_tile, (0, 0)),
        ("eyes", np.concatenate([eye_l, eye_r]), uv2,
         np.concatenate([tuv[eye_l], tuv[eye_r] + n_uv]), 0, 2, eye_tile, (0, skin_tile)),
        ("mouth", mouth, uv, tuv[mouth], 2, 2, mouth_tile, (2 * eye_tile, skin_tile)),
    ]
    parts, t_all, rows_all, cpx_all, idx_all, ttri_all, bary_all = [], [], [], [], [], [], []
    width = max(skin_tiles * skin_tile, 2 * eye_tile + 2 * mouth_tile)
    height = skin_tile + max(eye_tile, mouth_tile)
    base = 0
    for name, rows, uvs, tuvs, first, count, size, (ox, oy) in specs:
        lay = TextureLayout.build(tris[rows], uvs, tuvs, first_tile=first, tile_count=count, tile_size=size)
        keep = _rows_in_layout(tris[rows], uvs, tuvs, first, count)
        rows = rows[keep]
        parts.append(AtlasPart(name, rows, lay, (ox, oy)))
        t_all.append(lay.triangles)
        rows_all.append(rows)
        cpx_all.append(lay.corner_px + np.array([ox, oy], np.float64))
        yy, xx = np.divmod(lay.texel_index, lay.shape[1])
        idx_all.append((yy + oy) * width + (xx + ox))
        ttri_all.append(lay.texel_triangle + base)
        bary_all.append(lay.texel_bary)
        base += lay.triangles.shape[0]
    atlas = Atlas(triangles=np.concatenate(t_all), rows=np.concatenate(rows_all), corner_px=np.concatenate(cpx_all),
                  shape=(height, width), texel_index=np.concatenate(idx_all), texel_triangle=np.concatenate(ttri_all),
                  texel_bary=np.concatenate(bary_all).astype(np.float32), parts=parts)
    atlas.mirror = mirror_map(atlas, np.asarray(model.symmetry, np.int64))
    return atlas


def _rows_in_layout(tris, uv, tuv, first, count) -> np.ndarray:
    """The same tile selection as TextureLayout.build (which triangles it kept)."""
    tile = np.floor(np.asarray(uv)[np.asarray(tuv)][:, :, 0].mean(1)).astype(np.int64)
    return (tile >= first) & (tile < first + count)


def mirror_triangles(triangles: np.ndarray, symmetry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each triangle (F,3) the row of the triangle made of its corners' mirror partners
    (``symmetry`` (N,) vertex map) -> (rows (F,) int64, -1 where the mirror mesh splits the
    quad the other way; perm (F,3): corner j of triangle f is the partner of corner perm[f, j]
    of its mirror... i.e. ``symmetry[triangles[f, j]] == triangles[rows[f], perm[f, j]]``)."""
    t = np.asarray(triangles, np.int64)
    mt = symmetry[t]
    weights = np.array([1 << 42, 1 << 21, 1], dtype=np.int64)
    key = np.sort(t, 1) @ weights
    mkey = np.sort(mt, 1) @ weights
    order = np.argsort(key, kind="stable")
    pos = np.clip(np.searchsorted(key[order], mkey), 0, len(key) - 1)
    rows = order[pos]
    found = key[rows] == mkey
    rows = np.where(found, rows, -1)
    perm = np.zeros_like(t)
    other = t[np.maximum(rows, 0)]
    for j in range(3):
        perm[:, j] = np.argmax(other == mt[:, j:j + 1], axis=1)
    return rows, perm


def mirror_map(atlas: Atlas, symmetry: np.ndarray) -> np.ndarray:
    """(H,W,2) float32: for each covered texel, the atlas px (x, y) of the texel at the mirror
    point of the surface (same barycentrics in the triangle of the partner vertices); -1 where
    the texel is not covered or its mirror is not in the atlas.

    Where the mirror side splits a quad along the other diagonal, the mirror point is the same
    barycentric combination of the partners' texture positions taken from any triangle that uses
    them (exact inside a quad up to its bilinear stretch); near a UV seam, where those positions
    may come from different charts, the texel gets no mirror.
    """
    h, w = atlas.shape
    tris = atlas.triangles
    rows, perm = mirror_triangles(tris, symmetry)
    cpx = atlas.corner_px
    f = tris.shape[0]
    mcorner = np.full((f, 3, 2), np.nan)
    ok = rows >= 0
    for j in range(3):
        mcorner[ok, j] = cpx[rows[ok], perm[ok, j]]
    # fall-back: per-vertex texture positions (the last triangle corner written wins)
    vpx = np.full((int(tris.max()) + 1, 2), np.nan)
    vpx[tris.reshape(-1)] = cpx.reshape(-1, 2)
    bad = ~ok
    if bad.any():
        mt = symmetry[tris[bad]]
        cand = vpx[mt]  # B,3,2
        own = cpx[bad]
        span_own = np.ptp(own, axis=1).max(1)
        span_m = np.ptp(cand, axis=1).max(1)
        good = np.isfinite(span_m) & (span_m <= 3.0 * span_own + 2.0)
        cand[~good] = np.nan
        mcorner[bad] = cand
    out = np.full((h * w, 2), -1.0, np.float32)
    t = atlas.texel_triangle
    b = atlas.texel_bary.astype(np.float64)
    mc = mcorner[t]  # M,3,2
    pos = (mc * b[:, :, None]).sum(1)
    fine = np.isfinite(pos).all(1)
    out[atlas.texel_index[fine]] = pos[fine].astype(np.float32)
    return out.reshape(h, w, 2)


#: bump when what :func:`build_atlas` makes changes (part contents, layout): it keys
#: :func:`atlas_for`'s cache and the model file's stored atlas (``faceedit.precompute.caches_spec``),
#: so an atlas built by older code is never reused.  2: the eye part is the sclera shells only.
ATLAS_VERSION = 2

_CACHE: dict[tuple, tuple[weakref.ref, Atlas]] = {}
_LOCK = threading.Lock()


def atlas_for(model, **options) -> Atlas:
    """``build_atlas(model, **options)``, built once per model object and options (thread-safe)."""
    opts = (ATLAS_VERSION,) + tuple(sorted(options.items()))
    with _LOCK:
        hit = _CACHE.get((id(model), opts))
        if hit is not None and hit[0]() is model:
            return hit[1]
        a = build_atlas(model, **options)
        key = (id(model), opts)
        _CACHE[key] = (weakref.ref(model, lambda _r, key=key: _CACHE.pop(key, None)), a)
        return a
