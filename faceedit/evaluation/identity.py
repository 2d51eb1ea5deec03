"""Identity evaluation of frontalization (Hong et al. 2020, Sec. 3.3.1 and Table 1): ``faceedit eval-identity``.

No Qt.  The paper measures frontalization by face recognition; here the recognizer is dlib's
face-recognition ResNet on dlib's aligned chips (:mod:`faceedit.evaluation.embedding`).

Input: a manifest CSV (:func:`read_manifest`) with columns ``identity``, ``path``, ``role``
(``gallery`` | ``probe``), optionally ``yaw`` (degrees; only |yaw| matters) and the face box
``face_x, face_y, face_w, face_h`` (px) as in ``lfw-dev/manifest.csv``.

Each image (:func:`process_entry`) is embedded under up to three *conditions* (:data:`CONDITIONS`):

- ``original``: the photo as it is: the face box (dlib's HOG detector, the detected face that
  overlaps the manifest's box, else the shape predictor in that box; no box: the best face)
  -> 5 points -> chip -> descriptor.  Gallery photos are always embedded this way only.
- ``frontal``: 68 landmarks (:mod:`faceedit.landmarks`, same detection), ``fit_face``, then
  ``frontalize`` (expression kept), and the frontal image embedded like a photo (the detector
  runs on it, upsample 0 then 1).
- ``frontal_neutral``: the same with the expression set to neutral (``neutral=True``).

A probe without a face (no detection, in the photo or in its frontal image) counts as ``no_face``
for that condition; any other error (fit, frontalization, unreadable file) as ``failed``.

Metrics (:func:`identify`, :func:`summarise`) per |yaw| bin (:data:`YAW_BINS`; the manifest's
yaw, else the fit's): rank-1 identification (is the nearest gallery photo, in Euclidean descriptor
distance, of the same person?) and the mean same-identity distance (to the person's nearest
gallery photo).  Both are computed on the *common* probes, those embedded under every condition
(so conditions are compared on the same faces), and the counts of the others are reported.

Per-image results are cached (:class:`EmbeddingCache`, one JSON file per image content) so that
re-runs with other frontalization settings redo only what changed.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from faceedit.errors import FaceEditError, NoFaceError
from faceedit.evaluation.dataset import DatasetError
from faceedit.evaluation.embedding import CHIP_PADDING
from faceedit.io.digest import file_digest
from faceedit.io.paths import is_dir as _is_dir
from faceedit.io.paths import is_file as _is_file

CONDITIONS = ("original", "frontal", "frontal_neutral")
CONDITION_TITLES = {
    "original": "probe as it is",
    "frontal": "frontalized",
    "frontal_neutral": "frontalized + neutral geometry",
}
ROLES = ("gallery", "probe")
REQUIRED_COLUMNS = ("identity", "path", "role")
BOX_COLUMNS = ("face_x", "face_y", "face_w", "face_h")
#: |yaw| bins in degrees, [lo, hi)
YAW_BINS: tuple[tuple[float, float], ...] = ((0.0, 25.0), (25.0, 40.0), (40.0, math.inf))
YAW_BIN_LABELS: tuple[str, ...] = ("0-25", "25-40", "40+")
UNKNOWN_BIN = "unknown"
BACKGROUNDS = ("none", "photo")


class ManifestError(DatasetError):
    """An identity manifest CSV is missing, malformed or names images that cannot be read."""


@dataclass(frozen=True)
class ManifestEntry:
    """One manifest row: ``identity``, image ``path`` (resolved against the manifest's folder),
    ``role`` gallery|probe, ``yaw`` degrees or None, face ``box`` ``(x0, y0, x1, y1)`` px or None,
    ``row`` the 1-based CSV line number (header = line 1)."""

    identity: str
    path: Path
    role: str
    yaw: float | None = None
    box: tuple[float, float, float, float] | None = None
    row: int = 0


@dataclass(frozen=True)
class IdentitySettings:
    """What the evaluation does, all defaulted (``background`` was chosen, against ``none``, on the
    even-hash half of lfw-dev only, a near tie; see benchmarks/bench_identity.py and docs/BENCHMARKS.md).

    ``size`` frontal image side (px); ``background`` of the frontal image: ``none`` (RGBA; the
    face is composited on ``fill`` grey 0-255) or ``photo``; ``padding`` chip margin (fraction of
    the face size, for every condition); ``conditions`` a subset of :data:`CONDITIONS`;
    ``method`` the fit method; ``frontal_gallery``: also frontalize the gallery photos and match
    each frontal condition against the gallery frontalized alike (the paper's protocol keeps the
    gallery as it is, the default).
    """

    size: int = 512
    background: str = "photo"
    fill: int = 128
    padding: float = CHIP_PADDING
    conditions: tuple[str, ...] = CONDITIONS
    method: str = "adaptive"
    frontal_gallery: bool = False

    def __post_init__(self):
        object.__setattr__(self, "conditions", tuple(self.conditions))
        bad = [c for c in self.conditions if c not in CONDITIONS]
        if bad or not self.conditions:
            raise FaceEditError(f"unknown or no condition(s) {bad}; choose among {', '.join(CONDITIONS)}")
        if "original" not in self.conditions:
            raise FaceEditError("the conditions must include 'original' (the gallery is embedded that way)")
        if self.background not in BACKGROUNDS:
            raise FaceEditError(f"background must be one of {', '.join(BACKGROUNDS)}, got {self.background!r}")
        if not 64 <= int(self.size) <= 4096:
            raise FaceEditError(f"the frontal size must be 64-4096 px, got {self.size}")
        if not 0.0 <= float(self.padding) <= 1.0:
            raise FaceEditError(f"the chip padding must be 0-1, got {self.padding}")
        if not 0 <= int(self.fill) <= 255:
            raise FaceEditError(f"the fill grey must be 0-255, got {self.fill}")

    def condition_key(self, condition: str) -> str:
        """The cache key of a condition's embedding under these settings."""
        key = f"{condition}|pad={self.padding:g}"
        if condition != "original":
            key += f"|size={self.size}|bg={self.background}|fill={self.fill}|fit={self.method}"
        return key


# --------------------------------------------------------------------------- manifest


def _show(value, n: int = 60) -> str:
    """``value`` for an error message: repr (one line, control characters escaped), cut to ``n`` chars."""
    r = repr(value)
    return r if len(r) <= n else r[: n - 3] + "..."


def _yaw_cell(text: str, where: str) -> float | None:
    t = (text or "").strip()
    if not t:
        return None
    try:
        v = float(t)
    except ValueError:
        raise ManifestError(f"{where}: yaw {_show(t)} is not a number (degrees)") from None
    if not math.isfinite(v):
        raise ManifestError(f"{where}: yaw {_show(t)} is not a finite number (degrees)")
    return v


def _box_cells(row: dict, where: str) -> tuple[float, float, float, float] | None:
    cells = [(row.get(c) or "").strip() for c in BOX_COLUMNS]
    if not any(cells):
        return None
    try:
        x, y, w, h = (float(c) for c in cells)
    except ValueError:
        raise ManifestError(f"{where}: the face box {', '.join(BOX_COLUMNS)} must be four numbers (px), "
                            f"got {_show(cells)}") from None
    if not all(math.isfinite(v) for v in (x, y, w, h)) or w < 2 or h < 2:
        raise ManifestError(f"{where}: the face box must be finite with width and height of at least 2 px, "
                            f"got {_show(cells)}")
    return (x, y, x + w, y + h)


def read_manifest(path: str | Path, limit: int | None = None) -> list[ManifestEntry]:
    """Read an identity manifest CSV -> its entries in file order.

    Relative image paths are relative to the manifest's folder.  ``limit`` keeps the first N
    identities (in order of first appearance) with all their photos.  Raises
    :class:`ManifestError`, naming the file (and line), for: a missing/unreadable file, no header
    or a missing column, an empty identity/path, an unknown role, a bad yaw or box, an image that
    does not exist (or is a folder), an image listed twice, an identity with probes but no gallery
    photo, no probe at all, a bad limit.
    """
    try:
        path = Path(path).expanduser()
    except RuntimeError:  # "~nobody/m.csv": no such user's home; reported as missing below
        path = Path(path)
    if limit is not None and int(limit) < 1:
        raise ManifestError(f"--limit must be at least 1 identity, got {limit}")
    if not path.exists():
        raise ManifestError(f"manifest {path} does not exist")
    if not path.is_file():
        raise ManifestError(f"manifest {path} is not a file; give the CSV listing identity,path,role[,yaw]")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ManifestError(f"manifest {path} cannot be read as UTF-8 text: {exc}") from None
    # newline="": csv sees the file's own line ends (a quoted field may hold one; line_num stays true)
    reader = csv.DictReader(io.StringIO(text, newline=""))
    try:
        header = [h.strip() for h in (reader.fieldnames or [])]
    except csv.Error as exc:
        raise ManifestError(f"manifest {path} line 1: not a readable CSV header ({exc})") from None
    reader.fieldnames = header
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise ManifestError(
            f"manifest {path} lacks the column(s) {', '.join(missing)} (its header is "
            f"{_show(','.join(header), 120) if header else 'empty'}); it needs identity,path,role and optionally yaw"
        )
    root = path.parent
    entries: list[ManifestEntry] = []
    seen: dict[Path, int] = {}
    rows = iter(reader)
    while True:
        try:
            row = next(rows)
        except StopIteration:
            break
        except csv.Error as exc:  # e.g. a field longer than csv's limit (a huge line)
            raise ManifestError(f"{path} line {reader.line_num}: not a readable CSV row ({exc})") from None
        line = reader.line_num
        where = f"{path} line {line}"
        identity = (row.get("identity") or "").strip()
        rel = (row.get("path") or "").strip()
        role = (row.get("role") or "").strip().lower()
        if not identity or not rel:
            raise ManifestError(f"{where}: the identity and path must not be empty")
        if role not in ROLES:
            raise ManifestError(f"{where}: role {_show(row.get('role'))} is not one of {', '.join(ROLES)}")
        yaw = _yaw_cell(row.get("yaw") or "", where) if "yaw" in header else None
        box = _box_cells(row, where)
        try:
            img = Path(rel).expanduser()
        except RuntimeError:  # "~nobody/x.jpg": no such user's home
            img = Path(rel)
        img = img if img.is_absolute() else root / img
        if img in seen:  # a probe twice counts twice; a gallery photo as its own probe always matches
            raise ManifestError(f"{where}: the image {_show(rel)} is listed twice (also line {seen[img]}); "
                                "each photo must appear once")
        seen[img] = line
        entries.append(ManifestEntry(identity, img, role, yaw, box, line))
    if not entries:
        raise ManifestError(f"manifest {path} has a header but no rows")
    if limit is not None:
        keep: list[str] = []
        for e in entries:
            if e.identity not in keep:
                keep.append(e.identity)
        keep_set = set(keep[: int(limit)])
        entries = [e for e in entries if e.identity in keep_set]
    missing_files = [e for e in entries if not _is_file(e.path)]
    if missing_files:
        first = missing_files[0]
        folder = ": a folder, not an image" if _is_dir(first.path) else ""
        raise ManifestError(
            f"manifest {path}: {len(missing_files)} image(s) do not exist, first {_show(str(first.path), 200)} "
            f"(line {first.row}{folder}); paths are relative to the manifest's folder"
        )
    with_gallery = {e.identity for e in entries if e.role == "gallery"}
    orphans = sorted({e.identity for e in entries if e.role == "probe"} - with_gallery)
    if orphans:
        names = ", ".join(o if o.isprintable() and len(o) <= 40 else _show(o, 40) for o in orphans[:5])
        raise ManifestError(f"manifest {path}: {len(orphans)} identity(ies) have probes but no gallery photo: "
                            f"{names}{' ...' if len(orphans) > 5 else ''}")
    if not any(e.role == "probe" for e in entries):
        raise ManifestError(f"manifest {path} has no probe rows (role=probe)")
    return entries


def yaw_bin_label(yaw: float | None) -> str:
    """The :data:`YAW_BIN_LABELS` bin of ``|yaw|`` degrees, or ``"unknown"`` for None / NaN."""
    if yaw is None or not math.isfinite(float(yaw)):
        return UNKNOWN_BIN
    a = abs(float(yaw))
    for (lo, hi), label in zip(YAW_BINS, YAW_BIN_LABELS):
        if lo <= a < hi:
            return label
    return YAW_BIN_LABELS[-1]


# --------------------------------------------------------------------------- cache


def model_fingerprint(model) -> str:
    """A short digest of a FaceModel's geometry (neutral mesh and bases), for cache keys."""
    h = hashlib.sha1()
    for a in (model.neutral, model.identity_basis, model.expression_basis):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def code_fingerprint() -> str:
    """A digest of the source of everything a frontal embedding depends on (faceedit/render,
    faceedit/fit, the embedding module): a changed renderer invalidates cached frontal embeddings."""
    import faceedit

    base = Path(faceedit.__file__).parent
    h = hashlib.sha1()
    for sub in ("render", "fit"):
        for p in sorted((base / sub).glob("*.py")):
            h.update(p.name.encode())
            h.update(p.read_bytes())
    h.update((base / "evaluation" / "embedding.py").read_bytes())
    return h.hexdigest()[:16]


class EmbeddingCache:
    """Per-image results kept between runs: ``DIR/<sha1 of the image file>.json`` holding
    ``{"detect": {key: ...}, "fit": {key: FitResult dict}, "embed": {key: ...}}``.
    ``root=None`` caches nothing.  Writes are atomic; a damaged file is ignored (recomputed)."""

    def __init__(self, root: str | Path | None):
        self.root = Path(root).expanduser() if root is not None else None

    def load(self, image: Path) -> tuple[str | None, dict]:
        if self.root is None:
            return None, {}
        digest = file_digest(image, "sha1")
        p = self.root / f"{digest}.json"
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
            return digest, data if isinstance(data, dict) else {}
        except (OSError, ValueError):
            return digest, {}

    def save(self, digest: str | None, data: dict) -> None:
        if self.root is None or digest is None:
            return
        from faceedit.io.atomic import atomic_write

        self.root.mkdir(parents=True, exist_ok=True)
        with atomic_write(self.root / f"{digest}.json", "w") as f:
            json.dump(data, f, allow_nan=False)


# --------------------------------------------------------------------------- one image


@dataclass
class Context:
    """What one worker process holds: the face model, its fingerprint, settings and cache."""

    model: object
    settings: IdentitySettings
    cache: EmbeddingCache
    model_fp: str = ""
    code_fp: str = ""

    def __post_init__(self):
        self.model_fp = self.model_fp or model_fingerprint(self.model)
        self.code_fp = self.code_fp or code_fingerprint()


def _error(exc: BaseException) -> dict:
    kind = "no_face" if isinstance(exc, NoFaceError) else "failed"
    msg = str(exc) if isinstance(exc, FaceEditError) else f"{type(exc).__name__}: {exc}"
    return {"error": msg, "kind": kind}


def frontal_rgb(image: np.ndarray, fill: int) -> np.ndarray:
    """A frontalized image as RGB ``(S, S, 3) uint8``: RGB as it is; RGBA composited over the
    grey ``fill`` (0-255) with its alpha (coverage)."""
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise FaceEditError(f"a frontalized image is (S, S, 3|4), got {a.shape}")
    if a.shape[2] == 3:
        return np.ascontiguousarray(a, dtype=np.uint8)
    alpha = a[..., 3:4].astype(np.float32) / 255.0
    rgb = a[..., :3].astype(np.float32) * alpha + float(fill) * (1.0 - alpha)
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def detect_box(rgb: np.ndarray, box=None) -> tuple[tuple[float, float, float, float], str, np.ndarray]:
    """The face to embed -> ``(box (x0, y0, x1, y1) px, source, landmarks (68, 2) px)``:
    ``faceedit.landmarks.detect_landmarks`` (with ``box`` as a hint).  Raises NoFaceError."""
    from faceedit.landmarks.detect import detect_landmarks

    det = detect_landmarks(rgb, box=box)
    return tuple(float(v) for v in det.box), str(det.source), np.asarray(det.landmarks, np.float64)


def frontal_box(rgb: np.ndarray) -> tuple[float, float, float, float]:
    """The best detected face box in a frontalized image (upsample 0, then 1).  Raises NoFaceError."""
    from faceedit.landmarks.detect import detect_faces

    for level in (0, 1):
        faces = detect_faces(rgb, upsample=level)
        if faces:
            return tuple(float(v) for v in faces[0].box)
    h, w = rgb.shape[:2]
    raise NoFaceError(f"no face found in the {w}x{h} frontalized image (dlib HOG detector, upsample 0 and 1)")


def frontalized(photo: np.ndarray, model, fit, neutral: bool, settings: IdentitySettings,
                texture=None) -> tuple[np.ndarray, list[str], object]:
    """``faceedit.render.frontalize`` (canonical placement) with the settings' size and background
    -> (RGB ``(S, S, 3) uint8``, its warnings, the filled texture).  ``texture``: the one an earlier
    call returned for the same photo and fit (only the render is redone).  Raises FrontalizeError
    (e.g. |yaw| > 75)."""
    from faceedit.render.frontalize import frontalize

    res = frontalize(photo, model, fit, neutral=neutral, size=int(settings.size), background=settings.background,
                     texture=texture)
    return frontal_rgb(res.image, settings.fill), list(res.warnings), res.texture


def process_entry(entry: ManifestEntry, ctx: Context) -> dict:
    """Embed one manifest image under every condition its role needs -> a JSON-safe record:
    ``identity, path, role, manifest_yaw, fit_yaw, times_ms {stage: ms}, warnings [str],
    conditions {name: {"descriptor": [128 floats], "source"} | {"error", "kind"}}`` (each with
    ``"cached": bool``).  Never raises for a bad image: the error goes into the record."""
    from faceedit.evaluation.embedding import face_descriptor
    from faceedit.io.images import load_image

    s = ctx.settings
    rec: dict = {"identity": entry.identity, "path": str(entry.path), "role": entry.role,
                 "manifest_yaw": entry.yaw, "fit_yaw": None, "times_ms": {}, "warnings": [], "conditions": {}}
    wanted = ("original",) if entry.role == "gallery" and not s.frontal_gallery else s.conditions
    conds = rec["conditions"]
    times = rec["times_ms"]
    try:
        digest, cache = ctx.cache.load(entry.path)
    except OSError as exc:
        for c in wanted:
            conds[c] = {"error": f"{entry.path} cannot be read: {exc.strerror or exc}", "kind": "failed"}
        return rec
    dirty = False
    keys = {c: s.condition_key(c) + (f"|code={ctx.code_fp}|model={ctx.model_fp}" if c != "original" else "")
            for c in wanted}
    embed_cache = cache.setdefault("embed", {})
    todo = [c for c in wanted if keys[c] not in embed_cache]
    for c in wanted:
        if c not in todo:
            conds[c] = {**embed_cache[keys[c]], "cached": True}
    fit_cache = cache.setdefault("fit", {})
    fit_key = f"{s.method}|model={ctx.model_fp}|code={ctx.code_fp}"
    if fit_cache.get(fit_key, {}).get("yaw") is not None:
        rec["fit_yaw"] = fit_cache[fit_key]["yaw"]
    if not todo:
        return rec

    def put(c: str, value: dict) -> None:
        nonlocal dirty
        conds[c] = {**value, "cached": False}
        embed_cache[keys[c]] = value
        dirty = True

    try:
        try:
            photo = load_image(entry.path).rgb
            t0 = time.perf_counter()
            box, source, landmarks = detect_box(photo, entry.box)
            times["detect"] = (time.perf_counter() - t0) * 1000.0
        except FaceEditError as exc:
            for c in todo:
                put(c, _error(exc))
            return rec
        if "original" in todo:
            t0 = time.perf_counter()
            try:
                put("original", {"descriptor": face_descriptor(photo, box, s.padding).tolist(), "source": source})
            except (FaceEditError, ValueError) as exc:
                put("original", _error(exc))
            times["embed"] = (time.perf_counter() - t0) * 1000.0
        frontal = [c for c in todo if c != "original"]
        if not frontal:
            return rec
        fit = _cached_fit(fit_cache, fit_key, landmarks, ctx, times)
        if isinstance(fit, dict):  # an error
            for c in frontal:
                put(c, fit)
            return rec
        rec["fit_yaw"] = float(fit.pose.yaw)
        texture = None  # the photo's filled texture, shared by the frontal conditions
        for c in frontal:
            try:
                t0 = time.perf_counter()
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    img, said, texture = frontalized(photo, ctx.model, fit, c == "frontal_neutral", s, texture)
                times[f"frontalize_{c}"] = (time.perf_counter() - t0) * 1000.0
                rec["warnings"].extend(f"{c}: {w}" for w in [*said, *(str(w.message) for w in caught)])
                t0 = time.perf_counter()
                fbox = frontal_box(img)
                put(c, {"descriptor": face_descriptor(img, fbox, s.padding).tolist(), "source": "detector"})
                times[f"embed_{c}"] = (time.perf_counter() - t0) * 1000.0
            except (FaceEditError, ValueError) as exc:
                put(c, _error(exc))
            except Exception as exc:  # a bug in a step: reported per image (not cached), the run goes on
                conds[c] = {**_error(exc), "cached": False, "unexpected": True}
        return rec
    finally:
        if dirty:
            try:
                ctx.cache.save(digest, cache)
            except OSError as exc:
                rec["warnings"].append(f"cache not written: {exc}")


def _cached_fit(fit_cache: dict, key: str, landmarks: np.ndarray, ctx: Context, times: dict):
    """The fit of ``landmarks`` (from the cache when the landmarks match) -> FitResult, or an
    error dict when the fit fails."""
    from faceedit.errors import FitError
    from faceedit.fit import FitResult, fit_face

    hit = fit_cache.get(key)
    if hit and "fit" in hit and np.allclose(np.asarray(hit.get("landmarks"), float), landmarks):
        return FitResult.from_dict(hit["fit"])
    t0 = time.perf_counter()
    try:
        fit = fit_face(ctx.model, landmarks, method=ctx.settings.method)
    except FitError as exc:
        return _error(exc)
    times["fit"] = (time.perf_counter() - t0) * 1000.0
    # the recorded contour rounds are for the editor; the cache keeps the fit itself
    saved = {k: v for k, v in fit.to_dict().items() if k != "rounds"}
    fit_cache[key] = {"landmarks": landmarks.tolist(), "fit": saved, "yaw": float(fit.pose.yaw)}
    return fit


# --------------------------------------------------------------------------- metrics


def identify(probes: np.ndarray, probe_ids, gallery: np.ndarray, gallery_ids) -> dict:
    """Rank-1 identification of ``probes`` ``(P, D)`` against ``gallery`` ``(G, D)`` (Euclidean).

    Returns ``{"nearest": (P,) gallery identity of the nearest gallery descriptor,
    "nearest_distance": (P,), "same_distance": (P,) distance to the nearest gallery descriptor of
    the probe's own identity (NaN when it has none), "rank1": (P,) bool nearest == own identity}``.
    """
    p = np.asarray(probes, np.float64).reshape(len(probe_ids), -1)
    g = np.asarray(gallery, np.float64).reshape(len(gallery_ids), -1)
    if len(gallery_ids) == 0:
        raise ValueError("the gallery is empty")
    if p.shape[0] and p.shape[1] != g.shape[1]:
        raise ValueError(f"probe descriptors {p.shape} and gallery descriptors {g.shape} differ in length")
    gids = np.asarray(list(gallery_ids), dtype=object)
    pids = np.asarray(list(probe_ids), dtype=object)
    d = np.sqrt(np.maximum(((p[:, None, :] - g[None, :, :]) ** 2).sum(axis=2), 0.0))  # (P, G)
    k = np.argmin(d, axis=1) if p.shape[0] else np.zeros(0, int)
    same_mask = pids[:, None] == gids[None, :]
    same = np.where(same_mask, d, np.inf).min(axis=1) if p.shape[0] else np.zeros(0)
    same = np.where(np.isfinite(same), same, np.nan)
    nearest = gids[k] if p.shape[0] else np.zeros(0, dtype=object)
    return {"nearest": nearest, "nearest_distance": d[np.arange(p.shape[0]), k],
            "same_distance": same, "rank1": nearest == pids}


def _bin_of(rec: dict) -> str:
    yaw = rec.get("manifest_yaw")
    return yaw_bin_label(yaw if yaw is not None else rec.get("fit_yaw"))


def _gallery(records: list[dict], condition: str) -> tuple[list[str], np.ndarray]:
    """(identities, descriptors (G, D)) of the gallery records embedded under ``condition``."""
    g = [r for r in records if r["role"] == "gallery" and "descriptor" in r["conditions"].get(condition, {})]
    return [r["identity"] for r in g], np.array([r["conditions"][condition]["descriptor"] for r in g], np.float64)


def score_records(records: list[dict], conditions=CONDITIONS, frontal_gallery: bool = False) -> list[dict]:
    """Score every probe record against the gallery records -> one row per probe: ``identity,
    path, bin, yaw, yaw_source, has_gallery`` and per condition ``{"rank1", "same_distance",
    "nearest", "nearest_distance"}`` or ``{"error", "kind"}``.

    The gallery is the gallery photos as they are (``original``); with ``frontal_gallery`` a
    frontal condition is matched against the gallery photos frontalized the same way (a probe
    whose own gallery photo has no such embedding then fails for that condition).
    """
    g_ids, g_desc = _gallery(records, "original")
    probes = [r for r in records if r["role"] == "probe"]
    rows = []
    for r in probes:
        yaw = r.get("manifest_yaw")
        rows.append({"identity": r["identity"], "path": r["path"], "bin": _bin_of(r),
                     "yaw": yaw if yaw is not None else r.get("fit_yaw"),
                     "yaw_source": "manifest" if yaw is not None else ("fit" if r.get("fit_yaw") is not None else None),
                     "has_gallery": r["identity"] in set(g_ids), "conditions": {}})
    for c in conditions:
        ids, desc = _gallery(records, c) if frontal_gallery and c != "original" else (g_ids, g_desc)
        idx = [i for i, r in enumerate(probes) if "descriptor" in r["conditions"].get(c, {})]
        for i, r in enumerate(probes):
            cell = r["conditions"].get(c, {"error": "not run", "kind": "failed"})
            if "descriptor" not in cell:
                rows[i]["conditions"][c] = {"error": cell.get("error", "?"), "kind": cell.get("kind", "failed"),
                                            **({"unexpected": True} if cell.get("unexpected") else {})}
        lost = [i for i in idx if probes[i]["identity"] not in set(ids)]
        for i in lost:
            rows[i]["conditions"][c] = {"error": f"the gallery photo of {probes[i]['identity']} has no {c} embedding",
                                        "kind": "failed"}
        idx = [i for i in idx if i not in set(lost)]
        if not idx:
            continue
        res = identify([probes[i]["conditions"][c]["descriptor"] for i in idx], [probes[i]["identity"] for i in idx],
                       desc, ids)
        for j, i in enumerate(idx):
            rows[i]["conditions"][c] = {"rank1": bool(res["rank1"][j]), "same_distance": float(res["same_distance"][j]),
                                        "nearest": str(res["nearest"][j]),
                                        "nearest_distance": float(res["nearest_distance"][j])}
    return rows


def _mean(vals) -> float:
    v = np.asarray(list(vals), np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def summarise(rows: list[dict], conditions=CONDITIONS) -> dict:
    """Per-condition, per-bin metrics of :func:`score_records` rows (JSON-safe).

    ``bins`` labels in use (``unknown`` only when some probe has no yaw), ``bin_counts`` probes
    per bin; ``rows[condition]["bins"|"overall"][label]``: ``n_common`` probes embedded under
    every condition and with a gallery photo, ``rank1`` (fraction) and ``mean_same_distance`` on
    them, ``closer_than_original`` fraction of them whose same-identity distance is below the
    original's, ``n_embedded``, ``rank1_embedded`` / ``mean_same_distance_embedded`` on every probe
    this condition embedded, and ``n_no_face`` / ``n_failed``.
    """
    labels = [b for b in (*YAW_BIN_LABELS, UNKNOWN_BIN) if b != UNKNOWN_BIN or any(r["bin"] == b for r in rows)]
    common = [r for r in rows if r["has_gallery"] and all("rank1" in r["conditions"].get(c, {}) for c in conditions)]

    def cell(c: str, members: list[dict], common_members: list[dict]) -> dict:
        emb = [r["conditions"][c] for r in members if "rank1" in r["conditions"].get(c, {})]
        com = [r["conditions"][c] for r in common_members]
        closer = [r["conditions"][c]["same_distance"] < r["conditions"]["original"]["same_distance"]
                  for r in common_members] if "original" in conditions else []
        kinds = [r["conditions"].get(c, {}).get("kind") for r in members]
        return {
            "n_probes": len(members),
            "n_common": len(com),
            "rank1": _mean(x["rank1"] for x in com),
            "mean_same_distance": _mean(x["same_distance"] for x in com),
            "closer_than_original": _mean(closer) if c != "original" else float("nan"),
            "n_embedded": len(emb),
            "rank1_embedded": _mean(x["rank1"] for x in emb),
            "mean_same_distance_embedded": _mean(x["same_distance"] for x in emb),
            "n_no_face": kinds.count("no_face"),
            "n_failed": kinds.count("failed"),
        }

    out_rows = {}
    for c in conditions:
        out_rows[c] = {
            "bins": {b: cell(c, [r for r in rows if r["bin"] == b], [r for r in common if r["bin"] == b])
                     for b in labels},
            "overall": cell(c, rows, common),
        }
    return {
        "conditions": list(conditions),
        "bins": labels,
        "bin_counts": {b: sum(1 for r in rows if r["bin"] == b) for b in labels},
        "n_probes": len(rows),
        "n_common": len(common),
        "n_probes_without_gallery": sum(1 for r in rows if not r["has_gallery"]),
        "n_unexpected_errors": sum(1 for r in rows for v in r["conditions"].values() if v.get("unexpected")),
        "rows": out_rows,
    }


# --------------------------------------------------------------------------- the run

_WORKER: Context | None = None


def make_context(model, settings: IdentitySettings, cache_root: str | None) -> Context:
    """A :class:`Context` for :func:`process_entry`; ``model`` may be None when only the
    ``original`` condition runs (no fit), else the fit's caches are built now."""
    if model is None:
        if any(c != "original" for c in settings.conditions):
            raise FaceEditError("the frontal conditions need a face model")
        return Context(_NoModel(), settings, EmbeddingCache(cache_root), model_fp="-", code_fp="-")
    from faceedit.fit import prepare

    prepare(model)
    return Context(model, settings, EmbeddingCache(cache_root))


def _init_worker(model_path: str | None, settings: IdentitySettings, cache_root: str | None) -> None:
    global _WORKER
    model = None
    if any(c != "original" for c in settings.conditions):
        from faceedit.model import load_model

        model = load_model(model_path)
    _WORKER = make_context(model, settings, cache_root)


def _work(item: tuple[int, ManifestEntry]) -> tuple[int, dict]:
    i, entry = item
    return i, process_entry(entry, _WORKER)


@dataclass(frozen=True)
class IdentityOutcome:
    """What :func:`run_identity_evaluation` produced."""

    summary: dict
    rows: list
    records: list
    paths: dict = field(default_factory=dict)


def run_identity_evaluation(manifest: str | Path, out_dir: str | Path | None, *, settings: IdentitySettings | None = None,
                            limit: int | None = None, workers: int = 1, model=None,
                            model_path: str | Path | None = None, cache_dir: str | Path | None = "default",
                            progress: bool = True) -> IdentityOutcome:
    """Evaluate a manifest: embed every image (``workers`` processes, one model load each; 1 =
    in this process), score the probes, write report.md / report.json / identity.png into
    ``out_dir`` (None: write nothing).  ``cache_dir`` ``"default"`` = ``out_dir/cache``, None = no
    cache.  ``model`` (a loaded FaceModel) is used with ``workers == 1`` only.

    Raises ManifestError / FaceEditError (bad settings, model not installed) before any image
    is processed.
    """
    from tqdm import tqdm

    settings = settings or IdentitySettings()
    if int(workers) < 1:
        raise FaceEditError(f"--workers must be at least 1, got {workers}")
    entries = read_manifest(manifest, limit=limit)
    out = Path(out_dir).expanduser() if out_dir is not None else None
    if cache_dir == "default":
        cache_dir = out / "cache" if out is not None else None
    cache_root = str(Path(cache_dir).expanduser()) if cache_dir is not None else None
    if model_path is None and model is None:
        from faceedit.paths import compiled_model_path

        model_path = compiled_model_path()
    needs_model = any(c != "original" for c in settings.conditions)
    if model is None and needs_model:
        from faceedit.model import load_model

        model = load_model(model_path)  # fails here, before any worker starts, if it is missing
    workers = min(int(workers), len(entries))
    t0 = time.perf_counter()
    records: list[dict | None] = [None] * len(entries)
    bar = tqdm(total=len(entries), desc="eval-identity", unit="img", disable=not progress, leave=False)
    items = list(enumerate(entries))
    if workers == 1:
        ctx = make_context(model if needs_model else None, settings, cache_root)
        for i, entry in items:
            records[i] = process_entry(entry, ctx)
            bar.update(1)
    else:
        import multiprocessing as mp

        saved = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
        os.environ.update({k: "1" for k in saved})  # one core per worker; the workers inherit it
        try:
            pool = mp.get_context("spawn").Pool(
                workers, _init_worker, (str(model_path) if model_path else None, settings, cache_root))
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        with pool:
            for i, rec in pool.imap_unordered(_work, items, chunksize=1):
                records[i] = rec
                bar.update(1)
    bar.close()
    wall = time.perf_counter() - t0
    rows = score_records(records, settings.conditions, settings.frontal_gallery)
    summary = summarise(rows, settings.conditions)
    summary.update({
        "manifest": str(Path(manifest).expanduser()),
        "n_images": len(entries),
        "n_identities": len({e.identity for e in entries}),
        "n_gallery": sum(1 for e in entries if e.role == "gallery"),
        "gallery_failures": [{"path": r["path"], **r["conditions"]["original"]} for r in records
                             if r["role"] == "gallery" and "descriptor" not in r["conditions"]["original"]],
        "settings": {**asdict(settings), "conditions": list(settings.conditions)},
        "workers": workers,
        "wall_s": wall,
        "n_cached": sum(1 for r in records for v in r["conditions"].values() if v.get("cached")),
        "median_ms": _median_times(records),
        "n_warnings": sum(len(r["warnings"]) for r in records),
    })
    paths = {}
    if out is not None:
        from faceedit.evaluation.identity_report import write_identity_report

        paths = write_identity_report(out, summary, rows, records)
    return IdentityOutcome(summary, rows, records, paths)


class _NoModel:
    """Stands in for the face model when only the ``original`` condition runs (no fit)."""


def _median_times(records: list[dict]) -> dict:
    stages: dict[str, list[float]] = {}
    for r in records:
        for k, v in r["times_ms"].items():
            stages.setdefault(k, []).append(float(v))
    return {k: float(np.median(v)) for k, v in sorted(stages.items())}
