"""``faceedit landmarks IMAGE``: find the face and its 68 landmarks in a photo."""

from __future__ import annotations

import argparse
import sys

from faceedit.cli.common import IMAGE_HELP, image_path as resolve_image_arg
from faceedit.cli.common import add_detector_option, add_variants_option

HELP = "find the face and its 68 landmarks in a photo"
DESCRIPTION = """\
Find the face in IMAGE with dlib (HOG face detector, its CNN detector when HOG finds
no face; 68-point shape predictor)
and write its landmarks (iBUG 68-point order, image px) to a .pts (300-W) or
.json file, and/or draw them on a copy of the photo.

IMAGE may be `demo` for the built-in demo photo (a NASA astronaut portrait,
public domain); to open a file that is called `demo`, write ./demo.

Without --out the points are printed as a .pts file on standard output (and the
summary goes to standard error), so `faceedit landmarks photo.jpg > photo.pts`
works.  When the photo shows several faces the main subject, the largest face, is
used (or, with --box, the one overlapping the box most); --all lists every face
found (box, detector score, landmarks) as a FaceEdit .json landmark document whose
"points" are the chosen face's and whose "faces" list holds them all, and the
overlay then draws every face.
The chosen face's landmarks are the mean of --variants predictions (the photo, its
mirror image, shifted and scaled boxes), more accurate than dlib's single prediction.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("landmarks", help=HELP, description=DESCRIPTION,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("image", metavar="IMAGE", help=IMAGE_HELP)
    p.add_argument("--out", metavar="FILE", help="write the landmarks to FILE.pts or FILE.json")
    p.add_argument("--overlay", metavar="FILE", help="write a copy of the photo with the landmarks drawn "
                                                     "(FILE.png, .jpg, ...)")
    p.add_argument("--upsample", type=int, choices=range(0, 4), metavar="N",
                   help="run the face detector at upsample level N (0-3) only, instead of the automatic "
                        "0, then 1, then 2 for small photos; higher finds smaller faces, slower")
    p.add_argument("--box", type=_parse_box, metavar="X0,Y0,X1,Y1",
                   help="use the face overlapping this box (px), or predict the landmarks inside it "
                        "when no detected face does")
    add_variants_option(p)
    add_detector_option(p)
    p.add_argument("--all", action="store_true",
                   help="list every face found (box, score, landmarks) as JSON on standard output or in "
                        "--out FILE.json, and draw them all on --overlay")
    p.set_defaults(func=run)


def run(args) -> int:
    from faceedit.io.images import image_format_for, load_image, save_image
    from faceedit.io.landmark_files import format_landmarks_json, format_pts, landmark_format_for, write_landmarks
    from faceedit.landmarks.detect import detect_landmarks

    # refuse bad output names before the (slower) detection
    if args.out:
        if landmark_format_for(args.out) == ".pts" and args.all:
            from faceedit.errors import LandmarkFileError

            raise LandmarkFileError(f"{args.out}: a .pts file holds one face; with --all write a .json file")
    if args.overlay:
        image_format_for(args.overlay)

    image_path = resolve_image_arg(args.image)
    image = load_image(image_path)
    det = detect_landmarks(image.rgb, box=args.box, upsample=args.upsample, variants=args.variants,
                           detector=args.detector)

    info = sys.stdout if args.out else sys.stderr
    say = lambda text: print(text, file=info)  # noqa: E731
    say(f"{image_path}: {image.width}x{image.height} px"
        + (f", EXIF orientation {image.exif_orientation} applied" if image.orientation_applied else ""))
    levels = ", ".join(str(v) for v in det.upsample_tried)
    n = det.n_faces
    if det.source == "box":
        say(f"{n} face{'s' if n != 1 else ''} found, none overlapping --box: landmarks predicted "
            "inside the box")
    elif n > 1:
        rule = "overlapping --box most" if args.box else "largest (the main subject)"
        say(f"{n} faces found, using the {rule}" + ("" if args.all else "; --all lists them all"))
    else:
        say("1 face found")
    if det.source == "box":
        say(f"face: no detector score (given box), {_box_text(det.box)}; detector tried upsample {levels}")
    else:
        say(f"face: score {det.score:.3f}, {_box_text(det.box)}, {det.summary()}")
    say("landmarks: a single prediction" if det.variants == 1 else f"landmarks: mean of {det.variants} predictions")
    faces = None
    if args.all:
        faces = [(f.box, f.score, f.landmarks, f.box == det.box) for f in det.faces]
        if det.source == "box":
            faces.append((det.box, float("nan"), det.landmarks, True))
        for k, (box, score, _, chosen) in enumerate(faces, 1):
            say(f"  face {k}: score {score:.3f}, {_box_text(box)}" + (" (used)" if chosen else ""))

    source = f"faceedit landmarks (dlib {'CNN' if det.detector == 'cnn' else 'HOG'} detector + 68-point shape predictor" + (
        f", mean of {det.variants} predictions)" if det.variants > 1 else ")")
    if args.out:
        written = write_landmarks(args.out, det.landmarks, image_path=image_path,
                                  image_size=image.size, source=source, faces=faces)
        say(f"landmarks written to {written}")
    elif args.all:
        sys.stdout.write(format_landmarks_json(det.landmarks, image_path=image_path, image_size=image.size,
                                               source=source, faces=faces))
    else:
        sys.stdout.write(format_pts(det.landmarks))
    if args.overlay:
        from faceedit.render.overlay import landmark_overlay

        others = [f for f in det.faces if f.box != det.box]
        label = None if det.source == "box" else f"score {det.score:.2f}"
        drawn = landmark_overlay(image.rgb, det.landmarks, box=det.box, other_boxes=[f.box for f in others],
                                 label=label, other_landmarks=[f.landmarks for f in others] if args.all else ())
        say(f"overlay written to {save_image(args.overlay, drawn)}")
    return 0


def _box_text(box) -> str:
    x0, y0, x1, y1 = box
    return f"box x0={x0:.0f} y0={y0:.0f} x1={x1:.0f} y1={y1:.0f} px"


def _parse_box(text: str) -> tuple[float, float, float, float]:
    parts = text.replace(" ", "").split(",")
    try:
        box = tuple(float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"a box is X0,Y0,X1,Y1 in px, got {text!r}") from None
    if len(box) != 4 or not box[2] > box[0] + 1 or not box[3] > box[1] + 1:
        raise argparse.ArgumentTypeError(f"a box is X0,Y0,X1,Y1 in px with X1 > X0 and Y1 > Y0, got {text!r}")
    return box  # type: ignore[return-value]
