"""Are the detected landmarks trustworthy at this pose?  (issue 11)

dlib's 68-point predictor was trained on faces turned less than about 45 degrees; beyond that
its jaw line collapses onto the face (the points of the side turned away land on the cheek,
not on the outline) and a fit presents a confident wrong face.  :func:`assess_landmarks`
looks at a finished fit and flags that case from three measurements:

- ``yaw_deg``: the fit's |yaw| (degrees); above ``YAW_LIMIT`` the predictor is out of its range;
- ``jaw_residual``: the mean fit residual of the 17 jaw points over the face size
  (``faceedit.fit.energy.face_size``, px/px): the 3D face cannot follow a collapsed jaw line;
- ``jaw_ratio``: the narrower half of the jaw line over the wider one, each the mean distance
  of its six outer points (0-5, 11-16) from the nose line (27-33) in the photo: 1 for a frontal
  face, near 0 when one side has collapsed onto the nose;
- ``cnn_only``: only dlib's CNN detector found the face (the HOG detector, whose range is about
  30 degrees of yaw, found none): a strongly turned or partly covered face.  On AFLW2000-3D
  image00251 (yaw -55) the predictor returns a frontal-looking shape that a fit follows with a
  small residual at yaw 19, so only this tells.

The limits (``JAW_RESIDUAL_LIMIT``, ``JAW_RATIO_LIMIT``) were chosen on the even half of the
HELEN test faces (each flags at most 1 % of the faces whose detected jaw line is good) and
checked on the odd half and on AFLW2000-3D (``benchmarks/tune_reliability.py``,
docs/BENCHMARKS.md).  Pure numpy; no Qt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from faceedit.fit.energy import face_size

#: |yaw| (degrees) beyond which dlib's 68-point predictor is unreliable (its training range)
YAW_LIMIT = 45.0
#: mean jaw residual / face size above which the jaw line does not fit the 3D face
JAW_RESIDUAL_LIMIT = 0.024
#: narrower / wider jaw half below which one side has collapsed onto the face
JAW_RATIO_LIMIT = 0.19
#: the user-facing warning
WARNING = "landmarks unreliable at this pose: check the jaw line"

JAW = np.arange(17)
_RIGHT = np.arange(0, 6)
_LEFT = np.arange(11, 17)
_NOSE = np.array([27, 28, 29, 30, 33])


@dataclass(frozen=True)
class Reliability:
    """``unreliable``: any limit exceeded; ``reasons``: which, in words; the measurements."""

    unreliable: bool
    yaw_deg: float
    jaw_residual: float
    jaw_ratio: float
    reasons: tuple[str, ...] = ()
    cnn_only: bool = False

    @property
    def message(self) -> str:
        """The warning with its reasons, or "" when the landmarks look reliable."""
        return f"{WARNING} ({'; '.join(self.reasons)})" if self.unreliable else ""

    def to_dict(self) -> dict:
        return {"unreliable": self.unreliable, "yaw_deg": self.yaw_deg, "jaw_residual": self.jaw_residual,
                "jaw_ratio": self.jaw_ratio, "cnn_only": self.cnn_only, "reasons": list(self.reasons), "message": self.message}


def jaw_ratio(landmarks: np.ndarray) -> float:
    """Narrower / wider half of the jaw line of ``landmarks`` ``(68, 2)`` px, each half the mean
    distance of its six outer points from the nose line (a least-squares line through 27-30, 33)."""
    p = np.asarray(landmarks, np.float64).reshape(68, 2)
    nose = p[_NOSE]
    c = nose.mean(axis=0)
    _, _, vt = np.linalg.svd(nose - c)
    normal = np.array([-vt[0, 1], vt[0, 0]])
    right = float(np.mean(np.abs((p[_RIGHT] - c) @ normal)))
    left = float(np.mean(np.abs((p[_LEFT] - c) @ normal)))
    wide = max(right, left)
    return min(right, left) / wide if wide > 0 else 0.0


def jaw_residual(result) -> float:
    """Mean residual of the 17 jaw points of a FitResult over the face size of its targets."""
    size = face_size(result.target_landmarks)
    return float(np.mean(np.asarray(result.residuals)[JAW])) / size if size > 0 else float("inf")


def assess_landmarks(result, detector: str | None = None, yaw_limit: float = YAW_LIMIT,
                     residual_limit: float = JAW_RESIDUAL_LIMIT, ratio_limit: float = JAW_RATIO_LIMIT) -> Reliability:
    """Flag a fit (a :class:`~faceedit.fit.FitResult`) whose landmarks are unreliable at its pose.
    ``detector``: which face detector found the face (``Face.detector``: "hog", "cnn", "box"), or
    None when unknown (landmarks from a file, pins)."""
    yaw = abs(float(result.pose.yaw))
    res = jaw_residual(result)
    ratio = jaw_ratio(result.target_landmarks)
    reasons = []
    if yaw > yaw_limit:
        reasons.append(f"yaw {yaw:.0f}° is beyond the landmark detector's {yaw_limit:.0f}°")
    if res > residual_limit:
        reasons.append(f"the jaw points are {res * 100:.0f} % of the face size from the fitted face")
    if ratio < ratio_limit:
        reasons.append(f"one side of the jaw line has collapsed onto the face ({ratio:.2f} of the other)")
    cnn_only = detector == "cnn"
    if cnn_only:
        reasons.append("only the CNN face detector found this face, so it is strongly turned or partly "
                       "covered; place five pins if the points are wrong")
    return Reliability(bool(reasons), yaw, res, ratio, tuple(reasons), cnn_only)
