"""The wrinkle browser's "Preview" pane: one table row's patch on the current face.

The row's wrinkle layer (``faceedit.wrinkles.apply.contrast`` of its luminance: the detail, not
its skin colour) is blended into the face's UV texture at the row's region
(``apply.blend_layer``, Poisson, eyes and lips kept out); the face is rendered at the photo's
pose over the region's window with and without it and the difference is added to the photo,
so only that region's wrinkles change.  Shown beside the photo, cropped to the region.  Computed off the UI thread;
the synthesis cache (``faceedit.expression.synthesize.build_cache``) of the (photo, fit) is
reused between rows.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QHBoxLayout, QLabel, QPushButton, QSizePolicy, QVBoxLayout, QWidget

from faceedit.gui.wrinkle_model import region_label, rgb_pixmap


@dataclass
class PatchPreview:
    """``row`` id, ``region``; ``before`` / ``after`` (h,w,3) uint8 crops of the photo and of the
    photo with the row's wrinkles at ``crop`` (x0, y0, x1, y1) px; ``image`` the whole result;
    ``cache`` the SynthesisCache (pass it back); ``fit`` it was made for; ``ms``."""

    row: int
    region: str
    before: np.ndarray
    after: np.ndarray
    crop: tuple[int, int, int, int]
    image: np.ndarray
    cache: object
    fit: object
    ms: float


def region_crop(model, cache, fit, box, shape: tuple[int, int], margin: float = 0.6) -> tuple[int, int, int, int]:
    """The photo window (x0, y0, x1, y1) px around a region ``box`` (UVBox) of the fitted face:
    its corners and centre through the mesh (``regions.surface_points``) projected with the fit's
    pose, widened by ``margin`` of its size on each side, clipped to ``shape`` (h, w)."""
    from faceedit.fit import project
    from faceedit.wrinkles.regions import surface_points

    us = np.linspace(box.u0, box.u1, 5)
    vs = np.linspace(box.v0, box.v1, 5)
    uv = np.stack(np.meshgrid(us, vs), -1).reshape(-1, 2)
    pts = surface_points(model, cache.parts.atlas, uv, cache.v_fit)
    pts = pts[np.isfinite(pts).all(1)]
    h, w = shape
    if len(pts) == 0:
        return 0, 0, w, h
    xy = project(pts, fit.pose)
    lo, hi = xy.min(0), xy.max(0)
    pad = margin * float(max(hi - lo)) + 4
    x0, y0 = int(max(0, np.floor(lo[0] - pad))), int(max(0, np.floor(lo[1] - pad)))
    x1, y1 = int(min(w, np.ceil(hi[0] + pad))), int(min(h, np.ceil(hi[1] + pad)))
    return x0, y0, max(x1, x0 + 1), max(y1, y0 + 1)


def preview_patch(photo: np.ndarray, model, fit, row: int, region: str, patch: np.ndarray, *,
                  cache=None, cancel=None) -> PatchPreview:
    """The photo with ``patch``'s (h,w,3) uint8 wrinkle layer in ``region`` of the fitted face.

    The synthesis cache (``expression.synthesize.build_cache``: the photo-scale atlas, its filled
    texture, the fitted mesh) gives the texture; the row's layer is blended into it
    (``wrinkles.apply.blend_layer``); the face is rendered at the photo's pose
    (``render.renderer.render_textured``, front-facing triangles) over the region's window with
    and without it, and the difference is added to the photo, so only the region changes and the
    rest keeps the photo's own pixels.  ``cache``: a SynthesisCache of this (photo, fit) to reuse."""
    import time

    from faceedit.errors import Cancelled
    from faceedit.expression.synthesize import build_cache
    from faceedit.render.renderer import render_textured
    from faceedit.render.texture import camera_points, facing_cosine
    from faceedit.wrinkles.apply import LAYER_SIGMA, blend_layer, contrast
    from faceedit.wrinkles.features import luminance
    from faceedit.wrinkles.regions import keep_out_polygons, region_boxes, skin_tile_of

    t0 = time.perf_counter()
    if cache is None:
        cache = build_cache(photo, model, fit)
    if cancel is not None and cancel():
        raise Cancelled("wrinkle preview cancelled")
    box = region_boxes(model)[region]
    atlas = cache.parts.atlas
    base = cache.texture
    layer = contrast(luminance(patch), LAYER_SIGMA)
    changed = blend_layer(base.image, box, skin_tile_of(atlas), layer, 1.0, keep_out_polygons(model))
    x0, y0, x1, y1 = crop = region_crop(model, cache, fit, box, photo.shape[:2])
    xy, z = camera_points(cache.v_fit, fit.pose)
    view = np.asarray(fit.pose.rotation, np.float64)[2].astype(np.float32)
    cull = facing_cosine(np.asarray(cache.v_fit, np.float32), atlas.triangles, view, normalize=False) <= 0
    off = np.array([x0, y0], np.float64)
    shape = (y1 - y0, x1 - x0)
    r0 = render_textured(xy - off, z, atlas.triangles, atlas.corner_px, base.image, shape, cull=cull)
    r1 = render_textured(xy - off, z, atlas.triangles, atlas.corner_px, changed, shape, cull=cull)
    delta = r1.image[:, :, :3].astype(np.float32) - r0.image[:, :, :3].astype(np.float32)
    delta[~(r0.coverage & r1.coverage)] = 0
    image = np.array(photo, copy=True)
    image[y0:y1, x0:x1] = np.clip(image[y0:y1, x0:x1].astype(np.float32) + delta + 0.5, 0, 255).astype(np.uint8)
    return PatchPreview(row, region, np.ascontiguousarray(photo[y0:y1, x0:x1]),
                        np.ascontiguousarray(image[y0:y1, x0:x1]), crop, image, cache, fit,
                        1000.0 * (time.perf_counter() - t0))


class PreviewPane(QWidget):
    """Photo and photo-with-the-row's-wrinkles side by side.  ``previewRequested()`` when the
    button is pressed (the browser starts the work and calls :meth:`set_preview`)."""

    previewRequested = Signal()

    def __init__(self) -> None:
        super().__init__()
        self.setObjectName("wrinkle-preview")
        self.preview: PatchPreview | None = None
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.button = QPushButton("Preview on This Face")
        self.button.setObjectName("wrinkle-preview-button")
        self.button.setToolTip("Blend the selected row's wrinkles into its region of the current face")
        self.button.clicked.connect(self.previewRequested)
        lay.addWidget(self.button)
        pics = QHBoxLayout()
        self.before_label = QLabel("Photo")
        self.after_label = QLabel("With the row's wrinkles")
        for lab in (self.before_label, self.after_label):
            lab.setAlignment(Qt.AlignCenter)
            lab.setMinimumSize(120, 120)
            lab.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Expanding)
            pics.addWidget(lab, 1)
        self.before_label.setObjectName("wrinkle-preview-before")
        self.after_label.setObjectName("wrinkle-preview-after")
        lay.addLayout(pics, 1)
        self.info = QLabel("Select one row, then Preview.")
        self.info.setObjectName("wrinkle-preview-info")
        self.info.setWordWrap(True)
        lay.addWidget(self.info)

    def set_preview(self, preview: PatchPreview | None, message: str = "") -> None:
        self.preview = preview
        if preview is None:
            self.before_label.setPixmap(rgb_pixmap(np.zeros((1, 1, 3), np.uint8)))
            self.after_label.setPixmap(rgb_pixmap(np.zeros((1, 1, 3), np.uint8)))
            self.info.setText(message or "Select one row, then Preview.")
            return
        self._show()
        self.info.setText(message or f"Row {preview.row}'s wrinkles in the {region_label(preview.region).lower()} "
                                     f"of this face (left: the photo) · {preview.ms:.0f} ms")

    def _show(self) -> None:
        p = self.preview
        if p is None:
            return
        side = max(80, min(self.before_label.width(), self.before_label.height()))
        for lab, img in ((self.before_label, p.before), (self.after_label, p.after)):
            lab.setPixmap(rgb_pixmap(img).scaled(side, side, Qt.KeepAspectRatio, Qt.SmoothTransformation))

    def resizeEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().resizeEvent(event)
        self._show()
