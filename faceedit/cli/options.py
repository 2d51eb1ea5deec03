"""Options shared by several subcommands (not a subcommand itself)."""

from __future__ import annotations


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
             "no face; the CNN finds turned faces but takes ~1-3 s), hog (never the CNN), cnn (only the CNN)",
    )
