"""``faceedit eval-identity MANIFEST --out DIR [--limit N] [--workers N] [--size N] [--background none|photo]
[--padding P] [--conditions ...] [--frontal-gallery] [--cache DIR | --no-cache]``: recognition before and after frontalization."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from faceedit.evaluation.identity import BACKGROUNDS, CONDITIONS, IdentitySettings

_DEFAULTS = IdentitySettings()


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "eval-identity",
        help="measure frontalization by face recognition (rank-1, same-identity distance per yaw bin)",
        description=(
            "Embed every photo of a manifest with dlib's face-recognition ResNet (aligned chips) and, for "
            "each probe, also its frontalized image and its frontalized image with neutral geometry; report "
            "rank-1 identification over the gallery and the mean same-identity distance per |yaw| bin "
            "(0-25, 25-40, 40+), and how many probes had no face or failed: report.md, report.json and "
            "identity.png in --out. MANIFEST is a CSV with the columns identity,path,role (gallery|probe) "
            "and optionally yaw and face_x,face_y,face_w,face_h; paths are relative to its folder."
        ),
    )
    parser.add_argument("manifest", type=Path, metavar="MANIFEST", help="CSV: identity,path,role[,yaw]")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder")
    parser.add_argument("--limit", type=int, metavar="N", help="only the first N identities of the manifest")
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), metavar="N",
                        help="worker processes, each loading the models once (default: 2 or the core count)")
    parser.add_argument("--size", type=int, default=_DEFAULTS.size, metavar="PX",
                        help=f"frontal image side in px (default {_DEFAULTS.size})")
    parser.add_argument("--background", choices=BACKGROUNDS, default=_DEFAULTS.background,
                        help=f"frontal background: none (face on grey) or photo (default {_DEFAULTS.background})")
    parser.add_argument("--padding", type=float, default=_DEFAULTS.padding, metavar="P",
                        help=f"face chip margin, fraction of the face size (default {_DEFAULTS.padding:g})")
    parser.add_argument("--conditions", nargs="+", choices=CONDITIONS, default=list(CONDITIONS), metavar="C",
                        help="conditions to run: " + " ".join(CONDITIONS) + " (default: all; original is required)")
    parser.add_argument("--frontal-gallery", action="store_true",
                        help="also frontalize the gallery photos and match frontal probes against them "
                             "(default: the gallery as it is, the paper's protocol)")
    parser.add_argument("--cache", type=Path, metavar="DIR",
                        help="cache of per-image detections, fits and embeddings (default: DIR/cache)")
    parser.add_argument("--no-cache", action="store_true", help="compute everything, keep nothing")
    parser.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from faceedit.evaluation.identity import run_identity_evaluation
    from faceedit.evaluation.identity_report import tables_markdown

    settings = IdentitySettings(size=args.size, background=args.background, padding=args.padding,
                                conditions=tuple(args.conditions), frontal_gallery=args.frontal_gallery)
    cache = None if args.no_cache else (args.cache if args.cache is not None else "default")
    outcome = run_identity_evaluation(args.manifest, args.out, settings=settings, limit=args.limit,
                                      workers=args.workers, model_path=args.model, cache_dir=cache,
                                      progress=not args.no_progress)
    print(tables_markdown(outcome.summary))
    print(f"\nwrote {outcome.paths['markdown']}, {outcome.paths['json']}, {outcome.paths['figure']}", file=sys.stderr)
    return 0
