"""Landmark files: 300-W ``.pts`` and FaceEdit ``.json``.

Points are ``(N, 2) float64`` image coordinates in px (origin top-left, y down),
in iBUG-68 order for faces (``N = 68``).  Coordinates are read and written as they
are in the file; no 0/1-based shift is applied (300-W files come from Matlab tools
and are nominally 1-based, which is within a pixel of FaceEdit's convention).

``.pts`` (300-W / iBUG), with a header::

    version: 1
    n_points: 68
    {
    x0 y0
    ...
    }

or without one (just ``x y`` lines).  Blank lines are ignored.

``.json`` (FaceEdit), schema version 1::

    {
      "format": "faceedit-landmarks",     # required, exactly this
      "version": 1,                       # required; readers refuse other versions
      "convention": "ibug-68",            # point order ("ibug-68" when N = 68)
      "units": "px",                      # image px, origin top-left, y down
      "points": [[x, y], ...],            # required, N pairs of finite numbers
      "image": {"path": "...", "width": W, "height": H},   # optional
      "source": "dlib-hog+shape-predictor-68",             # optional free text
      "faces": [                                           # optional: every face found
        {"box": [x0, y0, x1, y1], "score": s, "main": true, "points": [[x, y], ...]},
        ...                                                # ("points" above: the main face's)
      ]
    }

Readers raise :class:`~faceedit.errors.LandmarkFileError` for a missing or empty
file, an unknown extension, unparseable or non-finite numbers, and the wrong number
of points (saying how many were found and expected).  Writers are atomic.
"""

from __future__ import annotations

import json
import math
import os
import stat
from pathlib import Path

import numpy as np

from faceedit.errors import LandmarkFileError
from faceedit.io.atomic import atomic_write

N_POINTS = 68
JSON_FORMAT = "faceedit-landmarks"
JSON_VERSION = 1
EXTENSIONS = (".pts", ".json")
#: landmark files larger than this are refused unread (they cannot be landmark files)
MAX_FILE_BYTES = 10_000_000


# --------------------------------------------------------------------------- reading


def read_landmarks(path: str | os.PathLike, n_points: int | None = N_POINTS) -> np.ndarray:
    """Read a ``.pts`` or ``.json`` landmark file -> ``(n_points, 2) float64`` px.

    ``n_points=None`` accepts any number of points (at least one).
    """
    path = Path(path).expanduser()
    suffix = _suffix(path)
    text = _read_text(path)
    if suffix == ".pts":
        points = parse_pts(text, source=str(path))
    else:
        points = parse_landmarks_json(text, source=str(path))
    return _check_count(points, n_points, str(path))


def parse_pts(text: str, source: str = "<text>") -> np.ndarray:
    """Parse the text of a 300-W ``.pts`` file (with or without header) -> ``(N, 2) float64``.

    ``source`` names the file in error messages.
    """
    lines = [(i + 1, line.strip()) for i, line in enumerate(text.splitlines())]
    lines = [(n, s) for n, s in lines if s]
    if not lines:
        raise LandmarkFileError(f"{source} is empty: no landmark points in it")
    declared = None
    body = lines
    if any(s.startswith("{") for _, s in lines) or ":" in lines[0][1]:
        # header form: "key: value" lines, then "{", the points, "}"
        try:
            open_at = next(k for k, (_, s) in enumerate(lines) if s == "{")
        except StopIteration:
            raise LandmarkFileError(
                f"{source}: line {lines[0][0]}: has a header but no '{{' line before the points"
            ) from None
        for n, s in lines[:open_at]:
            key, sep, value = s.partition(":")
            if not sep:
                raise LandmarkFileError(f"{source}: line {n}: expected 'key: value' in the header, got {_quote(s)}")
            if key.strip().lower() == "n_points":
                try:
                    declared = int(value.strip())
                except ValueError:
                    raise LandmarkFileError(
                        f"{source}: line {n}: n_points must be a whole number, got {_quote(value.strip())}"
                    ) from None
        close_at = next((k for k in range(open_at + 1, len(lines)) if lines[k][1] == "}"), None)
        if close_at is None:
            raise LandmarkFileError(f"{source}: the point list opened by '{{' is never closed by '}}' "
                                    "(the file may be truncated)")
        extra = lines[close_at + 1:]
        if extra:
            raise LandmarkFileError(f"{source}: line {extra[0][0]}: unexpected text after '}}': {_quote(extra[0][1])}")
        body = lines[open_at + 1:close_at]
        if not body:
            raise LandmarkFileError(f"{source} has no points between '{{' and '}}'")
    points = np.empty((len(body), 2), np.float64)
    for k, (n, s) in enumerate(body):
        fields = s.replace(",", " ").split()
        if len(fields) != 2:
            raise LandmarkFileError(f"{source}: line {n}: expected two numbers 'x y', got {_quote(s)}")
        try:
            x, y = float(fields[0]), float(fields[1])
        except ValueError:
            raise LandmarkFileError(f"{source}: line {n}: cannot read {_quote(s)} as two numbers 'x y'") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise LandmarkFileError(f"{source}: line {n}: point {k} is not finite ({_quote(s)})")
        points[k] = x, y
    if declared is not None and declared != len(points):
        raise LandmarkFileError(
            f"{source}: the header says n_points: {declared} but {len(points)} points follow"
        )
    return points


def parse_landmarks_json(text: str, source: str = "<text>") -> np.ndarray:
    """Parse a FaceEdit landmark JSON document (schema above) -> ``(N, 2) float64``."""
    if not text.strip():
        raise LandmarkFileError(f"{source} is empty: no landmark points in it")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LandmarkFileError(f"{source} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except (ValueError, RecursionError) as exc:  # a number of 4300+ digits, nesting too deep
        raise LandmarkFileError(f"{source} is not a landmark file FaceEdit can read ({str(exc)[:120]})") from None
    if not isinstance(doc, dict) or doc.get("format") != JSON_FORMAT:
        raise LandmarkFileError(
            f"{source} is not a FaceEdit landmark file (expected a JSON object with \"format\": "
            f"\"{JSON_FORMAT}\")"
        )
    version = doc.get("version")
    if version != JSON_VERSION:
        raise LandmarkFileError(
            f"{source} is a landmark file of version {version!r}; this FaceEdit reads version {JSON_VERSION}"
        )
    pts = doc.get("points")
    if not isinstance(pts, list) or not pts:
        raise LandmarkFileError(f"{source}: \"points\" must be a non-empty list of [x, y] pairs")
    points = np.empty((len(pts), 2), np.float64)
    for k, p in enumerate(pts):
        if (
            not isinstance(p, (list, tuple)) or len(p) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)
        ):
            raise LandmarkFileError(f"{source}: point {k} must be a pair of numbers [x, y], got {_quote(str(p))}")
        try:
            x, y = float(p[0]), float(p[1])
        except OverflowError:  # an integer beyond float range
            x = y = math.inf
        if not (math.isfinite(x) and math.isfinite(y)):
            raise LandmarkFileError(f"{source}: point {k} is not finite ({_quote(str(p))})")
        points[k] = x, y
    return points


def _quote(text: str, limit: int = 60) -> str:
    """``repr`` of a line of the file for a message, cut to ``limit`` characters."""
    return repr(text if len(text) <= limit else text[:limit] + "...")


def landmark_format_for(path: str | os.PathLike) -> str:
    """The landmark file type (``".pts"`` or ``".json"``) of ``path``; LandmarkFileError if neither."""
    return _suffix(Path(path))


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in EXTENSIONS:
        raise LandmarkFileError(
            f"{path}: unknown landmark file type {suffix or '(no extension)'!r}; "
            "FaceEdit reads and writes .pts (300-W) and .json"
        )
    return suffix


def _read_text(path: Path) -> str:
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise LandmarkFileError(f"{path}: no such file") from None
    except OSError as exc:
        raise LandmarkFileError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if path.is_dir():
        raise LandmarkFileError(f"{path} is a folder, not a landmark file")
    if not stat.S_ISREG(path.stat().st_mode):  # a pipe or device could block or never end
        raise LandmarkFileError(f"{path} is not a regular file (a pipe or device), not a landmark file")
    if size > MAX_FILE_BYTES:
        raise LandmarkFileError(f"{path} is {size} bytes, far too large to be a landmark file")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LandmarkFileError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not data.strip():
        raise LandmarkFileError(f"{path} is empty: no landmark points in it")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise LandmarkFileError(f"{path} is not a text file (it cannot be a .pts or .json landmark file)") from None


def _check_count(points: np.ndarray, n_points: int | None, source: str) -> np.ndarray:
    if n_points is not None and len(points) != n_points:
        raise LandmarkFileError(
            f"{source} has {len(points)} points; expected {n_points}"
            + (" (the iBUG 68-point layout)" if n_points == N_POINTS else "")
        )
    return points


# --------------------------------------------------------------------------- writing


def write_landmarks(
    path: str | os.PathLike,
    points: np.ndarray,
    *,
    header: bool = True,
    image_path: str | os.PathLike | None = None,
    image_size: tuple[int, int] | None = None,
    source: str | None = None,
    faces=None,
) -> Path:
    """Write ``points`` ``(N, 2)`` px to a ``.pts`` or ``.json`` file, atomically.

    ``header`` (``.pts`` only): write the ``version/n_points/{ }`` header.
    ``image_path``, ``image_size`` ``(width, height)``, ``source`` and ``faces`` (see
    ``format_landmarks_json``) are recorded in ``.json`` files; a ``.pts`` file holds one
    face, so ``faces`` with a ``.pts`` name is refused.  Raises LandmarkFileError for an
    unknown extension or points that are not a finite ``(N, 2)`` array.
    """
    path = Path(path).expanduser()
    suffix = _suffix(path)
    pts = _check_points(points, path)
    if suffix == ".pts":
        if faces is not None:
            raise LandmarkFileError(f"cannot write {path}: a .pts file holds one face; write every face to .json")
        text = format_pts(pts, header=header)
    else:
        text = format_landmarks_json(pts, image_path=image_path, image_size=image_size, source=source,
                                     faces=faces)
    _write_atomic(path, text)
    return path


def format_pts(points: np.ndarray, header: bool = True) -> str:
    """Text of a 300-W ``.pts`` file for ``points (N, 2)`` (3 decimals, as 300-W)."""
    pts = _check_points(points, "points")
    body = "".join(f"{x:.3f} {y:.3f}\n" for x, y in pts)
    if not header:
        return body
    return f"version: 1\nn_points: {len(pts)}\n{{\n{body}}}\n"


def format_landmarks_json(
    points: np.ndarray,
    image_path: str | os.PathLike | None = None,
    image_size: tuple[int, int] | None = None,
    source: str | None = None,
    faces=None,
) -> str:
    """Text of a FaceEdit landmark JSON file (schema version 1) for ``points (N, 2)``.

    ``faces``: optionally every face found, a sequence of ``(box (x0, y0, x1, y1) px, score
    (float, NaN when none), points (N, 2) px, main (bool))``, written as the ``"faces"`` list;
    readers take ``"points"`` (the main face's) and ignore the list.
    """
    pts = _check_points(points, "points")
    doc: dict = {
        "format": JSON_FORMAT,
        "version": JSON_VERSION,
        "convention": "ibug-68" if len(pts) == N_POINTS else "custom",
        "units": "px",
        "points": None,  # filled in below, one [x, y] pair per line
    }
    if image_path is not None or image_size is not None:
        image: dict = {}
        if image_path is not None:
            image["path"] = str(image_path)
        if image_size is not None:
            image["width"], image["height"] = int(image_size[0]), int(image_size[1])
        doc["image"] = image
    if source is not None:
        doc["source"] = str(source)
    rows = ",\n".join(f"  [{float(x)!r}, {float(y)!r}]" for x, y in pts)
    listing = None
    if faces is not None:
        doc["faces"] = None  # filled in below, one face per line
        listing = []
        for k, (box, score, face_points, main) in enumerate(faces):
            fp = _check_points(face_points, f"face {k}")
            entry = {"box": [round(float(v), 3) for v in box],
                     "score": None if score is None or not math.isfinite(score) else round(float(score), 4),
                     "main": bool(main), "points": [[round(float(x), 3), round(float(y), 3)] for x, y in fp]}
            listing.append("  " + json.dumps(entry))
    head = json.dumps(doc, indent=1)
    text = head.replace('"points": null', '"points": [\n' + rows + "\n ]")
    if listing is not None:
        text = text.replace('"faces": null', '"faces": [\n' + ",\n".join(listing) + "\n ]")
    return text + "\n"


def _check_points(points: np.ndarray, where) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise LandmarkFileError(f"cannot write {where}: the points are not numbers") from None
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) == 0:
        raise LandmarkFileError(f"cannot write {where}: expected an (N, 2) array of points, got shape {pts.shape}")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise LandmarkFileError(
            f"cannot write {where}: point {int(np.argmax(bad))} is not finite ({pts[bad][0].tolist()})"
        )
    return pts


def _write_atomic(path: Path, text: str) -> None:
    folder = path.parent
    if not folder.is_dir():
        raise LandmarkFileError(f"cannot write {path}: the folder {folder} does not exist")
    try:
        with atomic_write(path, "w") as f:
            f.write(text)
    except OSError as exc:
        raise LandmarkFileError(f"cannot write {path}: {exc}") from None
