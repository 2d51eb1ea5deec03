"""The five wrinkle regions (Hong et al. 2020, Sec. 2.2.1), defined once in the model's UV space,
so they follow any pose, identity and expression: the outer corners of both eyes (crow's feet),
the glabella (frown lines between the brows) and both nasolabial folds.  The forehead is left
out (hair), as in the paper.

No Qt.  Each region is a box in the model's UV tile 0 (u right = the subject's left, v up),
placed from the UVs of the model's 68 landmark vertices (iBUG numbering) in units of the
eye width (UV distance of the right eye's corners, iBUG 36-39), so any model with landmark
vertices gets the same regions:

- ``eye_corner_right`` / ``eye_corner_left``: beside the outer eye corner (iBUG 36 / 45), from
  1.0 eye width outward to 0.15 inward, 0.7 below to 0.35 above it;
- ``glabella``: between the inner brow ends (iBUG 21, 22) 0.05 eye width further out each,
  from the nose root (iBUG 27) to 1.3 eye widths above it;
- ``nasolabial_right`` / ``nasolabial_left``: from 0.1 eye width outside the nostril wing
  (iBUG 31 / 35) to 1.0 outside the mouth corner (iBUG 48 / 54), from 0.4 below the mouth
  corner to 0.4 above the nostril wing.

Texture px of a UV point in an atlas skin tile of ``tile`` px: ``x = u * tile - 0.5``,
``y = (1 - v) * tile - 0.5`` (as :class:`faceedit.render.texture.TextureLayout`).  Patches are cut
at a fixed size per region (``PATCH_SIZE`` (w, h) px), whatever the texture's resolution.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass

import numpy as np

REGIONS = ("eye_corner_left", "eye_corner_right", "glabella", "nasolabial_left", "nasolabial_right")
#: fixed patch size (w, h) px per region (about one patch px per texture px at a 512 px skin tile)
PATCH_SIZE = {"eye_corner_left": (56, 48), "eye_corner_right": (56, 48), "glabella": (48, 64),
              "nasolabial_left": (48, 80), "nasolabial_right": (48, 80)}


@dataclass(frozen=True)
class UVBox:
    """A region's box in the model's UV tile 0: ``u0 < u1``, ``v0 < v1``."""

    name: str
    u0: float
    v0: float
    u1: float
    v1: float

    @property
    def center(self) -> tuple[float, float]:
        return 0.5 * (self.u0 + self.u1), 0.5 * (self.v0 + self.v1)

    def px(self, tile: int) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) texture px of the box in a skin tile of ``tile`` px (x0 < x1, y0 < y1)."""
        return (self.u0 * tile - 0.5, (1.0 - self.v1) * tile - 0.5, self.u1 * tile - 0.5, (1.0 - self.v0) * tile - 0.5)


def landmark_uvs(model) -> np.ndarray:
    """(68,2) the UV of each landmark vertex of ``model`` (its first UV where a vertex has several)."""
    tri = np.asarray(model.triangles, np.int64).reshape(-1)
    tuv = np.asarray(model.triangle_uvs, np.int64).reshape(-1)
    uv = np.asarray(model.uv_coords, np.float64)
    vuv = np.full((model.n_vertices, 2), np.nan)
    order = np.arange(tri.size)[::-1]  # first occurrence wins
    vuv[tri[order]] = uv[tuv[order]]
    out = vuv[np.asarray(model.landmark_vertices, np.int64)]
    if not np.isfinite(out).all():
        raise ValueError("the model has landmark vertices without texture coordinates")
    return out


def define_regions(lm_uv: np.ndarray) -> dict[str, UVBox]:
    """The five boxes from the landmark vertices' UVs ``lm_uv`` (68,2) (rules in the module doc)."""
    p = np.asarray(lm_uv, np.float64)
    ew = float(np.linalg.norm(p[39] - p[36]))
    out = {}
    for name, corner, side in (("eye_corner_right", 36, -1.0), ("eye_corner_left", 45, 1.0)):
        u, v = p[corner]
        a, b = u + side * 1.0 * ew, u - side * 0.15 * ew
        out[name] = UVBox(name, min(a, b), v - 0.7 * ew, max(a, b), v + 0.35 * ew)
    v27 = p[27, 1]
    out["glabella"] = UVBox("glabella", p[21, 0] - 0.05 * ew, v27, p[22, 0] + 0.05 * ew, v27 + 1.3 * ew)
    for name, wing, mouth, side in (("nasolabial_right", 31, 48, -1.0), ("nasolabial_left", 35, 54, 1.0)):
        a = p[wing, 0] + side * 0.1 * ew
        b = p[mouth, 0] + side * 1.0 * ew
        out[name] = UVBox(name, min(a, b), p[mouth, 1] - 0.4 * ew, max(a, b), p[wing, 1] + 0.4 * ew)
    return {n: out[n] for n in REGIONS}


#: iBUG point runs whose closed polygons (eye openings, outer lips) no wrinkle layer may touch
KEEP_OUT = (tuple(range(36, 42)), tuple(range(42, 48)), tuple(range(48, 60)))


def keep_out_polygons(model) -> list[np.ndarray]:
    """The eye openings and the lips as UV polygons (K,2) (tile 0): a region's blend mask is zero
    inside them (the eye-corner boxes reach the lashes, the nasolabial boxes the mouth corners)."""
    p = landmark_uvs(model)
    return [p[list(run)] for run in KEEP_OUT]


_CACHE: dict[int, tuple[weakref.ref, dict[str, UVBox]]] = {}
_LOCK = threading.Lock()


def region_boxes(model) -> dict[str, UVBox]:
    """``{region: UVBox}`` of ``model`` (computed once per model object)."""
    with _LOCK:
        hit = _CACHE.get(id(model))
        if hit is not None and hit[0]() is model:
            return hit[1]
    boxes = define_regions(landmark_uvs(model))
    with _LOCK:
        key = id(model)
        _CACHE[key] = (weakref.ref(model, lambda _r, key=key: _CACHE.pop(key, None)), boxes)
    return boxes


def skin_tile_of(atlas) -> int:
    """The skin tile size (px) of an atlas (or TextureLayout) whose skin part holds UV tile 0."""
    layout = atlas.part("skin").layout if hasattr(atlas, "part") else atlas
    return int(layout.shape[0])


def surface_points(model, atlas, uv: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Points (n,3) cm on the mesh ``vertices`` (N,3) at the UVs ``uv`` (n,2) of tile 0: the
    skin texel of ``atlas`` under each UV (its triangle and barycentrics); NaN where no triangle
    covers it."""
    skin = atlas.part("skin") if hasattr(atlas, "part") else None
    layout = skin.layout if skin is not None else atlas
    h, w = layout.shape
    tile = h
    uv = np.atleast_2d(np.asarray(uv, np.float64))
    x = np.rint(uv[:, 0] * tile - 0.5).astype(np.int64)
    y = np.rint((1.0 - uv[:, 1]) * tile - 0.5).astype(np.int64)
    flat = np.where((x >= 0) & (x < w) & (y >= 0) & (y < h), y * w + x, -1)
    pos = np.searchsorted(layout.texel_index, flat)
    pos = np.clip(pos, 0, layout.texel_index.size - 1)
    hit = (flat >= 0) & (layout.texel_index[pos] == flat)
    out = np.full((uv.shape[0], 3), np.nan)
    if hit.any():
        t = layout.texel_triangle[pos[hit]]
        b = layout.texel_bary[pos[hit]].astype(np.float64)
        corners = np.asarray(vertices, np.float64)[layout.triangles[t]]  # n,3,3
        out[hit] = (corners * b[:, :, None]).sum(1)
    return out


def region_mask(box: UVBox, shape: tuple[int, int], tile: int, feather: float = 0.25,
                keep_out: list[np.ndarray] | None = None) -> tuple[np.ndarray, tuple]:
    """The soft elliptical mask of ``box`` in an atlas of ``shape`` (H, W) with a skin tile of
    ``tile`` px -> (weights (h,w) float32 in [0,1] over the box's px window, (y0, y1, x0, x1) of
    that window).  1 inside the inner ellipse, falling to 0 at the box's inscribed ellipse over
    ``feather`` of its radius; 0 inside the ``keep_out`` UV polygons (grown by 2 % of the tile
    and feathered as much)."""
    x0, y0, x1, y1 = box.px(tile)
    X0, Y0 = max(0, int(np.floor(x0))), max(0, int(np.floor(y0)))
    X1, Y1 = min(shape[1], int(np.ceil(x1)) + 1), min(shape[0], int(np.ceil(y1)) + 1)
    yy, xx = np.mgrid[Y0:Y1, X0:X1].astype(np.float32)
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    rx, ry = max(0.5 * (x1 - x0), 1.0), max(0.5 * (y1 - y0), 1.0)
    r = np.sqrt(((xx - cx) / rx) ** 2 + ((yy - cy) / ry) ** 2)
    wgt = np.clip((1.0 - r) / max(feather, 1e-6), 0.0, 1.0).astype(np.float32)
    if keep_out:
        import cv2

        block = np.zeros(wgt.shape, np.uint8)
        for poly in keep_out:
            pts = np.stack([poly[:, 0] * tile - 0.5 - X0, (1.0 - poly[:, 1]) * tile - 0.5 - Y0], 1)
            cv2.fillPoly(block, [np.round(pts * 4).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=2)
        if block.any():
            grow = max(1.0, 0.02 * tile)
            dist = cv2.distanceTransform((1 - block).astype(np.uint8), cv2.DIST_L2, 3)
            wgt *= np.clip((dist - grow) / grow, 0.0, 1.0).astype(np.float32)
    return wgt, (Y0, Y1, X0, X1)


__all__ = ["KEEP_OUT", "PATCH_SIZE", "REGIONS", "keep_out_polygons", "UVBox", "define_regions", "landmark_uvs", "region_boxes", "region_mask",
           "skin_tile_of", "surface_points"]
