"""``faceedit wrinkles build|info|list|export|match``: the expression-wrinkle table."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from faceedit.errors import FaceEditError

DESCRIPTION = """\
The expression-wrinkle table (one SQLite file, docs/FILE_FORMATS.md): per person, expression and
region (eye corners, glabella, nasolabial folds) the wrinkle patch, the person's neutral patch and
its Gabor features. `build` fits every photo of SOURCE (a CSV manifest with person, expression,
image; a folder of PERSON_EXPRESSION.jpg or PERSON.EXPRESSION.png, `normal` = neutral; or a folder
per person) and adds its rows; photos already in the table are skipped, so a stopped build
continues where it stopped. `match` shows the rows Eq. 5 (per region) and Eq. 6 (one person for all
regions) pick for a photo.
"""


def register(subparsers) -> None:
    from faceedit.cli.common import IMAGE_HELP, add_detector_option, add_variants_option

    p = subparsers.add_parser("wrinkles", help="build, inspect and match the expression-wrinkle table",
                              description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="wrinkles_command", metavar="ACTION")
    b = sub.add_parser("build", help="fit the photos of SOURCE and add their wrinkle rows to the table")
    b.add_argument("source", metavar="SOURCE", type=Path, help="a .csv manifest or a folder of photos")
    b.add_argument("--table", type=Path, required=True, help="the table file (created when missing)")
    b.add_argument("--workers", type=int, metavar="N", help="worker processes (default: the usable cores)")
    b.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    b.add_argument("--log", type=Path, help="failure log (CSV; default: TABLE.failures.csv beside the table)")
    b.add_argument("--quiet", action="store_true", help="no progress line")
    add_variants_option(b)
    add_detector_option(b)
    b.set_defaults(func=run_build)
    i = sub.add_parser("info", help="what a table holds: rows per expression and region, people")
    i.add_argument("table", type=Path)
    i.set_defaults(func=run_info)
    ls = sub.add_parser("list", help="the table's rows (one per line)")
    ls.add_argument("table", type=Path)
    ls.add_argument("--region")
    ls.add_argument("--expression")
    ls.add_argument("--person")
    ls.add_argument("--excluded", action="store_true", help="only excluded rows")
    ls.set_defaults(func=run_list)
    e = sub.add_parser("export", help="write the patches (PNG) and rows.csv to a folder")
    e.add_argument("table", type=Path)
    e.add_argument("--out", type=Path, required=True, help="output folder (created)")
    e.add_argument("--region")
    e.add_argument("--expression")
    e.set_defaults(func=run_export)
    m = sub.add_parser("match", help="the rows Eq. 5 and Eq. 6 pick for a photo, with distances")
    m.add_argument("image", metavar="IMAGE", help=IMAGE_HELP)
    m.add_argument("--table", type=Path, required=True)
    m.add_argument("--expression", action="append", help="match against this expression's rows (repeatable; "
                                                         "default: every expression of the table)")
    m.add_argument("--weights", help="Eq. 6 region weights REGION=W,... (default: faceedit.wrinkles.match.LAMBDA)")
    m.add_argument("--landmarks", type=Path, help="68-point landmark file (default: detect)")
    m.add_argument("--model", type=Path, help="compiled face model (default: the installed one)")
    add_variants_option(m)
    add_detector_option(m)
    m.set_defaults(func=run_match)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _model_path(arg: Path | None) -> str:
    from faceedit.errors import ModelNotInstalledError
    from faceedit.paths import compiled_model_path

    path = arg.expanduser().resolve() if arg else compiled_model_path()
    if not path.is_file():
        raise ModelNotInstalledError(f"no face model at {path}: run `faceedit model install` first (or pass --model)")
    return str(path)


def run_build(args) -> int:
    from faceedit.wrinkles.build import build_table, read_build_source, write_failure_log

    if args.workers is not None and args.workers < 1:
        raise FaceEditError(f"--workers {args.workers}: use 1 or more")
    model = _model_path(args.model)
    entries, ignored = read_build_source(args.source)
    tty = sys.stderr.isatty()

    def show(p) -> None:
        if args.quiet or (not tty and p.done != p.total and p.done % 10):
            return
        line = (f"{p.done}/{p.total} photos ({p.skipped} already in the table, {p.failed} failed), "
                f"{p.rate:.2f} photos/s")
        print(("\r" + line + "\033[K") if tty else line, end="" if tty else "\n", file=sys.stderr, flush=True)

    s = build_table(None, args.table, workers=args.workers, model_path=model, variants=args.variants,
                    detector=args.detector, progress=show, entries=entries)
    s.ignored = ignored
    if tty and not args.quiet:
        print(file=sys.stderr)
    for f in s.failures:
        print(f"faceedit: failed: {f.path}: {f.reason}", file=sys.stderr)
    log = write_failure_log(args.log or args.table.with_name(args.table.name + ".failures.csv"), s)
    print(f"{s.added} photos added, {s.skipped} already in the table, {len(s.failures)} failed, {len(s.ignored)} "
          f"ignored of {s.total} in {s.elapsed:.1f} s ({s.rate:.2f} photos/s) -> {args.table}"
          + (f"; reasons in {log}" if log else ""))
    if s.interrupted:
        print("faceedit: stopped; run the same command again to continue", file=sys.stderr)
        return 130
    return 1 if s.failures else 0


def run_info(args) -> int:
    from faceedit.wrinkles.regions import REGIONS
    from faceedit.wrinkles.table import WrinkleTable

    with WrinkleTable.open(args.table) as t:
        meta = t.meta()
        print(f"{t.path}: wrinkle table, schema {meta.get('schema_version')}, created {meta.get('created_at')}")
        print(f"{t.count()} rows ({t.count(included=False)} excluded) from {len(t.sources())} photos of "
              f"{len(t.persons())} people")
        exprs = t.expressions()
        if exprs:
            w = max(len(r) for r in REGIONS)
            print(" " * (w + 2) + "  ".join(f"{e:>9}" for e in exprs))
            for r in REGIONS:
                print(f"  {r:<{w}}" + "  ".join(f"{t.count(region=r, expression=e):>9}" for e in exprs))
    return 0


def run_list(args) -> int:
    from faceedit.wrinkles.table import WrinkleTable

    with WrinkleTable.open(args.table) as t:
        rows = t.rows(region=args.region, expression=args.expression, person=args.person,
                      included=False if args.excluded else None)
        print("id\tperson\texpression\tregion\tincluded\tflag\ttag\tnote\tsource")
        for r in rows:
            print(f"{r.id}\t{r.person}\t{r.expression}\t{r.region}\t{'yes' if r.included else 'no'}\t{r.flag}\t"
                  f"{r.tag}\t{r.note}\t{r.source_path}")
    return 0


def run_export(args) -> int:
    import csv
    import io

    from faceedit.io.atomic import atomic_write
    from faceedit.io.images import save_image
    from faceedit.wrinkles.table import WrinkleTable

    out = args.out.expanduser()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FaceEditError(f"cannot create the output folder {out}: {exc.strerror or exc}") from None
    with WrinkleTable.open(args.table) as t:
        rows = t.rows(region=args.region, expression=args.expression)
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(["id", "person", "expression", "region", "included", "flag", "tag", "note", "source_path",
                    "source_sha256", "added_at", "patch", "neutral_patch"])
        for r in rows:
            name = f"{r.id:06d}_{r.person}_{r.expression}_{r.region}"
            save_image(out / f"{name}.png", t.patch(r.id))
            save_image(out / f"{name}_neutral.png", t.neutral_patch(r.id))
            w.writerow([r.id, r.person, r.expression, r.region, int(r.included), r.flag, r.tag, r.note, r.source_path,
                        r.source_sha256, r.added_at, f"{name}.png", f"{name}_neutral.png"])
    with atomic_write(out / "rows.csv", "w", encoding="utf-8") as fh:
        fh.write(buf.getvalue())
    print(f"{len(rows)} rows -> {out} (rows.csv and two PNG patches per row)")
    return 0


def run_match(args) -> int:
    from faceedit.cli.common import image_path, photo_and_start
    from faceedit.fit import fit_face
    from faceedit.model import load_model
    from faceedit.wrinkles.features import face_patches
    from faceedit.wrinkles.match import match_table, parse_weights
    from faceedit.wrinkles.table import WrinkleTable

    try:
        weights = parse_weights(args.weights) if args.weights else None
    except ValueError as exc:
        raise FaceEditError(f"--weights: {exc}") from None
    with WrinkleTable.open(args.table) as table:
        model = load_model(_model_path(args.model))
        rgb, landmarks, _, _ = photo_and_start(image_path(args.image), args.landmarks, args.variants, args.detector)
        fit = fit_face(model, landmarks)
        _, _, feats = face_patches(rgb, model, fit)
        known = table.expressions()
        for e in args.expression or []:
            if e not in known:
                raise FaceEditError(f"{table.path}: no rows of expression {e!r} (it has: {', '.join(known) or 'none'})")
        res = match_table(table, feats, args.expression, weights)
        for e, (regions, person) in res.items():
            print(f"{e}:")
            for r, m in regions.items():
                print(f"  Eq. 5 {r:<17} row {m.row:>6}  person {m.person:<12} distance {m.distance:.4f}")
            if person.person:
                rows = ", ".join(f"{r}={i}" for r, i in person.rows.items())
                print(f"  Eq. 6 person {person.person} distance {person.distance:.4f} (rows {rows})")
            else:
                print("  Eq. 6 no person has included rows in every region")
    return 0
