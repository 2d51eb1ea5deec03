"""The editor's document: one photo, its landmarks, the fit and the user's expression edits.

Pure Python + numpy (no Qt): the GUI observes a :class:`Session` through its
``changed`` event and edits it only through its methods (wrapped in undoable
commands by ``faceedit.gui.commands``); the CLI can use the same object.

State (N_LM = 68 landmarks, K = number of expression shapes):

- ``image`` (H,W,3) uint8 RGB and ``image_path`` (the file it came from, or None);
- ``detected`` (68,2) float64 px: the landmarks the detector found (or that a
  file gave), the target of "reset to detected";
- ``landmarks`` (68,2) float64 px: the current, possibly corrected, landmarks;
- ``locked`` (68,) bool: locked landmarks cannot be dragged;
- a landmark the user moved is one whose current position differs from ``detected``: a new
  detection (``set_detected``, e.g. detecting again or refining) moves neither it nor a locked one;
- ``method``: the fit method, one of :data:`METHODS`;
- ``fit``: the current ``faceedit.fit.FitResult`` (or None);
- ``overrides`` {expression name: weight}: sliders the user set; every other
  shape keeps the fitted weight.  :meth:`Session.expression` combines them;
- ``expression_source``: where the user's expression came from (JSON-safe dict, or None for
  slider edits only): a preset with its intensity (and a second preset mixed in), a transfer
  from another photo or project, or a neutralization (see :func:`check_expression_source`);
- ``view_options``: the result view's options (JSON-safe dict; the view interprets them, the
  project file keeps them);
- ``faces``: every face the detector found (``faceedit.landmarks.detect.Face``: box,
  score, landmarks) and ``face_index`` the one whose landmarks are edited (None when the
  landmarks came from a file or there was no detection).

Project files (``.faceedit``) are described in docs/FILE_FORMATS.md; the
functions here write them atomically and read every version they know, and
turn anything else into a :class:`ProjectFileError` that says what to do.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import os
import zipfile
import zlib
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from faceedit import __version__
from faceedit.errors import FaceEditError, one_line
from faceedit.io.atomic import atomic_write
from faceedit.io.digest import file_digest
from faceedit.landmarks.detect import Face

N_LANDMARKS = 68
METHODS = ("adaptive", "fixed", "candidates")

PROJECT_FORMAT = "faceedit-project"
PROJECT_VERSION = 3
PROJECT_SUFFIX = ".faceedit"
MANIFEST_NAME = "project.json"
EMBEDDED_IMAGE_NAME = "photo.png"

# kinds of change the ``changed`` event reports (first argument)
IMAGE = "image"          # a new photo: everything else was reset
LANDMARKS = "landmarks"  # detail: tuple of changed landmark indices, or None for all
LOCKS = "locks"
METHOD = "method"
FIT = "fit"              # a new FitResult (or None)
EXPRESSION = "expression"  # detail: tuple of changed expression names, or None for all
FACES = "faces"          # the detected faces, or which of them is edited, changed
VIEW = "view"            # the result view options (``view_options``) changed

#: kinds of ``Session.expression_source``
SOURCE_KINDS = ("preset", "transfer", "neutral")


class ProjectFileError(FaceEditError):
    """A project file cannot be read (damaged, not a project, or from an unknown version)."""


class Event:
    """A tiny observable: ``connect(fn)``, ``disconnect(fn)``, ``emit(*args)`` calls each ``fn(*args)``
    (in the order connected; ``connect(fn, first=True)`` puts ``fn`` before the others, e.g. a view
    that starts background work, so the work starts before other slots redraw)."""

    def __init__(self) -> None:
        self._slots: list[Callable[..., Any]] = []

    def connect(self, fn: Callable[..., Any], first: bool = False) -> None:
        if fn not in self._slots:
            if first:
                self._slots.insert(0, fn)
            else:
                self._slots.append(fn)

    def disconnect(self, fn: Callable[..., Any]) -> None:
        try:
            self._slots.remove(fn)
        except ValueError:
            pass

    def emit(self, *args: Any) -> None:
        for fn in list(self._slots):
            fn(*args)


def as_landmarks(points: Any, what: str = "landmarks") -> np.ndarray:
    """Validate and copy landmarks -> (68,2) float64 px; ValueError names the problem."""
    arr = np.array(points, dtype=np.float64, copy=True)
    if arr.shape != (N_LANDMARKS, 2):
        raise ValueError(f"{what} must have shape (68, 2), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what} contain non-finite values")
    return arr


def landmarks_key(landmarks: np.ndarray, method: str) -> bytes:
    """Cache key of a fit input: the landmarks rounded to 1/1000 px and the method."""
    q = np.round(np.asarray(landmarks, np.float64) * 1000.0).astype(np.int64)
    return method.encode() + b":" + q.tobytes()


def face_to_dict(face: Face) -> dict:
    """A detected face (``landmarks.detect.Face``) as project JSON: box, score (null when NaN), landmarks."""
    score = float(face.score)
    return {"box": [float(v) for v in face.box], "score": score if np.isfinite(score) else None,
            "landmarks": np.asarray(face.landmarks, np.float64).tolist()}


def face_from_dict(doc: Any) -> Face:
    """The inverse of :func:`face_to_dict`; ValueError/TypeError/KeyError name what is malformed."""
    box = tuple(float(v) for v in doc["box"])
    if len(box) != 4 or not all(np.isfinite(box)) or box[2] <= box[0] or box[3] <= box[1]:
        raise ValueError(f"a face box is four finite numbers (x0, y0, x1, y1) with x1 > x0, y1 > y0; got {doc['box']!r}")
    score = doc.get("score")
    return Face(box, float("nan") if score is None else float(score), as_landmarks(doc["landmarks"], "face landmarks"),
                None, "saved")


@dataclass
class ProjectInfo:
    """What :func:`load_project` found besides the state: ``warnings`` are non-fatal problems
    the user should hear about (e.g. the referenced photo changed since saving)."""

    path: Path
    version: int
    warnings: list[str]
    image_embedded: bool


class Session:
    """The document the editor edits (see the module docstring for the state and its shapes).

    ``expression_names`` are the model's K shape names (the order of :meth:`expression`).
    Every change emits ``changed(kind, detail)`` with one of the kind constants of this module.
    """

    FIT_CACHE_SIZE = 64

    def __init__(self, expression_names: tuple[str, ...] | list[str]) -> None:
        self.expression_names: tuple[str, ...] = tuple(expression_names)
        self._name_index = {n: i for i, n in enumerate(self.expression_names)}
        self.changed = Event()
        self.image: np.ndarray | None = None
        self.image_path: Path | None = None
        self.embed_image = True
        self.detected: np.ndarray | None = None
        self.landmarks: np.ndarray | None = None
        self.locked = np.zeros(N_LANDMARKS, dtype=bool)
        self.method = "adaptive"
        self.fit = None
        self.overrides: dict[str, float] = {}
        self.faces: tuple[Face, ...] = ()
        self.face_index: int | None = None
        self.expression_source: dict | None = None
        self.view_options: dict[str, Any] = {}
        self.input_revision = 0  # bumps whenever the fit inputs (landmarks, method) change
        self._fit_cache: OrderedDict[bytes, Any] = OrderedDict()

    # -- queries ------------------------------------------------------------
    @property
    def has_image(self) -> bool:
        return self.image is not None

    @property
    def has_landmarks(self) -> bool:
        return self.landmarks is not None

    def fit_key(self) -> bytes | None:
        """Cache key of the current fit inputs (None without landmarks)."""
        return None if self.landmarks is None else landmarks_key(self.landmarks, self.method)

    def fitted_expression(self) -> np.ndarray:
        """The fit's expression weights -> (K,) float64 (zeros without a fit)."""
        out = np.zeros(len(self.expression_names))
        if self.fit is not None:
            names = tuple(getattr(self.fit, "expression_names", self.expression_names) or self.expression_names)
            values = np.asarray(self.fit.expression, dtype=np.float64).ravel()
            if names == self.expression_names:
                out[:] = values
            else:
                for n, v in zip(names, values):
                    if n in self._name_index:
                        out[self._name_index[n]] = v
        return out

    def expression(self) -> np.ndarray:
        """The expression shown -> (K,) float64: the fitted weights with the user's overrides."""
        out = self.fitted_expression()
        for name, w in self.overrides.items():
            out[self._name_index[name]] = w
        return out

    def weight(self, name: str) -> float:
        """The shown weight of one expression shape."""
        self._check_name(name)
        if name in self.overrides:
            return float(self.overrides[name])
        return float(self.fitted_expression()[self._name_index[name]])

    def cached_fit(self, landmarks: np.ndarray | None = None, method: str | None = None):
        """A fit computed earlier for these inputs (default: the current ones), or None."""
        lm = self.landmarks if landmarks is None else landmarks
        if lm is None:
            return None
        key = landmarks_key(lm, method or self.method)
        fit = self._fit_cache.get(key)
        if fit is not None:
            self._fit_cache.move_to_end(key)
        return fit

    # -- edits --------------------------------------------------------------
    def set_image(self, rgb: np.ndarray, path: str | Path | None = None) -> None:
        """Start over with a new photo (H,W,3) uint8: landmarks, locks, fit and edits are cleared."""
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"the photo must be an (H, W, 3) uint8 array, got {rgb.shape} {rgb.dtype}")
        self.image = rgb
        self.image_path = Path(path) if path is not None else None
        self.detected = None
        self.landmarks = None
        self.locked = np.zeros(N_LANDMARKS, dtype=bool)
        self.fit = None
        self.overrides = {}
        self.expression_source = None
        self.faces = ()
        self.face_index = None
        self._fit_cache.clear()
        self.input_revision += 1
        self.changed.emit(IMAGE, None)

    def user_moved(self) -> np.ndarray:
        """(68,) bool: the landmarks the user moved away from the detection (all False without one)."""
        if self.landmarks is None or self.detected is None:
            return np.zeros(N_LANDMARKS, dtype=bool)
        return np.any(self.landmarks != self.detected, axis=1)

    def set_detected(self, landmarks: Any) -> None:
        """Set the detected landmarks (68,2) px (a new or a refined detection).  The current
        landmarks that still sit at the previous detection move to the new one; locked landmarks
        and the ones the user moved (:meth:`user_moved`) stay where they are."""
        det = as_landmarks(landmarks, "detected landmarks")
        if self.landmarks is None:
            self.landmarks = det.copy()
        else:
            keep = self.locked | self.user_moved()
            self.landmarks = np.where(keep[:, None], self.landmarks, det)
        self.detected = det
        self.input_revision += 1
        self.changed.emit(LANDMARKS, None)

    def set_faces(self, faces: Any, index: int | None) -> None:
        """The detected faces (a sequence of ``landmarks.detect.Face``) and the index of the one edited
        (None: none of them); the landmarks are the caller's business (``set_detected``)."""
        faces = tuple(faces)
        if index is not None and not 0 <= int(index) < len(faces):
            raise ValueError(f"face index {index} out of range for {len(faces)} faces")
        self.faces = faces
        self.face_index = None if index is None else int(index)
        self.changed.emit(FACES, None)

    def set_face_state(self, index: int | None, detected: Any, landmarks: Any, locked: Any) -> None:
        """Edit another of the detected faces (or go back to one): its ``index``, detected and
        current landmarks (68,2) px and locks (68,) bool, in one change."""
        if index is not None and not 0 <= int(index) < len(self.faces):
            raise ValueError(f"face index {index} out of range for {len(self.faces)} faces")
        self.face_index = None if index is None else int(index)
        self.detected = as_landmarks(detected, "detected landmarks")
        self.landmarks = as_landmarks(landmarks)
        self.locked = np.asarray(locked, dtype=bool).reshape(N_LANDMARKS).copy()
        self.input_revision += 1
        self.changed.emit(FACES, None)
        self.changed.emit(LANDMARKS, None)
        self.changed.emit(LOCKS, None)

    def set_landmarks(self, landmarks: Any, indices: tuple[int, ...] | None = None) -> None:
        """Replace the current landmarks (68,2) px; ``indices`` says which changed (for observers)."""
        self.landmarks = as_landmarks(landmarks)
        if self.detected is None:
            self.detected = self.landmarks.copy()
        self.input_revision += 1
        self.changed.emit(LANDMARKS, None if indices is None else tuple(int(i) for i in indices))

    def move_landmark(self, index: int, xy: Any) -> None:
        """Move landmark ``index`` to ``xy`` (2,) px (locks are the caller's business)."""
        if self.landmarks is None:
            raise ValueError("there are no landmarks to move")
        lm = self.landmarks.copy()
        lm[int(index)] = np.asarray(xy, dtype=np.float64).reshape(2)
        self.set_landmarks(lm, (int(index),))

    def set_locked(self, locked: Any) -> None:
        """Set the lock flags (68,) bool."""
        arr = np.asarray(locked, dtype=bool).reshape(-1)
        if arr.shape != (N_LANDMARKS,):
            raise ValueError(f"locks must have shape (68,), got {arr.shape}")
        self.locked = arr.copy()
        self.changed.emit(LOCKS, None)

    def set_method(self, method: str) -> None:
        if method not in METHODS:
            raise ValueError(f"unknown fit method {method!r}; choose one of {', '.join(METHODS)}")
        if method != self.method:
            self.method = method
            self.input_revision += 1
            self.changed.emit(METHOD, None)

    def set_fit(self, fit, cache: bool = True) -> None:
        """Show ``fit`` (a FitResult for the current inputs, or None); remember it for undo/redo."""
        self.fit = fit
        if fit is not None and cache and self.landmarks is not None:
            key = landmarks_key(self.landmarks, self.method)
            self._fit_cache[key] = fit
            self._fit_cache.move_to_end(key)
            while len(self._fit_cache) > self.FIT_CACHE_SIZE:
                self._fit_cache.popitem(last=False)
        self.changed.emit(FIT, None)

    def set_weight(self, name: str, value: float | None) -> None:
        """Override one shape's weight (clipped to [0,1]); None gives it back to the fit."""
        self._check_name(name)
        if value is None:
            self.overrides.pop(name, None)
        else:
            self.overrides[name] = float(np.clip(value, 0.0, 1.0))
        self.changed.emit(EXPRESSION, (name,))

    def set_overrides(self, overrides: dict[str, float]) -> None:
        """Replace all overrides at once (e.g. reset: ``{}``)."""
        for name in overrides:
            self._check_name(name)
        self.overrides = {k: float(np.clip(v, 0.0, 1.0)) for k, v in overrides.items()}
        self.changed.emit(EXPRESSION, None)

    def expression_state(self) -> tuple[dict[str, float], dict | None]:
        """(overrides, expression_source) as copies: what an expression edit changes (for undo)."""
        src = None if self.expression_source is None else json.loads(json.dumps(self.expression_source))
        return dict(self.overrides), src

    def set_expression_state(self, overrides: dict[str, float], source: dict | None) -> None:
        """Replace the overrides and where they came from in one change (a preset applied, a
        transfer, a neutralization, or their undo); ``source`` is checked by
        :func:`check_expression_source` (ValueError when malformed)."""
        for name in overrides:
            self._check_name(name)
        self.expression_source = check_expression_source(source)
        self.overrides = {k: float(np.clip(v, 0.0, 1.0)) for k, v in overrides.items()}
        self.changed.emit(EXPRESSION, None)

    def set_view_options(self, options: dict[str, Any]) -> None:
        """Replace the result view options (JSON-safe; not an edit of the face, not undoable)."""
        options = json.loads(json.dumps(dict(options)))
        if options != self.view_options:
            self.view_options = options
            self.changed.emit(VIEW, None)

    def assign(self, other: Session) -> None:
        """Take over another session's whole state (e.g. a loaded project); observers hear
        IMAGE first, then FACES, LANDMARKS, LOCKS, METHOD, FIT and EXPRESSION."""
        if other.expression_names != self.expression_names:
            raise ValueError("the sessions belong to models with different expression shapes")
        self.image = other.image
        self.image_path = other.image_path
        self.embed_image = other.embed_image
        self.detected = None if other.detected is None else other.detected.copy()
        self.landmarks = None if other.landmarks is None else other.landmarks.copy()
        self.locked = other.locked.copy()
        self.method = other.method
        self.fit = other.fit
        self.overrides = dict(other.overrides)
        self.expression_source = other.expression_state()[1]
        self.view_options = dict(other.view_options)
        self.faces = tuple(other.faces)
        self.face_index = other.face_index
        self._fit_cache = OrderedDict(other._fit_cache)
        self.input_revision += 1
        for kind in (IMAGE, FACES, LANDMARKS, LOCKS, METHOD, FIT, EXPRESSION, VIEW):
            self.changed.emit(kind, None)

    def _check_name(self, name: str) -> None:
        if name not in self._name_index:
            raise KeyError(f"unknown expression {name!r}")


def _weights_doc(doc: Any, what: str) -> dict[str, float]:
    """{name: finite weight} from JSON; ValueError naming ``what`` otherwise."""
    if not isinstance(doc, dict):
        raise ValueError(f"{what} must be an object of shape name -> weight")
    out = {}
    for name, w in doc.items():
        if not isinstance(name, str) or isinstance(w, bool) or not isinstance(w, (int, float)) or not np.isfinite(w):
            raise ValueError(f"{what}: the weight of {name!r} is not a number")
        out[name] = float(w)
    return out


def check_expression_source(doc: Any) -> dict | None:
    """Validate a ``Session.expression_source`` (JSON) -> a clean copy, or None; ValueError says
    what is malformed.  Forms (docs/FILE_FORMATS.md):

    - ``{"kind": "preset", "preset": NAME, "intensity": F >= 0, "mix": NAME or null,
      "mix_amount": F in [0,1], "base": {shape: w}}`` (``base``: the preset's weights, mixed,
      before the intensity: the overrides are ``scale(base, intensity)``);
    - ``{"kind": "transfer", "source": PATH, "from": "photo" | "project"}``;
    - ``{"kind": "neutral"}``.
    """
    if doc is None:
        return None
    if not isinstance(doc, dict) or doc.get("kind") not in SOURCE_KINDS:
        raise ValueError(f"the expression source must be an object with a kind in {SOURCE_KINDS}")
    kind = doc["kind"]
    if kind == "neutral":
        return {"kind": "neutral"}
    if kind == "transfer":
        src, frm = doc.get("source"), doc.get("from")
        if not isinstance(src, str) or frm not in ("photo", "project"):
            raise ValueError("a transfer source needs a path 'source' and 'from' photo or project")
        return {"kind": "transfer", "source": src, "from": frm}
    name, mix = doc.get("preset"), doc.get("mix")
    intensity, amount = doc.get("intensity", 1.0), doc.get("mix_amount", 0.0)
    if not isinstance(name, str) or not name or (mix is not None and not isinstance(mix, str)):
        raise ValueError("a preset source needs the preset's name (and the mixed preset's, or null)")
    for label, v, hi in (("intensity", intensity, 10.0), ("mix_amount", amount, 1.0)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= hi:
            raise ValueError(f"the preset {label} must be a number from 0 to {hi:g}, got {v!r}")
    return {"kind": "preset", "preset": name, "intensity": float(intensity), "mix": mix,
            "mix_amount": float(amount), "base": _weights_doc(doc.get("base", {}), "the preset weights")}


# -- project files ------------------------------------------------------------------
def _encode_png(rgb: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG")
    return buf.getvalue()


def _decode_png(data: bytes) -> np.ndarray:
    """An embedded photo's bytes -> (H,W,3) uint8; ValueError (before decoding) when it has more
    pixels than ``load_image`` accepts (a decompression bomb)."""
    import warnings as _warnings

    from PIL import Image

    from faceedit.io.images import MAX_PIXELS

    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore", Image.DecompressionBombWarning)  # the check below replaces it
        with Image.open(io.BytesIO(data)) as im:
            w, h = im.size
            if w * h > MAX_PIXELS:
                raise ValueError(f"it is {w}x{h} px ({w * h / 1e6:.0f} megapixels), more than FaceEdit's "
                                 f"{MAX_PIXELS / 1e6:.0f}-megapixel limit")
            return np.asarray(im.convert("RGB"), dtype=np.uint8).copy()


def _sha256_file(path: Path) -> str | None:
    try:
        return file_digest(path)
    except OSError:
        return None


def _default_image_loader(path: Path) -> np.ndarray:
    from faceedit.io.images import load_image

    return load_image(path).rgb


def project_manifest(session: Session, project_path: Path, embed_image: bool) -> dict:
    """The JSON document of a project (see docs/FILE_FORMATS.md)."""
    image: dict[str, Any] | None = None
    if session.image is not None:
        h, w = session.image.shape[:2]
        image = {"width": int(w), "height": int(h), "embedded": EMBEDDED_IMAGE_NAME if embed_image else None,
                 "path": None, "relative_path": None, "sha256": None}
        if session.image_path is not None:
            src = Path(session.image_path).resolve()
            image["path"] = str(src)
            try:
                image["relative_path"] = os.path.relpath(src, project_path.resolve().parent).replace(os.sep, "/")
            except ValueError:  # another drive on Windows
                image["relative_path"] = None
            image["sha256"] = _sha256_file(src)
    fit = None
    if session.fit is not None:
        fit = session.fit.to_dict()
    return {
        "format": PROJECT_FORMAT,
        "version": PROJECT_VERSION,
        "created_by": f"faceedit {__version__}",
        "saved_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "image": image,
        "landmarks": None if session.landmarks is None else session.landmarks.tolist(),
        "detected_landmarks": None if session.detected is None else session.detected.tolist(),
        "locked": [int(i) for i in np.flatnonzero(session.locked)],
        "method": session.method,
        "fit": fit,
        "expression_names": list(session.expression_names),
        "weights": {k: float(v) for k, v in sorted(session.overrides.items())},
        "faces": [face_to_dict(f) for f in session.faces],
        "face": session.face_index,
        "expression_source": session.expression_state()[1],
        "result_view": dict(session.view_options),
    }


def save_project(session: Session, path: str | Path, embed_image: bool | None = None) -> Path:
    """Write ``session`` to ``path`` (.faceedit zip) atomically: a temporary file beside it, then a rename.

    ``embed_image`` (default ``session.embed_image``) stores a PNG copy of the photo in the file,
    so the project opens even when the photo moves.  Returns the path written.
    """
    path = Path(path)
    if path.suffix.lower() != PROJECT_SUFFIX:
        path = path.with_name(path.name + PROJECT_SUFFIX)
    embed = session.embed_image if embed_image is None else bool(embed_image)
    if session.image is not None and session.image_path is None:
        embed = True  # nothing to refer to
    manifest = project_manifest(session, path, embed)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "wb") as f, zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr(MANIFEST_NAME, json.dumps(manifest, indent=1))
        if embed and session.image is not None:
            z.writestr(zipfile.ZipInfo(EMBEDDED_IMAGE_NAME), _encode_png(session.image),
                       compress_type=zipfile.ZIP_STORED)
    return path


def _damaged(path: Path, why: str) -> ProjectFileError:
    return ProjectFileError(
        f"The project file {path} is damaged ({one_line(why)}) and cannot be opened. "
        "Open a backup copy, or start again from the photo."
    )


def _check_project_file(path: Path) -> None:
    """ProjectFileError, naming ``path``, for what is plainly not a project: missing, a folder,
    empty, unreadable."""
    try:
        st = path.stat()
    except FileNotFoundError:
        raise ProjectFileError(f"The project file {path} does not exist. Check the name and folder.") from None
    except OSError as exc:
        raise ProjectFileError(f"The project file {path} cannot be read ({exc.strerror or exc}).") from None
    if path.is_dir():
        raise ProjectFileError(f"{path} is a folder, not a FaceEdit project file. Open the .faceedit file "
                               "FaceEdit saved (a single file), not a folder.")
    if st.st_size == 0:
        raise ProjectFileError(f"The project file {path} is empty (0 bytes): it was not saved completely "
                               "or was overwritten. Open a backup copy, or start again from the photo.")
    if not os.access(path, os.R_OK):
        raise ProjectFileError(f"The project file {path} cannot be read: permission denied.")


def _read_manifest(path: Path) -> tuple[dict, zipfile.ZipFile]:
    _check_project_file(path)
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, EOFError):
        raise ProjectFileError(
            f"{path} is not a FaceEdit project: a project is a zip archive saved by FaceEdit, and this "
            "file is not one (or it was cut short). Open a .faceedit file saved by FaceEdit, or a backup copy."
        ) from None
    except OSError as exc:
        raise ProjectFileError(f"The project file {path} cannot be read ({exc.strerror or exc}).") from None
    try:
        raw = z.read(MANIFEST_NAME)
    except KeyError:
        z.close()
        raise ProjectFileError(f"{path} is a zip file but not a FaceEdit project (it has no {MANIFEST_NAME}).") from None
    except (zipfile.BadZipFile, OSError, EOFError, zipfile.LargeZipFile, zlib.error) as exc:
        z.close()
        raise _damaged(path, str(exc)) from exc
    try:
        manifest = json.loads(raw.decode("utf-8"))
    except (ValueError, RecursionError) as exc:  # not UTF-8, not JSON, nested too deep, 4300+ digits
        z.close()
        raise _damaged(path, f"unreadable {MANIFEST_NAME}: {str(exc)[:200]}") from None
    if not isinstance(manifest, dict) or manifest.get("format") != PROJECT_FORMAT:
        z.close()
        raise ProjectFileError(f"{path} is not a FaceEdit project (its {MANIFEST_NAME} has another format).")
    return manifest, z


# versions this FaceEdit can upgrade: {old version: function(manifest) -> manifest of version+1}
def _v1_to_v2(manifest: dict) -> dict:
    """Version 2 added the detected faces and which one is edited; a version-1 project has none
    recorded (its landmarks stay as saved)."""
    return {**manifest, "version": 2, "faces": [], "face": None}


def _v2_to_v3(manifest: dict) -> dict:
    """Version 3 added where the expression came from (preset and intensity, transfer,
    neutralization) and the result view's options; a version-2 project has slider edits only."""
    return {**manifest, "version": 3, "expression_source": None, "result_view": {}}


_MIGRATIONS: dict[int, Callable[[dict], dict]] = {1: _v1_to_v2, 2: _v2_to_v3}


def _migrate(manifest: dict, path: Path) -> dict:
    version = manifest.get("version")
    if not isinstance(version, int) or version < 1:
        raise _damaged(path, f"invalid format version {version!r}")
    if version > PROJECT_VERSION:
        raise ProjectFileError(
            f"{path} was saved by a newer FaceEdit (project format version {version}); this FaceEdit "
            f"({__version__}) reads versions up to {PROJECT_VERSION}. Update FaceEdit to open it."
        )
    while version < PROJECT_VERSION:
        step = _MIGRATIONS.get(version)
        if step is None:
            raise ProjectFileError(
                f"{path} uses the old project format version {version}, which this FaceEdit cannot read. "
                "Open it with the FaceEdit version that saved it and save it again, or start again from the photo."
            )
        manifest = step(manifest)
        version = manifest["version"]
    return manifest


def load_project(
    path: str | Path,
    expression_names: tuple[str, ...] | list[str],
    image_loader: Callable[[Path], np.ndarray] | None = None,
    fit_from_dict: Callable[[dict], Any] | None = None,
) -> tuple[Session, ProjectInfo]:
    """Read a .faceedit file -> (Session, ProjectInfo).

    ``expression_names``: the installed model's shape names.  ``image_loader(path) -> (H,W,3) uint8``
    reads a referenced photo (default ``faceedit.io.images.load_image``); ``fit_from_dict``
    rebuilds the fit (default ``faceedit.fit.FitResult.from_dict``).  Raises ProjectFileError with
    a message for the user when the file is damaged, from an unknown version or its photo is missing.
    """
    path = Path(path)
    manifest, z = _read_manifest(path)
    warnings: list[str] = []
    with z:
        manifest = _migrate(manifest, path)
        session = Session(expression_names)
        try:
            img_info = manifest.get("image")
            embedded = False
            if img_info is not None:
                rgb, embedded = _project_image(path, z, img_info, image_loader or _default_image_loader, warnings)
                session.image = rgb
                p = img_info.get("path")
                session.image_path = Path(p) if p else None
                session.embed_image = embedded
            lm = manifest.get("landmarks")
            if lm is not None:
                session.landmarks = as_landmarks(lm)
            det = manifest.get("detected_landmarks")
            if det is not None:
                session.detected = as_landmarks(det, "detected landmarks")
            elif session.landmarks is not None:
                session.detected = session.landmarks.copy()
            locked = np.zeros(N_LANDMARKS, dtype=bool)
            idx = [int(i) for i in manifest.get("locked", [])]
            if any(i < 0 or i >= N_LANDMARKS for i in idx):
                raise ValueError("lock indices out of range")
            locked[idx] = True
            session.locked = locked
            method = manifest.get("method", "adaptive")
            if method not in METHODS:
                raise ValueError(f"unknown fit method {method!r}")
            session.method = method
            faces = manifest.get("faces") or []
            if not isinstance(faces, list):
                raise ValueError("faces must be a list")
            session.faces = tuple(face_from_dict(f) for f in faces)
            index = manifest.get("face")
            if index is not None:
                if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(session.faces):
                    raise ValueError(f"face index {index!r} out of range for {len(session.faces)} faces")
            session.face_index = index
            weights = manifest.get("weights") or {}
            if not isinstance(weights, dict):
                raise ValueError("weights must be an object")
            for name, w in weights.items():
                if name in session._name_index:
                    if isinstance(w, bool) or not np.isfinite(float(w)):
                        raise ValueError(f"the weight of {name!r} is not a number")
                    session.overrides[name] = float(np.clip(float(w), 0.0, 1.0))
                else:
                    warnings.append(f"the installed face model has no expression {name!r}; its weight was dropped")
            session.expression_source = check_expression_source(manifest.get("expression_source"))
            view = manifest.get("result_view") or {}
            if not isinstance(view, dict):
                raise ValueError("result_view must be an object")
            session.view_options = view
        except ProjectFileError:
            raise
        except (TypeError, ValueError, KeyError, AttributeError, OverflowError) as exc:
            raise _damaged(path, str(exc)[:200]) from exc
        fit_doc = manifest.get("fit")
        if fit_doc is not None:
            try:
                if fit_from_dict is None:
                    from faceedit.fit import FitResult

                    fit_from_dict = FitResult.from_dict
                fit = fit_from_dict(fit_doc)
                if session.landmarks is not None:
                    session.set_fit(fit)
                else:
                    session.fit = fit
            except Exception as exc:  # noqa: BLE001 - an unreadable fit is recomputed, not fatal
                warnings.append(f"the saved fit could not be read ({exc}); it will be computed again")
                session.fit = None
    return session, ProjectInfo(path=path, version=int(manifest["version"]), warnings=warnings,
                                image_embedded=embedded)


def _project_image(path: Path, z: zipfile.ZipFile, info: dict, loader, warnings: list[str]) -> tuple[np.ndarray, bool]:
    """The project's photo -> ((H,W,3) uint8, embedded?)."""
    member = info.get("embedded")
    if member:
        try:
            return _decode_png(z.read(member)), True
        except KeyError:
            raise _damaged(path, f"the embedded photo {member} is missing") from None
        except Exception as exc:
            raise _damaged(path, f"the embedded photo cannot be decoded: {exc}") from exc
    candidates = []
    if info.get("relative_path"):
        candidates.append((path.resolve().parent / info["relative_path"]).resolve())
    if info.get("path"):
        candidates.append(Path(info["path"]))
    for cand in candidates:
        if cand.exists():
            digest = info.get("sha256")
            if digest and _sha256_file(cand) != digest:
                warnings.append(f"the photo {cand} changed since the project was saved")
            rgb = loader(cand)
            w, h = info.get("width"), info.get("height")
            if (w, h) != (None, None) and rgb.shape[:2] != (h, w):
                warnings.append(f"the photo {cand} is {rgb.shape[1]}x{rgb.shape[0]} px, the project expected {w}x{h}")
            return rgb, False
    where = " or ".join(str(c) for c in candidates) or "(no path recorded)"
    raise ProjectFileError(
        f"The photo of project {path} is not embedded and was not found at {where}. "
        "Put the photo back there (or beside the project file) and open the project again."
    )
