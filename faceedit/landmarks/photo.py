"""A photo and its 68 landmarks, read from a file (checked against the photo) or detected.

The one reader behind ``faceedit fit``/``frontalize`` (through ``faceedit.cli.common``) and
``faceedit batch``; it returns the warnings instead of printing them, so a batch worker can
record them in its results row."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class PhotoLandmarks:
    rgb: np.ndarray  #: (H,W,3) uint8
    landmarks: np.ndarray  #: (68,2) float64 px
    detected: bool  #: True when the landmarks were detected, False when read from a file
    source: str  #: in words: "landmark file F" or the detection's summary
    detector: str | None = None  #: which detector found the face ("hog", "cnn"; None when read from a file)
    warnings: list[str] = field(default_factory=list)


def read_photo_landmarks(photo: Path, landmarks_file: Path | None, variants: int | None,
                         detector: str = "auto") -> PhotoLandmarks:
    """The photo and its landmarks: read from ``landmarks_file`` (checked against the photo:
    warnings returned, ``LandmarkFileError`` when no point lies on it) or detected (the main
    subject, ``variants`` predictions averaged, ``detector`` as in ``detect_landmarks``;
    ``NoFaceError`` when there is none)."""
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.landmarks.detect import detect_faces, detect_landmarks
    from faceedit.landmarks.validate import check_landmarks

    rgb = load_image(photo).rgb
    if landmarks_file is None:
        det = detect_landmarks(rgb, variants=variants, detector=detector)
        return PhotoLandmarks(rgb, np.asarray(det.landmarks, np.float64), True, det.summary(), det.detector)
    landmarks = read_landmarks(landmarks_file)
    boxes = [f.box for f in detect_faces(rgb, variants=1)]  # only the boxes are needed
    warnings = check_landmarks(landmarks, (rgb.shape[1], rgb.shape[0]), boxes,
                               source=str(landmarks_file), photo=f"the photo {photo}")
    return PhotoLandmarks(rgb, landmarks, False, f"landmark file {landmarks_file}", None, list(warnings))
