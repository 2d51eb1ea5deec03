"""Symmetric fill of a projected texture: texels the photo saw badly take their mirror texel's
colour, Poisson-blended into the seen texture; texels neither side saw are filled smoothly.

No Qt.  Input: a :class:`~faceedit.render.texture.ProjectedTexture` with ``confidence`` and the
atlas's mirror map (:func:`faceedit.render.atlas.mirror_map`).  A texel uses its mirror when
its own confidence is below ``keep`` and the mirror's is higher by ``margin``.  The mirror
colours keep their gradients but take the seen side's colour at the seam (gradient-domain
blend, :func:`faceedit.render.poisson.poisson_blend`), so a skin-tone or lighting difference
between the two halves fades across the filled area instead of showing as a half-face.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from faceedit.render.kernels import native
from faceedit.render.poisson import poisson_blend

PHOTO, MIRROR, SMOOTH = 0, 1, 2  # FilledTexture.source codes
KEEP = 0.5     # own confidence at or above which a texel keeps its photo colour
MARGIN = 0.1   # the mirror must be this much more confident to replace a texel
POISSON_CELLS = 128  # the Poisson correction is solved on a grid about this many cells high
#: how that grid's correction is solved (faceedit.render.poisson.poisson_blend's ``solver``): "cascade"
#: (coarse-to-fine SOR, ~2x faster than the sparse LU and within a fraction of a grey level of it
#: where the filled texels meet the seen ones; tests/test_poisson_solver.py) or "direct"
POISSON_SOLVER = "cascade"


@dataclass
class FilledTexture:
    """``image`` (H,W,3) uint8 the filled texture; ``source`` (H,W) uint8 where each texel came
    from (PHOTO, MIRROR, SMOOTH; 255 outside the covered texels); ``confidence`` (H,W) float32
    of the photo; ``covered`` (H,W) bool; ``layout`` the texture's layout (or atlas);
    ``plain``: its PHOTO texels are the photo's plain projection (nothing painted on them since), so a
    renderer may sample the photo itself there instead (``faceedit.render.frontalize``'s
    ``sample_photo``); set by whoever made it so (frontalize does for its own textures), with
    ``photo_xy`` (N,2) px the mesh's vertices in the photo it was projected from (or None)."""

    image: np.ndarray
    source: np.ndarray
    confidence: np.ndarray
    covered: np.ndarray
    layout: object
    plain: bool = False
    photo_xy: np.ndarray | None = None

    def strip_uv(self, uv: np.ndarray) -> np.ndarray:
        return self.layout.strip_uv(uv)

    @property
    def visible(self) -> np.ndarray:
        return self.source == PHOTO

    def fraction(self, code: int) -> float:
        """Share of covered texels whose colour came from ``code``."""
        c = int(self.covered.sum())
        return float((self.source == code).sum()) / c if c else 0.0


def sample_mirror(image: np.ndarray, weight: np.ndarray, mirror: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Look up every texel's mirror texel: ``image`` (H,W,C) and ``weight`` (H,W) float at the
    ``mirror`` (H,W,2) px positions (bilinear, normalised by ``weight`` so unseen texels do not
    bleed in) -> (colours (H,W,C) float32, mirror weight (H,W) float32; 0 where no mirror)."""
    import cv2

    k = native()
    if k is not None and image.ndim == 3:
        h, w, c = image.shape
        colours = np.empty((h, w, c), np.float32)
        mw = np.empty((h, w), np.float32)
        k.sample_mirror(np.ascontiguousarray(image, np.float32), np.ascontiguousarray(weight, np.float32),
                        np.ascontiguousarray(mirror, np.float32), h, w, c, colours, mw)
        return colours, mw
    mx = np.ascontiguousarray(mirror[:, :, 0])
    my = np.ascontiguousarray(mirror[:, :, 1])
    none = mx < 0
    mx = np.where(none, -10.0, mx).astype(np.float32)
    my = np.where(none, -10.0, my).astype(np.float32)
    wgt = np.asarray(weight, np.float32)
    c = image.shape[2]
    stack = np.empty(wgt.shape + (c + 1,), np.float32)  # colour * seen, seen: one remap
    seen = (wgt > 0).astype(np.float32)
    np.multiply(image, seen[:, :, None], out=stack[:, :, :c], casting="unsafe")
    stack[:, :, c] = seen
    # (OpenCV's remap has fast paths for 1-4 channels: 4 + 1 is ~3x faster than one 5-channel map)
    out = cv2.remap(stack, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    mwgt = cv2.remap(wgt, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    den = out[:, :, c]
    inv = 1.0 / np.maximum(den, 1e-6)
    colours = out[:, :, :c] * inv[:, :, None]
    mw = np.where(den > 0.5, mwgt * inv, 0.0).astype(np.float32)
    return colours, mw


def symmetric_fill(texture, mirror: np.ndarray, keep: float = KEEP, margin: float = MARGIN,
                   blend: bool = True, factor: int | None = None, solver: str | None = None) -> FilledTexture:
    """Fill ``texture`` (ProjectedTexture with ``confidence``) from the mirror side.

    ``mirror`` (H,W,2) the mirror texel of each texel (atlas px, -1 where none).  ``blend``:
    Poisson-blend the mirror colours into the seen ones (False: paste them, for comparison).
    ``factor``: coarsening of the Poisson correction (default: texture height / ``POISSON_CELLS``).
    ``solver``: how that correction is solved (default :data:`POISSON_SOLVER`; "direct": the exact
    sparse LU).
    """
    from faceedit.render.texture import _fill_from_visible

    conf = texture.confidence if texture.confidence is not None else texture.visible.astype(np.float32)
    covered = texture.covered
    k = native()
    if k is not None and texture.image.ndim == 3 and texture.image.shape[2] == 3:
        # the same classes and guidance in one compiled pass
        h, w = covered.shape
        img = np.empty((h, w, 3), np.float32)
        guide = np.empty((h, w, 3), np.float32)
        guide8 = np.empty((h, w, 3), np.uint8)
        source = np.empty((h, w), np.uint8)
        region = np.empty((h, w), bool)
        have = np.empty((h, w), bool)
        conf = np.ascontiguousarray(conf, np.float32)
        any_region, any_seen = k.fill_prepare(np.ascontiguousarray(texture.image, np.uint8), conf,
                                              np.ascontiguousarray(covered, bool), np.ascontiguousarray(mirror, np.float32),
                                              h, w, float(keep), float(margin), img, guide, guide8, source, region, have)
        _fill_from_visible(guide8, have, float_copy=guide)  # the guidance's floats get the same fill
        return _blend_filled(img, guide, guide8, region, covered, source, conf, texture.layout,
                             blend and any_region and any_seen, factor, solver)
    img = texture.image.astype(np.float32)
    mcol, mconf = sample_mirror(img, conf, mirror)
    use_mirror = covered & (conf < keep) & (mconf > conf + margin)
    seen = covered & (conf > 0) & ~use_mirror
    smooth = covered & ~seen & ~use_mirror
    source = np.full(covered.shape, 255, np.uint8)
    source[seen] = PHOTO
    source[use_mirror] = MIRROR
    source[smooth] = SMOOTH
    # the guidance: the mirror colours wherever the mirror was seen (so the seam condition
    # compares the photo with the mirror colour on the seen side), the photo where only it was,
    # and a smooth fill from both where neither was
    has_mirror = mconf > 0
    guide = img.copy()
    np.copyto(guide, mcol, where=has_mirror[:, :, None])
    guide8 = np.clip(guide + 0.5, 0, 255).astype(np.uint8)
    _fill_from_visible(guide8, has_mirror | (covered & (conf > 0)))  # also pads beyond the charts
    np.copyto(guide, guide8, where=~(has_mirror | (covered & (conf > 0)))[:, :, None])
    region = use_mirror | smooth
    return _blend_filled(img, guide, guide8, region, covered, source, conf, texture.layout,
                         blend and region.any() and seen.any(), factor, solver)


def _blend_filled(img, guide, guide8, region, covered, source, conf, layout, blend: bool, factor,
                  solver: str | None = None) -> FilledTexture:
    """The second half of :func:`symmetric_fill`: the guidance Poisson-blended into the photo's
    colours on ``region`` (or pasted when not ``blend``), the guidance bytes outside the charts."""
    if blend:
        f = factor if factor is not None else max(1, covered.shape[0] // POISSON_CELLS)
        out = poisson_blend(img, guide, region, covered, f, solver=solver or POISSON_SOLVER,
                            overwrite_target=True)  # img is this fill's own float copy
    else:
        out = np.where(region[:, :, None], guide, img)
    k = native()
    if k is not None and out.ndim == 3 and out.dtype == np.float32 and out.flags.c_contiguous and guide8.flags.c_contiguous:
        image = np.empty(guide8.shape, np.uint8)  # the same bytes in one compiled pass
        k.texture_bytes(out, np.ascontiguousarray(covered, bool), guide8, covered.size, out.shape[2], image)
    else:
        image = np.clip(out + 0.5, 0, 255).astype(np.uint8)
        np.copyto(image, guide8, where=~covered[:, :, None])
    return FilledTexture(image=image, source=source, confidence=conf, covered=covered, layout=layout)


#: the z-buffer scale of the interior's per-vertex visibility (px per cm of the face; only the mouth
#: socket's colours come from it): chosen on London 001_neutral (32 px/cm: 0.9 % of the visible
#: vertices differ from a full-resolution buffer, 143 instead of 729 ms at load ~10; at 8 px/cm 1.7 %,
#: and 6 % on breakingbad); checked on 002_smiling: 2.0 % (tests/test_frontalize_parts.py)
INTERIOR_ZBUFFER_PX_PER_CM = 16.0


def filled_skin_and_interior(photo: np.ndarray, vertices: np.ndarray, pose, atlas, interior: np.ndarray,
                             occluders: np.ndarray | None = None):
    """What the editor's 3D view and the mesh exports show: the photo projected onto the atlas
    (``faceedit.render.atlas``, skin tiles 0-1), symmetrically filled and Poisson-blended ->
    (skin ``ProjectedTexture`` (the atlas's skin part, filled), per-vertex colours (N,3) uint8 of
    the ``interior`` triangles (F',3): eyeballs and teeth/gums from the filled atlas, the rest
    (mouth socket) from the photo)."""
    from faceedit.fit._blas import single_threaded_blas

    with single_threaded_blas():  # see faceedit.render.frontalize.frontalize
        return _filled_skin_and_interior(photo, vertices, pose, atlas, interior, occluders)


def _filled_skin_and_interior(photo, vertices, pose, atlas, interior, occluders):
    from faceedit.render.texture import ProjectedTexture, texture_with_confidence, vertex_colors

    tex = texture_with_confidence(photo, vertices, pose, atlas, occluders=occluders)
    filled = symmetric_fill(tex, atlas.mirror)
    skin = atlas.part("skin")
    crop = lambda a: np.ascontiguousarray(atlas.crop(a, "skin"))  # noqa: E731
    skin_tex = ProjectedTexture(image=crop(filled.image), visible=crop(filled.source == PHOTO),
                                covered=crop(filled.covered), layout=skin.layout, confidence=crop(filled.confidence))
    colors, _ = vertex_colors(photo, vertices, interior, pose, occluders=occluders,
                              zbuffer_px_per_cm=INTERIOR_ZBUFFER_PX_PER_CM)
    h, w = atlas.shape
    for name in ("eyes", "mouth"):
        sl = atlas.part_slice(name)
        ids = atlas.triangles[sl].reshape(-1)
        px = np.rint(atlas.corner_px[sl].reshape(-1, 2)).astype(np.int64)
        px[:, 0] = np.clip(px[:, 0], 0, w - 1)
        px[:, 1] = np.clip(px[:, 1], 0, h - 1)
        colors[ids] = filled.image[px[:, 1], px[:, 0]]
    return skin_tex, colors
