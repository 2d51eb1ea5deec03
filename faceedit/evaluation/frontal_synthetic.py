"""Synthetic ground truth for frontalization: the model drawn with a known texture at a yaw,
frontalized, and compared with the frontal render of the same textured model.

No Qt.  The known texture is an atlas image (``faceedit.render.atlas``, the frontal atlas:
face tile, eyes, mouth).  The "photo" is :func:`faceedit.render.renderer.render_textured` of the
posed mesh on a grey background; the fit is the true one (pose, identity, expression), so the
comparison measures the frontalization, not the fitter.  PSNR (dB, peak 255) is taken over the
reference's face pixels, over its hidden half (the side of the face midline turned away from
the camera) and over the pixels the photo did not see.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

METHODS = ("none", "nearest", "mirror_paste", "symmetric")


@dataclass
class RoundTrip:
    """PSNR per method: ``face``, ``hidden_half``, ``unseen`` {method: dB}; ``unseen_fraction``
    of the face pixels; ``images`` {method: (S,S,3) uint8} and ``reference`` for inspection."""

    yaw: float
    face: dict[str, float]
    hidden_half: dict[str, float]
    unseen: dict[str, float]
    unseen_fraction: float
    images: dict[str, np.ndarray]
    reference: np.ndarray


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> float:
    """PSNR (dB, peak 255) of two (H,W,3) uint8 images over ``mask`` (H,W) bool."""
    d = a[mask].astype(np.float64) - b[mask].astype(np.float64)
    mse = float(np.mean(d * d)) if d.size else 0.0
    return float("inf") if mse == 0 else 10.0 * np.log10(255.0 ** 2 / mse)


def true_fit(model, identity: np.ndarray, expression: np.ndarray, pose):
    """A FitResult holding the true parameters (landmarks = the projected ICT landmark vertices)."""
    from faceedit.fit import FitResult
    from faceedit.fit.camera import project

    lmv = np.asarray(model.landmark_vertices, np.int64)
    lm = project(model.vertices(identity, expression, lmv), pose)
    return FitResult(pose=pose, identity=identity, expression=expression, expression_names=model.expression_names,
                     method="fixed", landmark_vertices=lmv, target_landmarks=lm, landmarks_2d=lm,
                     residuals=np.zeros(68), energy=0.0)


def frontal_parts_for(model, size: int):
    """The FrontalParts ``frontalize`` uses for a canonical output of ``size`` px."""
    from faceedit.render.frontalize import canonical_face_px, frontal_parts, skin_tile_for

    return frontal_parts(model, skin_tile_for(canonical_face_px(size)))


def render_photo(model, texture: np.ndarray, vertices: np.ndarray, pose, shape: tuple[int, int],
                 background: int = 128, size: int = 256) -> np.ndarray:
    """The textured frontal atlas parts (the atlas of a ``size`` px frontalization) of the mesh
    ``vertices`` (N,3) seen with ``pose``, on a flat grey background -> (H,W,3) uint8."""
    from faceedit.render.renderer import render_textured
    from faceedit.render.texture import camera_points, face_normals

    parts = frontal_parts_for(model, size)
    if texture.shape[:2] != parts.atlas.shape:
        raise ValueError(f"the texture is {texture.shape[:2]}, the atlas of a {size} px frontalization is {parts.atlas.shape}")
    atlas = parts.atlas
    xy, z = camera_points(vertices, pose)
    fn = face_normals(vertices, atlas.triangles) @ np.asarray(pose.rotation)[2]
    r = render_textured(xy, z, atlas.triangles, atlas.corner_px, texture, shape, cull=~parts.draw | (fn <= 0))
    out = r.image.copy()
    out[~r.coverage] = background
    return out


def round_trip(model, texture: np.ndarray, yaw: float, identity: np.ndarray | None = None,
               expression: np.ndarray | None = None, size: int = 256, photo_px: int = 400) -> RoundTrip:
    """Draw the model with ``texture`` (atlas-shaped (H,W,3) uint8) at ``yaw`` degrees in a
    ``photo_px`` square photo, frontalize it at ``size`` px with each method of ``METHODS``
    ("none": unseen texels black; "nearest": the nearest seen colour, the old texture fill;
    "mirror_paste": mirror colours without the Poisson blend; "symmetric": the product) and
    compare with the frontal render of the same textured model."""
    from faceedit.fit import Pose
    from faceedit.render.fill import PHOTO, FilledTexture, symmetric_fill
    from faceedit.render.frontalize import FILL_KEEP, frontal_pose, frontalize
    from faceedit.render.texture import _fill_from_visible, texture_with_confidence

    identity = np.zeros(model.n_identity) if identity is None else identity
    expression = np.zeros(model.n_expression) if expression is None else expression
    v = model.vertices(identity, expression)
    atlas = frontal_parts_for(model, size).atlas
    # the photo: face about 55% of its width, turned by yaw
    scale = 0.55 * photo_px / 16.0
    centre = np.array([photo_px / 2.0, photo_px / 2.0])
    mid = v[model.landmark_vertices[27]]
    pose = Pose.from_angles(float(yaw), 0.0, 0.0, scale, np.zeros(2))
    from faceedit.render.texture import camera_points

    t = centre - camera_points(mid[None], pose)[0][0]
    pose = Pose.from_angles(float(yaw), 0.0, 0.0, scale, t)
    photo = render_photo(model, texture, v, pose, (photo_px, photo_px), size=size)
    fit = true_fit(model, identity, expression, pose)
    # the reference: the frontal render of the same textured model, at the pose frontalize uses
    fpose = frontal_pose(model, v, fit, size, True)
    reference = render_photo(model, texture, v, fpose, (size, size), background=0, size=size)
    tex = texture_with_confidence(photo, v, pose, atlas)
    variants = {}
    for method in METHODS:
        if method == "symmetric":
            filled = symmetric_fill(tex, atlas.mirror, keep=FILL_KEEP)  # as frontalize fills
        elif method == "mirror_paste":
            filled = symmetric_fill(tex, atlas.mirror, keep=FILL_KEEP, blend=False)
        else:
            img = tex.image.copy()
            if method == "nearest":
                _fill_from_visible(img, tex.visible)
            src = np.where(tex.visible, PHOTO, 2).astype(np.uint8)
            filled = FilledTexture(image=img, source=src, confidence=tex.confidence, covered=tex.covered, layout=atlas)
        filled.plain = True  # its seen texels are the photo's projection: frontalize samples the photo there (the product's way)
        variants[method] = frontalize(photo, model, fit, size=size, texture=filled)
    sym = variants["symmetric"]
    face = (reference.max(2) > 0) & sym.coverage
    lm = camera_points(v[model.landmark_vertices], fpose)[0]
    mid_x = 0.5 * (lm[36:42, 0].mean() + lm[42:48, 0].mean())
    xs = np.arange(size)[None, :].repeat(size, 0)
    # positive yaw turns the subject's right side (image left in the frontal view) away
    hidden = face & ((xs < mid_x) if yaw > 0 else (xs > mid_x))
    unseen = face & ~sym.visible
    out = RoundTrip(yaw=float(yaw), face={}, hidden_half={}, unseen={},
                    unseen_fraction=float(unseen.sum()) / max(1, int(face.sum())),
                    images={}, reference=reference)
    for method, r in variants.items():
        img = r.image[:, :, :3]
        out.images[method] = img
        out.face[method] = psnr(img, reference, face)
        out.hidden_half[method] = psnr(img, reference, hidden)
        out.unseen[method] = psnr(img, reference, unseen)
    return out


def known_texture(model, photo: np.ndarray, fit, size: int = 256) -> np.ndarray:
    """A realistic known texture: the frontal atlas texture (of a ``size`` px frontalization) of a
    (near-frontal) photo and its fit, symmetrically filled -> atlas-shaped (H,W,3) uint8."""
    from faceedit.render.fill import symmetric_fill
    from faceedit.render.texture import texture_with_confidence

    atlas = frontal_parts_for(model, size).atlas
    v = model.vertices(fit.identity, fit.expression)
    return symmetric_fill(texture_with_confidence(photo, v, fit.pose, atlas), atlas.mirror).image


def symmetrized(model, texture: np.ndarray, lighting: float = 0.0, size: int = 256) -> np.ndarray:
    """``texture`` (atlas-shaped (H,W,3) uint8) made left-right symmetric (the mean of each texel
    and its mirror texel), then lit ``1 + lighting * clip(x / 8 cm, -1, 1)`` (x of the texel's
    point on the neutral mesh: one side brighter) -> (H,W,3) uint8.  A face that is symmetric
    up to the lighting: what the symmetric fill assumes, with the lighting difference the
    Poisson blend must hide."""
    from faceedit.render.fill import sample_mirror

    atlas = frontal_parts_for(model, size).atlas
    h, w = atlas.shape
    t = texture.astype(np.float32)
    covered = np.zeros(h * w, np.float32)
    covered[atlas.texel_index] = 1.0
    covered = covered.reshape(h, w)
    mc, mw = sample_mirror(t, covered, atlas.mirror)
    sym = np.where((mw > 0)[:, :, None], 0.5 * (t + mc), t)
    if lighting:
        v = np.asarray(model.neutral, np.float64)
        x = np.zeros(h * w)
        x[atlas.texel_index] = (v[atlas.texel_corners][:, :, 0] * atlas.texel_bary).sum(1)
        sym = sym * (1.0 + lighting * np.clip(x.reshape(h, w) / 8.0, -1.0, 1.0))[:, :, None]
    return np.clip(sym + 0.5, 0, 255).astype(np.uint8)
