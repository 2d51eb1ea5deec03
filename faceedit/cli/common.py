"""What several subcommands share: the IMAGE argument (a photo file, or ``demo``), ``--variants``,
and reading a photo with its landmarks (given or detected)."""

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


def photo_and_landmarks(photo: Path, landmarks_file: Path | None, variants: int | None) -> tuple[np.ndarray, np.ndarray]:
    """The photo ``(H,W,3) uint8`` and its 68 landmarks ``(68,2)`` px: read from ``landmarks_file``
    (checked against the photo: warnings on standard error, refused when no point lies on it) or
    detected (the main subject, ``variants`` predictions averaged).  The engine's
    :func:`faceedit.landmarks.photo.read_photo_landmarks`, with its warnings printed."""
    from faceedit.landmarks.photo import read_photo_landmarks

    read = read_photo_landmarks(photo, landmarks_file, variants)
    for warning in read.warnings:
        print(f"faceedit: warning: {warning}", file=sys.stderr)
    return read.rgb, read.landmarks
