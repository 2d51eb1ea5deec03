"""Facial landmarks: the iBUG 68-point convention, error measures, and detection.

Point ``i`` of a ``(68, 2)`` px array follows the iBUG / 300-W order.  "Right" and
"left" are the subject's: the subject's right eye (36-41) is on the image's left.

Detection (dlib HOG detector + 68-point shape predictor) lives in
:mod:`faceedit.landmarks.detect`; ``detect_faces``, ``detect_landmarks``,
``predict_landmarks``, ``face_box_from_landmarks``, ``main_face``, ``Face`` and ``Detection`` are
importable from here too (loaded on first use, so importing this package is cheap).
:mod:`faceedit.landmarks.refine` averages the predictor over a mirrored photo and shifted
boxes (the default output of detection); :data:`IBUG_MIRROR` is the left/right map it uses.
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


def _ibug_mirror() -> tuple[int, ...]:
    pairs = [(i, 16 - i) for i in range(8)]                                       # jaw, 8 = chin
    pairs += [(17 + i, 26 - i) for i in range(5)]                                 # eyebrows
    pairs += [(31, 35), (32, 34)]                                                 # nostrils; 27-30, 33 self
    pairs += [(36, 45), (37, 44), (38, 43), (39, 42), (40, 47), (41, 46)]        # eyes
    pairs += [(48, 54), (49, 53), (50, 52), (55, 59), (56, 58)]                  # outer lips; 51, 57 self
    pairs += [(60, 64), (61, 63), (65, 67)]                                       # inner lips; 62, 66 self
    perm = list(range(N_LANDMARKS))
    for a, b in pairs:
        perm[a], perm[b] = b, a
    return tuple(perm)


#: iBUG left/right mirror map: in a horizontally mirrored photo, point ``i`` of the face is
#: point ``IBUG_MIRROR[i]`` of the original (36 <-> 45, 48 <-> 54, 0 <-> 16, 8 <-> 8, ...).
#: An involution: ``IBUG_MIRROR[IBUG_MIRROR[i]] == i``.
IBUG_MIRROR: tuple[int, ...] = _ibug_mirror()


def mirror_landmarks(points: np.ndarray, width: int) -> np.ndarray:
    """Landmarks ``(68, 2)`` px (pixel centres) of a face in a photo ``width`` px wide ->
    the same face's landmarks in the horizontally mirrored photo ``(68, 2) float64``:
    ``x -> width - 1 - x`` and the left/right points swapped (:data:`IBUG_MIRROR`).
    Its own inverse for the same ``width``."""
    p = np.asarray(points, np.float64)
    if p.shape != (N_LANDMARKS, 2):
        raise ValueError(f"expected (68, 2) landmarks, got {p.shape}")
    out = p[list(IBUG_MIRROR)].copy()
    out[:, 0] = (width - 1) - out[:, 0]
    return out


_DETECT_NAMES = ("detect_faces", "detect_landmarks", "main_face", "predict_landmarks", "refine_face",
                 "face_box_from_landmarks",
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


__all__ = ["N_LANDMARKS", "IBUG_GROUPS", "IBUG_CLOSED_GROUPS", "OUTER_EYE_CORNERS", "IBUG_MIRROR",
           "mirror_landmarks", "normalized_error", *_DETECT_NAMES]
