"""Building a wrinkle table from photos (`faceedit wrinkles build SOURCE --table T.sqlite`).

No Qt.  ``SOURCE`` is (:func:`read_build_source`):
- a CSV manifest with columns ``person``, ``expression``, ``image`` (or ``path``/``photo``;
  relative paths are relative to the manifest's folder);
- a folder of ``PERSON_EXPRESSION.ext`` photos (as ``london-set``: ``012_neutral.jpg``);
- a folder of ``PERSON.EXPRESSION.ext`` photos (as ``yale``: ``subject01.happy.png``);
- a folder with a sub-folder per person whose photos are named ``EXPRESSION.ext``.
Expression names are lower-cased; ``ALIASES`` maps ``normal`` to ``neutral`` and ``happy``/
``smile`` to ``smiling``; ``NOT_EXPRESSIONS`` (Yale's lighting and glasses variants) are skipped
with a logged reason.

Every photo is fitted (landmarks detected, :func:`faceedit.fit.fit_face`), its UV texture
filled (:func:`faceedit.wrinkles.features.face_texture`) and its five patches and feature
vectors computed, in worker processes (:func:`faceedit.batch.runner.process_pool`: forkserver,
the model loaded once per worker, SIGINT left to the parent).  The main process alone writes the
table: each photo is one transaction (its source record and its rows), so a stop or a crash
leaves whole photos only.  Each expression photo is paired with its person's neutral photo
(from this run or already in the table); a photo whose bytes are already in the table is
skipped (resumable); a failure (no face, unreadable, no neutral photo of the person) is logged
with its reason and the build goes on.
"""

from __future__ import annotations

import csv
import json
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from faceedit.errors import FaceEditError

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp", ".webp")
ALIASES = {"normal": "neutral", "happy": "smiling", "smile": "smiling", "smiley": "smiling"}
NOT_EXPRESSIONS = ("glasses", "noglasses", "centerlight", "leftlight", "rightlight")
NEUTRAL = "neutral"
PERSON_COLUMNS = ("person", "identity", "subject")
EXPRESSION_COLUMNS = ("expression", "label")
IMAGE_COLUMNS = ("image", "path", "photo")


class BuildError(FaceEditError):
    """A table cannot be built from this source (missing, empty, a manifest without the columns)."""


@dataclass(frozen=True)
class PhotoEntry:
    """One photo of a build: ``person``, ``expression`` (normalized), absolute ``path``."""

    person: str
    expression: str
    path: str


@dataclass
class BuildFailure:
    path: str
    reason: str


@dataclass
class BuildProgress:
    """``done`` of ``total`` photos (``skipped`` already in the table, ``failed``), ``elapsed`` s,
    ``rate`` photos/s of this run's processed photos, ``last`` photo."""

    done: int
    total: int
    skipped: int
    failed: int
    elapsed: float
    rate: float
    last: str = ""


@dataclass
class BuildSummary:
    total: int
    added: int
    skipped: int
    failures: list[BuildFailure] = field(default_factory=list)
    ignored: list[BuildFailure] = field(default_factory=list)
    elapsed: float = 0.0
    processed: int = 0
    interrupted: bool = False

    @property
    def rate(self) -> float:
        """Photos fitted and cut per second in this run."""
        return self.processed / self.elapsed if self.elapsed > 0 else 0.0


def expression_name(raw: str) -> str:
    e = raw.strip().lower()
    return ALIASES.get(e, e)


def read_build_source(source) -> tuple[list[PhotoEntry], list[BuildFailure]]:
    """The photos of ``source`` (see the module doc) -> (entries, ignored with their reason)."""
    root = Path(source).expanduser()
    if root.is_dir():
        entries, ignored = _folder(root.resolve())
    elif not root.exists():
        raise BuildError(f"{root}: no such folder or CSV manifest")
    elif root.suffix.lower() != ".csv" or not root.is_file():
        raise BuildError(f"{root}: a wrinkle-table source is a folder of photos or a .csv manifest")
    else:
        entries, ignored = _manifest(root.resolve()), []
    keep, seen = [], set()
    for e in entries:
        if e.expression in NOT_EXPRESSIONS:
            ignored.append(BuildFailure(e.path, f"'{e.expression}' is not an expression (lighting or glasses variant)"))
        elif e.path not in seen:
            seen.add(e.path)
            keep.append(e)
    if not keep:
        raise BuildError(f"{root}: no photos named PERSON_EXPRESSION, PERSON.EXPRESSION or PERSON/EXPRESSION "
                         f"({', '.join(PHOTO_SUFFIXES)})")
    # neutral photos first, so expression photos find their pair early
    keep.sort(key=lambda e: (e.expression != NEUTRAL, e.person, e.expression, e.path))
    return keep, ignored


def _folder(root: Path) -> tuple[list[PhotoEntry], list[BuildFailure]]:
    entries, ignored = [], []
    files = sorted(p for p in root.iterdir() if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES
                   and not p.name.startswith("."))
    dirs = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    for f in files:
        stem = f.stem
        if "." in stem:
            person, _, expr = stem.rpartition(".")
        elif "_" in stem:
            person, _, expr = stem.rpartition("_")
        else:
            ignored.append(BuildFailure(str(f), "the name is not PERSON_EXPRESSION or PERSON.EXPRESSION"))
            continue
        if not person or not expr:
            ignored.append(BuildFailure(str(f), "the name is not PERSON_EXPRESSION or PERSON.EXPRESSION"))
            continue
        entries.append(PhotoEntry(person, expression_name(expr), str(f)))
    for d in dirs:
        for f in sorted(d.iterdir()):
            if f.is_file() and f.suffix.lower() in PHOTO_SUFFIXES and not f.name.startswith("."):
                entries.append(PhotoEntry(d.name, expression_name(f.stem), str(f)))
    return entries, ignored


def _manifest(path: Path) -> list[PhotoEntry]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise BuildError(f"{path}: cannot read the manifest ({exc})") from None
    if not rows:
        raise BuildError(f"{path}: the manifest has no rows")
    cols = {c.strip().lower(): c for c in rows[0].keys() if c}

    def col(options):
        return next((cols[c] for c in options if c in cols), None)

    pc, ec, ic = col(PERSON_COLUMNS), col(EXPRESSION_COLUMNS), col(IMAGE_COLUMNS)
    if not (pc and ec and ic):
        raise BuildError(f"{path}: the manifest needs the columns person, expression and image "
                         f"(found: {', '.join(cols) or 'none'})")
    out = []
    for i, r in enumerate(rows, start=2):
        person, expr, img = (r.get(pc) or "").strip(), (r.get(ec) or "").strip(), (r.get(ic) or "").strip()
        if not (person and expr and img):
            raise BuildError(f"{path} line {i}: person, expression and image must all be given")
        p = Path(img).expanduser()
        if not p.is_absolute():
            p = path.parent / p
        out.append(PhotoEntry(person, expression_name(expr), str(p.resolve())))
    return out


# -- one photo, in any process ----------------------------------------------------------------
def photo_sha256(path: str) -> str:
    from faceedit.io.digest import file_digest

    return file_digest(path)


def process_photo(entry: dict, model_path: str | None, variants: int | None = None, detector: str = "auto") -> dict:
    """Fit one photo and cut its patches -> {"status": "ok", "sha256", "patches" {region: (h,w,3)
    uint8}, "features" {region: (D,) float32}, "fit" JSON} or {"status": "failed", "reason"}.
    Never raises for a bad photo."""
    from faceedit.batch.worker import _model

    t0 = time.perf_counter()
    try:
        sha = photo_sha256(entry["path"])
    except OSError as exc:
        return {"status": "failed", "reason": f"cannot read the file: {exc.strerror or exc}"}
    try:
        model = _model(model_path)
        out = photo_patches(model, Path(entry["path"]), variants, detector)
        out.update(status="ok", sha256=sha)
    except FaceEditError as exc:
        out = {"status": "failed", "reason": str(exc), "sha256": sha}
    except Exception as exc:  # a bug, not the photo's fault: logged, the build goes on
        out = {"status": "failed", "sha256": sha, "reason": f"{type(exc).__name__}: {exc} "
                                                          f"({traceback.extract_tb(exc.__traceback__)[-1].name})"}
    out["ms"] = 1000 * (time.perf_counter() - t0)
    return out


def photo_patches(model, path: Path, variants: int | None = None, detector: str = "auto") -> dict:
    """Detect, fit, texture and cut one photo -> {"patches", "features", "fit" (JSON text)}."""
    from faceedit.fit import fit_face
    from faceedit.landmarks.photo import read_photo_landmarks
    from faceedit.wrinkles.features import face_patches

    read = read_photo_landmarks(path, None, variants, detector)
    fit = fit_face(model, read.landmarks)
    _, patches, feats = face_patches(read.rgb, model, fit)
    d = fit.to_dict()
    d.pop("rounds", None)  # the contour rounds are for the inspector, not needed here
    return {"patches": patches, "features": feats, "fit": json.dumps(d)}


# -- the build ----------------------------------------------------------------------------------
def build_table(source, table_path, *, workers: int | None = None, model_path: str | None = None,
                variants: int | None = None, detector: str = "auto",
                progress: Callable[[BuildProgress], None] | None = None,
                should_stop: Callable[[], bool] | None = None, entries: list[PhotoEntry] | None = None) -> BuildSummary:
    """Add the photos of ``source`` (or the given ``entries``) to the table at ``table_path``
    (created when missing).  ``workers``: processes (default the usable cores; 1 = here)."""
    from faceedit.batch.runner import default_workers
    from faceedit.wrinkles.table import SourcePhoto, WrinkleTable, now_iso

    ignored: list[BuildFailure] = []
    if entries is None:
        entries, ignored = read_build_source(source)
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise BuildError(f"--workers {workers}: use 1 or more")
    t0 = time.perf_counter()
    summary = BuildSummary(total=len(entries), added=0, skipped=0, ignored=ignored)
    with WrinkleTable.open(table_path, create=True) as table:
        todo, first = [], {}
        for e in entries:
            try:
                sha = photo_sha256(e.path)
            except OSError as exc:
                summary.failures.append(BuildFailure(e.path, f"cannot read the file: {exc.strerror or exc}"))
                continue
            if table.has_source(sha):
                summary.skipped += 1
            elif sha in first:
                summary.failures.append(BuildFailure(e.path, f"the same photo (identical bytes) as {first[sha]}"))
            else:
                first[sha] = e.path
                todo.append(e)
        neutrals: dict[str, tuple[str, dict]] = {}   # person -> (sha, {region: patch})
        waiting: dict[str, list[tuple[PhotoEntry, dict]]] = {}

        def report(last: str) -> None:
            if progress is not None:
                el = time.perf_counter() - t0
                progress(BuildProgress(summary.added + summary.skipped + len(summary.failures), summary.total,
                                       summary.skipped, len(summary.failures), el,
                                       summary.processed / el if el > 0 else 0.0, last))

        def neutral_of(person: str):
            if person not in neutrals:
                rows = table.rows(person=person, expression=NEUTRAL)
                by_region = {}
                sha = ""
                for r in rows:
                    if r.region not in by_region:
                        by_region[r.region] = table.patch(r.id)
                        sha = sha or r.source_sha256
                if by_region:
                    neutrals[person] = (sha, by_region)
            return neutrals.get(person)

        def add(e: PhotoEntry, res: dict) -> None:
            src = SourcePhoto(sha256=res["sha256"], path=e.path, person=e.person, expression=e.expression,
                              fit=res["fit"], added_at=now_iso())
            if e.expression == NEUTRAL:
                table.add_photo(src, {r: (p, p, res["features"][r]) for r, p in res["patches"].items()})
                neutrals.setdefault(e.person, (res["sha256"], res["patches"]))
                summary.added += 1
                report(e.path)
                for we, wres in waiting.pop(e.person, []):
                    add(we, wres)
                return
            n = neutral_of(e.person)
            if n is None:
                waiting.setdefault(e.person, []).append((e, res))
                return
            nsha, npatches = n
            table.add_photo(src, {r: (p, npatches[r], res["features"][r]) for r, p in res["patches"].items()
                                  if r in npatches}, neutral_sha256=nsha)
            summary.added += 1
            report(e.path)

        report("")
        results = _run(todo, workers, model_path, variants, detector)
        try:
            for e, res in results:
                summary.processed += 1
                if res["status"] != "ok":
                    summary.failures.append(BuildFailure(e.path, res["reason"]))
                    report(e.path)
                else:
                    add(e, res)
                if should_stop is not None and should_stop():
                    summary.interrupted = True
                    break
        except KeyboardInterrupt:
            summary.interrupted = True
        finally:
            results.close()
        if not summary.interrupted:
            for person, items in waiting.items():
                for e, _ in items:
                    summary.failures.append(BuildFailure(e.path, f"no neutral photo of person {person} "
                                                                 "(the table pairs each expression with it)"))
    summary.elapsed = time.perf_counter() - t0
    return summary


def _run(todo: list[PhotoEntry], workers: int, model_path, variants, detector) -> Iterator[tuple[PhotoEntry, dict]]:
    if workers == 1 or len(todo) <= 1:
        for e in todo:
            yield e, process_photo(e.__dict__, model_path, variants, detector)
        return
    from faceedit.batch.runner import process_pool
    from faceedit.batch.worker import init_worker

    def submit(pool, e: PhotoEntry):
        return pool.submit(process_photo, e.__dict__, model_path, variants, detector)

    results = process_pool(todo, submit, workers, init_worker, (model_path,))
    try:
        for e, fut in results:
            try:
                res = fut.result()
            except Exception as exc:  # the worker process died
                res = {"status": "failed", "reason": f"the worker stopped: {type(exc).__name__}: {exc}"}
            yield e, res
    finally:
        results.close()


def write_failure_log(path, summary: BuildSummary) -> Path | None:
    """``path`` (a .csv: path, reason) of the failures and ignored photos, written atomically;
    None (and an old log removed) when there were none."""
    from faceedit.io.atomic import atomic_write

    path = Path(path)
    rows = [("failed", f.path, f.reason) for f in summary.failures] + [("ignored", f.path, f.reason)
                                                                      for f in summary.ignored]
    if not rows:
        try:
            path.unlink()
        except OSError:
            pass
        return None
    with atomic_write(path, "w", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["status", "path", "reason"])
        w.writerows(rows)
    return path


__all__ = ["ALIASES", "NOT_EXPRESSIONS", "BuildError", "BuildFailure", "BuildProgress", "BuildSummary",
           "PhotoEntry", "build_table", "photo_patches", "process_photo", "read_build_source", "write_failure_log"]
