"""``faceedit batch SOURCE --out DIR --do fit,frontalize,landmarks,mesh [--workers N] [--dask local|ADDRESS]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from faceedit.errors import FaceEditError

DESCRIPTION = """\
Run operations on every photo of a folder (recursive) or of a CSV manifest (a `path` column,
optional `landmarks`; paths relative to the CSV). Outputs mirror the source tree under --out,
with results.csv (per photo: pose, residuals, timings, status), failures.log (each failed
photo and why) and .faceedit-batch/ (the records that make a rerun skip photos whose outputs
are complete: checked by checksum, not assumed). A photo's NAME.pts beside it is used as its
landmarks (--landmarks detect to detect always). Ctrl+C stops cleanly; rerun to continue.
"""


def register(subparsers) -> None:
    from faceedit.batch import OPERATIONS
    from faceedit.io.meshes import MESH_SUFFIXES

    ops = "; ".join(f"{op.name}: {op.help}" for op in OPERATIONS.values())
    p = subparsers.add_parser("batch", help="run fit/frontalize/landmarks/mesh over a folder or CSV of photos",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("source", metavar="SOURCE", type=Path, help="a folder of photos (searched recursively) or a .csv manifest")
    p.add_argument("--out", type=Path, required=True, help="output folder (created; outputs mirror SOURCE's tree)")
    p.add_argument("--do", default="fit", metavar="OPS", help=f"comma-separated operations (default fit). {ops}")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes (default: the usable cores; with --dask local: 2)")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run on Dask: `local` starts a LocalCluster, else a scheduler address (tcp://host:8786) "
                        "whose workers see the same paths")
    p.add_argument("--landmarks", choices=("auto", "detect"), default="auto",
                   help="auto: a photo's NAME.pts (or the manifest's column) when there is one, else detect (default)")
    p.add_argument("--method", choices=("adaptive", "fixed", "candidates"), default="adaptive", help="the fit's contour method")
    p.add_argument("--size", type=int, default=512, help="frontal image size in px (default 512)")
    p.add_argument("--background", choices=("none", "photo"), default="none",
                   help="frontal background: none (RGBA .png, default) or photo (.jpg)")
    p.add_argument("--neutral", action="store_true", help="frontalize with neutral geometry")
    p.add_argument("--mesh-format", choices=MESH_SUFFIXES, default=".obj", help="mesh output format (default .obj)")
    from faceedit.cli.common import add_detector_option, add_variants_option

    add_variants_option(p)
    add_detector_option(p)
    p.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=run)


def _format_eta(seconds: float | None) -> str:
    if seconds is None:
        return "--:--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return (f"{h}:" if h else "") + f"{rest // 60:02d}:{rest % 60:02d}"


def _printer(quiet: bool):
    tty = sys.stderr.isatty()

    def show(p) -> None:
        if quiet or (not tty and p.done != p.total and p.done % 10):
            return
        line = (f"{p.done}/{p.total} photos ({p.skipped} already done, {p.failed} failed), "
                f"{p.rate:.2f} photos/s, ETA {_format_eta(p.eta)}")
        print(("\r" + line + "\033[K") if tty else line, end="" if tty else "\n", file=sys.stderr, flush=True)

    return show


def run(args: argparse.Namespace) -> int:
    from faceedit.batch import BatchOptions, parse_operations, read_source, run_batch

    if not (32 <= args.size <= 4096):
        raise FaceEditError(f"--size {args.size}: use 32 to 4096 px")
    if args.workers is not None and args.workers < 1:
        raise FaceEditError(f"--workers {args.workers}: use 1 or more")
    options = BatchOptions(parse_operations(args.do), method=args.method, variants=args.variants,
                           landmarks=args.landmarks, detector=args.detector, size=args.size, background=args.background,
                           neutral=args.neutral, mesh_format=args.mesh_format,
                           model=str(args.model.resolve()) if args.model else None)
    if options.model is None:  # resolved here, so every worker (also a Dask worker) loads the same file
        from faceedit.errors import ModelNotInstalledError
        from faceedit.paths import compiled_model_path

        path = compiled_model_path()
        if not path.is_file():
            raise ModelNotInstalledError(f"no face model at {path}: run `faceedit model install` first (or pass --model)")
        options.model = str(path)
    jobs = read_source(args.source, args.landmarks, exclude=args.out)
    summary = run_batch(jobs, args.out, options, workers=args.workers, dask=args.dask, progress=_printer(args.quiet))
    if sys.stderr.isatty() and not args.quiet:
        print(file=sys.stderr)
    print(f"{summary.processed} photos processed, {summary.skipped} already complete, {summary.failed} failed "
          f"of {summary.total} in {summary.elapsed:.1f} s ({summary.rate:.2f} photos/s) -> "
          f"{', '.join(str(p) for p in summary.results)}"
          + (f"; failures in {summary.failures}" if summary.failed else ""))
    if summary.interrupted:
        print("faceedit: stopped; run the same command again to continue", file=sys.stderr)
        return 130
    return 1 if summary.failed else 0
