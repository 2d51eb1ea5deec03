"""Wrinkle patches and their features (Hong et al. 2020, Sec. 2.2.1).

No Qt.  Normalization as in the paper: shape, pose, rotation and scale are undone by cutting
each region from the fit's UV texture (:func:`cut_patch`, the region's box of
:mod:`faceedit.wrinkles.regions` resampled to its fixed ``PATCH_SIZE``); colour by working on
luminance; illumination by :func:`normalise_illumination` (the luminance minus its local mean,
divided by that mean: Weber contrast; the local variance is kept, it is the wrinkles).

Features (:func:`patch_features`): a Gabor bank per region (``cv2.getGaborKernel``, even and
odd kernels -> local energy), orientations that suit the region's wrinkles (``BANKS``: line
angles, degrees in the texture image, 0 = horizontal, 90 = vertical), two wavelengths; the
energy averaged over a grid of cells and log-scaled -> a fixed-length vector (D,) float32 per
region.  :func:`wrinkle_energy` is the scalar filter energy of a region (for measurements).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from faceedit.wrinkles.regions import PATCH_SIZE, REGIONS, UVBox, region_boxes, skin_tile_of


@dataclass(frozen=True)
class Bank:
    """A region's filter bank: ``angles`` line orientations (degrees, texture image, 0 =
    horizontal, positive = clockwise on screen, i.e. toward +y), ``wavelengths`` px at patch
    scale, ``grid`` (rows, cols) of pooling cells."""

    angles: tuple[float, ...]
    wavelengths: tuple[float, ...] = (4.0, 8.0)
    grid: tuple[int, int] = (2, 2)


#: crow's feet fan out from the eye corner (near horizontal, +-40 degrees); glabella frown
#: lines are vertical (+-20) with the horizontal lines at the nose root; the nasolabial fold runs
#: from the nostril wing down and outward (~115 degrees on the subject's right = image left,
#: ~65 on the left), with the lines across it
BANKS = {
    "eye_corner_left": Bank((-40.0, -20.0, 0.0, 20.0, 40.0)),
    "eye_corner_right": Bank((-40.0, -20.0, 0.0, 20.0, 40.0)),
    "glabella": Bank((0.0, 70.0, 90.0, 110.0)),
    "nasolabial_right": Bank((95.0, 115.0, 135.0, 25.0), grid=(3, 2)),
    "nasolabial_left": Bank((85.0, 65.0, 45.0, 155.0), grid=(3, 2)),
}
#: local-mean scale (Gaussian sigma, px at patch scale): larger than a wrinkle, smaller than shading
MEAN_SIGMA = 6.0
#: the unit of the normalized contrast (4 % of the local mean luminance)
CONTRAST_UNIT = 0.04
LOG_EPS = 1e-4
#: face tile (px) of the texture patches are cut from when building a table (~1 texel per patch px)
TEXTURE_TILE = 512


def luminance(rgb: np.ndarray) -> np.ndarray:
    """(h,w,3) uint8/float RGB -> (h,w) float32 luminance (Rec. 601), 0-255."""
    a = np.asarray(rgb, np.float32)
    return a[..., 0] * 0.299 + a[..., 1] * 0.587 + a[..., 2] * 0.114


def patch_to_texture(box: UVBox, tile: int, size: tuple[int, int]) -> np.ndarray:
    """(2,3) affine map patch px -> texture px (patch px centres at integers, the box's edges at
    -0.5 and size - 0.5)."""
    x0, y0, x1, y1 = box.px(tile)
    w, h = size
    ax, ay = (x1 - x0) / w, (y1 - y0) / h
    return np.array([[ax, 0.0, x0 + 0.5 * ax], [0.0, ay, y0 + 0.5 * ay]], np.float64)


def cut_patch(texture: np.ndarray, box: UVBox, tile: int, size: tuple[int, int] | None = None,
              shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The region ``box`` of an atlas-shaped ``texture`` (H,W,C) whose skin tile is ``tile`` px,
    resampled (bilinear; area-averaged first when the texture is finer) to ``size`` (w, h)
    (default the region's ``PATCH_SIZE``) -> (h,w,C) of the texture's dtype.  ``shift`` (dx, dy)
    patch px moves the window (for tests)."""
    import cv2

    size = size or PATCH_SIZE[box.name]
    m = patch_to_texture(box, tile, size)
    m[:, 2] += m[:, :2] @ np.asarray(shift, np.float64)
    src = np.asarray(texture)
    scale = float(max(m[0, 0], m[1, 1]))
    if scale > 1.5:  # the texture is finer than the patch: blur it to the patch's resolution first
        x0, y0, x1, y1 = box.px(tile)
        pad = int(3 * scale) + 2
        X0, Y0 = max(0, int(x0) - pad), max(0, int(y0) - pad)
        X1, Y1 = min(src.shape[1], int(x1) + pad + 1), min(src.shape[0], int(y1) + pad + 1)
        win = cv2.GaussianBlur(np.ascontiguousarray(src[Y0:Y1, X0:X1]), (0, 0), 0.45 * scale)
        m[0, 2] -= X0
        m[1, 2] -= Y0
        src = win
    w, h = size
    return cv2.warpAffine(np.ascontiguousarray(src), m, (w, h), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REFLECT)


def face_texture(photo: np.ndarray, model, fit, tile: int = TEXTURE_TILE):
    """The fit's filled UV texture: the photo projected on the fitted mesh (the atlas of
    :func:`faceedit.render.frontalize.frontal_parts` with a ``tile`` px face tile), the badly seen
    side filled from the mirror side -> a :class:`faceedit.render.fill.FilledTexture`."""
    from faceedit.render.fill import symmetric_fill
    from faceedit.render.frontalize import frontal_parts
    from faceedit.render.texture import texture_with_confidence

    parts = frontal_parts(model, int(tile))
    v = model.vertices(fit.identity, fit.expression)
    tex = texture_with_confidence(np.asarray(photo), v, fit.pose, parts.atlas, occluders=parts.occluders)
    return symmetric_fill(tex, parts.atlas.mirror)


def cut_patches(texture: np.ndarray, model, atlas) -> dict[str, np.ndarray]:
    """Every region's patch from a filled atlas texture (H,W,3) uint8 -> {region: (h,w,3) uint8}."""
    tile = skin_tile_of(atlas)
    boxes = region_boxes(model)
    return {name: cut_patch(texture, boxes[name], tile) for name in REGIONS}


def face_patches(photo: np.ndarray, model, fit, tile: int = TEXTURE_TILE):
    """A fitted photo's five patches and feature vectors -> (FilledTexture, {region: (h,w,3)
    uint8}, {region: (D,) float32})."""
    from faceedit.render.frontalize import frontal_parts

    filled = face_texture(photo, model, fit, tile)
    patches = cut_patches(filled.image, model, frontal_parts(model, int(tile)).atlas)
    return filled, patches, {r: patch_features(p, r) for r, p in patches.items()}


def normalise_illumination(lum: np.ndarray, sigma: float = MEAN_SIGMA, unit: float = CONTRAST_UNIT) -> np.ndarray:
    """(h,w) luminance -> (h,w) float32 contrast: (Y - local mean) / local mean, in units of
    ``unit``.  A brightness gain and smooth shading cancel; the local variance is *not* divided
    out, because it is the wrinkle signal itself (a smooth neutral patch would be amplified to
    look like a wrinkled one)."""
    import cv2

    y = np.asarray(lum, np.float32)
    mean = cv2.GaussianBlur(y, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    c = (y - mean) / np.maximum(mean, 8.0)
    return (c / unit).astype(np.float32)


@functools.lru_cache(maxsize=32)
def _kernels(angles: tuple[float, ...], wavelengths: tuple[float, ...]) -> tuple:
    """[(even, odd)] float32 kernels, unit L1 of the even one's magnitude, zero-mean."""
    import cv2

    out = []
    for lam in wavelengths:
        sigma = 0.56 * lam
        k = int(2 * round(2.5 * sigma) + 1)
        for ang in angles:
            theta = np.deg2rad(ang + 90.0)  # cv2's theta is the normal of the stripes
            even = cv2.getGaborKernel((k, k), sigma, theta, lam, 0.6, 0.0, ktype=cv2.CV_32F)
            odd = cv2.getGaborKernel((k, k), sigma, theta, lam, 0.6, np.pi / 2, ktype=cv2.CV_32F)
            even -= even.mean()
            odd -= odd.mean()
            n = np.abs(even).sum()
            out.append((even / n, odd / n))
    return tuple(out)


def gabor_energy(contrast: np.ndarray, bank: Bank) -> np.ndarray:
    """(h,w) normalized contrast -> (n_filters, h, w) float32 local energy (even^2 + odd^2)."""
    import cv2

    c = np.asarray(contrast, np.float32)
    out = np.empty((len(bank.wavelengths) * len(bank.angles),) + c.shape, np.float32)
    for i, (e, o) in enumerate(_kernels(tuple(bank.angles), tuple(bank.wavelengths))):
        re = cv2.filter2D(c, cv2.CV_32F, e, borderType=cv2.BORDER_REFLECT)
        im = cv2.filter2D(c, cv2.CV_32F, o, borderType=cv2.BORDER_REFLECT)
        out[i] = re * re + im * im
    return out


def pool(energy: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """(n,h,w) -> (n * rows * cols,) mean energy per filter and grid cell."""
    n, h, w = energy.shape
    rows, cols = grid
    ys = np.linspace(0, h, rows + 1).round().astype(int)
    xs = np.linspace(0, w, cols + 1).round().astype(int)
    cells = [energy[:, ys[i]:ys[i + 1], xs[j]:xs[j + 1]].mean((1, 2)) for i in range(rows) for j in range(cols)]
    return np.stack(cells, 1).reshape(-1)


def patch_features(patch: np.ndarray, region: str) -> np.ndarray:
    """A region's patch (h,w,3) uint8 RGB -> its feature vector (D,) float32 (log pooled Gabor energy)."""
    bank = BANKS[region]
    e = gabor_energy(normalise_illumination(luminance(patch)), bank)
    return np.log(LOG_EPS + pool(e, bank.grid)).astype(np.float32)


def feature_dim(region: str) -> int:
    b = BANKS[region]
    return len(b.angles) * len(b.wavelengths) * b.grid[0] * b.grid[1]


def patch_mask(model, region: str, tile: int = TEXTURE_TILE) -> np.ndarray:
    """(h,w) float32 in [0,1] at the region's ``PATCH_SIZE``: its blend mask (the soft ellipse
    without the eye openings and lips, :func:`faceedit.wrinkles.regions.region_mask`), the part of
    the patch the wrinkle layer changes."""
    from faceedit.wrinkles.regions import keep_out_polygons, region_mask

    box = region_boxes(model)[region]
    x0, y0, x1, y1 = box.px(tile)
    shape = (int(np.ceil(y1)) + 2, int(np.ceil(x1)) + 2)
    w, (Y0, Y1, X0, X1) = region_mask(box, shape, tile, keep_out=keep_out_polygons(model))
    full = np.zeros(shape, np.float32)
    full[Y0:Y1, X0:X1] = w
    return cut_patch(full, box, tile)


def wrinkle_energy(patch: np.ndarray, region: str, mask: np.ndarray | None = None) -> float:
    """The region's wrinkle energy: the mean Gabor energy (all filters) of the patch's normalized
    contrast, weighted by ``mask`` (h,w) (e.g. :func:`patch_mask`; default uniform) -> a scalar
    >= 0 (larger = more and deeper wrinkles)."""
    return luminance_energy(luminance(patch), region, mask)


def luminance_energy(lum: np.ndarray, region: str, mask: np.ndarray | None = None) -> float:
    """:func:`wrinkle_energy` of a patch's luminance (h,w) float (0-255) -> a scalar >= 0."""
    bank = BANKS[region]
    e = gabor_energy(normalise_illumination(lum), bank).sum(0)
    if mask is None:
        return float(e.mean())
    w = np.asarray(mask, np.float32)
    return float((e * w).sum() / max(float(w.sum()), 1e-6))


__all__ = ["BANKS", "Bank", "TEXTURE_TILE", "cut_patch", "cut_patches", "face_patches", "face_texture", "feature_dim", "gabor_energy", "luminance", "luminance_energy",
           "normalise_illumination", "patch_features", "patch_mask", "pool", "wrinkle_energy"]
