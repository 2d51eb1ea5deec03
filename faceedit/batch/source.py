"""What a batch works on: the photos of a folder (recursive) or of a CSV manifest, each with
the path its outputs mirror (``Job.rel``) and, when there is one, its landmark file."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from faceedit.errors import BatchError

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
    "detect" = always detect.  Raises :class:`BatchError` naming the source."""
    if landmarks not in ("auto", "detect"):
        raise ValueError(f"landmarks must be 'auto' or 'detect', not {landmarks!r}")
    root = Path(source).expanduser()
    if root.is_dir():
        jobs = _folder_jobs(root.resolve(), landmarks == "auto", Path(exclude).resolve() if exclude else None)
        if not jobs:
            raise BatchError(f"{root}: no photos ({', '.join(PHOTO_SUFFIXES)}) in this folder or below it")
        return jobs
    if not root.exists():
        raise BatchError(f"{root}: no such folder or CSV manifest")
    if root.suffix.lower() != ".csv":
        raise BatchError(f"{root}: a batch source is a folder of photos or a .csv manifest, not a {root.suffix or 'plain'} file")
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
            reader = csv.DictReader(f)
            columns = [c.strip().lower() for c in (reader.fieldnames or [])]
            rows = [{(k or "").strip().lower(): (v or "").strip() for k, v in row.items()} for row in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise BatchError(f"{csv_path}: cannot read the manifest: {getattr(exc, 'strerror', None) or exc}") from None
    path_col = next((c for c in PATH_COLUMNS if c in columns), None)
    if path_col is None:
        raise BatchError(f"{csv_path}: the manifest needs a column named {' or '.join(PATH_COLUMNS)} "
                         f"(its header has: {', '.join(columns) or 'nothing'})")
    lm_col = next((c for c in LANDMARK_COLUMNS if c in columns), None)
    base = csv_path.parent
    jobs, seen = [], {}
    for line, row in enumerate(rows, start=2):
        value = row.get(path_col, "")
        if not value:
            raise BatchError(f"{csv_path}, line {line}: the {path_col} column is empty")
        photo = Path(value).expanduser()
        full = photo if photo.is_absolute() else base / photo
        rel = _relative(photo, full, base)
        if rel in seen:
            raise BatchError(f"{csv_path}, line {line}: {value} is listed twice (first on line {seen[rel]}); "
                             "its outputs would overwrite each other")
        seen[rel] = line
        lm = None
        if use_landmarks:
            given = row.get(lm_col, "") if lm_col else ""
            if given:
                lm_path = Path(given).expanduser()
                lm = str(lm_path if lm_path.is_absolute() else base / lm_path)
            elif full.with_suffix(".pts").is_file():
                lm = str(full.with_suffix(".pts"))
        jobs.append(Job(len(jobs), str(full), lm, rel))
    if not jobs:
        raise BatchError(f"{csv_path}: the manifest lists no photos")
    return jobs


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
