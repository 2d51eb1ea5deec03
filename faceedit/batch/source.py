"""What a batch works on: the photos of a folder (recursive) or of a CSV manifest, each with
the path its outputs mirror (``Job.rel``) and, when there is one, its landmark file."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from faceedit.errors import BatchError
from faceedit.io.paths import exists, expand_user, is_dir, is_file, is_regular_file

#: photo suffixes a folder source picks up (lower case)
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff", ".bmp", ".webp")
#: column names a CSV manifest may use for the photo and for its landmark file
PATH_COLUMNS = ("path", "image", "photo")
LANDMARK_COLUMNS = ("landmarks", "pts")


@dataclass(frozen=True)
class Job:
    """One photo of a batch: ``photo`` (absolute path), ``landmarks`` (a 68-point file or None:
    detect), ``rel`` (POSIX path relative to the source root; the outputs mirror it)."""

    index: int
    photo: str
    landmarks: str | None
    rel: str

    def to_dict(self) -> dict:
        return {"index": self.index, "photo": self.photo, "landmarks": self.landmarks, "rel": self.rel}


def read_source(source: str | os.PathLike, landmarks: str = "auto", exclude: str | os.PathLike | None = None) -> list[Job]:
    """The jobs of ``source``: a folder (every photo under it, sorted, hidden folders and
    ``exclude`` skipped) or a ``.csv`` manifest (a ``path`` column, optional ``landmarks``;
    relative paths are relative to the CSV's folder).  ``landmarks``: "auto" = a photo's
    ``NAME.pts`` beside it when there is one (or the manifest's column), else detect;
    "detect" = always detect.  Raises :class:`BatchError` naming the source (and line) for an
    empty folder, a missing source, a pipe, an unreadable manifest, no path column, no rows, a photo
    listed twice, a listed photo or landmark file that does not exist (docs/FILE_FORMATS.md)."""
    if landmarks not in ("auto", "detect"):
        raise ValueError(f"landmarks must be 'auto' or 'detect', not {landmarks!r}")
    root = expand_user(source)
    if is_dir(root):
        jobs = _folder_jobs(root.resolve(), landmarks == "auto", Path(exclude).resolve() if exclude else None)
        if not jobs:
            raise BatchError(f"{root}: no photos ({', '.join(PHOTO_SUFFIXES)}) in this folder or below it")
        return jobs
    if not exists(root):
        raise BatchError(f"{root}: no such folder or CSV manifest")
    if root.suffix.lower() != ".csv":
        raise BatchError(f"{root}: a batch source is a folder of photos or a .csv manifest, not a {root.suffix or 'plain'} file")
    if not is_regular_file(root):  # a FIFO or device would block the reader or never end
        raise BatchError(f"{root}: not a regular file (a pipe or device); give a folder of photos or a .csv manifest")
    return _manifest_jobs(root.resolve(), landmarks == "auto")


def _folder_jobs(root: Path, use_pts: bool, exclude: Path | None) -> list[Job]:
    photos: list[Path] = []
    for folder, dirs, files in os.walk(root):
        here = Path(folder)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and (exclude is None or (here / d).resolve() != exclude))
        photos.extend(here / f for f in files if not f.startswith(".") and Path(f).suffix.lower() in PHOTO_SUFFIXES)
    photos.sort(key=lambda p: p.relative_to(root).as_posix())
    jobs = []
    for i, photo in enumerate(photos):
        pts = photo.with_suffix(".pts")
        jobs.append(Job(i, str(photo), str(pts) if use_pts and pts.is_file() else None,
                        photo.relative_to(root).as_posix()))
    return jobs


def _manifest_jobs(csv_path: Path, use_landmarks: bool) -> list[Job]:
    try:
        with open(csv_path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            header = next(reader, [])
            columns = [c.strip().lower() for c in header]
            rows = []  # (line where the row ends, {column: cell}); cells beyond the header are ignored
            for cells in reader:
                if any(c.strip() for c in cells):
                    rows.append((reader.line_num, {k: v.strip() for k, v in zip(columns, cells)}))
    except csv.Error as exc:  # e.g. a field longer than csv's limit (a huge line)
        raise BatchError(f"{csv_path}, line {reader.line_num}: not a readable CSV row ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise BatchError(f"{csv_path}: cannot read the manifest as UTF-8 text: "
                         f"{getattr(exc, 'strerror', None) or exc}") from None
    path_col = next((c for c in PATH_COLUMNS if c in columns), None)
    if path_col is None:
        shown = ", ".join(columns)
        shown = repr(shown[:120] + " ...") if len(shown) > 120 or not shown.isprintable() else shown
        raise BatchError(f"{csv_path}: the manifest needs a column named {' or '.join(PATH_COLUMNS)} "
                         f"(its header has: {shown or 'nothing'})")
    lm_col = next((c for c in LANDMARK_COLUMNS if c in columns), None)
    base = csv_path.parent
    jobs, seen, missing = [], {}, []
    for line, row in rows:
        value = row.get(path_col, "")
        if not value:
            raise BatchError(f"{csv_path}, line {line}: the {path_col} column is empty")
        photo = expand_user(value)
        full = photo if photo.is_absolute() else base / photo
        rel = _relative(photo, full, base)
        if rel in seen:
            raise BatchError(f"{csv_path}, line {line}: {_show(value)} is listed twice (first on line {seen[rel]}); "
                             "its outputs would overwrite each other")
        seen[rel] = line
        if not is_file(full):
            missing.append((line, "photo", full))
        lm = None
        if use_landmarks:
            given = row.get(lm_col, "") if lm_col else ""
            if given:
                lm_path = expand_user(given)
                lm = str(lm_path if lm_path.is_absolute() else base / lm_path)
                if not is_file(Path(lm)):
                    missing.append((line, "landmark file", Path(lm)))
            elif is_file(full.with_suffix(".pts")):
                lm = str(full.with_suffix(".pts"))
        jobs.append(Job(len(jobs), str(full), lm, rel))
    if not jobs:
        raise BatchError(f"{csv_path}: the manifest lists no photos (a header and no rows)")
    if missing:
        line, what, p = missing[0]
        kind = "a folder, not a file" if is_dir(p) else "does not exist"
        raise BatchError(f"{csv_path}: {len(missing)} listed file(s) are missing, first the {what} on line {line}: "
                         f"{_show(str(p), 200)} {kind}; relative paths are relative to the manifest's folder")
    return jobs


def _show(text: str, n: int = 60) -> str:
    """``text`` for a one-line message: repr when it is long or not printable."""
    return text if len(text) <= n and text.isprintable() else repr(text[:n]) + (" ..." if len(text) > n else "")


def _relative(given: Path, full: Path, base: Path) -> str:
    """The mirrored output path of a manifest row: the path as written when relative, else the
    path below the manifest's folder, else the absolute path without its root."""
    if not given.is_absolute():
        parts = [p for p in PurePosixPath(given.as_posix()).parts if p not in (".", "")]
        if ".." in parts:
            return PurePosixPath(*Path(os.path.normpath(full)).parts[1:]).as_posix()
        return PurePosixPath(*parts).as_posix()
    try:
        return full.relative_to(base).as_posix()
    except ValueError:
        return PurePosixPath(*full.parts[1:]).as_posix()
