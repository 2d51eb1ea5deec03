"""``faceedit eval DATASET_DIR [--methods ...] [--out REPORT_DIR] [--eos-model DIR]
[--convention 300w|3d] [--limit N] [--variants N]``: benchmark the fit on an annotated dataset."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from faceedit.cli.common import add_detector_option, add_variants_option
from faceedit.fit.result import METHODS


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "eval",
        help="benchmark the fit on a folder of annotated photos",
        description=(
            "Detect landmarks (dlib, on the box of the annotated points), fit each method to them and "
            "report the paper's normalised errors (Eq. 8-9) per |yaw| bin: report.md, report.json and "
            "figure.png in the output folder. Every row is computed on dlib's single prediction and, "
            "unless --variants 1, again on the refined landmarks (rows '... refined'). "
            "DATASET_DIR holds NAME.jpg/.png + NAME.pts pairs, optionally pose.json and dataset.json."
        ),
    )
    parser.add_argument("dataset", type=Path, metavar="DATASET_DIR", help="folder of NAME.jpg + NAME.pts")
    parser.add_argument("--methods", nargs="*", choices=METHODS, default=list(METHODS), metavar="METHOD",
                        help="fit methods to evaluate: adaptive fixed candidates (default: all; "
                             "give none for the detector/eos rows only)")
    parser.add_argument("--out", type=Path, metavar="REPORT_DIR",
                        help="output folder (default: ./eval-DATASETNAME)")
    parser.add_argument("--eos-model", type=Path, metavar="DIR",
                        help="folder with the Surrey Face Model and eos config files: adds an eos row "
                             "(needs eos-py; benchmark only)")
    parser.add_argument("--convention", choices=("300w", "3d"),
                        help="jawline convention of the annotations (overrides dataset.json; default 300w)")
    parser.add_argument("--limit", type=int, metavar="N", help="evaluate only the first N images (by name)")
    parser.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    parser.add_argument("--eos-iterations", type=int, default=5, metavar="K",
                        help="eos fit_shape_and_pose iterations (default 5)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_variants_option(parser)
    add_detector_option(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from faceedit.evaluation import run_evaluation, tables_markdown

    out = args.out or Path.cwd() / f"eval-{args.dataset.expanduser().resolve().name}"
    outcome = run_evaluation(
        args.dataset, out, methods=tuple(args.methods), eos_model_dir=args.eos_model,
        convention=args.convention, limit=args.limit, model_path=args.model,
        eos_iterations=args.eos_iterations, progress=not args.no_progress, variants=args.variants,
        detector=args.detector,
    )
    print(tables_markdown(outcome.summary))
    s = outcome.summary
    if s["detection_failures"]:
        print(f"\n{len(s['detection_failures'])} image(s) without a detected face were left out.")
    print(f"\nwrote {outcome.paths['markdown']}, {outcome.paths['json']}, {outcome.paths['figure']}", file=sys.stderr)
    return 0
