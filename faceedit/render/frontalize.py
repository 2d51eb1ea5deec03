"""Frontalization (Hong et al. 2020, Sec. 2.1.2): the fitted face rendered with its rotation
set to identity (or, as an option, only its yaw and roll set to 0: :data:`KEEP_PITCH`), the side the photo
did not see filled from the mirror side and Poisson-blended, at a canonical place and size (eyes
at fixed positions) or at the photo's own scale, on a transparent or a warped-photo background.

No Qt.  Steps, each its own function: :func:`faceedit.render.texture.texture_with_confidence`
(photo -> atlas texture, visibility, confidence), :func:`faceedit.render.fill.symmetric_fill`
(mirror fill + Poisson blend), :func:`frontal_pose`, :func:`faceedit.render.renderer.render_textured`,
:func:`faceedit.render.background.warp_background`, :func:`composite`.
"""

from __future__ import annotations

import threading
import time
import weakref
from dataclasses import dataclass, field

import numpy as np

from faceedit.errors import FrontalizeError

MAX_YAW = 75.0        # beyond this the hidden half is too large to fill: an error
WARN_YAW = 60.0       # beyond this: a warning in FrontalResult.warnings
EYE_Y = 0.42          # canonical eye line, fraction of the output height
EYE_DISTANCE = 0.25   # canonical distance between the eye centres, fraction of the output width
BACKGROUNDS = ("none", "photo")
SKIN_TILE = 384       # default texture px of the face's UV tile (see skin_tile_for)
#: the fill's keep threshold for frontal images (fill.KEEP = 0.5 for the editor's 3D view and the
#: exports): chosen for identity on lfw-dev's even half (benchmarks/ablate_identity.py; docs/BENCHMARKS.md
#: "frontid"): 0.3 keeps more of what the photo saw at grazing angles
FILL_KEEP = 0.3
SAMPLE_PHOTO = True  # frontalize(sample_photo=): seen pixels straight from the photo (see frontalize)
#: frontalize(keep_pitch=): True keeps the fit's pitch (yaw and roll 0).  Off by default: frontalization
#: is rotation identity (issue 8), so every output looks straight at the camera.  Measured for identity on
#: lfw-dev's even half (benchmarks/ablate_identity.py; docs/BENCHMARKS.md "frontid2"): keeping the pitch
#: gives a mean same-identity distance of 0.4351 instead of 0.4409 at |yaw| < 25, 0.4994 vs 0.4998 at 25+
KEEP_PITCH = False
FEATHER_PX = 3.0      # the rendered face fades into the warped photo over this many px (background photo)

LEFT_EYE = slice(42, 48)    # iBUG: the subject's left eye (image right)
RIGHT_EYE = slice(36, 42)


@dataclass
class FrontalResult:
    """What :func:`frontalize` made.

    ``image``: (size,size,4) uint8 RGBA for background "none" (alpha from coverage) or
    (size,size,3) uint8 RGB for "photo" ((H,W,...) of the photo when ``canonical`` is False).
    ``coverage`` (h,w) bool pixels the face covers; ``filled`` (h,w) bool covered pixels whose
    colour came from the mirror side or the smooth fill (not from the photo); ``source`` (h,w)
    uint8 where each pixel's colour came from (``faceedit.render.fill`` PHOTO, MIRROR, SMOOTH;
    255 outside the face); ``visible``
    (h,w) bool covered pixels the photo saw directly; ``confidence`` (h,w) float32 the photo's
    confidence at each pixel; ``triangle`` (h,w) int32 model triangle row or -1; ``depth`` (h,w)
    px; ``pose`` the frontal :class:`~faceedit.fit.Pose` used; ``texture`` the filled
    :class:`~faceedit.render.fill.FilledTexture` (atlas); ``timings`` {step: ms};
    ``warnings`` [str].
    """

    image: np.ndarray
    coverage: np.ndarray
    filled: np.ndarray
    source: np.ndarray
    visible: np.ndarray
    confidence: np.ndarray
    triangle: np.ndarray
    depth: np.ndarray
    pose: object
    texture: object
    timings: dict[str, float] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def work_ms(self) -> float:
        """Milliseconds of this frontalization, without the one-time atlas build."""
        return float(sum(v for k, v in self.timings.items() if k != "atlas"))

    @property
    def coverage_fraction(self) -> float:
        return float(self.coverage.mean())

    @property
    def filled_fraction(self) -> float:
        """Share of the face's pixels that came from the mirror or the smooth fill."""
        n = int(self.coverage.sum())
        return float(self.filled.sum()) / n if n else 0.0


@dataclass
class FrontalParts:
    """Per-model data of the frontalization (built once): the atlas, which atlas triangles are
    drawn frontal (``draw`` (F,) bool: face, eyes, mouth; the head/neck is only an occluder),
    the face ``outline`` (K,) vertex ids that anchor the background mesh, the ``occluders``
    (F',3) of the photo's z-buffer (skin and eyes: the mouth interior hides no skin), the
    ``eyes`` and ``mouth`` rows of the atlas triangles."""

    atlas: object
    draw: np.ndarray
    outline: np.ndarray
    occluders: np.ndarray | None = None
    eyes: slice | None = None
    mouth: slice | None = None


_PARTS: dict[tuple[int, ...], tuple[weakref.ref, FrontalParts]] = {}
_LOCK = threading.Lock()


def skin_tile_for(face_px: float) -> int:
    """The face tile's texture size for a face drawn ``face_px`` wide: about one texel per output
    pixel across the face (measured: 384 for a 512 px canonical output is 40 dB from 512 and ~20%
    faster), a multiple of 64 in 256..1024."""
    return int(np.clip(64 * round(1.15 * float(face_px) / 64), 256, 1024))


def canonical_face_px(size: int) -> float:
    """Width of the face (ear to ear ~2.6 eye distances) in a canonical output of ``size`` px."""
    return 2.6 * EYE_DISTANCE * size


def frontal_parts(model, skin_tile: int = SKIN_TILE, eye_tile: int = 128, mouth_tile: int = 128) -> FrontalParts:
    """The model's :class:`FrontalParts` for a face tile of ``skin_tile`` px (eyeballs and mouth
    ``eye_tile``/``mouth_tile``; cached per model object and tile sizes; ~0.5 s the first time)."""
    from faceedit.render.atlas import atlas_for
    from faceedit.render.background import outline_loop

    key = (id(model), int(skin_tile), int(eye_tile), int(mouth_tile))
    with _LOCK:
        hit = _PARTS.get(key)
        if hit is not None and hit[0]() is model:
            return hit[1]
    atlas = atlas_for(model, skin_tiles=1, skin_tile=int(skin_tile), eye_tile=int(eye_tile), mouth_tile=int(mouth_tile))
    face = model.vertex_masks["face"]
    skin = atlas.part_slice("skin")
    draw = np.ones(atlas.triangles.shape[0], bool)
    draw[skin] = face[atlas.triangles[skin]].all(1)
    outline = outline_loop(atlas.triangles[skin][draw[skin]])
    occ = np.concatenate([atlas.triangles[skin], atlas.triangles[atlas.part_slice("eyes")]])
    parts = FrontalParts(atlas=atlas, draw=draw, outline=outline, occluders=occ,
                         eyes=atlas.part_slice("eyes"), mouth=atlas.part_slice("mouth"))
    with _LOCK:
        _PARTS[key] = (weakref.ref(model, lambda _r, key=key: _PARTS.pop(key, None)), parts)
    return parts


def check_inputs(photo: np.ndarray, model, fit, size: int, background: str) -> list[str]:
    """Raise FrontalizeError for input that cannot be frontalized; return warnings."""
    photo = np.asarray(photo)
    if photo.ndim != 3 or photo.shape[2] != 3 or photo.dtype != np.uint8:
        raise FrontalizeError(f"the photo must be an RGB image (H, W, 3) of bytes, got {photo.shape} {photo.dtype}")
    if background not in BACKGROUNDS:
        raise FrontalizeError(f"unknown background {background!r}: use one of {', '.join(BACKGROUNDS)}")
    if not (32 <= int(size) <= 4096):
        raise FrontalizeError(f"the output size must be 32 to 4096 px, got {size}")
    if (np.asarray(fit.identity).shape[0] != model.n_identity
            or tuple(fit.expression_names) != tuple(model.expression_names)):
        raise FrontalizeError(
            f"the fit was made with another face model ({np.asarray(fit.identity).shape[0]} identity and "
            f"{len(fit.expression_names)} expression weights; the installed model has {model.n_identity} and "
            f"{model.n_expression}): fit the photo again with this model")
    h, w = photo.shape[:2]
    lm = np.asarray(fit.target_landmarks, np.float64)
    tol = 0.05 * max(h, w)
    inside = (lm[:, 0] >= -tol) & (lm[:, 0] <= w - 1 + tol) & (lm[:, 1] >= -tol) & (lm[:, 1] <= h - 1 + tol)
    if inside.mean() < 0.9:
        raise FrontalizeError(
            f"the fit's landmarks lie outside this {w}x{h} px photo: the fit was made on an image of another "
            "size (or another photo); fit this photo again")
    yaw = float(fit.pose.yaw)
    if abs(yaw) > MAX_YAW:
        raise FrontalizeError(
            f"the face is turned {abs(yaw):.0f} degrees (yaw {yaw:+.0f}); frontalization fills the hidden half "
            f"only up to {MAX_YAW:.0f} degrees")
    warnings = []
    if abs(yaw) > WARN_YAW:
        warnings.append(f"the face is turned {abs(yaw):.0f} degrees: most of its far half is filled from the mirror side")
    return warnings


def frontal_pose(model, vertices: np.ndarray, fit, size: int, canonical: bool, rotation: np.ndarray | None = None):
    """The frontal :class:`~faceedit.fit.Pose` (rotation identity, or ``rotation`` (3,3) when
    given, e.g. the fit's pitch alone) for the mesh ``vertices``
    (N,3) cm: canonical — eye centres at ``EYE_Y * size`` height, ``EYE_DISTANCE * size``
    apart, centred in a size x size image; otherwise the fit's scale with the eyes' midpoint
    where the fit put it in the photo."""
    from faceedit.fit import Pose

    rot = np.eye(3) if rotation is None else np.asarray(rotation, np.float64)
    lmv = np.asarray(fit.landmark_vertices, np.int64)
    eyes = np.stack([vertices[lmv[RIGHT_EYE]].mean(0), vertices[lmv[LEFT_EYE]].mean(0)]) @ rot.T  # 2,3 cm
    mid = eyes.mean(0)
    if canonical:
        dist = float(np.linalg.norm(eyes[1, :2] - eyes[0, :2]))
        scale = EYE_DISTANCE * size / max(dist, 1e-6)
        target = np.array([0.5 * size, EYE_Y * size])
    else:
        scale = float(fit.pose.scale)
        target = np.asarray(fit.landmarks_2d, np.float64)[list(range(36, 48))].mean(0)
    translation = target - scale * np.array([mid[0], -mid[1]])
    return Pose(scale=scale, rotation=rot, translation=translation)


def hidden_interior(parts: FrontalParts, xy: np.ndarray, landmark_vertices: np.ndarray, margin: float = 0.25) -> np.ndarray:
    """(F,) bool: eyeball and mouth-interior triangles that cannot show in a render whose points
    are ``xy`` (N,2) px: outside the eye openings' / inner lips' bounding boxes (iBUG 36-47 /
    60-67 of the projected ``landmark_vertices`` (68,)), grown by ``margin`` of their size.
    (Only the part seen through the eyelids and lips is drawn: a large saving, the interior has
    more triangles than the face.)"""
    f = parts.atlas.triangles.shape[0]
    out = np.zeros(f, bool)
    lm = xy[landmark_vertices]
    for sl, groups in ((parts.eyes, (slice(36, 42), slice(42, 48))), (parts.mouth, (slice(60, 68),))):
        if sl is None:
            continue
        c = xy[parts.atlas.triangles[sl]].mean(1)
        inside = np.zeros(c.shape[0], bool)
        for g in groups:
            lo, hi = lm[g].min(0), lm[g].max(0)
            pad = margin * (hi - lo) + 2.0
            inside |= np.all((c >= lo - pad) & (c <= hi + pad), axis=1)
        out[sl] = ~inside
    return out


def background_anchors(model, parts: FrontalParts, fit, v_fit: np.ndarray, xy_out: np.ndarray):
    """Anchors of the background mesh -> (src (K,2) photo px, dst (K,2) output px).

    Along the jaw, the fit's contour correspondences: in the photo the landmarks on the *visible*
    outline (``fit.target_landmarks[:17]``), in the output where those mesh vertices land; so on
    the side turned away the photo's silhouette (not the hidden jaw projected through the cheek)
    is what meets the frontal face, and the photo's face does not show again beside it.  Above
    the jaw (forehead, temples), the face outline vertices that face the camera in the photo."""
    from faceedit.render.texture import camera_points, vertex_normals

    lmv = np.asarray(fit.landmark_vertices, np.int64)
    src = [np.asarray(fit.target_landmarks, np.float64)[:17]]
    dst = [xy_out[lmv[:17]]]
    ol = parts.outline
    brow_y = float(np.median(v_fit[lmv[17:27], 1]))
    upper = ol[v_fit[ol, 1] > brow_y]
    facing = (vertex_normals(v_fit, model.triangles)[upper] @ np.asarray(fit.pose.rotation)[2]) > 0.2
    upper = upper[facing]
    if upper.size:
        src.append(camera_points(v_fit[upper], fit.pose)[0])
        dst.append(xy_out[upper])
    return np.concatenate(src), np.concatenate(dst)


def photo_colours(render, photo: np.ndarray, xy: np.ndarray, photo_xy: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The photo's colour at the surface point of each pixel in ``render.box`` -> (y1-y0, x1-x0, 3)
    uint8: the pixel's triangle (``render.triangle``, rows of ``triangles`` (F,3)) and barycentrics
    in the render (vertices at ``xy`` (V,2) px) carried to the vertices' photo positions
    ``photo_xy`` (V,2) px, sampled bilinearly from ``photo`` (H',W',3) (meaningless where not covered)."""
    import cv2

    from faceedit.render.renderer import retexel

    x0, y0, x1, y1 = render.box
    if x1 <= x0 or y1 <= y0:
        return np.zeros((max(0, y1 - y0), max(0, x1 - x0), 3), np.uint8)
    tex = retexel(render, xy, triangles, np.asarray(photo_xy, np.float64)[triangles])[y0:y1, x0:x1]
    return cv2.remap(np.ascontiguousarray(photo), np.ascontiguousarray(tex[:, :, 0]), np.ascontiguousarray(tex[:, :, 1]),
                     cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def draw_photo(render, photo: np.ndarray, xy: np.ndarray, photo_xy: np.ndarray, triangles: np.ndarray,
               where: np.ndarray, colours: np.ndarray | None = None) -> None:
    """Paint ``render.image`` (H,W,3) uint8 in place at the pixels ``where`` (H,W) bool with the
    photo's colour at the same surface point (:func:`photo_colours`, or ``colours`` when already made)."""
    from faceedit.render.renderer import copy_where

    x0, y0, x1, y1 = render.box
    if x1 <= x0 or y1 <= y0:
        return
    if colours is None:
        colours = photo_colours(render, photo, xy, photo_xy, triangles)
    copy_where(render.image[y0:y1, x0:x1], colours, where[y0:y1, x0:x1])


def composite(face: np.ndarray, coverage: np.ndarray, background: np.ndarray | None,
              feather_px: float = FEATHER_PX) -> np.ndarray:
    """The rendered ``face`` (H,W,3) uint8 over ``background`` (H,W,3) uint8 -> RGB, the
    coverage edge feathered over ``feather_px`` inside the face; without background -> RGBA
    (H,W,4) with alpha = coverage."""
    import cv2

    if background is None:  # (cv2's channel insertion: ~2.5x faster than np.dstack at 512 px)
        out = cv2.cvtColor(np.ascontiguousarray(face, np.uint8), cv2.COLOR_RGB2RGBA)
        out[:, :, 3] = np.asarray(coverage, bool).view(np.uint8) * np.uint8(255)
        return out
    dist = cv2.distanceTransform(coverage.astype(np.uint8), cv2.DIST_L2, 3)
    a = np.clip(dist / max(feather_px, 1e-6), 0.0, 1.0)[:, :, None]
    out = face.astype(np.float32) * a + background.astype(np.float32) * (1.0 - a)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def frontalize(photo: np.ndarray, model, fit, *, neutral: bool = False, size: int = 512,
               background: str = "none", canonical: bool = True, expression: np.ndarray | None = None,
               fill: bool = True, blend: bool = True, texture=None, should_cancel=None,
               parallel: bool = True, sample_photo: bool | None = None, fill_keep: float = FILL_KEEP,
               fill_margin: float | None = None, identity_weight: float = 1.0,
               keep_pitch: bool = KEEP_PITCH, silhouette_cm: float = 0.0) -> FrontalResult:
    """Render the fitted face frontal.

    ``photo`` (H,W,3) uint8 the photo ``fit`` (a FitResult of ``model``) was made on.
    ``neutral``: expression weights 0 (else the fit's, or ``expression`` (K,) when given, e.g.
    the editor's slider values).  ``size``: output px (canonical).  ``background``: "none"
    (RGBA, alpha from coverage) or "photo" (the photo around the face warped to follow the head).
    ``canonical``: eyes at fixed positions in a size x size image; False: the photo's own frame
    and scale.  ``fill``/``blend``: symmetric fill and its Poisson blend (off: for comparison).
    ``texture``: the ``FrontalResult.texture`` of an earlier call with the same photo and fit
    (skips the texture and fill steps: a slider change or another option re-renders only).
    ``should_cancel()``: polled between steps (raises Cancelled).  ``parallel``: compute the output
    geometry in a second thread while the texture is made (the same result; False: one thread).
    ``sample_photo``: the pixels the photo saw take its colour at the same surface point directly
    (output pixel -> triangle and barycentrics -> the point projected with the fit's pose -> the
    photo, bilinear: one resampling, :func:`faceedit.render.renderer.retexel`); the atlas texture
    (photo -> atlas -> output, two resamplings) only for the filled pixels.  False: every pixel
    from the atlas.  None (default): :data:`SAMPLE_PHOTO` when the texture is made here or is a
    ``plain`` one (an earlier call's), False for a caller's own texture (e.g. one with wrinkles
    painted on it: its colours are what must show).  ``fill_keep``: the fill's ``keep`` (a texel the
    photo saw at a lower confidence takes its mirror's colour when that was seen better;
    ``faceedit.render.fill.symmetric_fill``); ``fill_margin``: its ``margin`` (None: the fill's).
    ``identity_weight``: the drawn geometry's identity weights are the fit's times this (1: the
    fitted shape; 0: the model's mean shape, as Hassner et al. 2015's generic shape; the texture
    and the photo's colours still follow the fitted shape, so only the depth drawn changes).
    ``keep_pitch``: the output keeps the fit's pitch (yaw and roll 0; default :data:`KEEP_PITCH`, False:
    rotation identity).
    ``silhouette_cm``: > 0: on the half turned away, the texture's confidence falls to 0 outside the
    photo's detected jaw contour (``fit.target_landmarks``), over this many cm inside it
    (:func:`faceedit.render.silhouette.silhouette_weight`); those texels are filled from the mirror.
    Raises FrontalizeError for a fit of another model, another image's fit, |yaw| > 75 degrees.
    (Its matrix products run on one BLAS thread: OpenBLAS's pool is slower for these sizes and much
    slower when the other core is busy; ``faceedit.fit._blas``.)
    """
    from faceedit.fit._blas import single_threaded_blas

    with single_threaded_blas():
        return _frontalize(photo, model, fit, neutral=neutral, size=size, background=background, canonical=canonical,
                           expression=expression, fill=fill, blend=blend, texture=texture,
                           should_cancel=should_cancel, parallel=parallel, sample_photo=sample_photo,
                           fill_keep=fill_keep, fill_margin=fill_margin, identity_weight=identity_weight,
                           keep_pitch=keep_pitch, silhouette_cm=silhouette_cm)


def _frontalize(photo, model, fit, *, neutral, size, background, canonical, expression, fill, blend, texture,
                should_cancel, parallel, sample_photo, fill_keep, fill_margin=None, identity_weight=1.0,
                keep_pitch=False, silhouette_cm=0.0) -> FrontalResult:
    """:func:`frontalize`'s steps."""
    from faceedit.errors import Cancelled
    from faceedit.fit._blas import single_threaded_blas
    from faceedit.render.background import warp_background
    from faceedit.render.fill import PHOTO, symmetric_fill
    from faceedit.render.renderer import lookup, render_geometry, shade
    from faceedit.render.texture import facing_cosine, camera_points, texture_with_confidence

    timings: dict[str, float] = {}
    t0 = time.perf_counter()

    def step(name):
        nonlocal t0
        t = time.perf_counter()
        timings[name] = (t - t0) * 1000.0
        t0 = t
        if should_cancel is not None and should_cancel():
            raise Cancelled("frontalization cancelled")

    photo = np.asarray(photo)
    warnings = check_inputs(photo, model, fit, size, background)
    face_px = canonical_face_px(size) if canonical else 16.0 * float(fit.pose.scale)
    parts = frontal_parts(model, skin_tile_for(face_px))
    step("atlas")  # ~0 ms, except the first time for a model and tile size (built, then cached)
    atlas = parts.atlas
    reuse = texture is not None and texture.layout is atlas
    seen_xy = getattr(texture, "photo_xy", None) if reuse else None  # the photo px of the vertices
    if sample_photo is None:
        sample_photo = SAMPLE_PHOTO and (not reuse or bool(getattr(texture, "plain", False)))
    # the geometry the photo shows: for the texture, the background and the default output
    # (not computed on a re-render with the texture given, e.g. a slider move)
    need_fit = not reuse or background == "photo" or (sample_photo and seen_xy is None) or (not neutral and expression is None)
    v_fit = fit.cached_mesh_vertices(model) if need_fit else None  # shared with the 3D view's texture
    step("prepare")
    shape = (size, size) if canonical else photo.shape[:2]

    def geometry():
        """Where each output pixel lands on the mesh (needs no texture)."""
        with single_threaded_blas():
            return _geometry()

    def _geometry():
        ident = np.asarray(fit.identity, np.float64) * float(identity_weight)
        if neutral:
            v_out = model.vertices(ident, np.zeros(model.n_expression))
        elif expression is not None:
            v_out = model.vertices(ident, np.asarray(expression, np.float64))
        elif identity_weight != 1.0:
            v_out = model.vertices(ident, fit.expression)
        else:
            v_out = v_fit
        rot = None
        if keep_pitch:
            from faceedit.fit.camera import rotation_from_angles

            rot = rotation_from_angles(0.0, float(fit.pose.pitch), 0.0)
        pose = frontal_pose(model, v_out, fit, size, canonical, rotation=rot)
        xy, z = camera_points(v_out, pose)
        view = np.asarray(pose.rotation, np.float64)[2].astype(np.float32)
        toward = facing_cosine(np.asarray(v_out, np.float32), atlas.triangles, view, normalize=False)
        cull = ~parts.draw | (toward <= 0) | hidden_interior(parts, xy, np.asarray(fit.landmark_vertices, np.int64))
        geom = render_geometry(xy, z, atlas.triangles, atlas.corner_px, shape, cull=cull)
        back = None
        if background == "photo":
            src, dst = background_anchors(model, parts, fit, v_fit, xy)
            back = warp_background(photo, src, dst, shape)
        sxy = direct = None
        if sample_photo:  # the photo's colours of the output pixels need no texture either
            sxy = seen_xy if seen_xy is not None else camera_points(v_fit, fit.pose)[0]
            direct = photo_colours(geom, photo, xy, sxy, atlas.triangles)
        return pose, geom, back, xy, sxy, direct

    if reuse:
        filled = texture
        pose, geom, back, xy_out, sxy, direct = geometry()
    else:
        # the output geometry is independent of the texture: on a second core while the texture
        # and the fill are made (the compiled kernels and most numpy work release the GIL)
        worker = _Background(geometry) if parallel else None
        try:
            tex = texture_with_confidence(photo, v_fit, fit.pose, atlas, occluders=parts.occluders)
            if silhouette_cm > 0:
                from faceedit.render.silhouette import silhouette_weight

                tex.confidence *= silhouette_weight(atlas, v_fit, fit.pose, fit.landmark_vertices, fit.target_landmarks,
                                                    float(silhouette_cm) * float(fit.pose.scale))
            step("texture")
            fkw = {} if fill_margin is None else {"margin": float(fill_margin)}
            filled = symmetric_fill(tex, atlas.mirror, keep=fill_keep, blend=blend, **fkw) if fill else _unfilled(tex)
            filled.plain = True
            step("fill")
        finally:
            if worker is not None:
                worker.thread.join()
        pose, geom, back, xy_out, sxy, direct = worker.result() if worker is not None else geometry()
        filled.photo_xy = sxy if sxy is not None else camera_points(v_fit, fit.pose)[0]
    r = shade(geom, filled.image)
    src_code = lookup(r.texel, r.coverage, filled.source, fill=255)
    if sample_photo:
        draw_photo(r, photo, xy_out, sxy, atlas.triangles, r.coverage & (src_code == PHOTO), colours=direct)
    step("render")
    conf = lookup(r.texel, r.coverage, filled.confidence, fill=0.0)
    is_filled = r.coverage & (src_code != PHOTO)
    image = composite(r.image, r.coverage, back)  # back: the warped photo, or None
    step("composite")
    tri = np.where(r.triangle >= 0, atlas.rows[np.maximum(r.triangle, 0)], -1).astype(np.int32)
    return FrontalResult(image=image, coverage=r.coverage, filled=is_filled, source=src_code, visible=r.coverage & (src_code == PHOTO),
                         confidence=conf, triangle=tri, depth=r.depth, pose=pose, texture=filled,
                         timings=timings, warnings=warnings)


class _Background:
    """``fn()`` run in a thread; ``result()`` after ``thread.join()`` returns it or raises its error."""

    def __init__(self, fn):
        self._out = self._err = None

        def run():
            try:
                self._out = fn()
            except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
                self._err = exc

        self.thread = threading.Thread(target=run, name="frontalize-geometry", daemon=True)
        self.thread.start()

    def result(self):
        if self._err is not None:
            raise self._err
        return self._out


def _unfilled(tex):
    """The projected texture as a FilledTexture without any fill (unseen texels black)."""
    from faceedit.render.fill import PHOTO, SMOOTH, FilledTexture

    source = np.full(tex.covered.shape, 255, np.uint8)
    source[tex.covered] = SMOOTH
    source[tex.covered & tex.visible] = PHOTO
    conf = tex.confidence if tex.confidence is not None else tex.visible.astype(np.float32)
    return FilledTexture(image=tex.image, source=source, confidence=conf, covered=tex.covered, layout=tex.layout)


__all__ = ["BACKGROUNDS", "EYE_DISTANCE", "EYE_Y", "FILL_KEEP", "KEEP_PITCH", "MAX_YAW", "SAMPLE_PHOTO", "FrontalResult", "composite", "draw_photo",
           "photo_colours",
           "frontal_pose",
           "frontalize", "frontal_parts", "check_inputs", "skin_tile_for", "canonical_face_px"]
