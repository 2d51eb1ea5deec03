"""Facial landmarks: the iBUG 68-point convention, error measures, and detection.

Point ``i`` of a ``(68, 2)`` px array follows the iBUG / 300-W order.  "Right" and
"left" are the subject's: the subject's right eye (36-41) is on the image's left.

Detection (dlib HOG detector + 68-point shape predictor) lives in
:mod:`faceedit.landmarks.detect`; ``detect_faces``, ``detect_landmarks``,
``predict_landmarks``, ``face_box_from_landmarks``, ``main_face``, ``Face`` and ``Detection`` are
importable from here too (loaded on first use, so importing this package is cheap).
"""

from __future__ import annotations

import numpy as np

N_LANDMARKS = 68

#: iBUG 68 groups: name -> point indices (contour = jaw line 0-16)
IBUG_GROUPS: dict[str, tuple[int, ...]] = {
    "jaw": tuple(range(0, 17)),
    "right_eyebrow": tuple(range(17, 22)),
    "left_eyebrow": tuple(range(22, 27)),
    "nose_bridge": tuple(range(27, 31)),
    "nose_lower": tuple(range(31, 36)),
    "right_eye": tuple(range(36, 42)),
    "left_eye": tuple(range(42, 48)),
    "outer_lips": tuple(range(48, 60)),
    "inner_lips": tuple(range(60, 68)),
}
#: groups whose polyline is closed (eyes, lips)
IBUG_CLOSED_GROUPS = frozenset({"right_eye", "left_eye", "outer_lips", "inner_lips"})
#: the outer eye corners (subject's right eye outer corner, left eye outer corner)
OUTER_EYE_CORNERS = (36, 45)

_DETECT_NAMES = ("detect_faces", "detect_landmarks", "main_face", "predict_landmarks", "face_box_from_landmarks",
                 "Face", "Detection", "load_models")


def normalized_error(points: np.ndarray, reference: np.ndarray) -> float:
    """Mean point distance between ``points`` and ``reference`` (both ``(68, 2)`` px),
    divided by the reference's outer-eye-corner distance (iBUG 36-45): unitless.

    Raises ValueError on a shape mismatch or a reference with coincident eye corners.
    """
    p = np.asarray(points, np.float64)
    r = np.asarray(reference, np.float64)
    if p.shape != r.shape or r.shape != (N_LANDMARKS, 2):
        raise ValueError(f"expected two (68, 2) arrays, got {p.shape} and {r.shape}")
    d = float(np.linalg.norm(r[OUTER_EYE_CORNERS[0]] - r[OUTER_EYE_CORNERS[1]]))
    if not d > 0:
        raise ValueError("the reference's outer eye corners (36, 45) coincide")
    return float(np.mean(np.linalg.norm(p - r, axis=1)) / d)


def __getattr__(name: str):
    if name in _DETECT_NAMES:
        from faceedit.landmarks import detect

        return getattr(detect, name)
    raise AttributeError(f"module 'faceedit.landmarks' has no attribute {name!r}")


__all__ = ["N_LANDMARKS", "IBUG_GROUPS", "IBUG_CLOSED_GROUPS", "OUTER_EYE_CORNERS",
           "normalized_error", *_DETECT_NAMES]
