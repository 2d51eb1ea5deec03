"""Expression synthesis (Hong et al. 2020, Sec. 2.2, Figure 8): the photo of the same person
with another expression.

No Qt.  In the photo's own pose the face is re-rendered with the new geometry (the fit's identity
kept exactly, the expression weights replaced but for the fitted weights that the fitter also gives
neutral faces, :func:`kept_expression`) and the photo's own pixels where it saw each surface point
(:func:`sample_photo`; the filled atlas texture elsewhere); the region
around the face (chin, neck, hair) follows through an image-plane mesh anchored on the face
outline and fixed on the border of a box around what moved; pixels outside the changed region (where the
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
slider move re-renders only the box around the vertices that moved.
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
POISSON_CELLS = 32.0   # full quality: the Poisson correction is solved on a grid about this many cells across the face
ANCHOR_CELLS = 40.0    # the image-plane mesh has about this many anchors across the face
PREVIEW_ANCHOR_CELLS = 20.0  # ... and in the preview (its Delaunay triangulation was a third of the preview's time)
LID_STRETCH = (1.4, 2.6)  # an eyelid triangle stretched this much (area) fades from its photo texture to lid skin
UNSEEN_COS = 0.08      # skin the photo saw at a cosine below this (edge-on, from behind) is not re-rendered
PREVIEW_SCALE = 0.5    # the preview renders at this scale at most ...
PARALLEL_WARP = True   # the surroundings' warp runs in a second thread beside the render (the same pixels)
PREVIEW_FACE_PX = 160.0  # ... and smaller for large faces: the face about this many px across (:func:`preview_scale`)
FEATHER_PX = 1.5       # the re-rendered face fades into its warped surroundings over this many px
BAND_MOVE = 0.3        # a lid/lip margin over the open eye/mouth is drawn once it moved this share of the opening
MOUTH_GROW = 0.03      # the photo's open mouth (iBUG 60-67) grown by this share of its width: dlib's inner-lip points sit on the teeth
MOUTH_GROW_GAP = (0.04, 0.08)  # ... not for an inner-lip gap below [0] of the mouth width (London neutrals: <= 0.036), fully from [1]
CLOSED_MOUTH_GAP = 0.02  # a photo's inner-lip gap below this share of the mouth width is a closed mouth: no lip band over it
DIRECT_SAMPLING = True  # surface points the photo saw take the photo's pixel where they were (not the atlas's copy)
LIP_BAND_HARMONIC = True  # the lip band's texels (teeth in the photo) filled harmonically from the lips around (:func:`fill_lip_band`)
NEUTRAL_BASELINE: dict | None = None  # {shape: level} the fitter gives neutral faces; None: resources/neutral-baseline.json
LIP_CLOSE_CM = (0.05, 0.25)  # a target whose own inner-lip gap is up to [0] cm gets the kept weights' lip gap closed, fading out by [1]
LIP_SEAL_CM = -0.02  # ... and, closing a photo's parted lips, the identity's own gap too: the inner lips meet (this far past)
KEEP_PX = (0.4, 1.2)   # direct pixels whose surface point moved less than [0] px show the photo's own pixel, fading to the move by [1]
GAP_LIGHT = (0.04, 0.16)  # mouth interior seen through a lip gap of this share of the mouth width (and less) is dark
GAP_MIN_SHADE = 0.2       # ... down to this share of its brightness (little light enters a nearly closed mouth)

# plausible mouth colours (RGB, at a skin brightness of SKIN_REFERENCE) where the photo shows none
TEETH_RGB = (226.0, 214.0, 190.0)
GUMS_TONGUE_RGB = (178.0, 92.0, 96.0)
SOCKET_RGB = (92.0, 38.0, 42.0)
SKIN_REFERENCE = 185.0      # luminance of the lit skin the palette is meant for
SKIN_CHROMA = 40.0          # colour spread (max - min channel) of that skin: less in the photo, a greyer palette
DEPTH_DARKEN = 0.10          # the mouth interior loses this share of its brightness per cm behind the front teeth
MIN_SHADE = 0.45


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
    geometry (the texture's), ``xy_fit`` (N,2) the projection moves are measured from: its own, or with
    closed lips sealed (:func:`seal_closed_lips`; then ``xy_src`` is its own); ``photo`` (H,W,3) a copy of the photo;
    ``old_triangle`` (H,W) the atlas triangle the photo's geometry shows at each pixel (-1);
    ``face_px`` the face size in px (landmark extent); ``teeth_from_photo``;
    ``frontal`` {size: FilledTexture} of the frontal atlas."""

    key: tuple
    model_id: int
    parts: object
    texture: object
    v_id: np.ndarray
    v_fit: np.ndarray
    xy_fit: np.ndarray
    photo: np.ndarray
    old_triangle: np.ndarray
    face_px: float
    teeth_from_photo: bool
    frontal: dict = field(default_factory=dict)
    band: np.ndarray | None = None       # (F,) bool lid/lip margin triangles over the photo's open eyes/mouth
    band_move: np.ndarray | None = None  # (F,) px a band triangle must move before it is drawn
    band_mouth: np.ndarray | None = None  # (F,) bool the band triangles at the mouth (drawn all once the lips close)
    anchors: np.ndarray | None = None    # (K,) vertex ids the image-plane mesh follows (outline + face, ~uniform)
    preview_anchors: np.ndarray | None = None  # (K',) the preview's subset of them (:func:`coarse_anchors`)
    source_corners: np.ndarray | None = None   # (F,3,2) float64 ``xy_src`` of each atlas triangle's corners (direct sampling)
    xy_src: np.ndarray | None = None     # (N,2) where the photo showed each vertex, when not ``xy_fit`` (:func:`seal_closed_lips`)
    to_box = None  # (offset (2,), scale (2,)): photo px -> this view's px (a :class:`_BoxView`); None: the photo's
    lid: tuple | None = None             # (lid atlas rows (L,), lid_texture image) for stretched eyelids
    hidden: np.ndarray | None = None     # (F,) bool never drawn (skin the photo saw edge-on or from behind)
    hooked: tuple | None = None  # (hook, base texture, expression bytes, texture): the last texture_hook result
    direct: np.ndarray | None = None     # (F,) bool atlas triangles drawn from the photo where they were (:func:`direct_triangles`)
    delta: tuple | None = None           # (hooked texture, (Ht,Wt,3) int16 its change from ``texture``) for direct pixels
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


_BASELINE: dict = {}


def neutral_baseline(names) -> np.ndarray:
    """(K,) float64 over ``names``: the level each expression shape reaches in the fits of real
    neutral faces (``NEUTRAL_BASELINE``, else the shipped ``resources/neutral-baseline.json``, made by
    ``benchmarks/bench_synthesize.py baseline`` from the tuning half of the London set; zeros when it
    is missing).  The fitter explains part of a person's own face with expression shapes (e.g. a nose
    or jaw shape as noseSneer, jawForward, cheekPuff: the identity basis lacks it); taking those away
    changes who the person looks like."""
    table = NEUTRAL_BASELINE
    if table is None:
        table = _BASELINE.get("file")
        if table is None:
            import json

            from faceedit.paths import resources_dir

            try:
                table = json.loads((resources_dir() / "neutral-baseline.json").read_text())["weights"]
            except (OSError, ValueError, KeyError, TypeError):
                table = {}
            _BASELINE["file"] = table
    return np.array([float(table.get(n, 0.0)) for n in names], np.float64)


def kept_expression(model, fit, expression: np.ndarray) -> np.ndarray:
    """The weights the synthesis gives the mesh for the target ``expression`` (K,): each weight at
    least the fit's own up to the neutral baseline (:func:`neutral_baseline`), ``max(expression,
    min(fit.expression, baseline))``: what the fit put on the person's own face stays (neutralization
    then removes the expression, not the face; the photo's own weights are unchanged), and the lips
    closed by as much as those kept weights would part them beyond the target's (:func:`close_kept_lips`)."""
    e = np.asarray(expression, np.float64)
    return close_kept_lips(model, fit, e, np.maximum(e, kept_levels(model, fit)))


def kept_levels(model, fit) -> np.ndarray:
    """(K,) float64 the least weight the synthesis keeps of each shape: the fit's own, up to the neutral
    baseline (``min(fit.expression, neutral_baseline)``)."""
    return np.minimum(np.asarray(fit.expression, np.float64), neutral_baseline(model.expression_names))


HELD_MIN = 0.01  # held_weights: a target at least this far below the kept level is reported


def held_weights(model, fit, expression: np.ndarray) -> dict[str, float]:
    """The shapes whose target weight in ``expression`` (K,) lies below the level the synthesis keeps
    of the person's own face (:func:`kept_levels`) -> {name: the
    kept level}, largest first.  Below that level a weight changes only the lips' gap (:func:`close_kept_lips`), not
    the shape: the editor says so beside the result (lowering such a slider would otherwise seem to do
    nothing)."""
    e = np.asarray(expression, np.float64)
    base = kept_levels(model, fit)
    held = np.flatnonzero(base - e >= HELD_MIN)
    names = model.expression_names
    return {names[i]: float(base[i]) for i in held[np.argsort(-base[held], kind="stable")]}


_LIP_GAP: dict = {}
LIP_PAIRS = ((61, 67), (62, 66), (63, 65))  # iBUG inner-lip points above / below the mouth's gap


def _lip_pairs(landmark_vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lv = np.asarray(landmark_vertices, np.int64)
    return lv[[a for a, _ in LIP_PAIRS]], lv[[b for _, b in LIP_PAIRS]]


def lip_gap_rates(model, landmark_vertices: np.ndarray) -> np.ndarray:
    """(K,) cm per unit weight: how much each expression shape opens the inner lips (the mean vertical
    distance in model space of the ``LIP_PAIRS`` landmark vertices; mouthClose < 0 closes them)."""
    top, bottom = _lip_pairs(landmark_vertices)
    key = (id(model), top.tobytes(), bottom.tobytes())
    hit = _LIP_GAP.get(key)
    if hit is None:
        basis = model.expression_basis
        hit = (basis[:, top, 1] - basis[:, bottom, 1]).astype(np.float64).mean(1)
        _LIP_GAP.clear()
        _LIP_GAP[key] = hit
    return hit


def identity_lip_gap(model, fit) -> float:
    """cm: the inner-lip gap of the fitted identity with no expression (the mean vertical distance in model
    space of the ``LIP_PAIRS`` landmark vertices; < 0 where its lips overlap).  A fit of parted lips puts
    some of their gap in the identity (London smiles with teeth: 0.02-0.09 cm), which zero weights leave
    open over the old teeth."""
    top, bottom = _lip_pairs(fit.landmark_vertices)
    v = model.vertices(fit.identity, None, indices=np.concatenate([top, bottom]))
    return float((v[:top.size, 1] - v[top.size:, 1]).astype(np.float64).mean())


def close_kept_lips(model, fit, target: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """``kept`` (K,) with mouthClose raised so the inner-lip gap is that of the ``target`` (K,) weights:
    shapes kept for the person's own face (jawOpen for the jaw, noseSneer for the nose, ...) part the
    lips too, which would hold a neutralized smile's mouth open over its teeth.  Where the target closes
    lips the photo showed parted (its weights' gap above the target's by ``LIP_CLOSE_CM[1] -
    LIP_CLOSE_CM[0]`` or more), the identity's own gap (:func:`identity_lip_gap`) is closed too, to
    ``LIP_SEAL_CM``: the inner lips meet instead of leaving a dark slit over the old teeth.  A target that
    parts the lips itself (a smile with teeth, a scream: its own gap from ``LIP_CLOSE_CM[0]`` to
    ``LIP_CLOSE_CM[1]`` cm) is closed less and less, not at all beyond: its mouth is open anyway and the
    kept weights' part of the opening stays as before.  Unchanged when the model has no mouthClose
    shape (or no linear expression basis), for the photo's own weights, or when nothing parts the lips."""
    names = list(model.expression_names)
    if "mouthClose" not in names or LIP_CLOSE_CM is None or getattr(model, "expression_basis", None) is None:
        return kept  # (a model without linear expression shapes, e.g. the multilinear one: no rates to close by)
    rate = lip_gap_rates(model, fit.landmark_vertices)
    c = names.index("mouthClose")
    lo, hi = LIP_CLOSE_CM
    own_gap = float(rate @ target)
    extra = float(rate @ (kept - target))
    if LIP_SEAL_CM is not None:
        closing = float(np.clip((float(rate @ np.asarray(fit.expression, np.float64)) - own_gap) / (hi - lo), 0.0, 1.0))
        if closing > 0:
            extra += closing * max(0.0, identity_lip_gap(model, fit) - LIP_SEAL_CM)
    share = float(np.clip((hi - own_gap) / (hi - lo), 0.0, 1.0))
    if extra <= 0 or rate[c] >= 0 or share == 0:
        return kept
    out = kept.copy()
    out[c] = min(1.0, out[c] + share * extra / -rate[c])
    return out


def seal_closed_lips(model, fit, weights: np.ndarray) -> np.ndarray:
    """``weights`` (K,) with mouthClose raised so that the inner lips meet (to ``LIP_SEAL_CM``) when the
    photo's mouth is closed (:func:`photo_mouth_open`) and the weights part the lips no more than the photo's
    own (fading out as they part them ``LIP_CLOSE_CM[0]`` to ``[1]`` cm more: a smile with teeth, an open
    jaw keep their opening).  A fit of closed lips leaves the mesh's inner lips apart (London neutrals at
    1350 px: 0.6-1.6 mm), and a re-render shows that slit's mouth interior wherever anything moves.
    Applied alike to the photo's own weights (the geometry moves are measured from: ``SynthesisCache.xy_fit``;
    the texture and the photo's pixels stay those of the fit itself) and to every target, so that the photo's
    own weights still move nothing.  Unchanged for an open mouth,
    without a mouthClose shape (or a linear expression basis), or with ``LIP_SEAL_CM`` None."""
    names = list(model.expression_names)
    if (LIP_SEAL_CM is None or LIP_CLOSE_CM is None or "mouthClose" not in names
            or getattr(model, "expression_basis", None) is None or photo_mouth_open(fit.target_landmarks)):
        return weights
    rate = lip_gap_rates(model, fit.landmark_vertices)
    c = names.index("mouthClose")
    w = np.asarray(weights, np.float64)
    lo, hi = LIP_CLOSE_CM
    share = float(np.clip((hi - float(rate @ (w - np.asarray(fit.expression, np.float64)))) / (hi - lo), 0.0, 1.0))
    extra = share * max(0.0, identity_lip_gap(model, fit) + float(rate @ w) - LIP_SEAL_CM)
    if extra <= 0 or rate[c] >= 0:
        return weights
    out = w.copy()
    out[c] = min(1.0, out[c] + extra / -rate[c])
    return out


def mesh_expression(model, fit, expression: np.ndarray) -> np.ndarray:
    """The weights the synthesis's mesh gets for the target ``expression`` (K,): :func:`kept_expression`, then
    :func:`seal_closed_lips`."""
    return seal_closed_lips(model, fit, kept_expression(model, fit, expression))


def _vertices(model, v_id: np.ndarray | None, identity, expression: np.ndarray) -> np.ndarray:
    """The mesh (N,3) cm with ``expression``: the identity's vertices ``v_id`` plus the expression
    deltas (the linear model: one matrix-vector product over the basis, no copy of it), else the
    model's own evaluation (e.g. a multilinear model)."""
    from faceedit.model.face_model import FaceModel

    if v_id is None or not isinstance(model, FaceModel):
        return model.vertices(identity, expression)
    if not np.any(expression):
        return v_id
    from faceedit.fit._blas import single_threaded_blas

    basis = model.expression_basis
    flat = basis.reshape(basis.shape[0], -1)
    with single_threaded_blas():  # OpenBLAS's thread pool made this 10x slower beside a busy core (and burnt both)
        return v_id + (expression.astype(np.float32) @ flat).reshape(v_id.shape)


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


def photo_mouth_open(landmarks: np.ndarray) -> bool:
    """Whether a photo's mouth (iBUG landmarks (68,2) px) is open: an inner-lip polygon of some area and an
    inner-lip gap (:func:`lip_gap_px`) of at least ``CLOSED_MOUTH_GAP`` of the mouth width (48-54).  Lips
    that touch leave dlib a sliver of a polygon (its area grows with the photo's resolution: a 2200 px
    portrait's closed lips ~20 px^2); no teeth show through it."""
    lm = np.asarray(landmarks, np.float64)
    if open_mouth_area(lm) <= 1.0:
        return False
    return CLOSED_MOUTH_GAP is None or lip_gap_share(lm, np.arange(68)) >= CLOSED_MOUTH_GAP


def band_triangles(parts, vertices: np.ndarray, fit) -> np.ndarray:
    """(F,) bool: the drawn skin triangles of the atlas (eyelid and lip margins) that the fit puts
    inside the photo's eye openings (iBUG 36-41, 42-47: the centroid) or its open mouth (60-67: the
    centroid or a corner), where the photo shows the eyeball or the teeth, not skin."""
    from faceedit.render.texture import camera_points

    atlas = parts.atlas
    xy, _ = camera_points(vertices, fit.pose)
    lm = np.asarray(fit.target_landmarks, np.float64)
    polygons = [lm[36:42], lm[42:48]]
    r = 0
    if photo_mouth_open(lm):
        polygons.append(lm[60:68])
        # (only lips parted over teeth: a neutral photo's, barely parted, keep their lip texels)
        lo_gap, hi_gap = MOUTH_GROW_GAP
        grow = float(np.clip((lip_gap_share(lm, np.arange(68)) - lo_gap) / (hi_gap - lo_gap), 0.0, 1.0))
        r = int(round(MOUTH_GROW * float(np.ptp(lm[60:68, 0])) * grow))
    c = xy[atlas.triangles].mean(1)
    lo = np.floor(np.concatenate(polygons).min(0)) - 2 - r
    hi = np.ceil(np.concatenate(polygons).max(0)) + 2 + r
    shape = (int(hi[1] - lo[1]) + 1, int(hi[0] - lo[0]) + 1)
    mask = _polygon_mask(shape, [p - lo for p in polygons])
    q = np.rint(c - lo).astype(np.int64)
    ok = (q[:, 0] >= 0) & (q[:, 1] >= 0) & (q[:, 0] < shape[1]) & (q[:, 1] < shape[0])
    out = np.zeros(atlas.triangles.shape[0], bool)
    out[ok] = mask[q[ok, 1], q[ok, 0]]
    if len(polygons) == 3:  # the open mouth: also lip triangles with a corner inside it (their texels show teeth)
        import cv2

        mouth = _polygon_mask(shape, [polygons[2] - lo])
        if r > 0:  # the teeth reach past the inner-lip points, most near the mouth's corners
            mouth = cv2.dilate(mouth.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))).astype(bool)
        for k in range(3):
            q = np.rint(xy[atlas.triangles[:, k]] - lo).astype(np.int64)
            ok = (q[:, 0] >= 0) & (q[:, 1] >= 0) & (q[:, 0] < shape[1]) & (q[:, 1] < shape[0])
            out[ok] |= mouth[q[ok, 1], q[ok, 0]]
    sk = atlas.part_slice("skin")
    keep = np.zeros_like(out)
    keep[sk] = parts.draw[sk]
    return out & keep


def unseen_skin(atlas, vertices: np.ndarray, fit, min_cos: float = UNSEEN_COS) -> np.ndarray:
    """(F,) bool skin triangles of the atlas that the photo saw edge-on or from behind (cos(normal, view)
    below ``min_cos`` in the fit): never re-rendered in the photo's pose (their texture is the mirror
    side's; the photo's pixels there are kept or warped instead)."""
    from faceedit.render.texture import facing_cosine

    view = np.asarray(fit.pose.rotation, np.float64)[2].astype(np.float32)
    cos = facing_cosine(np.asarray(vertices, np.float32), atlas.triangles, view)
    out = np.zeros(atlas.triangles.shape[0], bool)
    sk = atlas.part_slice("skin")
    out[sk] = cos[sk] < min_cos
    return out


def photo_texture(photo: np.ndarray, model, fit, vertices: np.ndarray, parts, band: np.ndarray):
    """The photo projected on the atlas (``texture_with_confidence``) with the ``band`` triangles
    (:func:`band_triangles`) neither occluding (the eyeball and teeth behind them are the photo's)
    nor seen (their texels show eyeball or teeth colours, which a closing lid or lip must not carry:
    they are filled from the skin around) -> ProjectedTexture (before the fill)."""
    from faceedit.render.texture import texture_with_confidence

    atlas = parts.atlas
    sk, ey = atlas.part_slice("skin"), atlas.part_slice("eyes")
    rows = np.concatenate([np.arange(sk.start, sk.stop), np.arange(ey.start, ey.stop)])
    occluders = atlas.triangles[rows[~band[rows]]]
    tex = texture_with_confidence(photo, vertices, fit.pose, atlas, occluders=occluders)
    inside = atlas.texel_index[band[atlas.texel_triangle]]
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
    skin_rgb = None
    if seen_skin.size:  # the lit skin: texels between the 60th and 90th luminance percentile (not hair or shadow)
        px = img[seen_skin].astype(np.float32)
        lum = _luminance(px)
        lo, hi = np.percentile(lum, [60, 90])
        skin_rgb = np.median(px[(lum >= lo) & (lum <= hi)], axis=0)
    skin_lum = float(_luminance(skin_rgb)) if skin_rgb is not None else SKIN_REFERENCE
    light = float(np.clip(skin_lum / SKIN_REFERENCE, 0.35, 1.3))
    # a grey (or weakly coloured) photo gets a palette as grey as its skin
    saturation = float(np.clip(np.ptp(skin_rgb) / SKIN_CHROMA, 0.0, 1.0)) if skin_rgb is not None else 1.0
    seen = tex.visible.reshape(-1)[flat]
    mouth_open = photo_mouth_open(fit.target_landmarks)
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
        rgb = _luminance(rgb) + (rgb - _luminance(rgb)) * saturation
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


def build_texture(photo: np.ndarray, model, fit, vertices: np.ndarray, parts, band: np.ndarray | None = None,
                  own_pose: bool = False, projected: bool = False):
    """The filled atlas texture the synthesis draws: :func:`photo_texture` -> ``symmetric_fill`` ->
    :func:`colour_mouth` (-> :func:`own_pose_colours` with ``own_pose``: for a render in the photo's
    pose) -> (FilledTexture, teeth_from_photo), and the ProjectedTexture last with ``projected``."""
    from faceedit.render.fill import symmetric_fill

    if band is None:
        band = band_triangles(parts, vertices, fit)
    tex = photo_texture(photo, model, fit, vertices, parts, band)
    filled = symmetric_fill(tex, parts.atlas.mirror)
    used = colour_mouth(filled, tex, model, fit)
    if own_pose:
        own_pose_colours(filled, tex, photo, vertices, fit, parts, band)
    return (filled, used, tex) if projected else (filled, used)


def fill_lip_band(filled, atlas, rows: np.ndarray) -> None:
    """The texels of the lip-margin triangles ``rows`` (F,) bool (the band over the photo's open mouth, whose
    texels showed teeth) filled harmonically from the texels around them (``poisson_blend`` with a zero
    source; texels of no triangle are a free border): a smooth lip colour that meets the photo's lips at the
    band's edge, instead of the symmetric fill's coarse pull-push blocks (bright streaks of lip highlight
    dragged across the closed lips).  In place on ``filled.image``; solved over the band's box only (not
    the whole atlas)."""
    from faceedit.render.poisson import poisson_blend

    if not rows.any():
        return
    h, w = filled.image.shape[:2]
    region = np.zeros(h * w, bool)
    region[atlas.texel_index[rows[atlas.texel_triangle]]] = True
    region = region.reshape(h, w)
    ys, xs = np.nonzero(region)
    y0, y1, x0, x1 = max(0, ys.min() - 2), min(h, ys.max() + 3), max(0, xs.min() - 2), min(w, xs.max() + 3)
    box, sel = filled.image[y0:y1, x0:x1], region[y0:y1, x0:x1]
    target = box.astype(np.float32)
    out = poisson_blend(target, np.zeros_like(target), sel, filled.covered[y0:y1, x0:x1])
    box[sel] = np.clip(out[sel] + 0.5, 0, 255).astype(np.uint8)


def own_pose_colours(filled, tex, photo: np.ndarray, vertices: np.ndarray, fit, parts, band: np.ndarray) -> None:
    """For a render in the photo's own pose: skin texels that face the camera inside the photo take the
    photo's colour where they project, also those seen at a grazing angle or hidden (behind the nose,
    at a silhouette: the occlusion test is conservative there), which the symmetric fill gave the
    mirror side's colour: a render in the same pose shows them exactly there (the mirror colours made
    dark seams along silhouettes).  Only skin facing away keeps the fill.  In place on ``filled``."""
    from faceedit.render.texture import _sample, camera_points, facing_cosine, texel_columns

    atlas = parts.atlas
    sk = atlas.part_slice("skin")
    tri = atlas.texel_triangle
    view = np.asarray(fit.pose.rotation, np.float64)[2].astype(np.float32)
    facing = facing_cosine(np.asarray(vertices, np.float32), atlas.triangles, view, normalize=False) > 0
    sel = np.flatnonzero((tri >= sk.start) & (tri < sk.stop) & facing[tri] & ~band[tri])
    flat = atlas.texel_index[sel]
    xy, _ = camera_points(vertices, fit.pose)
    (c0, c1, c2), (b0, b1, b2) = texel_columns(atlas)
    pts = (xy[c0[sel]] * b0[sel, None] + xy[c1[sel]] * b1[sel, None] + xy[c2[sel]] * b2[sel, None])
    h, w = photo.shape[:2]
    inside = (pts[:, 0] >= 0) & (pts[:, 1] >= 0) & (pts[:, 0] <= w - 1) & (pts[:, 1] <= h - 1)
    filled.image.reshape(-1, 3)[flat[inside]] = _sample(photo, pts[inside])


def _opening_px(landmarks: np.ndarray, groups) -> float:
    lm = np.asarray(landmarks, np.float64)
    return float(np.mean([np.ptp(lm[g, 1]) for g in groups]))


def photo_parts(model, scale: float):
    """The atlas parts for a face drawn at ``scale`` px/cm: the face tile ~1 texel per photo px
    (``skin_tile_for``), eyeballs and mouth about 4 texels per px of the eyeball (the eye tile holds the
    whole eyeball, of which the photo shows a small cap)."""
    from faceedit.render.frontalize import frontal_parts, skin_tile_for

    inner = int(np.clip(64 * round(10.0 * scale / 64), 128, 512))
    return frontal_parts(model, skin_tile_for(16.0 * scale), eye_tile=inner, mouth_tile=inner)


def build_cache(photo: np.ndarray, model, fit, key: tuple | None = None,
                cancel: Callable[[], bool] | None = None) -> SynthesisCache:
    """Everything of the synthesis in the photo's pose that depends on the photo and the fit only.
    ``cancel()`` polled between its steps (raises Cancelled): a dock's build for a photo the user
    has just replaced stops within ~20 ms instead of competing with the new photo's detection."""
    from faceedit.render.renderer import render_textured
    from faceedit.render.texture import camera_points

    def check():
        if cancel is not None and cancel():
            raise Cancelled("expression synthesis cancelled")

    t0 = time.perf_counter()
    parts = photo_parts(model, float(fit.pose.scale))
    atlas = parts.atlas
    v_id = model.vertices(fit.identity, None)
    e_fit = np.asarray(fit.expression, np.float64)
    v_fit = _vertices(model, v_id, fit.identity, e_fit)
    band = band_triangles(parts, v_fit, fit)
    check()
    filled, teeth, tex = build_texture(photo, model, fit, v_fit, parts, band, own_pose=True, projected=True)
    xy_src, z = camera_points(v_fit, fit.pose)
    e_rest = seal_closed_lips(model, fit, e_fit)  # the geometry moves are measured from (closed lips sealed)
    xy, z = (xy_src, z) if e_rest is e_fit else camera_points(_vertices(model, v_id, fit.identity, e_rest), fit.pose)
    lm = np.asarray(fit.target_landmarks, np.float64)
    face_px = float(max(np.ptp(lm[:, 0]), np.ptp(lm[:, 1])))
    h, w = photo.shape[:2]
    # how far a band triangle must move before it is drawn (skin over the eye / mouth)
    band_move = np.zeros(atlas.triangles.shape[0])
    eye_open = max(1.0, _opening_px(lm, (slice(37, 42), slice(43, 48))))
    mouth_open = max(1.0, _opening_px(lm, (slice(61, 68),)))
    c = xy[atlas.triangles].mean(1)
    mouth_side = np.linalg.norm(c - lm[60:68].mean(0), axis=1) < np.linalg.norm(c - lm[36:48].mean(0), axis=1)
    band_move[band] = np.where(mouth_side[band], BAND_MOVE * mouth_open, BAND_MOVE * eye_open)
    if LIP_BAND_HARMONIC:
        fill_lip_band(filled, atlas, band & mouth_side)
    cache = SynthesisCache(key=key if key is not None else _fingerprint(photo, fit), model_id=id(model), parts=parts,
                           texture=filled, v_id=v_id, v_fit=v_fit, xy_fit=xy, photo=photo.copy(),
                           old_triangle=np.empty((0, 0), np.int32), face_px=face_px, teeth_from_photo=teeth,
                           band=band, band_move=band_move, band_mouth=band & mouth_side,
                           hidden=unseen_skin(atlas, v_fit, fit), xy_src=None if xy is xy_src else xy_src)
    check()
    cache.anchors = warp_anchors(model, parts, v_fit, fit, xy, face_px)
    cache.direct = direct_triangles(parts, v_fit, fit, tex, band, cache.hidden, teeth)
    lids = lid_rows(model, atlas)
    lid_img = lid_texture(filled, atlas, lids, band, around=lid_rows(model, atlas, min_cm=0.02))
    cache.lid = (lids, lid_img) if lid_img is not None else None
    check()
    cull = _cull(cache, v_fit, fit, xy)
    r = render_textured(xy, z, atlas.triangles, atlas.corner_px, filled.image, (h, w), cull=cull)
    cache.old_triangle = r.triangle
    cache.build_ms = (time.perf_counter() - t0) * 1000.0
    return cache


def warp_anchors(model, parts, vertices: np.ndarray, fit, xy: np.ndarray, face_px: float) -> np.ndarray:
    """(K,) vertex ids anchoring the image-plane mesh: the face outline and face vertices that face the
    camera, about one per ``face_px / ANCHOR_CELLS`` px cell (so pixels inside the face that the new
    render leaves open, e.g. edge-on skin, follow the mesh's own local motion, not the outline's)."""
    from faceedit.render.texture import vertex_normals

    view = np.asarray(fit.pose.rotation, np.float64)[2]
    n = vertex_normals(np.asarray(vertices, np.float64), model.triangles)
    facing = (n @ view) > 0.3
    vid = np.flatnonzero(model.vertex_masks["face"] & facing)
    cell = max(4.0, face_px / ANCHOR_CELLS)
    keys = np.floor(xy[vid] / cell).astype(np.int64)
    _, first = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
    return np.unique(np.concatenate([parts.outline, vid[first]]))


def coarse_anchors(anchors: np.ndarray, xy: np.ndarray, face_px: float, cells: float) -> np.ndarray:
    """(K',) the subset of ``anchors`` (K,) vertex ids, at ``xy`` (N,2) px, that keeps about one per
    ``face_px / cells`` px cell (the first in each, in the order of ``anchors``): a coarser image-plane
    mesh for the preview."""
    cell = max(4.0, face_px / cells)
    keys = np.floor(xy[anchors] / cell).astype(np.int64)
    _, first = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
    return anchors[np.sort(first)]


def _cull(cache: SynthesisCache, vertices: np.ndarray, fit, xy: np.ndarray, hold: np.ndarray | None = None) -> np.ndarray:
    """(F,) bool atlas triangles not drawn in the photo's pose: the head/neck (not re-rendered),
    triangles facing away, eyeball and mouth interior outside the eye and lip openings, and the lid
    and lip margins over the photo's open eyes and mouth until they have moved (``band_move``).
    ``hold`` (F,) bool, when given and the photo's own teeth are not used (the mouth interior is the
    palette, not what the photo showed behind the lips): the lip margins still waiting are set in it
    instead of culled, to be drawn from the photo where they are (its pixels there, a dark lip line
    or a mouth slightly open: what the palette teeth would replace)."""
    from faceedit.render.frontalize import hidden_interior
    from faceedit.render.texture import facing_cosine

    parts = cache.parts
    tris = parts.atlas.triangles
    view = np.asarray(fit.pose.rotation, np.float64)[2].astype(np.float32)
    toward = facing_cosine(np.asarray(vertices, np.float32), tris, view, normalize=False)
    cull = ~parts.draw | (toward <= 0) | hidden_interior(parts, xy, np.asarray(fit.landmark_vertices, np.int64))
    if cache.hidden is not None:
        cull |= cache.hidden
    if cache.band.any():
        rows = np.flatnonzero(cache.band)
        moved = np.linalg.norm(xy[tris[rows]] - cache.xy_fit[tris[rows]], axis=2).max(1)
        wait = moved < cache.band_move[rows]
        if cache.band_mouth is not None and cache.band_mouth.any():
            lv = np.asarray(fit.landmark_vertices, np.int64)
            if lip_gap_px(xy, lv) <= (1.0 - BAND_MOVE) * lip_gap_px(cache.xy_fit, lv):
                wait &= ~cache.band_mouth[rows]  # closing lips: all their margin, also where it moved little
        if hold is not None and not cache.teeth_from_photo and cache.band_mouth is not None:
            lips = wait & cache.band_mouth[rows] & ~cull[rows]
            hold[rows[lips]] = True
            wait &= ~lips
        cull[rows[wait]] = True
    return cull


def work_box(cache: SynthesisCache, xy: np.ndarray, moved: np.ndarray) -> tuple[int, int, int, int]:
    """The pixels (x0, y0, x1, y1) a synthesis may change: around the moved vertices (old and new
    places), grown by the margin and by twice the largest move of the face outline (room for the
    surroundings to follow smoothly)."""
    a, b = xy[moved], cache.xy_fit[moved]
    ol = cache.parts.outline
    reach = float(np.max(np.linalg.norm(xy[ol] - cache.xy_fit[ol], axis=1)))
    pad = MARGIN * cache.face_px + 2.0 * reach + 4.0
    h, w = cache.photo.shape[:2]
    # (per column: numpy's min over axis 0 of an (n,2) array is ~10x slower)
    lo = np.array([min(a[:, k].min(), b[:, k].min()) for k in (0, 1)]) - pad
    hi = np.array([max(a[:, k].max(), b[:, k].max()) for k in (0, 1)]) + pad
    return (int(max(0, np.floor(lo[0]))), int(max(0, np.floor(lo[1]))),
            int(min(w, np.ceil(hi[0]) + 1)), int(min(h, np.ceil(hi[1]) + 1)))


def source_corners(cache) -> np.ndarray:
    """(F,3,2) float64 the photo px of every atlas triangle's corners (``xy_src``, else ``xy_fit``), made once
    per cache (a :class:`_BoxView` shares its cache's)."""
    own = getattr(cache, "_cache", cache)
    if own.source_corners is None:
        src = own.xy_fit if own.xy_src is None else own.xy_src
        own.source_corners = np.ascontiguousarray(src[own.parts.atlas.triangles], np.float64)
    return own.source_corners


def outside_box(xy: np.ndarray, triangles: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """(F,) bool triangles ``triangles`` (F,3) of the points ``xy`` (N,2) px that cannot cover a pixel
    centre of ``box`` (x0, y0, x1, y1): all three corners beyond one of its sides (by a pixel, so the
    test is conservative).  Leaving them out of a render of the box changes no pixel (the depth test
    only ever compares triangles that cover a pixel) and saves their per-triangle work."""
    x0, y0, x1, y1 = box
    x, y = xy[:, 0], xy[:, 1]
    code = ((x < x0 - 1).astype(np.uint8) | ((x > x1).astype(np.uint8) << 1)
            | ((y < y0 - 1).astype(np.uint8) << 2) | ((y > y1).astype(np.uint8) << 3))
    t = np.asarray(triangles)
    return (code[t[:, 0]] & code[t[:, 1]] & code[t[:, 2]]) != 0


def render_expression(cache: SynthesisCache, model, fit, vertices: np.ndarray, xy: np.ndarray, z: np.ndarray,
                      texture, box: tuple[int, int, int, int]):
    """The face with the new mesh ``vertices`` (projected ``xy``, ``z``) re-rendered in the photo's
    pose over ``box`` -> Render in box coordinates."""
    from faceedit.render.renderer import render_geometry, shade

    x0, y0, x1, y1 = box
    atlas = cache.parts.atlas
    hold = np.zeros(atlas.triangles.shape[0], bool) if DIRECT_SAMPLING and cache.direct is not None else None
    cull = _cull(cache, vertices, fit, xy, hold) | outside_box(xy, atlas.triangles, box)
    direct = cache.direct if DIRECT_SAMPLING else None
    if hold is not None and hold.any():
        direct = direct | hold
    source = None if direct is None else source_corners(cache)
    r = shade(render_geometry(xy - np.array([x0, y0], np.float64), z, atlas.triangles, atlas.corner_px,
                              (y1 - y0, x1 - x0), cull=cull, source_px=source), texture.image)
    if source is not None and cache.to_box is not None:  # the photo px of each pixel, in the view's px
        off, sc = cache.to_box
        r.source -= np.asarray(off, np.float32)
        r.source *= np.asarray(sc, np.float32)
        r.source[~r.coverage] = -1.0
    if direct is not None:
        sample_photo(cache, r, direct, texture, origin=(x0, y0))
    if GAP_LIGHT is not None:
        shade_mouth_gap(cache, r, xy, np.asarray(fit.landmark_vertices, np.int64))
    if cache.lid is not None:
        _cover_lids(cache, r, xy)
    return r


def lip_gap_px(xy: np.ndarray, landmark_vertices: np.ndarray) -> float:
    """px: the inner-lip gap of the lips at ``xy`` (N,2) (the mean |vertical distance| of the ``LIP_PAIRS``;
    ``landmark_vertices`` (68,) the iBUG points' vertex ids)."""
    p = xy[landmark_vertices]
    return float(np.mean([abs(p[a, 1] - p[b, 1]) for a, b in LIP_PAIRS]))


def mouth_gap_shade(xy: np.ndarray, landmark_vertices: np.ndarray) -> float:
    """The brightness factor of the mouth interior for lips at ``xy`` (N,2) px (``landmark_vertices``
    (68,) the iBUG points' vertex ids): the inner-lip gap (61-67, 62-66, 63-65) over the mouth width
    (48-54) below ``GAP_LIGHT[0]`` -> ``GAP_MIN_SHADE``, above ``GAP_LIGHT[1]`` -> 1, linear between."""
    return _gap_ramp(lip_gap_share(xy, landmark_vertices), *GAP_LIGHT)


def lip_gap_share(xy: np.ndarray, landmark_vertices: np.ndarray) -> float:
    """The inner-lip gap (:func:`lip_gap_px`) of the lips at ``xy`` (N,2) px over the mouth width (48-54)."""
    p = xy[landmark_vertices]
    return lip_gap_px(xy, landmark_vertices) / max(float(np.linalg.norm(p[54] - p[48])), 1e-6)


def _gap_ramp(share: float, lo: float, hi: float) -> float:
    """``GAP_MIN_SHADE`` for a lip-gap ``share`` up to ``lo``, 1 from ``hi``, linear between."""
    return float(np.clip(GAP_MIN_SHADE + (1.0 - GAP_MIN_SHADE) * (share - lo) / max(hi - lo, 1e-6), GAP_MIN_SHADE, 1.0))


def palette_gap_shade(xy: np.ndarray, landmark_vertices: np.ndarray) -> float:
    """The brightness factor of a mouth interior drawn in the palette (the photo showed no teeth) for lips at
    ``xy`` (N,2) px: lips barely parted (an inner-lip gap below ``CLOSED_MOUTH_GAP`` of the mouth width)
    show a dark line (``GAP_MIN_SHADE``), not lit teeth; fully lit from ``GAP_LIGHT[0]`` (smiles with teeth
    keep the palette's brightness)."""
    if CLOSED_MOUTH_GAP is None or GAP_LIGHT is None:
        return 1.0
    return _gap_ramp(lip_gap_share(xy, landmark_vertices), CLOSED_MOUTH_GAP, GAP_LIGHT[0])


def shade_mouth_gap(cache, r, xy: np.ndarray, landmark_vertices: np.ndarray) -> None:
    """Darken the mouth interior pixels of Render ``r`` by :func:`mouth_gap_shade` of the new lips
    over that of the photo's (teeth showing through the thin gap of a closing mouth are in shadow,
    not lit white; a mouth that opens no less than in the photo keeps its colours), and a palette
    interior (the photo showed no teeth: ``cache.teeth_from_photo`` False) by :func:`palette_gap_shade` too.
    In place."""
    k = mouth_gap_shade(xy, landmark_vertices) / mouth_gap_shade(cache.xy_fit, landmark_vertices)
    if not cache.teeth_from_photo:
        k = min(k, palette_gap_shade(xy, landmark_vertices))
    if k >= 1.0:
        return
    sl = cache.parts.atlas.part_slice("mouth")
    t = r.triangle
    px = (t >= sl.start) & (t < sl.stop)
    if px.any():
        r.image[px] = (r.image[px].astype(np.float32) * k + 0.5).astype(np.uint8)


def direct_triangles(parts, vertices: np.ndarray, fit, tex, band: np.ndarray, hidden: np.ndarray,
                     teeth_from_photo: bool, min_seen: float = 0.5) -> np.ndarray:
    """(F,) bool atlas triangles a render in the photo's pose draws straight from the photo, at the
    place the photo showed each of their surface points (``Render.source``): skin facing the camera
    in the fit (as :func:`own_pose_colours` gives its texels) but the lid/lip ``band`` and the
    ``hidden`` rows; eyeball and (when the photo's own teeth are used) mouth triangles of which the
    photo saw at least ``min_seen`` of the texels (``tex`` the ProjectedTexture).  The atlas copy of
    the photo is resampled twice (photo -> texel -> pixel at ~1 texel/px), which blurs the face."""
    from faceedit.render.texture import facing_cosine

    atlas = parts.atlas
    f = atlas.triangles.shape[0]
    view = np.asarray(fit.pose.rotation, np.float64)[2].astype(np.float32)
    facing = facing_cosine(np.asarray(vertices, np.float32), atlas.triangles, view, normalize=False) > 0
    out = np.zeros(f, bool)
    sk = atlas.part_slice("skin")
    out[sk] = facing[sk]
    seen = np.bincount(atlas.texel_triangle, tex.visible.reshape(-1)[atlas.texel_index], minlength=f)
    total = np.bincount(atlas.texel_triangle, minlength=f)
    ok = seen >= min_seen * np.maximum(total, 1)
    parts_seen = [atlas.part_slice("eyes")] + ([atlas.part_slice("mouth")] if teeth_from_photo else [])
    for sl in parts_seen:
        out[sl] = facing[sl] & ok[sl] & (total[sl] > 0)
    return out & ~band & ~hidden


def sample_photo(cache, r, direct: np.ndarray, texture, origin=(0, 0)) -> None:
    """The pixels of Render ``r`` drawn by ``direct`` triangles (F,) take the photo's colour at their
    ``r.source`` (bilinear, the photo of ``cache``; ``origin`` the render's pixel (0, 0) in that photo),
    plus what a texture hook changed there (the difference of ``texture`` from the cache's, at the
    pixel's texel).  A surface point that moved less than ``KEEP_PX[0]`` shows the photo's own pixel
    (no resampling blur where nothing visibly moved), the move fading in up to ``KEEP_PX[1]``.  In
    place on ``r.image``."""
    import cv2

    from faceedit.render.renderer import copy_where

    px = r.coverage & direct[np.maximum(r.triangle, 0)]
    x0, y0, x1, y1 = r.box
    if not px.any() or x1 <= x0 or y1 <= y0:
        return
    src = r.source[y0:y1, x0:x1]
    mx, my = np.ascontiguousarray(src[:, :, 0]), np.ascontiguousarray(src[:, :, 1])
    if KEEP_PX is not None:  # the move fades in linearly from KEEP_PX[0] to KEEP_PX[1] px
        gx = np.arange(x0, x1, dtype=np.float32) + np.float32(origin[0])
        gy = np.arange(y0, y1, dtype=np.float32)[:, None] + np.float32(origin[1])
        mx -= gx
        my -= gy
        a, b = KEEP_PX
        t = cv2.magnitude(mx, my)
        t -= np.float32(a)
        t *= np.float32(1.0 / (b - a))
        np.clip(t, 0, 1, out=t)
        mx *= t
        my *= t
        mx += gx
        my += gy
    photo = cv2.remap(cache.photo, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    sel = px[y0:y1, x0:x1]
    base = getattr(cache, "texture", None)
    if base is not None and texture is not base and texture.image is not base.image:
        d = cache.delta
        if d is None or d[0] is not texture:
            diff = texture.image.astype(np.int16) - base.image.astype(np.int16)
            d = cache.delta = (texture, diff if diff.any() else None)
        if d[1] is not None:
            t = r.texel[y0:y1, x0:x1]
            add = cv2.remap(d[1], np.ascontiguousarray(t[:, :, 0]), np.ascontiguousarray(t[:, :, 1]), cv2.INTER_LINEAR,
                            borderMode=cv2.BORDER_REPLICATE)
            photo = np.clip(photo.astype(np.int16) + add, 0, 255).astype(np.uint8)
    copy_where(r.image[y0:y1, x0:x1], photo, sel)


def lid_rows(model, atlas, min_cm: float = 0.08) -> np.ndarray:
    """(L,) atlas rows of the skin triangles a blink moves (the eyelids: a corner moves > ``min_cm``
    in ``eyeBlink_L``/``eyeBlink_R``)."""
    names = list(model.expression_names)
    move = np.zeros(model.n_vertices)
    for n in ("eyeBlink_L", "eyeBlink_R"):
        if n in names:
            move = np.maximum(move, np.linalg.norm(model.expression_basis[names.index(n)], axis=1))
    sk = atlas.part_slice("skin")
    rows = np.arange(sk.start, sk.stop)
    return rows[(move[atlas.triangles[rows]] > min_cm).any(1)]


def lid_texture(texture, atlas, rows: np.ndarray, band: np.ndarray, around: np.ndarray | None = None) -> np.ndarray | None:
    """The eyelid skin as it looks stretched over a closed eye: the lid texels of ``texture`` replaced by
    a smooth average of the brighter, photo-seen texels of the lids and the skin ``around`` them (rows;
    skin, not the lashes and liner that the open eye's folded lid shows) -> atlas image (H,W,3) uint8,
    or None without lids."""
    import cv2

    if rows.size == 0:
        return None
    is_lid = np.zeros(atlas.triangles.shape[0], bool)
    is_lid[rows] = True
    src = is_lid.copy()
    if around is not None:
        src[around] = True
    t = atlas.texel_index[src[atlas.texel_triangle] & ~band[atlas.texel_triangle]]
    if t.size == 0:
        return None
    img = texture.image.reshape(-1, 3).astype(np.float32)
    seen = texture.source.reshape(-1)[t] == 0
    lum = _luminance(img[t])
    good = t[seen & (lum >= np.median(lum[seen]) if seen.any() else seen)]
    if good.size == 0:
        return None
    h, w = atlas.shape
    acc = np.zeros((h * w, 4), np.float32)
    acc[good, :3] = img[good]
    acc[good, 3] = 1.0
    sigma = max(2.0, 0.03 * atlas.part("skin").layout.shape[0])
    acc = cv2.GaussianBlur(acc.reshape(h, w, 4), (0, 0), sigma).reshape(-1, 4)
    out = texture.image.copy().reshape(-1, 3)
    t_all = atlas.texel_index[is_lid[atlas.texel_triangle]]
    ok = t_all[acc[t_all, 3] > 1e-3]
    out[ok] = np.clip(acc[ok, :3] / acc[ok, 3:4] + 0.5, 0, 255).astype(np.uint8)
    return out.reshape(h, w, 3)


def _cover_lids(cache, r, xy: np.ndarray) -> None:
    """Eyelid triangles stretched over the eye (projected area ``LID_STRETCH`` times the photo's and more)
    fade to :func:`lid_texture`'s smooth lid skin, so a closing lid shows skin, not the lashes and liner
    of the folded lid stretched into dark bands (in place on the Render ``r``)."""
    from faceedit.render.renderer import lookup

    rows, lid_img = cache.lid
    tris = cache.parts.atlas.triangles[rows]

    def area(p):
        a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
        return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))

    stretch = area(xy) / np.maximum(area(cache.xy_fit), 1e-3)
    wt = np.clip((stretch - LID_STRETCH[0]) / (LID_STRETCH[1] - LID_STRETCH[0]), 0.0, 1.0)
    if not wt.any():
        return
    weight = np.zeros(cache.parts.atlas.triangles.shape[0], np.float32)
    weight[rows] = wt
    px = r.coverage & (weight[np.maximum(r.triangle, 0)] > 0)
    if not px.any():
        return
    a = weight[r.triangle[px]][:, None]
    skin = lookup(r.texel, px, lid_img)[px].astype(np.float32)
    r.image[px] = np.clip(r.image[px] * (1.0 - a) + skin * a + 0.5, 0, 255).astype(np.uint8)


def warp_surroundings(cache: SynthesisCache, xy: np.ndarray, box: tuple[int, int, int, int]) -> tuple[np.ndarray, np.ndarray | None]:
    """The photo in ``box`` warped so the face outline follows the new mesh (``xy`` (N,2) photo px), the
    box's border fixed -> ((h,w,3) uint8, (h,w) bool the pixels that moved (around the anchors that
    moved ``MOVE_PX`` or more), or None when nothing moved)."""
    from faceedit.render.background import warp_background

    x0, y0, x1, y1 = box
    photo = cache.photo[y0:y1, x0:x1]
    ol = cache.anchors
    src, dst = cache.xy_fit[ol], xy[ol]
    if float(np.max(np.linalg.norm(dst - src, axis=1))) < MOVE_PX:
        return photo, None
    off = np.array([x0, y0], np.float64)
    src, dst = src - off, dst - off
    hi = np.array([x1 - x0 - 2, y1 - y0 - 2])
    inside = np.all((dst > 1) & (dst < hi), axis=1) & np.all((src > 1) & (src < hi), axis=1)
    if not inside.any():
        return photo, None
    per_side = max(4, int(max(x1 - x0, y1 - y0) // 48))
    h, w = photo.shape[:2]
    back = warp_background(photo, src[inside], dst[inside], (h, w), per_side=per_side, border="fixed")
    # what moved: around the anchors that moved, out to twice their move plus the anchor spacing (beyond,
    # the piecewise-affine warp moves pixels by a small fraction of that and the photo is kept)
    move = np.linalg.norm(dst - src, axis=1)
    moving = inside & (move >= MOVE_PX)
    if not moving.any():
        return back, np.zeros((h, w), bool)
    import cv2

    reach = 2.0 * float(move[moving].max()) + 2.0 * cache.face_px / getattr(cache, "anchor_cells", ANCHOR_CELLS)
    free = np.ones((h, w), np.uint8)
    for p in (src[moving], dst[moving]):
        q = np.clip(np.rint(p).astype(np.int64), 0, [w - 1, h - 1])
        free[q[:, 1], q[:, 0]] = 0
    return back, cv2.distanceTransform(free, cv2.DIST_L2, 3) <= reach


_POOL: list = []


def _beside(fn, *args):
    """Start ``fn(*args)`` in the synthesis's second thread (``PARALLEL_WARP``; else run it now) -> a
    function that returns its result (raising what it raised).  The warp of the surroundings needs only
    the new points, as the render does: the two run side by side (OpenCV, Qhull and the compiled
    kernels release the interpreter lock)."""
    if not PARALLEL_WARP:
        out = fn(*args)
        return lambda: out
    if not _POOL:
        from concurrent.futures import ThreadPoolExecutor

        _POOL.append(ThreadPoolExecutor(max_workers=1, thread_name_prefix="faceedit-synthesis-warp"))
    return _POOL[0].submit(fn, *args).result


def preview_scale(face_px: float) -> float:
    """The scale the preview renders at for a face ``face_px`` px across: ``PREVIEW_SCALE``, less
    for a face larger than ``PREVIEW_FACE_PX / PREVIEW_SCALE`` px (so a large face's preview shows it
    about ``PREVIEW_FACE_PX`` px across: its per-pixel work stays about the same), never below 0.25."""
    return float(np.clip(PREVIEW_FACE_PX / max(face_px, 1.0), 0.25, PREVIEW_SCALE))


def render_in_box(cache: SynthesisCache, model, fit, vertices, xy, z, texture, box, scale: float = 1.0, step=None):
    """The new face over its warped surroundings in ``box`` -> (synth (h,w,3) uint8, coverage (h,w)
    bool, triangle (h,w) atlas rows or -1, (h,w) bool surroundings that moved or None, None); at ``scale`` != 1 (the preview) all of them in the box resized by ``scale``
    and, last, the cache seen at that scale (a :class:`_BoxView`)."""
    import cv2

    from faceedit.render.frontalize import composite

    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    if scale != 1.0:
        sw, sh = max(8, int(round(bw * scale))), max(8, int(round(bh * scale)))
        sx, sy = sw / bw, sh / bh
        off = np.array([x0, y0], np.float64)
        photo_s = cv2.resize(cache.photo[y0:y1, x0:x1], (sw, sh), interpolation=cv2.INTER_AREA)
        small = _BoxView(cache, photo_s, (cache.xy_fit - off) * [sx, sy], scale,
                         cv2.resize(cache.old_triangle[y0:y1, x0:x1], (sw, sh), interpolation=cv2.INTER_NEAREST))
        small.to_box = (off, (sx, sy))
        xy_s = (xy - off) * [sx, sy]
        warped = _beside(warp_surroundings, small, xy_s, (0, 0, sw, sh))
        r = render_expression(small, model, fit, vertices, xy_s, z * sx, texture, (0, 0, sw, sh))
        back, moved = warped()
        synth = composite(r.image, r.coverage, back, feather_px=FEATHER_PX * scale)
        if step:
            step("render")
        return synth, r.coverage, r.triangle, moved, small
    warped = _beside(warp_surroundings, cache, xy, box)
    r = render_expression(cache, model, fit, vertices, xy, z, texture, box)
    if step:
        step("render")
    back, moved = warped()
    if step:
        step("warp")  # (with PARALLEL_WARP: the wait for it after the render)
    synth = composite(r.image, r.coverage, back, feather_px=FEATHER_PX)
    if step:
        step("composite")
    return synth, r.coverage, r.triangle, moved, None


class _BoxView:
    """The cache seen at another scale (preview): the photo of the box resized, the fit's points
    in its pixels; culling and the outline as the cache's."""

    def __init__(self, cache, photo, xy_fit, scale, old_triangle):
        self.parts, self.band, self.photo, self.xy_fit = cache.parts, cache.band, photo, xy_fit
        self.hidden = cache.hidden
        self.band_move = None if cache.band_move is None else cache.band_move * scale
        self.band_mouth = cache.band_mouth
        self.old_triangle, self.face_px = old_triangle, cache.face_px * scale
        if cache.preview_anchors is None:
            cache.preview_anchors = coarse_anchors(cache.anchors, cache.xy_fit, cache.face_px, PREVIEW_ANCHOR_CELLS)
        self.anchors, self.anchor_cells, self.lid = cache.preview_anchors, PREVIEW_ANCHOR_CELLS, cache.lid
        self.direct, self.texture, self._cache = cache.direct, cache.texture, cache
        self.teeth_from_photo = cache.teeth_from_photo
        self.to_box = None  # set by render_in_box: (offset, scale) of the box in the photo

    @property
    def delta(self):
        return self._cache.delta

    @delta.setter
    def delta(self, value):
        self._cache.delta = value


def changed_region(cache: SynthesisCache, triangle: np.ndarray, coverage: np.ndarray, moved_t: np.ndarray, box,
                   moved: np.ndarray | None) -> np.ndarray:
    """(h,w) bool pixels of ``box`` that may differ from the photo: those whose triangle moved (in the
    new render, ``triangle`` (h,w) atlas rows, or the photo's), plus where the warped surroundings
    ``moved`` (h,w) bool, grown by ``MARGIN`` of the face size (the Poisson blend's border lies in
    unmoved pixels)."""
    import cv2

    x0, y0, x1, y1 = box
    core = (triangle >= 0) & moved_t[np.maximum(triangle, 0)]
    old = cache.old_triangle[y0:y1, x0:x1]
    core |= (old >= 0) & moved_t[np.maximum(old, 0)]
    if moved is not None:
        core |= moved & ~coverage
    if not core.any():
        return core
    r = max(2, int(round(MARGIN * cache.face_px)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    region = cv2.dilate(core.astype(np.uint8), kernel).astype(bool)
    region[0, :] = region[-1, :] = region[:, 0] = region[:, -1] = False  # the box border keeps the photo
    return region


def blend_into_photo(photo: np.ndarray, synth: np.ndarray, region: np.ndarray, face_px: float, quality: str) -> np.ndarray:
    """``photo`` (h,w,3) with ``region`` replaced by ``synth`` (h,w,3) uint8: Poisson-blended at the
    region's border (full quality), or feathered over the margin (preview) -> (h,w,3) uint8."""
    import cv2

    from faceedit.render.poisson import poisson_blend
    from faceedit.render.renderer import copy_where

    if not region.any():
        return photo
    if quality == "full":
        factor = max(1, int(round(face_px / POISSON_CELLS)))
        out = poisson_blend(photo, synth, region, factor=factor)
        blended = np.clip(out + 0.5, 0, 255).astype(np.uint8)
    else:
        r = max(2.0, MARGIN * face_px)
        a = np.minimum(cv2.distanceTransform(region.astype(np.uint8), cv2.DIST_L2, 3) * np.float32(1.0 / r), np.float32(1.0))
        blended = cv2.blendLinear(synth, np.ascontiguousarray(photo), a, np.float32(1.0) - a)
    return copy_where(np.array(photo, copy=True), blended, region)


def _hooked_texture(cache, base, texture_hook, model, fit, expression, atlas):
    if texture_hook is None:
        return base
    weights = expression.tobytes()
    hit = cache.hooked  # held, not compared by id(): a freed hook's id is soon another hook's
    if hit is not None and hit[0] is texture_hook and hit[1] is base and hit[2] == weights:
        return hit[3]
    ctx = {"model": model, "fit": fit, "expression": expression.copy(),
           "source_expression": np.asarray(fit.expression, np.float64).copy(), "atlas": atlas}
    out = texture_hook(base, ctx)
    img = getattr(out, "image", None)
    if img is None or np.asarray(img).shape != base.image.shape or np.asarray(img).dtype != np.uint8:
        raise ExpressionError("the texture hook returned no texture of the atlas's size (a broken plug-in?)")
    cache.hooked = (texture_hook, base, weights, out)
    return out


def retextured_triangles(atlas, base: np.ndarray, hooked: np.ndarray) -> np.ndarray:
    """Atlas triangles (F,) bool with at least one texel that differs between the atlas images
    ``base`` and ``hooked`` (H,W,3) uint8 — where a texture hook (wrinkles) changed the face, so
    those pixels are re-rendered even where the geometry did not move."""
    out = np.zeros(len(atlas.triangles), bool)
    if hooked is base:
        return out
    diff = np.any(np.asarray(hooked) != np.asarray(base), axis=2).ravel()[atlas.texel_index]
    out[atlas.texel_triangle[diff]] = True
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
        cache = build_cache(photo, model, fit, key, cancel=cancel)
    step("cache")
    if frontal:
        return _synthesize_frontal(photo, model, fit, e, size, cache, texture_hook, cancel, timings, warnings)
    texture = _hooked_texture(cache, cache.texture, texture_hook, model, fit, e, cache.parts.atlas)
    step("texture")
    from faceedit.render.texture import camera_points

    v = _vertices(model, cache.v_id, fit.identity, mesh_expression(model, fit, e))
    xy, z = camera_points(v, fit.pose)
    moved_v = np.linalg.norm(xy - cache.xy_fit, axis=1) > MOVE_PX
    h, w = photo.shape[:2]
    image = photo.copy()
    changed = np.zeros((h, w), bool)
    coverage = np.zeros((h, w), bool)
    tris = cache.parts.atlas.triangles
    retextured = retextured_triangles(cache.parts.atlas, cache.texture.image, texture.image)
    if not moved_v.any() and not retextured.any():  # the photo's own expression, no hook change: nothing to do
        step("paste")
        return SynthesisResult(image=image, changed=changed, coverage=coverage, cache=cache, timings=timings,
                               warnings=warnings)
    moved_t = moved_v[tris].any(1) | retextured
    touched = moved_v.copy()
    touched[tris[retextured].ravel()] = True
    box = work_box(cache, xy, touched)
    x0, y0, x1, y1 = box
    scale = preview_scale(cache.face_px) if quality == "preview" else 1.0
    step("prepare")
    synth, cover, tri, moved_bg, small = render_in_box(cache, model, fit, v, xy, z, texture, box, scale, step)
    if small is None:
        region = changed_region(cache, tri, cover, moved_t, box, moved_bg)
        step("region")
        image[y0:y1, x0:x1] = blend_into_photo(photo[y0:y1, x0:x1], synth, region, cache.face_px, quality)
    else:  # the preview: region and blend at its scale, then up to the photo's pixels
        import cv2

        from faceedit.render.renderer import copy_where

        sh, sw = synth.shape[:2]
        region = changed_region(small, tri, cover, moved_t, (0, 0, sw, sh), moved_bg)
        step("region")
        blended = blend_into_photo(small.photo, synth, region, small.face_px, quality)
        size = (x1 - x0, y1 - y0)
        region = cv2.resize(region.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
        cover = cv2.resize(cover.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
        copy_where(image[y0:y1, x0:x1], cv2.resize(blended, size, interpolation=cv2.INTER_LINEAR), region)
    step("blend")
    changed[y0:y1, x0:x1] = region
    coverage[y0:y1, x0:x1] = cover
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
    fr = frontalize(photo, model, fit, size=size, background="photo", expression=mesh_expression(model, fit, e), texture=texture,
                    should_cancel=cancel)
    for k, v in fr.timings.items():
        timings["frontal_" + k] = v
    changed = np.ones(fr.image.shape[:2], bool)
    return SynthesisResult(image=fr.image, changed=changed, coverage=fr.coverage, cache=cache, timings=timings,
                           warnings=warnings + fr.warnings)


def _mark_mouth_interior(base, ctx):
    """A texture hook: the atlas's mouth interior texels (teeth, gums and tongue, socket) magenta."""
    import dataclasses

    atlas = ctx["atlas"]
    sl, t = atlas.part_slice("mouth"), atlas.texel_triangle
    image = base.image.copy()
    image.reshape(-1, 3)[atlas.texel_index[(t >= sl.start) & (t < sl.stop)]] = (255, 0, 255)
    return dataclasses.replace(base, image=image)


def _magenta(image: np.ndarray) -> np.ndarray:
    r, g, b = (image[..., i].astype(np.int32) for i in range(3))
    return (r > 20) & (b > 20) & (g < 0.3 * np.minimum(r, b))


def mouth_interior_shown(photo: np.ndarray, model, fit, expression: np.ndarray,
                         cache: SynthesisCache | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Where a synthesis in the photo's pose shows the mouth interior -> (the result image (H,W,3) uint8,
    (H,W) bool its pixels drawn from the interior: found by drawing it again with the interior's texels
    magenta).  For inspecting a mouth: a closed one must show none."""
    image = synthesize(photo, model, fit, expression, cache=cache).image
    marked = synthesize(photo, model, fit, expression, cache=cache, texture_hook=_mark_mouth_interior).image
    return image, _magenta(marked) & ~_magenta(image)


__all__ = ["QUALITIES", "SynthesisCache", "SynthesisResult", "build_cache", "build_texture", "changed_region",
           "colour_mouth", "held_weights", "mesh_expression", "mouth_interior_shown", "photo_mouth_open",
           "photo_texture", "render_expression", "seal_closed_lips", "synthesize", "warp_surroundings"]
