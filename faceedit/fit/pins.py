"""Manual start: five pins clicked on the photo -> 68 landmarks from the model's mean face.

When no face is found (or the user wants to) they place five pins, in this order
(``PIN_NAMES``): the subject's right eye (image left on a frontal photo), the left eye,
the nose tip, the right and the left mouth corner, in image px.  The mean face (zero
identity and expression weights) is posed to them by the closed-form weak-perspective pose
(:func:`faceedit.fit.camera.initial_pose`) and its 68 landmark vertices projected: a start
the user then drags and refits as usual.  No Qt.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from faceedit.errors import FitError, LandmarkFileError
from faceedit.fit.camera import Pose, initial_pose, project

#: the five pins, in order
PIN_NAMES = ("right eye", "left eye", "nose tip", "right mouth corner", "left mouth corner")
#: iBUG landmark indices each pin stands for (an eye pin is the mean of its six points)
PIN_LANDMARKS = ((36, 37, 38, 39, 40, 41), (42, 43, 44, 45, 46, 47), (30,), (48,), (54,))
#: the distance between the eye pins must be at least this (px)
MIN_EYE_DISTANCE = 4.0


def pins_from_landmarks(landmarks: np.ndarray) -> np.ndarray:
    """The five pins ``(5, 2)`` px that 68 landmarks ``(68, 2)`` px imply (eye centres, nose tip,
    mouth corners): where a user would click them."""
    p = np.asarray(landmarks, np.float64).reshape(68, 2)
    return np.stack([p[list(ids)].mean(axis=0) for ids in PIN_LANDMARKS])


def model_pin_points(model) -> np.ndarray:
    """The five pins on the mean face ``(5, 3)`` cm (model space)."""
    lv = np.asarray(model.landmark_vertices, np.int64)
    v = np.asarray(model.vertices(np.zeros(model.identity_basis.shape[0]),
                                  np.zeros(model.expression_basis.shape[0]), indices=lv), np.float64)
    return np.stack([v[list(ids)].mean(axis=0) for ids in PIN_LANDMARKS])


def check_pins(pins, source: str = "the pins") -> np.ndarray:
    """``pins`` as a ``(5, 2) float64`` array px, or LandmarkFileError naming ``source`` and what is wrong."""
    try:
        p = np.asarray(pins, np.float64)
    except (TypeError, ValueError):
        raise LandmarkFileError(f"{source}: pins are five x,y pairs in px ({', '.join(PIN_NAMES)})") from None
    if p.shape != (5, 2):
        n = p.size // 2 if p.ndim >= 1 else 0
        raise LandmarkFileError(f"{source}: expected 5 pins ({', '.join(PIN_NAMES)}), got {n}")
    if not np.isfinite(p).all():
        raise LandmarkFileError(f"{source}: the pins must be finite numbers (px)")
    if np.hypot(*(p[1] - p[0])) < MIN_EYE_DISTANCE:
        raise LandmarkFileError(f"{source}: the two eye pins are less than {MIN_EYE_DISTANCE:.0f} px apart")
    eyes = p[1] - p[0]
    down = p[3:5].mean(axis=0) - p[0:2].mean(axis=0)
    if eyes[0] * down[1] - eyes[1] * down[0] <= 0:  # image y is down: a face has its mouth "below" its eyes
        raise LandmarkFileError(
            f"{source}: the pins are in mirrored order or the mouth is not below the eyes; place the "
            "subject's right eye first (on the image left when the face looks at the camera), then the "
            "left eye, the nose tip, the right and the left mouth corner")
    return p


def pose_from_pins(model, pins) -> Pose:
    """The weak-perspective pose that puts the mean face's five pin points on ``pins`` ``(5, 2)`` px.
    Raises FitError when the pins do not determine a face pose (collinear, or in mirrored order)."""
    p = check_pins(pins)
    try:
        pose = initial_pose(model_pin_points(model), p)
    except FitError as exc:
        raise FitError(f"the five pins do not determine a face pose: {exc}") from None
    if not math.isfinite(pose.scale) or abs(pose.yaw) > 90:
        raise FitError("the five pins do not determine a face pose looking toward the camera; check "
                       "their order (right eye, left eye, nose tip, right and left mouth corner)")
    return pose


def landmarks_from_pins(model, pins) -> np.ndarray:
    """68 landmarks ``(68, 2)`` px: the mean face posed to the five ``pins`` ``(5, 2)`` px
    (:func:`pose_from_pins`), its landmark vertices projected."""
    pose = pose_from_pins(model, pins)
    lv = np.asarray(model.landmark_vertices, np.int64)
    v = model.vertices(np.zeros(model.identity_basis.shape[0]), np.zeros(model.expression_basis.shape[0]),
                       indices=lv)
    return project(v, pose)


def parse_pins(text: str, source: str = "--pins") -> np.ndarray:
    """``"x,y;x,y;x,y;x,y;x,y"`` (also newline- or whitespace-separated pairs, ``#`` comments) ->
    ``(5, 2)`` px.  LandmarkFileError naming ``source`` on anything else."""
    lines = [ln.split("#", 1)[0] for ln in str(text).replace(";", "\n").splitlines()]
    pairs = []
    for ln in lines:
        ln = ln.strip()
        if not ln:
            continue
        parts = ln.replace(",", " ").split()
        if len(parts) != 2:
            raise LandmarkFileError(f"{source}: {ln!r} is not a pin; write x,y pairs separated by ';' "
                                    f"({', '.join(PIN_NAMES)})")
        try:
            pairs.append((float(parts[0]), float(parts[1])))
        except ValueError:
            raise LandmarkFileError(f"{source}: {ln!r} is not a pair of numbers (px)") from None
    return check_pins(pairs if pairs else np.zeros((0, 2)), source)


def read_pins(path: str | Path) -> np.ndarray:
    """Five pins from a text file (one ``x,y`` or ``x y`` pair a line, or ``;``-separated)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise LandmarkFileError(f"{path}: the pin file does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise LandmarkFileError(f"{path}: cannot read the pin file ({exc})") from None
    return parse_pins(text, str(path))


def pins_argument(value: str) -> np.ndarray:
    """The CLI's ``--pins``: ``x,y;...`` text, or the name of a file holding it (a value without
    ``;`` that names an existing file, or has no ``,``)."""
    candidate = Path(value)
    if ";" not in value and (candidate.exists() or "," not in value):
        return read_pins(candidate)
    return parse_pins(value)
