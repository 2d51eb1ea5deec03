"""Expression synthesis (Hong et al. 2020, Sec. 2.2, Figure 8): the photo of the same person
with another expression.

No Qt.  In the photo's own pose the face is re-rendered with the new geometry (the fit's identity
kept exactly, the expression weights replaced) and the photo's own filled texture; the region
around the face (chin, neck, hair) follows through an image-plane mesh anchored on the face
outline and fixed on a crop around the face; pixels outside the changed region (where the
geometry moved, grown by a margin) stay the photo's, pixel for pixel, and the changed region is
Poisson-blended into the photo at its border.  Frontal synthesis is frontalization with the new
expression.  The steps, each its own function, join the frontalization's
(``faceedit.render``: ``texture_with_confidence`` -> ``symmetric_fill`` -> ``render_textured`` ->
``warp_background`` -> ``poisson_blend``):

- :func:`photo_texture`: the photo on the atlas, with the eyelid and lip texels that the photo
  shows inside the eye openings and the open mouth (eyeball and teeth colours) dropped before the
  fill, so a closing lid or lip never carries them;
- :func:`colour_mouth`: teeth, gums/tongue and the mouth socket coloured (from the photo's own
  teeth when its mouth was open, else a plausible palette at the photo's brightness) and shaded
  darker with depth into the mouth;
- :func:`render_expression`, :func:`changed_region`, :func:`blend_into_photo`.

A :class:`SynthesisCache` holds everything that depends on the photo and the fit only, so a
slider move re-renders the crop around the face only.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from faceedit.errors import Cancelled, ExpressionError, FrontalizeError

QUALITIES = ("full", "preview")
MOVE_PX = 0.3          # a point that moves less than this (photo px) has not moved
MARGIN = 0.03          # the changed region reaches this fraction of the face size beyond the moved pixels
CROP = 0.45            # the crop around the face (warp anchors fixed on its border): this fraction of the face size
POISSON_CELL_PX = 6.0  # full quality: the Poisson correction is solved on cells about this many px wide

# plausible mouth colours (RGB, at a skin brightness of SKIN_REFERENCE) where the photo shows none
TEETH_RGB = (226.0, 214.0, 190.0)
GUMS_TONGUE_RGB = (178.0, 92.0, 96.0)
SOCKET_RGB = (92.0, 38.0, 42.0)
SKIN_REFERENCE = 165.0      # luminance of the skin the palette is meant for
DEPTH_DARKEN = 0.22          # the mouth interior loses this share of its brightness per cm behind the front teeth
MIN_SHADE = 0.25


@dataclass
class SynthesisResult:
    """``image`` (H,W,3) uint8 (frontal: (size,size,3)); ``changed`` (H,W) bool: pixels that differ
    from the photo lie only inside it (frontal: all True); ``coverage`` (H,W) bool: the re-rendered
    face; ``cache`` to pass back for the next call; ``timings`` {step: ms}; ``warnings``."""

    image: np.ndarray
    changed: np.ndarray
    coverage: np.ndarray
    cache: "SynthesisCache"
    timings: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


@dataclass(eq=False)
class SynthesisCache:
    """What depends on the photo and the fit only (built by the first :func:`synthesize` call,
    reused while only the weights change; a call with another photo or fit rebuilds it).

    ``parts`` the atlas at the photo's scale (``faceedit.render.frontalize.FrontalParts``);
    ``texture`` its FilledTexture (mouth coloured, lids cleaned); ``v_fit`` (N,3) cm the photo's
    geometry, ``xy_fit`` (N,2) its projection; ``crop`` (x0, y0, x1, y1) px the area that may
    change; ``photo_crop`` the photo there; ``old_triangle`` (h,w) the atlas triangle the photo's
    geometry shows at each crop pixel (-1); ``face_px`` the face size in px; ``teeth_from_photo``;
    ``frontal`` {size: FilledTexture} of the frontal atlas."""

    key: tuple
    model_id: int
    parts: object
    texture: object
    v_id: np.ndarray
    v_fit: np.ndarray
    xy_fit: np.ndarray
    crop: tuple[int, int, int, int]
    photo_crop: np.ndarray
    old_triangle: np.ndarray
    face_px: float
    teeth_from_photo: bool
    frontal: dict = field(default_factory=dict)
    hooked: tuple | None = None  # (hook, expression bytes, texture): the last texture_hook result
    build_ms: float = 0.0

    def matches(self, model, key: tuple) -> bool:
        return self.model_id == id(model) and self.key == key


def _fingerprint(photo: np.ndarray, fit) -> tuple:
    """A cheap key of (photo, fit): the photo's shape and a sparse sample of it, the fit's weights and pose."""
    h = hashlib.blake2b(digest_size=16)
    h.update(np.ascontiguousarray(photo[::7, ::7]).tobytes())
    for a in (fit.identity, fit.expression, fit.target_landmarks, fit.pose.rotation, fit.pose.translation):
        h.update(np.ascontiguousarray(np.asarray(a, np.float64)).tobytes())
    h.update(np.float64(fit.pose.scale).tobytes())
    return (photo.shape, h.hexdigest())


def check_synthesis_inputs(photo, model, fit, expression, size: int, frontal: bool, quality: str) -> tuple[np.ndarray, list[str]]:
    """Raise ExpressionError for input that cannot be synthesized -> (expression (K,) float64, warnings)."""
    from faceedit.render.frontalize import MAX_YAW, check_inputs

    if quality not in QUALITIES:
        raise ExpressionError(f"unknown synthesis quality {quality!r}: use one of {', '.join(QUALITIES)}")
    try:
        warnings = check_inputs(photo, model, fit, size if frontal else 512, "photo")
    except FrontalizeError as exc:
        if frontal or abs(float(fit.pose.yaw)) <= MAX_YAW:  # only the yaw limit is frontal's own
            raise ExpressionError(str(exc)) from None
        warnings = []
    if not frontal:
        warnings = []  # the photo's own pose hides nothing new: the frontal warnings do not apply
    e = np.asarray(expression, np.float64)
    if e.ndim != 1 or e.shape[0] != model.n_expression:
        raise ExpressionError(
            f"{e.size} expression weights given for a model with {model.n_expression} expression shapes")
    if not np.all(np.isfinite(e)):
        raise ExpressionError("the expression weights must be finite numbers (got NaN or infinity)")
    if e.min() < -1e-6 or e.max() > 1 + 1e-6:
        raise ExpressionError(f"expression weights lie in [0, 1]; got {e.min():.3g} to {e.max():.3g}")
    return np.clip(e, 0.0, 1.0), warnings


def _vertices(model, v_id: np.ndarray | None, identity, expression: np.ndarray) -> np.ndarray:
    """The mesh (N,3) cm with ``expression``: the identity's vertices ``v_id`` plus the expression
    deltas (the linear model), else the model's own evaluation (e.g. a multilinear model)."""
    from faceedit.model.face_model import FaceModel

    if v_id is None or not isinstance(model, FaceModel):
        return model.vertices(identity, expression)
    nz = np.flatnonzero(expression)
    if nz.size == 0:
        return v_id
    return v_id + np.tensordot(expression[nz].astype(np.float32), model.expression_basis[nz], axes=1)


def _polygon_mask(shape: tuple[int, int], polygons: list[np.ndarray]) -> np.ndarray:
    import cv2

    mask = np.zeros(shape, np.uint8)
    for p in polygons:
        cv2.fillPoly(mask, [np.rint(np.asarray(p) * 4).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=2)
    return mask.astype(bool)


def open_mouth_area(landmarks: np.ndarray) -> float:
    """Area (px^2) of the inner-lip polygon (iBUG 60-67): 0 for a closed mouth."""
    p = np.asarray(landmarks, np.float64)[60:68]
    x, y = p[:, 0], p[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def texel_photo_points(atlas, vertices: np.ndarray, pose, texels: np.ndarray) -> np.ndarray:
    """Photo px (n,2) of the covered texels ``texels`` (indices into the atlas's covered-texel list)."""
    from faceedit.render.texture import camera_points, texel_columns

    xy, _ = camera_points(vertices, pose)
    (c0, c1, c2), (b0, b1, b2) = texel_columns(atlas)
    c0, c1, c2, b0, b1, b2 = (a[texels] for a in (c0, c1, c2, b0, b1, b2))
    return xy[c0] * b0[:, None] + xy[c1] * b1[:, None] + xy[c2] * b2[:, None]


def photo_texture(photo: np.ndarray, model, fit, vertices: np.ndarray, parts):
    """The photo projected on the atlas (``texture_with_confidence``), with the skin texels that the
    photo shows inside the eye openings (iBUG 36-41, 42-47) or inside an open mouth (60-67) marked
    unseen (they show eyeball or teeth colours, which a closing lid or lip must not carry) ->
    ProjectedTexture (before the fill)."""
    from faceedit.render.texture import texture_with_confidence

    atlas = parts.atlas
    tex = texture_with_confidence(photo, vertices, fit.pose, atlas, occluders=parts.occluders)
    lm = np.asarray(fit.target_landmarks, np.float64)
    polygons = [lm[36:42], lm[42:48]]
    if open_mouth_area(lm) > 1.0:
        polygons.append(lm[60:68])
    sk = parts.atlas.part_slice("skin")
    tri = atlas.texel_triangle
    skin_texels = np.flatnonzero((tri >= sk.start) & (tri < sk.stop))
    flat = atlas.texel_index[skin_texels]
    seen = tex.visible.reshape(-1)[flat]
    skin_texels, flat = skin_texels[seen], flat[seen]
    pts = texel_photo_points(atlas, vertices, fit.pose, skin_texels)
    h, w = photo.shape[:2]
    mask = _polygon_mask((h, w), polygons)
    px = np.clip(np.rint(pts).astype(np.int64), 0, [w - 1, h - 1])
    inside = flat[mask[px[:, 1], px[:, 0]]]
    tex.visible.reshape(-1)[inside] = False
    tex.confidence.reshape(-1)[inside] = 0.0
    tex.image.reshape(-1, 3)[inside] = 0
    return tex


def _luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114


def colour_mouth(filled, tex, model, fit, teeth_from_photo: bool | None = None) -> bool:
    """Colour the mouth interior of ``filled`` (FilledTexture of an atlas, in place): teeth, gums and
    tongue, mouth socket, each the photo's colour where the photo saw it through an open mouth (and
    the median of those for the rest of the part), else a plausible colour at the brightness of the
    photo's skin; shaded darker with depth behind the front teeth.  -> whether the photo's own teeth
    were used."""
    from faceedit.render.texture import texel_columns

    atlas = filled.layout
    tri = atlas.texel_triangle
    sl = atlas.part_slice("mouth")
    texels = np.flatnonzero((tri >= sl.start) & (tri < sl.stop))
    if texels.size == 0:
        return False
    flat = atlas.texel_index[texels]
    first = atlas.texel_corners[texels]  # (n,3) vertex ids
    masks = model.vertex_masks
    teeth = masks["teeth"][first].sum(1) >= 2 if "teeth" in masks else np.zeros(texels.size, bool)
    gums = ~teeth & (masks["gums_tongue"][first].sum(1) >= 2 if "gums_tongue" in masks else False)
    socket = ~teeth & ~gums
    # brightness of the photo's skin (seen skin texels)
    sk = atlas.part_slice("skin")
    skin_flat = atlas.texel_index[(tri >= sk.start) & (tri < sk.stop)]
    img = filled.image.reshape(-1, 3)
    seen_skin = skin_flat[tex.visible.reshape(-1)[skin_flat]]
    skin_lum = float(np.median(_luminance(img[seen_skin].astype(np.float32)))) if seen_skin.size else SKIN_REFERENCE
    light = float(np.clip(skin_lum / SKIN_REFERENCE, 0.35, 1.3))
    seen = tex.visible.reshape(-1)[flat]
    mouth_open = open_mouth_area(fit.target_landmarks) > 1.0
    if teeth_from_photo is None:
        teeth_from_photo = bool(mouth_open and teeth.any() and seen[teeth].mean() > 0.02 and seen[teeth].sum() >= 20)
    # depth behind the front teeth (the person's neutral mouth, cm) -> shade
    v0 = model.vertices(fit.identity, None)
    (c0, c1, c2), (b0, b1, b2) = texel_columns(atlas)
    z = v0[:, 2]
    tz = z[c0[texels]] * b0[texels] + z[c1[texels]] * b1[texels] + z[c2[texels]] * b2[texels]
    front = float(np.max(z[masks["teeth"]])) if "teeth" in masks and masks["teeth"].any() else float(tz.max())
    shade = np.clip(1.0 - DEPTH_DARKEN * np.maximum(front - tz, 0.0), MIN_SHADE, 1.0)[:, None]
    colours = np.zeros((texels.size, 3), np.float32)
    for part, base in ((teeth, TEETH_RGB), (gums, GUMS_TONGUE_RGB), (socket, SOCKET_RGB)):
        if not part.any():
            continue
        rgb = np.asarray(base, np.float32) * light
        own = part & seen
        if teeth_from_photo and own.sum() >= 20:
            px = img[flat[own]].astype(np.float32)
            lum = _luminance(px)
            bright = px[lum >= np.median(lum)]  # the lit half (gaps between teeth are dark)
            rgb = np.median(bright, axis=0) / max(float(shade[own].mean()), MIN_SHADE)
        colours[part] = rgb
    out = np.clip(colours * shade, 0, 255)
    keep = seen & teeth_from_photo  # the photo's own pixels of its visible teeth and tongue
    img[flat[~keep]] = (out[~keep] + 0.5).astype(np.uint8)
    return bool(teeth_from_photo)


def build_texture(photo: np.ndarray, model, fit, vertices: np.ndarray, parts):
    """The filled atlas texture the synthesis draws: :func:`photo_texture` -> ``symmetric_fill`` ->
    :func:`colour_mouth` -> (FilledTexture, teeth_from_photo)."""
    from faceedit.render.fill import symmetric_fill

    tex = photo_texture(photo, model, fit, vertices, parts)
    filled = symmetric_fill(tex, parts.atlas.mirror)
    used = colour_mouth(filled, tex, model, fit)
    return filled, used


def build_cache(photo: np.ndarray, model, fit, key: tuple | None = None) -> SynthesisCache:
    """Everything of the synthesis in the photo's pose that depends on the photo and the fit only."""
    from faceedit.render.frontalize import frontal_parts, skin_tile_for
    from faceedit.render.renderer import render_textured
    from faceedit.render.texture import camera_points

    t0 = time.perf_counter()
    face_px = 16.0 * float(fit.pose.scale)
    parts = frontal_parts(model, skin_tile_for(face_px))
    atlas = parts.atlas
    v_id = model.vertices(fit.identity, None)
    v_fit = _vertices(model, v_id, fit.identity, np.asarray(fit.expression, np.float64))
    filled, teeth = build_texture(photo, model, fit, v_fit, parts)
    xy, z = camera_points(v_fit, fit.pose)
    h, w = photo.shape[:2]
    drawn = atlas.triangles[parts.draw].reshape(-1)
    lo, hi = xy[drawn].min(0), xy[drawn].max(0)
    size = float(max(hi - lo))
    pad = CROP * size
    x0, y0 = int(max(0, np.floor(lo[0] - pad))), int(max(0, np.floor(lo[1] - pad)))
    x1, y1 = int(min(w, np.ceil(hi[0] + pad) + 1)), int(min(h, np.ceil(hi[1] + pad) + 1))
    if x1 - x0 < 8 or y1 - y0 < 8:
        raise ExpressionError("the fitted face lies outside the photo: fit this photo again")
    off = np.array([x0, y0], np.float64)
    cull = _cull(parts, v_fit, fit, xy)
    r = render_textured(xy - off, z, atlas.triangles, atlas.corner_px, filled.image, (y1 - y0, x1 - x0), cull=cull)
    return SynthesisCache(key=key if key is not None else _fingerprint(photo, fit), model_id=id(model), parts=parts,
                          texture=filled, v_id=v_id, v_fit=v_fit, xy_fit=xy, crop=(x0, y0, x1, y1),
                          photo_crop=np.ascontiguousarray(photo[y0:y1, x0:x1]), old_triangle=r.triangle,
                          face_px=size, teeth_from_photo=teeth, build_ms=(time.perf_counter() - t0) * 1000.0)


def _cull(parts, vertices: np.ndarray, fit, xy: np.ndarray) -> np.ndarray:
    """(F,) bool atlas triangles not drawn in the photo's pose: the head/neck (not re-rendered),
    triangles facing away, eyeball and mouth interior outside the eye and lip openings."""
    from faceedit.render.frontalize import hidden_interior
    from faceedit.render.texture import facing_cosine

    view = np.asarray(fit.pose.rotation, np.float64)[2].astype(np.float32)
    toward = facing_cosine(np.asarray(vertices, np.float32), parts.atlas.triangles, view, normalize=False)
    return ~parts.draw | (toward <= 0) | hidden_interior(parts, xy, np.asarray(fit.landmark_vertices, np.int64))


def render_expression(cache: SynthesisCache, model, fit, expression: np.ndarray, texture):
    """The face with ``expression`` re-rendered in the photo's pose over the crop -> (Render in crop
    coordinates, xy (N,2) photo px of the new mesh)."""
    from faceedit.render.renderer import render_textured
    from faceedit.render.texture import camera_points

    v = _vertices(model, cache.v_id, fit.identity, expression)
    xy, z = camera_points(v, fit.pose)
    x0, y0, x1, y1 = cache.crop
    atlas = cache.parts.atlas
    cull = _cull(cache.parts, v, fit, xy)
    r = render_textured(xy - np.array([x0, y0], np.float64), z, atlas.triangles, atlas.corner_px, texture.image,
                        (y1 - y0, x1 - x0), cull=cull)
    return r, xy


def warp_surroundings(cache: SynthesisCache, xy: np.ndarray) -> tuple[np.ndarray, bool]:
    """The photo's crop warped so the face outline follows the new mesh (``xy`` (N,2) photo px), the
    crop's border fixed -> ((h,w,3) uint8, whether anything moved)."""
    from faceedit.render.background import warp_background

    ol = cache.parts.outline
    src, dst = cache.xy_fit[ol], xy[ol]
    if float(np.max(np.linalg.norm(dst - src, axis=1))) < MOVE_PX:
        return cache.photo_crop, False
    x0, y0, x1, y1 = cache.crop
    off = np.array([x0, y0], np.float64)
    per_side = max(4, int(max(x1 - x0, y1 - y0) // 48))
    back = warp_background(cache.photo_crop, src - off, dst - off, (y1 - y0, x1 - x0), per_side=per_side, border="fixed")
    return back, True


def changed_region(cache: SynthesisCache, render, xy: np.ndarray, background_moved: bool, back: np.ndarray) -> np.ndarray:
    """(h,w) bool crop pixels that may differ from the photo: those whose triangle has a vertex that moved
    (in the new render or the photo's), plus where the surroundings moved, grown by ``MARGIN`` of the
    face size (the Poisson blend's border lies in unmoved pixels)."""
    import cv2

    moved_v = np.linalg.norm(xy - cache.xy_fit, axis=1) > MOVE_PX
    moved_t = moved_v[cache.parts.atlas.triangles].any(1)
    core = (render.triangle >= 0) & moved_t[np.maximum(render.triangle, 0)]
    old = cache.old_triangle
    core |= (old >= 0) & moved_t[np.maximum(old, 0)]
    if background_moved:
        core |= np.any(back != cache.photo_crop, axis=2) & ~render.coverage
    if not core.any():
        return core
    r = max(2, int(round(MARGIN * cache.face_px)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    region = cv2.dilate(core.astype(np.uint8), kernel).astype(bool)
    region[0, :] = region[-1, :] = region[:, 0] = region[:, -1] = False  # the crop border keeps the photo
    return region


def blend_into_photo(cache: SynthesisCache, synth: np.ndarray, region: np.ndarray, quality: str) -> np.ndarray:
    """The crop with ``region`` replaced by ``synth`` (h,w,3) uint8: Poisson-blended at the region's
    border (full quality), or feathered over the margin (preview) -> (h,w,3) uint8."""
    import cv2

    from faceedit.render.poisson import poisson_blend

    photo = cache.photo_crop
    if not region.any():
        return photo
    if quality == "full":
        factor = max(1, int(round(cache.face_px / 16.0 / POISSON_CELL_PX)))
        out = poisson_blend(photo, synth, region, factor=factor)
        blended = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    else:
        r = max(2.0, MARGIN * cache.face_px)
        a = np.clip(cv2.distanceTransform(region.astype(np.uint8), cv2.DIST_L2, 3) / r, 0.0, 1.0)[:, :, None]
        blended = np.clip(synth * a + photo * (1.0 - a) + 0.5, 0, 255).astype(np.uint8)
    return np.where(region[:, :, None], blended, photo)


def _hooked_texture(cache, base, texture_hook, model, fit, expression, atlas):
    if texture_hook is None:
        return base
    key = (id(texture_hook), id(base), expression.tobytes())
    if cache.hooked is not None and cache.hooked[0] == key:
        return cache.hooked[1]
    ctx = {"model": model, "fit": fit, "expression": expression.copy(),
           "source_expression": np.asarray(fit.expression, np.float64).copy(), "atlas": atlas}
    out = texture_hook(base, ctx)
    img = getattr(out, "image", None)
    if img is None or np.asarray(img).shape != base.image.shape or np.asarray(img).dtype != np.uint8:
        raise ExpressionError("the texture hook returned no texture of the atlas's size (a broken plug-in?)")
    cache.hooked = (key, out)
    return out


def synthesize(photo: np.ndarray, model, fit, expression: np.ndarray, *, frontal: bool = False, size: int = 512,
               cache: SynthesisCache | None = None, quality: str = "full",
               texture_hook: Callable | None = None, cancel: Callable[[], bool] | None = None) -> SynthesisResult:
    """The photo with the fitted face's expression replaced by ``expression`` (K,) in [0, 1].

    ``photo`` (H,W,3) uint8 the photo ``fit`` (a FitResult of ``model``) was made on.  In the photo's
    pose (default) -> (H,W,3), unchanged outside ``changed``; ``frontal``: the frontalized face with the
    expression on the warped photo -> (size,size,3).  ``cache``: the result's cache of an earlier call
    (rebuilt when the photo or fit differ).  ``quality`` "full" (Poisson blend) or "preview" (feathered
    edge, for a slider drag).  ``texture_hook(texture, context) -> texture``: changes the filled atlas
    texture (e.g. wrinkles); context {"model", "fit", "expression", "source_expression", "atlas"}.
    ``cancel()`` polled between steps (raises Cancelled).  ExpressionError for a fit of another model or
    of another image size, weights of the wrong length or outside [0, 1], an unknown quality.
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    def step(name):
        nonlocal t0
        t = time.perf_counter()
        timings[name] = timings.get(name, 0.0) + (t - t0) * 1000.0
        t0 = t
        if cancel is not None and cancel():
            raise Cancelled("expression synthesis cancelled")

    photo = np.asarray(photo)
    e, warnings = check_synthesis_inputs(photo, model, fit, expression, size, frontal, quality)
    key = _fingerprint(photo, fit)
    if cache is None or not cache.matches(model, key):
        cache = build_cache(photo, model, fit, key)
    step("cache")
    if frontal:
        return _synthesize_frontal(photo, model, fit, e, size, cache, texture_hook, cancel, timings, warnings)
    texture = _hooked_texture(cache, cache.texture, texture_hook, model, fit, e, cache.parts.atlas)
    step("texture")
    r, xy = render_expression(cache, model, fit, e, texture)
    step("render")
    back, moved = warp_surroundings(cache, xy)
    step("warp")
    from faceedit.render.frontalize import composite

    region = changed_region(cache, r, xy, moved, back)
    synth = composite(r.image, r.coverage, back)
    step("composite")
    crop = blend_into_photo(cache, synth, region, quality)
    step("blend")
    h, w = photo.shape[:2]
    x0, y0, x1, y1 = cache.crop
    image = photo.copy()
    image[y0:y1, x0:x1] = crop
    changed = np.zeros((h, w), bool)
    changed[y0:y1, x0:x1] = region
    coverage = np.zeros((h, w), bool)
    coverage[y0:y1, x0:x1] = r.coverage
    step("paste")
    return SynthesisResult(image=image, changed=changed, coverage=coverage, cache=cache, timings=timings, warnings=warnings)


def _synthesize_frontal(photo, model, fit, e, size, cache, texture_hook, cancel, timings, warnings) -> SynthesisResult:
    """Frontalize with the expression ``e`` on the warped photo (the paper's Figure 8 / Table 2 pipeline)."""
    from faceedit.render.frontalize import canonical_face_px, frontal_parts, frontalize, skin_tile_for

    t0 = time.perf_counter()
    parts = frontal_parts(model, skin_tile_for(canonical_face_px(size)))
    hit = cache.frontal.get(parts.atlas.shape)
    if hit is None or hit[0] is not parts.atlas:
        hit = (parts.atlas, build_texture(photo, model, fit, cache.v_fit, parts)[0])
        cache.frontal[parts.atlas.shape] = hit
    texture = _hooked_texture(cache, hit[1], texture_hook, model, fit, e, parts.atlas)
    timings["texture"] = (time.perf_counter() - t0) * 1000.0
    fr = frontalize(photo, model, fit, size=size, background="photo", expression=e, texture=texture,
                    should_cancel=cancel)
    for k, v in fr.timings.items():
        timings["frontal_" + k] = v
    changed = np.ones(fr.image.shape[:2], bool)
    return SynthesisResult(image=fr.image, changed=changed, coverage=fr.coverage, cache=cache, timings=timings,
                           warnings=warnings + fr.warnings)


__all__ = ["QUALITIES", "SynthesisCache", "SynthesisResult", "build_cache", "build_texture", "changed_region",
           "colour_mouth", "photo_texture", "render_expression", "synthesize", "warp_surroundings"]
