"""``faceedit fit IMAGE [--landmarks FILE.pts] [--method M] [--json OUT] [--mesh OUT] [--overlay OUT]``."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from faceedit.cli.options import add_variants_option
from faceedit.errors import FaceEditError, LandmarkFileError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "fit",
        help="fit the 3D face model to a photo",
        description=(
            "Fit the face model (pose, identity, expression) to the 68 landmarks of a face photo "
            "and print the pose. Without --landmarks the landmarks are detected."
        ),
    )
    parser.add_argument("image", type=Path, help="face photo")
    parser.add_argument("--landmarks", type=Path, help="68-point landmark file (300-W .pts) instead of detecting")
    parser.add_argument("--method", choices=("adaptive", "fixed", "candidates"), default="adaptive",
                        help="contour correspondences: adaptive (Algorithm 1, default), fixed, candidates (eos-style)")
    parser.add_argument("--json", type=Path, help="write the fit result as JSON")
    parser.add_argument("--mesh", type=Path, help="write the fitted mesh in model space (.obj, .ply or .glb)")
    parser.add_argument("--overlay", type=Path, help="write the photo with landmarks, fitted points, hull and contacts (.png)")
    parser.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    add_variants_option(parser)
    parser.set_defaults(func=run)


def _read_pts(path: Path) -> np.ndarray:
    """Fallback 300-W .pts reader (used only until faceedit.io.landmark_files exists)."""
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise LandmarkFileError(f"cannot read {path}: {exc.strerror or exc}") from None
    try:
        body = text[text.index("{") + 1 : text.rindex("}")]
        pts = np.array(body.split(), dtype=np.float64).reshape(-1, 2)
    except ValueError:
        raise LandmarkFileError(f"{path} is not a 300-W .pts file (version/n_points header, points in {{ }})") from None
    if pts.shape[0] != 68:
        raise LandmarkFileError(f"{path} has {pts.shape[0]} points; the fit needs the 68 iBUG points")
    return pts


def read_landmarks(path: Path) -> np.ndarray:
    try:
        from faceedit.io.landmark_files import read_landmarks as reader
    except ImportError:
        return _read_pts(path)
    return np.asarray(reader(path), np.float64)


def load_rgb(path: Path) -> np.ndarray:
    """The photo as (H,W,3) uint8."""
    try:
        from faceedit.io.images import load_image
    except ImportError:
        load_image = None
    if load_image is not None:
        return np.asarray(load_image(path).rgb)
    from PIL import Image, UnidentifiedImageError

    from faceedit.errors import ImageError

    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGB"))
    except (OSError, UnidentifiedImageError) as exc:
        raise ImageError(f"cannot read {path} as an image: {exc}") from None


def detect(rgb: np.ndarray, variants: int | None = None) -> np.ndarray:
    try:
        from faceedit.landmarks.detect import detect_landmarks
    except ImportError:
        raise FaceEditError("landmark detection is not available in this build; pass --landmarks FILE.pts") from None
    return np.asarray(detect_landmarks(rgb, variants=variants).landmarks, np.float64)


def run(args: argparse.Namespace) -> int:
    from faceedit.fit import fit_face, prepare
    from faceedit.fit.export import draw_overlay, write_json, write_mesh
    from faceedit.io.meshes import MESH_SUFFIXES, MeshExportError
    from faceedit.model import load_model

    if args.mesh is not None and args.mesh.suffix.lower() not in MESH_SUFFIXES:
        # say so before the work, not after it
        raise MeshExportError(f"cannot export a mesh as {args.mesh.suffix or 'a file without suffix'}: "
                              f"use one of {', '.join(MESH_SUFFIXES)}")
    model = load_model(args.model) if args.model else load_model()
    rgb = None
    if args.landmarks is not None:
        landmarks = read_landmarks(args.landmarks)
    else:
        rgb = load_rgb(args.image)
        landmarks = detect(rgb, args.variants)
    prepare(model)  # the per-model caches, so fit_ms is the fit alone
    result = fit_face(model, landmarks, method=args.method)
    p = result.pose
    print(f"{args.image}: method {result.method}, yaw {p.yaw:.1f}, pitch {p.pitch:.1f}, roll {p.roll:.1f} deg, "
          f"scale {p.scale:.2f} px/cm, mean landmark error {result.residuals.mean():.2f} px, "
          f"{len(result.rounds)} rounds, {result.fit_ms:.1f} ms")
    if args.json:
        d = result.to_dict()
        d["image"] = str(args.image)
        write_json(args.json, d)
    if args.mesh:
        write_mesh(args.mesh, model, result)
    if args.overlay:
        if rgb is None:
            rgb = load_rgb(args.image)
        save_rgb(args.overlay, draw_overlay(rgb, model, result))
    return 0


def save_rgb(path: Path, rgb: np.ndarray) -> None:
    try:
        from faceedit.io.images import save_image
    except ImportError:
        save_image = None
    path.parent.mkdir(parents=True, exist_ok=True)
    if save_image is not None:
        save_image(path, rgb)
        return
    from PIL import Image

    try:
        Image.fromarray(rgb).save(path)
    except (OSError, ValueError) as exc:
        raise FaceEditError(f"cannot write the overlay {path}: {exc}") from None
