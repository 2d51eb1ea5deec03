"""``faceedit synthesize IMAGE|PROJECT [--preset NAME] [--intensity F] [--weights W.json]
[--from OTHER_IMAGE|PROJECT] [--neutral] [--frontal] --out OUT.png``."""

from __future__ import annotations

import argparse
from pathlib import Path

from faceedit.cli.common import IMAGE_HELP, add_detector_option, add_variants_option, image_path, photo_and_start
from faceedit.errors import FaceEditError

DESCRIPTION = """\
Fit the face model to the photo (or take the fit of a .faceedit project) and write the photo
with another expression: the face re-rendered with the new expression on the person's own
identity and the photo's texture, the surroundings following, the rest of the photo untouched.
Give exactly one of --preset, --weights, --from and --neutral; --intensity scales the first
three.  `faceedit presets` lists the presets.  --frontal writes the frontalized face with the
expression instead (the paper's Figure 8 pipeline).
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("synthesize", help="the photo with another expression (preset, weights, transfer, neutral)",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("image", metavar="IMAGE", help=IMAGE_HELP + ", or a .faceedit project")
    p.add_argument("--preset", metavar="NAME", help="an expression preset (see `faceedit presets`)")
    p.add_argument("--weights", type=Path, metavar="W.json",
                   help="expression weights: a preset file or a JSON object {shape name: weight in [0, 1]}")
    p.add_argument("--from", dest="source", metavar="OTHER", help="transfer the expression of another photo or .faceedit project")
    p.add_argument("--neutral", action="store_true", help="neutralize: every expression weight 0")
    p.add_argument("--intensity", type=float, default=1.0, help="scale the weights (clipped to [0, 1]; default 1)")
    p.add_argument("--frontal", action="store_true", help="frontal output (frontalize + expression) instead of the photo's pose")
    p.add_argument("--size", type=int, default=512, help="output size in px with --frontal (square; default 512)")
    p.add_argument("--landmarks", type=Path, help="68-point landmark file (300-W .pts) instead of detecting")
    p.add_argument("--out", type=Path, required=True, help="output image (.png, .jpg, .tif, .webp)")
    p.add_argument("--wrinkles", type=Path, metavar="T.sqlite", help="neutralize and synthesize expression wrinkles "
                   "from this wrinkle table (`faceedit wrinkles build`); without it, geometry only")
    add_variants_option(p)
    add_detector_option(p)
    p.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    p.set_defaults(func=run)


def photo_and_fit(value: str, landmarks: Path | None, variants, detector, model):
    """(rgb, fit, expression (K,) the photo's or project's current weights, warnings) of an IMAGE or PROJECT argument."""
    from faceedit.cli.frontalize_cmd import _from_project
    from faceedit.fit import fit_face

    path = image_path(value)
    if path.suffix.lower() == ".faceedit":
        if landmarks is not None:
            raise FaceEditError("--landmarks cannot be used with a .faceedit project (it has its own landmarks)")
        return _from_project(path, model)
    rgb, points, _, _ = photo_and_start(path, landmarks, variants, detector)
    fit = fit_face(model, points)
    return rgb, fit, fit.expression, []


def target_weights(args, model):
    """The (K,) expression the options ask for (ExpressionError / FaceEditError for a wrong combination)."""
    import numpy as np

    from faceedit.expression import operations, presets

    chosen = [name for name, given in (("--preset", args.preset is not None), ("--weights", args.weights is not None),
                                       ("--from", args.source is not None), ("--neutral", args.neutral)) if given]
    if len(chosen) != 1:
        raise FaceEditError("give exactly one of --preset, --weights, --from and --neutral"
                            + (f" (got {', '.join(chosen)})" if chosen else ""))
    names = model.expression_names
    if args.neutral:
        if args.intensity != 1.0:
            raise FaceEditError("--intensity has no effect with --neutral")
        return operations.neutral_weights(names), "neutral"
    if args.preset is not None:
        w, what = presets.load_preset(args.preset).weights, f"preset {args.preset}"
    elif args.weights is not None:
        w, what = presets.read_weights_file(args.weights), f"weights {args.weights}"
    else:
        from types import SimpleNamespace

        _, other, other_expr, _ = photo_and_fit(args.source, None, args.variants, args.detector, model)
        # a project's expression is its slider values, a photo's the fit's
        source = SimpleNamespace(expression_names=other.expression_names, expression=np.asarray(other_expr, np.float64))
        w = presets.weights_dict(operations.transfer_weights(source, names), names)
        what = f"the expression of {args.source}"
    w = presets.scale(w, args.intensity)
    return presets.weights_vector(w, names), what + (f" x {args.intensity:g}" if args.intensity != 1.0 else "")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from faceedit.expression.synthesize import synthesize
    from faceedit.io.images import image_format_for, save_image
    from faceedit.model import load_model
    from faceedit.precompute import prepare_model

    image_format_for(args.out)  # refuse a bad output name before the work
    if not np.isfinite(args.intensity) or args.intensity < 0:
        raise FaceEditError(f"--intensity {args.intensity}: use a number >= 0")
    if args.frontal and not (32 <= args.size <= 4096):
        raise FaceEditError(f"--size {args.size}: use 32 to 4096 px")
    model = load_model(args.model) if args.model else load_model()
    prepare_model(model, texture=False)
    expression, what = target_weights(args, model)  # a wrong preset or weights file before the fit
    hook = None
    if args.wrinkles is not None:
        from faceedit.wrinkles.apply import WrinkleHook

        hook = WrinkleHook.open(args.wrinkles, target="neutral" if args.neutral else args.preset)
    rgb, fit, _, warnings = photo_and_fit(args.image, args.landmarks, args.variants, args.detector, model)
    try:
        result = synthesize(rgb, model, fit, expression, frontal=args.frontal, size=args.size, texture_hook=hook)
    except FaceEditError as exc:
        raise type(exc)(f"{args.image}: {exc}") from None
    if args.out.parent and not args.out.parent.exists():
        args.out.parent.mkdir(parents=True, exist_ok=True)
    save_image(args.out, result.image)
    for w in warnings + result.warnings:
        print(f"faceedit: warning: {args.image}: {w}")
    ms = sum(result.timings.values())
    h, w = result.image.shape[:2]
    changed = "" if args.frontal else f", {100 * result.changed.mean():.1f}% of the photo changed"
    print(f"{args.image}: {what} -> {args.out} ({w}x{h} px{changed}, {ms:.0f} ms)")
    if hook is not None:
        print(f"wrinkles: {hook.last.describe()}")
    return 0
