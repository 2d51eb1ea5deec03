"""Refined landmarks: the mean of several runs of the 68-point shape predictor.

dlib's predictor is a regression-tree cascade: its output depends on the start box and it
is not mirror-symmetric, so the mean of its predictions on slightly different inputs cancels
part of its error.  The inputs ("variants"), in the order they are used:

0. the photo and the face box itself (today's single prediction);
1. the horizontally mirrored photo and the mirrored box, the points mapped back with the
   iBUG left/right map (:func:`faceedit.landmarks.mirror_landmarks`);
2-3. the box shifted by +-3 % of its height along y;
4-5. the box scaled by 0.95 and 1.05 about its centre;
6-7. the box shifted by +-3 % of its width along x.

(For four variants, mirror + y shifts was the best of the three pairs on the even half of HELEN
test: contour error 0.0389, against 0.0392 with x shifts and 0.0394 with scales.)

``variants=n`` averages the first ``n`` (1 = the single prediction, 2 = photo + mirror).
The default, :data:`DEFAULT_VARIANTS` = 4, was chosen on the even-indexed half of HELEN test
(the fewest variants within 1 % of the best contour error: 0.0410 / 0.0398 / 0.0389 / 0.0389
for 1 / 2 / 4 / 8) and checked on the odd half (0.0411 / 0.0402 / 0.0399 / 0.0395);
``benchmarks/bench_refine.py``, docs/BENCHMARKS.md.

This module only builds the variants and combines the predictions; the predictor itself is
passed in as ``predict(rgb, box) -> (68, 2) px`` (``faceedit.landmarks.detect`` does so), so it
has no dlib dependency and no import of ``detect``.  Boxes are ``(x0, y0, x1, y1)`` px edges,
points ``(68, 2)`` px pixel centres, as in ``detect``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from faceedit.landmarks import N_LANDMARKS, mirror_landmarks

Box = tuple[float, float, float, float]
Predict = Callable[[np.ndarray, Box], np.ndarray]

#: the number of variants detection averages unless told otherwise (measured, see the module doc)
DEFAULT_VARIANTS = 4
#: box shift of variants 2-3 and 6-7 (fraction of the box height / width)
SHIFT = 0.03
#: box scales of variants 4-5
SCALES = (0.95, 1.05)


@dataclass(frozen=True)
class Variant:
    """One predictor input: ``mirror`` the photo; the box shifted by ``dx``, ``dy`` (fractions of
    its width, height) and scaled by ``scale`` about its centre."""

    mirror: bool = False
    dx: float = 0.0
    dy: float = 0.0
    scale: float = 1.0


#: the variants in the order ``variants=n`` takes them
VARIANTS: tuple[Variant, ...] = (
    Variant(),
    Variant(mirror=True),
    Variant(dy=SHIFT),
    Variant(dy=-SHIFT),
    Variant(scale=SCALES[0]),
    Variant(scale=SCALES[1]),
    Variant(dx=SHIFT),
    Variant(dx=-SHIFT),
)
MAX_VARIANTS = len(VARIANTS)


def check_variants(variants) -> int:
    """``variants`` as an int in 1..MAX_VARIANTS (None -> DEFAULT_VARIANTS); ValueError otherwise."""
    if variants is None:
        return DEFAULT_VARIANTS
    if isinstance(variants, bool) or not isinstance(variants, (int, np.integer)) \
            or not 1 <= variants <= MAX_VARIANTS:
        raise ValueError(f"the number of landmark variants must be an integer 1-{MAX_VARIANTS} "
                         f"(1 = a single prediction), got {variants!r}")
    return int(variants)


def variant_box(box: Box, variant: Variant, width: int) -> Box:
    """The box ``(x0, y0, x1, y1)`` px a variant runs the predictor in, in the coordinates of the
    photo it runs on (mirrored when ``variant.mirror``; ``width`` is the photo's width, px)."""
    x0, y0, x1, y1 = (float(v) for v in box)
    w, h = x1 - x0, y1 - y0
    cx, cy = (x0 + x1) / 2 + variant.dx * w, (y0 + y1) / 2 + variant.dy * h
    hw, hh = variant.scale * w / 2, variant.scale * h / 2
    x0, x1 = cx - hw, cx + hw
    if variant.mirror:
        x0, x1 = width - x1, width - x0  # edges: pixel column j -> width - 1 - j
    return (x0, cy - hh, x1, cy + hh)


def predict_variants(predict: Predict, rgb: np.ndarray, box: Box, variants: int,
                     first: np.ndarray | None = None) -> np.ndarray:
    """The predictions of the first ``variants`` inputs -> ``(variants, 68, 2) float64`` px, all
    in ``rgb``'s coordinates and iBUG order.  ``rgb`` ``(H, W, 3) uint8``; ``first``, when given,
    is variant 0's prediction already made (it is not run again)."""
    n = check_variants(variants)
    width = rgb.shape[1]
    mirrored = None
    out = np.empty((n, N_LANDMARKS, 2))
    for k, v in enumerate(VARIANTS[:n]):
        if k == 0 and first is not None:
            out[0] = np.asarray(first, np.float64).reshape(N_LANDMARKS, 2)
            continue
        b = variant_box(box, v, width)
        if v.mirror:
            if mirrored is None:
                mirrored = np.ascontiguousarray(rgb[:, ::-1])
            out[k] = mirror_landmarks(predict(mirrored, b), width)
        else:
            out[k] = predict(rgb, b)
    return out


def refine_landmarks(predict: Predict, rgb: np.ndarray, box: Box, variants: int | None = None,
                     first: np.ndarray | None = None) -> np.ndarray:
    """The mean of :func:`predict_variants` -> ``(68, 2) float64`` px (``variants=1``: the single
    prediction itself)."""
    return predict_variants(predict, rgb, box, check_variants(variants), first).mean(axis=0)


__all__ = ["DEFAULT_VARIANTS", "MAX_VARIANTS", "SCALES", "SHIFT", "VARIANTS", "Variant", "check_variants",
           "predict_variants", "refine_landmarks", "variant_box"]
