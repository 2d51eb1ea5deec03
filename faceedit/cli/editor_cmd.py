"""``faceedit [IMAGE|PROJECT|REPORT_DIR]`` / ``faceedit editor [IMAGE|PROJECT|REPORT_DIR]``: the desktop
editor (a ``faceedit eval`` report folder opens the failure inspector)."""

from __future__ import annotations

import argparse
from pathlib import Path

from faceedit.cli.common import IMAGE_HELP, image_path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "editor",
        help="open the desktop editor (the default command)",
        description=("Open the FaceEdit editor on a face photo or a .faceedit project "
                     "(no argument: the demo photo), or the failure inspector on a `faceedit eval` "
                     "report folder (REPORT_DIR, holding report.json). Landmarks are detected and the model fitted "
                     "in the background; drag landmarks to correct them, use the FACS sliders to "
                     "change the expression."),
    )
    parser.add_argument("path", nargs="?", metavar="IMAGE|PROJECT|REPORT_DIR",
                        help=f"a .faceedit project, a `faceedit eval` report folder, or IMAGE: {IMAGE_HELP}")
    parser.add_argument("--landmarks", type=Path, help="68-point .pts file for the photo instead of detecting")
    parser.add_argument("--method", choices=("adaptive", "fixed", "candidates"), help="fit method to start with")
    parser.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    parser.add_argument("--no-demo", action="store_true", help="start with an empty window when no path is given")
    parser.add_argument("--screenshot", type=Path, metavar="PNG",
                        help="once the photo is fitted, save a picture of the window to PNG and quit")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from faceedit.gui.app import run_editor

    return run_editor(image_path(args.path), landmarks=args.landmarks, method=args.method, model_path=args.model,
                      demo=not args.no_demo, screenshot=args.screenshot)
