"""``faceedit fit IMAGE [--landmarks FILE.pts | --pins X,Y;...] [--detector D] [--method M] [--json OUT]
[--mesh OUT] [--overlay OUT]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from faceedit.cli.common import IMAGE_HELP, add_detector_option, add_variants_option, image_path, photo_and_start
from faceedit.errors import FaceEditError
from faceedit.io.meshes import MESH_SUFFIXES


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "fit",
        help="fit the 3D face model to a photo",
        description=(
            "Fit the face model (pose, identity, expression) to the 68 landmarks of a face photo "
            "and print the pose. Without --landmarks or --pins the landmarks are detected (the largest "
            "face; dlib's HOG detector, then its CNN detector when HOG finds none). The summary says "
            "which detector found the face and warns when the landmarks are unreliable at the fitted pose."
        ),
    )
    parser.add_argument("image", metavar="IMAGE", help=IMAGE_HELP)
    parser.add_argument("--landmarks", type=Path, help="68-point landmark file (300-W .pts or .json) instead of "
                                                       "detecting; checked against the photo (warnings on stderr)")
    parser.add_argument("--pins", metavar="X,Y;X,Y;X,Y;X,Y;X,Y",
                        help="manual start instead of detecting: five points in px, in this order: the "
                             "subject's right eye, left eye, nose tip, right and left mouth corner "
                             "(or a file holding them, one x,y pair a line); the 68 landmarks come from "
                             "the model's mean face posed to them")
    parser.add_argument("--method", choices=("adaptive", "fixed", "candidates"), default="adaptive",
                        help="contour correspondences: adaptive (Algorithm 1, default), fixed, candidates (eos-style)")
    parser.add_argument("--json", type=Path, help="write the fit result as JSON")
    parser.add_argument("--mesh", type=Path,
                        help=f"write the fitted mesh in model space ({', '.join(MESH_SUFFIXES)})")
    parser.add_argument("--overlay", type=Path, help="write the photo with landmarks, fitted points, hull and "
                                                     "contacts (.png, .jpg, ...)")
    parser.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    add_variants_option(parser)
    add_detector_option(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from faceedit.fit import fit_face
    from faceedit.fit.export import draw_overlay, write_json, write_mesh
    from faceedit.io.images import image_format_for, save_image
    from faceedit.io.meshes import mesh_format_for
    from faceedit.model import load_model
    from faceedit.precompute import ensure_cached_file, prepare_model

    # refuse bad output names before the work, not after it
    if args.mesh is not None:
        mesh_format_for(args.mesh)
    if args.overlay is not None:
        image_format_for(args.overlay)
        _make_folder(args.overlay)
    from faceedit.fit.pins import pins_argument
    from faceedit.fit.reliability import assess_landmarks

    if args.landmarks is not None and args.pins is not None:
        raise FaceEditError("give either --landmarks or --pins, not both")
    pins = pins_argument(args.pins) if args.pins is not None else None
    photo = image_path(args.image)
    model = load_model(args.model) if args.model else load_model()
    rgb, landmarks, found_by, detector = photo_and_start(photo, args.landmarks, args.variants, args.detector,
                                                         pins, model)
    state = prepare_model(model, texture=False)  # the per-model caches (from the model file when stored)
    result = fit_face(model, landmarks, method=args.method)
    p = result.pose
    print(f"{photo}: method {result.method}, yaw {p.yaw:.1f}, pitch {p.pitch:.1f}, roll {p.roll:.1f} deg, "
          f"scale {p.scale:.2f} px/cm, mean landmark error {result.residuals.mean():.2f} px, "
          f"{len(result.rounds)} rounds, {result.fit_ms:.1f} ms")
    print(f"{photo}: {found_by}")
    # the check is about dlib's predictor: only for detected landmarks (not pins or a landmark file)
    check = assess_landmarks(result, detector) if detector is not None else None
    if check is not None and check.unreliable:
        print(f"faceedit: warning: {photo}: {check.message}", file=sys.stderr)
    if args.json:
        d = result.to_dict()
        d["image"] = str(photo)
        d["landmarks_source"] = found_by
        if check is not None:
            d["reliability"] = check.to_dict()
        write_json(args.json, d)
    if args.mesh:
        write_mesh(args.mesh, model, result, rgb)
    if args.overlay:
        save_image(args.overlay, draw_overlay(rgb, model, result))
    if state != "stored":
        ensure_cached_file(model, lambda msg: print(f"faceedit: note: {msg}", file=sys.stderr))
    return 0


def _make_folder(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FaceEditError(f"cannot create the folder {path.parent} for {path}: {exc.strerror or exc}") from None
