"""The paper's landmark error (Hong et al. 2020, Eq. 8-9) and yaw binning.

All point arrays are image pixels, iBUG 68-point order (0-based indices):
contour = 0-16, outer eye corners = 36 (subject's right) and 45 (subject's left).

Eq. 8-9: the error of one image is the mean Euclidean distance between the
annotated points and the fitted points, divided by the distance between the
annotation's outer eye corners.  It is dimensionless (a fraction of the
outer-inter-ocular distance).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

N_LANDMARKS = 68
CONTOUR = np.arange(0, 17)
ALL = np.arange(0, N_LANDMARKS)
OUTER_EYE_CORNERS = (36, 45)

# |yaw| bins in degrees: [lo, hi); the last bin is closed and takes everything >= 45
YAW_BINS: tuple[tuple[float, float], ...] = ((0.0, 15.0), (15.0, 30.0), (30.0, 45.0), (45.0, 90.0))
YAW_BIN_LABELS: tuple[str, ...] = ("0-15", "15-30", "30-45", "45-90")


def _points(a, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must be an (n,2) array of pixel coordinates, got shape {arr.shape}")
    return arr


def outer_eye_distance(annotation) -> float:
    """Distance (px) between the outer eye corners (iBUG 36 and 45) of a (68,2) annotation."""
    ann = _points(annotation, "annotation")
    if ann.shape[0] != N_LANDMARKS:
        raise ValueError(f"annotation must have {N_LANDMARKS} points, got {ann.shape[0]}")
    d = float(np.linalg.norm(ann[OUTER_EYE_CORNERS[0]] - ann[OUTER_EYE_CORNERS[1]]))
    if not np.isfinite(d) or d <= 0.0:
        raise ValueError("the annotation's outer eye corners (iBUG 36 and 45) coincide; cannot normalise")
    return d


def normalised_error(predicted, annotation, indices: Sequence[int] | np.ndarray = ALL) -> float:
    """Eq. 8-9: mean distance between ``predicted[indices]`` and ``annotation[indices]`` (px),
    divided by the annotation's outer-eye-corner distance.

    ``predicted`` and ``annotation`` are (68,2) px.  Points of ``predicted`` that are NaN
    (e.g. a landmark a model does not define) are left out of the mean; if none is left
    the result is NaN.
    """
    pred = _points(predicted, "predicted")
    ann = _points(annotation, "annotation")
    if pred.shape != ann.shape:
        raise ValueError(f"predicted {pred.shape} and annotation {ann.shape} must have the same shape")
    idx = np.asarray(indices, dtype=np.int64)
    d = np.linalg.norm(pred[idx] - ann[idx], axis=1)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return float("nan")
    return float(d.mean() / outer_eye_distance(ann))


def contour_error(predicted, annotation) -> float:
    """The paper's contour metric: :func:`normalised_error` over iBUG 0-16."""
    return normalised_error(predicted, annotation, CONTOUR)


def all_points_error(predicted, annotation) -> float:
    """:func:`normalised_error` over all 68 points."""
    return normalised_error(predicted, annotation, ALL)


def yaw_bin(yaw_deg: float) -> int:
    """Index into :data:`YAW_BINS` of ``|yaw_deg|``; |yaw| >= 90 goes to the last bin.
    Raises ValueError for a non-finite yaw."""
    a = abs(float(yaw_deg))
    if not np.isfinite(a):
        raise ValueError(f"yaw must be finite, got {yaw_deg}")
    for i, (lo, hi) in enumerate(YAW_BINS):
        if lo <= a < hi:
            return i
    return len(YAW_BINS) - 1


def angle_difference(a_deg: float, b_deg: float) -> float:
    """Signed difference a - b in degrees, wrapped to (-180, 180]."""
    d = (float(a_deg) - float(b_deg)) % 360.0
    return d - 360.0 if d > 180.0 else d


def finite_mean(values: Iterable[float]) -> float:
    """Mean of the finite values (NaN when there are none)."""
    v = np.asarray([x for x in values if x is not None], dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def finite_median(values: Iterable[float]) -> float:
    """Median of the finite values (NaN when there are none)."""
    v = np.asarray([x for x in values if x is not None], dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else float("nan")
