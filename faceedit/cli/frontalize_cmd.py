"""``faceedit frontalize IMAGE|PROJECT.faceedit [--landmarks F.pts] [--neutral] [--size N]
[--background none|photo] [--photo-scale] --out OUT.png``."""

from __future__ import annotations

import argparse
from pathlib import Path

from faceedit.cli.common import IMAGE_HELP, add_detector_option, add_variants_option, image_path, photo_and_start
from faceedit.errors import FaceEditError, FrontalizeError

DESCRIPTION = """\
Fit the face model to the photo (or take the fit saved in a .faceedit project) and render
the face frontal: rotation removed, the side the photo did not see filled from the mirror
side and Poisson-blended, the eyes at fixed places in a square image (so outputs line up).
With --background none (default) the output is RGBA, transparent around the face; with
--background photo the rest of the photo is warped to follow the head.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("frontalize", help="render the fitted face frontal (hidden side filled from the mirror)",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("image", metavar="IMAGE", help=IMAGE_HELP + ", or a .faceedit project")
    p.add_argument("--landmarks", type=Path, help="68-point landmark file (300-W .pts) instead of detecting")
    p.add_argument("--neutral", action="store_true", help="neutral geometry (expression weights 0)")
    p.add_argument("--size", type=int, default=512, help="output size in px (square; default 512)")
    p.add_argument("--background", choices=("none", "photo"), default="none",
                   help="none: RGBA, alpha from coverage (default); photo: the photo around the face, warped")
    p.add_argument("--photo-scale", action="store_true",
                   help="keep the photo's frame and scale instead of the canonical square (--size is ignored)")
    p.add_argument("--no-fill", action="store_true", help="leave the unseen side unfilled (for comparison)")
    p.add_argument("--out", type=Path, required=True, help="output image (.png; .jpg only with --background photo)")
    add_variants_option(p)
    add_detector_option(p)
    p.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    p.set_defaults(func=run)


def _from_project(path: Path, model):
    from faceedit.fit import fit_face
    from faceedit.session import load_project

    session, info = load_project(path, model.expression_names)
    if session.image is None:
        raise FaceEditError(f"{path}: the project has no photo")
    fit = session.fit
    if fit is None:
        if session.landmarks is None:
            raise FaceEditError(f"{path}: the project has neither landmarks nor a fit; open it in the editor first")
        fit = fit_face(model, session.landmarks, method=session.method)
    return session.image, fit, session.expression(), info.warnings


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from faceedit.fit import fit_face
    from faceedit.io.images import image_format_for, save_image
    from faceedit.model import load_model
    from faceedit.render.frontalize import frontalize

    fmt = image_format_for(args.out)  # refuse a bad output name before the work
    if args.background == "none" and fmt not in ("PNG", "TIFF", "WEBP"):
        raise FaceEditError(f"{args.out}: a transparent (--background none) frontal image needs .png, .tif or .webp; "
                            "use --background photo for .jpg")
    if not (32 <= args.size <= 4096):
        raise FaceEditError(f"--size {args.size}: use 32 to 4096 px")
    args.image = image_path(args.image)
    model = load_model(args.model) if args.model else load_model()
    from faceedit.precompute import prepare_model

    prepare_model(model, texture=False)  # the fitter's caches, from the model file when stored
    expression = None
    warnings: list[str] = []
    if args.image.suffix.lower() == ".faceedit":
        if args.landmarks is not None:
            raise FaceEditError("--landmarks cannot be used with a .faceedit project (it has its own landmarks)")
        rgb, fit, expression, warnings = _from_project(args.image, model)
        if np.allclose(expression, fit.expression):
            expression = None
    else:
        rgb, landmarks, _, _ = photo_and_start(args.image, args.landmarks, args.variants, args.detector)
        fit = fit_face(model, landmarks)
    try:
        result = frontalize(rgb, model, fit, neutral=args.neutral, size=args.size, background=args.background,
                            canonical=not args.photo_scale, expression=expression, fill=not args.no_fill)
    except FrontalizeError as exc:
        raise FrontalizeError(f"{args.image}: {exc}") from None
    if args.out.parent and not args.out.parent.exists():
        args.out.parent.mkdir(parents=True, exist_ok=True)
    save_image(args.out, result.image)
    for w in warnings + result.warnings:
        print(f"faceedit: warning: {args.image}: {w}")
    atlas = result.timings.get("atlas", 0.0)
    print(f"{args.image}: yaw {fit.pose.yaw:+.1f} deg -> {args.out} ({result.image.shape[1]}x{result.image.shape[0]} px, "
          f"{100 * result.filled_fraction:.0f}% of the face filled from the mirror side, {result.work_ms:.0f} ms"
          + (f" + {atlas:.0f} ms to build the texture atlas once" if atlas >= 50 else "") + ")")
    return 0
