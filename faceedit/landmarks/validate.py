"""Do landmarks belong to this photo?  Checks of ``(68, 2)`` px points (from a .pts/.json
file, or placed by hand) against the photo's size and the faces the detector found.  No Qt.

``check_landmarks`` returns warnings for the user (points outside the photo; a face box,
``face_box_from_landmarks(points)``, that overlaps no detected face box by at least
``AGREE_IOU``) and raises :class:`~faceedit.errors.LandmarkFileError` when no point lies
inside the photo at all: such points cannot be fitted to it.  The editor's landmark import
and ``faceedit fit --landmarks`` use it.
"""

from __future__ import annotations

import numpy as np

from faceedit.errors import LandmarkFileError
from faceedit.landmarks.detect import box_iou, face_box_from_landmarks

#: below this intersection-over-union with every detected face box, the points' face box
#: "disagrees with the detector" (chosen on the even-indexed half of the 330 HELEN test faces:
#: see docs/BENCHMARKS.md, "Landmarks that do not belong to the photo")
AGREE_IOU = 0.5


def points_inside(points: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """``(N,) bool``: which of ``points`` ``(N, 2)`` px (pixel centres) lie on the photo of
    ``image_size`` ``(width, height)`` px, i.e. within ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``."""
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must be an (N, 2) array, got shape {p.shape}")
    w, h = image_size
    x, y = p[:, 0], p[:, 1]
    return np.isfinite(p).all(axis=1) & (x >= -0.5) & (x <= w - 0.5) & (y >= -0.5) & (y <= h - 0.5)


def detector_agreement(points: np.ndarray, face_boxes) -> float | None:
    """The best IoU of the points' face box (``face_box_from_landmarks``) with ``face_boxes``
    (``(x0, y0, x1, y1)`` px each); None when there are no boxes to compare with."""
    boxes = list(face_boxes or ())
    if not boxes:
        return None
    own = face_box_from_landmarks(points)
    return max(box_iou(own, b) for b in boxes)


def check_landmarks(points: np.ndarray, image_size: tuple[int, int], face_boxes=None,
                    source: str = "the landmarks", photo: str = "the photo") -> list[str]:
    """Warnings (sentences for the user) about ``points`` ``(N, 2)`` px on a photo of
    ``image_size`` ``(width, height)`` px whose detected faces are ``face_boxes`` (None or
    empty: not compared).  ``source`` names the landmark file and ``photo`` the photo in the
    messages.  Raises LandmarkFileError when none of the points lies inside the photo."""
    p = np.asarray(points, np.float64)
    inside = points_inside(p, image_size)
    w, h = image_size
    n = len(p)
    finite = p[np.isfinite(p).all(axis=1)]
    if not inside.any():
        span = ""
        if len(finite):
            (x0, y0), (x1, y1) = finite.min(axis=0), finite.max(axis=0)
            span = f" (they span x {x0:.0f} to {x1:.0f}, y {y0:.0f} to {y1:.0f} px)"
        raise LandmarkFileError(
            f"{source}: none of its {n} points lies inside {photo}, which is {w}x{h} px{span}. "
            "They belong to another photo, or to this one at another size: choose the landmark "
            "file made for this photo."
        )
    warnings = []
    outside = int(n - inside.sum())
    if outside:
        warnings.append(f"{source}: {outside} of its {n} points lie outside {photo} ({w}x{h} px); "
                        "check that the file was made for this photo at this size.")
    iou = detector_agreement(finite, face_boxes) if len(finite) > 1 else None
    if iou is not None and iou < AGREE_IOU:
        x0, y0, x1, y1 = face_box_from_landmarks(finite)
        found = len(list(face_boxes))
        warnings.append(
            f"{source}: its face (box x {x0:.0f}-{x1:.0f}, y {y0:.0f}-{y1:.0f} px) is not where the face "
            f"detector finds {'a face' if found == 1 else 'any of the ' + str(found) + ' faces'} in {photo}; "
            "the points may belong to another photo."
        )
    return warnings
