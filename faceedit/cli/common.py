"""What several subcommands share: the IMAGE argument (a photo file, or ``demo``), ``--variants``,
``--detector``, and reading a photo with its landmarks (given, detected or from five pins)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from faceedit.demo import DEMO_NAME, resolve_image

#: how every command's help describes an IMAGE argument
IMAGE_HELP = (f"photo file (JPEG, PNG, TIFF...), or `{DEMO_NAME}` for the built-in demo photo "
              f"(write ./{DEMO_NAME} for a file of that name)")


def image_path(value: str | None) -> Path | None:
    """The file an IMAGE argument names: ``demo`` -> the demo photo (written on first use),
    anything else -> that path (``~`` expanded); None stays None.  The one resolver every
    command uses, so ``demo`` works wherever an IMAGE is accepted."""
    return None if value is None else resolve_image(value)


def add_variants_option(parser) -> None:
    """``--variants N``: how many shape-predictor runs the detected landmarks average
    (:mod:`faceedit.landmarks.refine`; 1 = dlib's single prediction)."""
    from faceedit.landmarks.refine import DEFAULT_VARIANTS, MAX_VARIANTS

    parser.add_argument(
        "--variants", type=int, choices=range(1, MAX_VARIANTS + 1), default=DEFAULT_VARIANTS, metavar="N",
        help=f"average the landmarks over N predictions (1-{MAX_VARIANTS}: the photo, its mirror image, "
             f"shifted and scaled face boxes; 1 = a single prediction; default {DEFAULT_VARIANTS}, "
             "chosen by measurement on HELEN test)",
    )


def add_detector_option(parser) -> None:
    """``--detector auto|hog|cnn``: which dlib face detector finds the face
    (:func:`faceedit.landmarks.detect.detect_landmarks`)."""
    parser.add_argument(
        "--detector", choices=("auto", "hog", "cnn"), default="auto",
        help="face detector: auto (default: the HOG detector, then dlib's CNN detector when HOG finds "
             "no face; the CNN finds turned faces but takes ~1-4 s), hog (never the CNN), cnn (only the CNN)",
    )


def photo_and_start(photo: Path, landmarks_file: Path | None, variants: int | None, detector: str = "auto",
                    pins: np.ndarray | None = None, model=None) -> tuple[np.ndarray, np.ndarray, str, str | None]:
    """The photo ``(H,W,3) uint8`` and its 68 landmarks ``(68,2)`` px: read from ``landmarks_file``
    (checked against the photo: warnings on standard error, refused when no point lies on it),
    detected (the main subject with ``detector``, ``variants`` predictions averaged), or the manual
    start from ``pins`` ``(5, 2)`` px (``faceedit.fit.pins``; needs ``model``)
    -> ``(rgb, landmarks, source, detector)``: ``source`` says in
    words where the landmarks come from, ``detector`` which detector found the face ("hog", "cnn",
    None when not detected).  Files and detection go through the engine's
    :func:`faceedit.landmarks.photo.read_photo_landmarks`; its warnings are printed here."""
    from faceedit.errors import FaceEditError
    from faceedit.io.images import load_image
    from faceedit.landmarks.photo import read_photo_landmarks

    if pins is not None:
        from faceedit.fit.pins import landmarks_from_pins

        rgb = load_image(photo).rgb
        h, w = rgb.shape[:2]
        outside = [k for k, (x, y) in enumerate(pins) if not (-0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5)]
        if outside:
            raise FaceEditError(f"--pins: pin {outside[0] + 1} lies outside the {w}x{h} photo {photo}")
        return rgb, landmarks_from_pins(model, pins), "landmarks from five pins (the mean face posed to them)", None
    read = read_photo_landmarks(photo, landmarks_file, variants, detector)
    for warning in read.warnings:
        print(f"faceedit: warning: {warning}", file=sys.stderr)
    return read.rgb, read.landmarks, read.source, read.detector
