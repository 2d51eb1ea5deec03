"""Faces and their 68 landmarks with dlib: HOG frontal face detector + 68-point
shape predictor (``face_recognition_models``).  No Qt.

Coordinates are image px of the array given (origin top-left, y down).
Landmarks use pixel *centres* (pixel ``(i, j)`` is the point ``x = j, y = i``);
boxes ``(x0, y0, x1, y1)`` use pixel *edges* (``x1 - x0`` is the width) and may
reach outside the image.

How faces are searched (``detect_faces``):

1. Photos whose longest side exceeds ``DETECT_MAX_SIDE`` are searched on a copy
   downscaled to that size (INTER_AREA); boxes are mapped back to the original.
   Measured on 55 HELEN faces upscaled 4x (~4096 px): detection on the full image
   takes 2.8 s, on the 1024 px copy 0.17 s, with the same faces found.
2. The detector runs at upsample level 0; only when it finds nothing, at level 1,
   and at level 2 only when the searched image's longest side is at most
   ``UPSAMPLE2_MAX_SIDE`` (a 640 px image at level 2 takes 0.7 s).  Upsampling
   makes false faces more likely (on the einstein fixture level 1 finds a false face
   with a higher score than the real one, which level 0 finds), so a level that
   found something is never followed by a higher one.
3. Faces are sorted by detector score, highest first.  Without a given box the face
   used is the main subject: the largest box (``main_face``), not the highest score
   (on the breakingbad fixture, at upsample 1, the large annotated face scores 0.07
   and a smaller one 0.62; at level 0 only the smaller one scores above 0, and the
   larger one is found as a confirmed near miss, below).
4. The shape predictor then runs at full resolution, on a crop around each box,
   resampled so the box is at least ``PREDICT_MIN_BOX`` px wide: dlib returns
   whole-pixel positions, and on small faces that rounding costs accuracy
   (measured on 54 HELEN faces shrunk to 80 px boxes: normalized error 0.0283 at
   native size, 0.0265 on the 200 px resampled crop; on large faces full resolution
   and a downscaled copy give the same 0.0257, so large crops are never shrunk).

   The detector reports faces down to ``NEAR_MISS_SCORE``; besides the confident ones
   (score >= 0), a near miss much larger than every confident face and overlapping none
   (``larger_near_misses``) is kept when dlib's CNN detector confirms it on a crop
   (``confirm_face``): a main subject turned too far for a confident HOG score, beside a
   smaller frontal face (``fixtures/breakingbad.jpg``).  It costs nothing where there is no
   such near miss (none on HELEN test, 400 LFW photos, the London set, the AFLW subset).

5. ``detector="auto"`` (the default): when the HOG ladder finds no face at all, dlib's CNN
   face detector (MMOD, ``mmod_human_face_detector.dat`` from ``face_recognition_models``)
   runs once, at level 0, on a copy whose longest side is at most ``CNN_MAX_SIDE``; it finds
   far more turned faces (AFLW2000-3D image00251, yaw -55) but costs ~1-3 s per photo on
   2 cores (docs/BENCHMARKS.md), so it is a fallback; ``detector="cnn"`` uses it alone,
   ``"hog"`` never.  Its boxes are mapped to the HOG detector's box convention
   (``CNN_BOX_*``, measured on HELEN, see ``cnn_box_to_hog``) before the shape predictor,
   which was trained on HOG boxes.  ``Face.detector`` says which detector found a face.

6. Unless ``variants=1``, the landmarks of the chosen face (of every face for
   ``detect_faces``) are the mean of several predictions (the photo, its mirror image,
   shifted and scaled boxes: :mod:`faceedit.landmarks.refine`; ``variants=None`` means
   ``refine.DEFAULT_VARIANTS``).

The dlib models are loaded once per process (``load_models``); the detector is
not thread-safe, so its calls are serialized with a lock.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace

import numpy as np

from faceedit.errors import ImageError, ModelError, NoFaceError
from faceedit.landmarks import refine

#: longest side (px) of the copy the detector searches; larger photos are downscaled
DETECT_MAX_SIDE = 1024
#: upsample level 2 is tried only on images whose longest side is at most this (px)
UPSAMPLE2_MAX_SIDE = 640
#: highest upsample level accepted from callers (level 3 on 1024 px is ~8k x 8k)
MAX_UPSAMPLE = 3
#: the predictor sees each face box at least this wide (px), resampling the crop up
PREDICT_MIN_BOX = 200
#: crop margin around a box for the predictor, as a fraction of the box size
PREDICT_MARGIN = 0.6
#: a detected face matches a given box when their intersection-over-union is at least this
MATCH_IOU = 0.3
#: the frontal detector's scanning window (px): the smallest face found at level 0
HOG_WINDOW = 80
#: which face detectors run: "auto" = HOG, then CNN only when HOG finds nothing
DETECTORS = ("auto", "hog", "cnn")
#: longest side (px) of the copy the CNN detector searches (its cost grows with the pixel count)
CNN_MAX_SIDE = 512
#: the HOG detector also reports faces down to this score: a near miss (score < 0) much larger than
#: every confident face is confirmed by the CNN detector on a crop (``larger_near_misses``)
NEAR_MISS_SCORE = -0.3
#: a near miss is a candidate when its box area is at least this many times the largest confident face's
NEAR_MISS_AREA = 1.5
#: the box side (px) the CNN detector sees when confirming a near miss
CONFIRM_BOX = 120
#: CNN (MMOD) box -> HOG-style box: side = CNN_BOX_SCALE * cnn side, centre moved by
#: (CNN_BOX_DX, CNN_BOX_DY) * cnn side: the median HOG/CNN box relation on the even half of the
#: HELEN faces both detectors find, the lowest predictor error of the maps tried there; on the odd
#: half it brings the predictor's NME68 in CNN boxes from 0.0262 to 0.0245, that of HOG boxes
#: (benchmarks/calibrate_cnn_box.py, docs/BENCHMARKS.md)
CNN_BOX_SCALE = 1.081
CNN_BOX_DX = 0.055
CNN_BOX_DY = 0.079
#: human-readable detector names for summaries
DETECTOR_NAMES = {"hog": "dlib HOG detector", "cnn": "dlib CNN (MMOD) detector", "box": "given box"}

Box = tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class Face:
    """One face: ``box`` ``(x0, y0, x1, y1)`` px (edges), detector ``score`` (higher is
    more face-like; NaN when the box was given, not detected), ``landmarks`` ``(68, 2)
    float64`` px (pixel centres), the ``upsample`` level it was found at (None when
    given), ``source``: ``"detector"`` or ``"box"`` (predictor run in a given box),
    ``variants``: how many predictions the landmarks average (1 = a single one), and
    ``detector``: ``"hog"``, ``"cnn"`` (the fallback) or ``"box"``.  A CNN face's ``score``
    is the MMOD confidence (not comparable with HOG scores)."""

    box: Box
    score: float
    landmarks: np.ndarray
    upsample: int | None = 0
    source: str = "detector"
    variants: int = 1
    detector: str = "hog"

    @property
    def width(self) -> float:
        return self.box[2] - self.box[0]

    @property
    def height(self) -> float:
        return self.box[3] - self.box[1]


@dataclass(frozen=True, eq=False)
class Detection(Face):
    """The face ``detect_landmarks`` chose (the main subject, or the one matching a given
    box), plus how it was found.

    ``faces``: every face the detector found at the level that ended the search,
    best score first (the chosen one is among them unless ``source == "box"``);
    ``image_size`` / ``detect_size``: ``(width, height)`` of the image and of the copy
    searched; ``upsample_tried``: the HOG levels run, in order; ``cnn_ms``: the time the CNN
    detector took (None when it did not run).
    """

    faces: tuple[Face, ...] = ()
    image_size: tuple[int, int] = (0, 0)
    detect_size: tuple[int, int] = (0, 0)
    upsample_tried: tuple[int, ...] = ()
    cnn_ms: float | None = None

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @property
    def face(self) -> Face:
        """The chosen face as a plain :class:`Face`."""
        return Face(self.box, self.score, self.landmarks, self.upsample, self.source, self.variants,
                    self.detector)

    def summary(self) -> str:
        """Which detector found the face, in words (for the fit summary)."""
        return detection_summary(self)


def detection_summary(det: "Face") -> str:
    """``"face found by the dlib HOG detector (upsample 0)"`` / ``"... CNN ... (fallback: the HOG
    detector found no face at upsample 0, 1)"`` / ``"landmarks predicted in the given box ..."``, for a
    :class:`Detection` or a plain :class:`Face` (then without the levels and the time)."""
    tried = getattr(det, "upsample_tried", ())
    cnn_ms = getattr(det, "cnn_ms", None)
    levels = ", ".join(str(v) for v in tried)
    if det.source == "box":
        return "landmarks predicted in the given box (no detected face overlaps it)"
    if det.detector == "cnn":
        why = f" (fallback: the HOG detector found no face at upsample {levels})" if tried else ""
        took = f", {cnn_ms:.0f} ms" if cnn_ms is not None else ""
        return f"face found by the {DETECTOR_NAMES['cnn']}{why}{took}"
    return f"face found by the {DETECTOR_NAMES['hog']} (upsample {det.upsample})"


# --------------------------------------------------------------------------- models

_load_lock = threading.Lock()
_detect_lock = threading.Lock()
_models: tuple | None = None
_cnn = None


def load_models():
    """``(detector, predictor)``: dlib's frontal face detector and the 68-point shape
    predictor, loaded on first call and cached.  Raises ModelError when missing."""
    global _models
    with _load_lock:
        if _models is None:
            _models = _load_models()
        return _models


def model_file(name: str) -> str | None:
    """The path of ``face_recognition_models``' ``models/<name>``, or None when not installed.

    Found without importing that package: its ``__init__`` imports ``pkg_resources``, which
    costs ~0.1-0.3 s of every start."""
    import importlib.util
    from pathlib import Path

    try:
        spec = importlib.util.find_spec("face_recognition_models")
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        path = Path(folder) / "models" / name
        if path.is_file():
            return str(path)
    return None


def _load_models():
    try:
        import dlib
    except ImportError:
        raise ModelError("dlib is not installed; install it with `pip install dlib-bin`") from None
    location = model_file("shape_predictor_68_face_landmarks.dat")
    if location is None:
        raise ModelError(
            "the 68-point landmark model is not installed; install it with "
            "`pip install face-recognition-models`"
        ) from None
    return frontal_detector(), load_predictor(location)


def frontal_detector():
    """dlib's HOG frontal face detector.  ``dlib.get_frontal_face_detector()`` builds it from a
    compressed copy inside dlib (~0.3 s of CPU at every start); the same detector saved once to
    FaceEdit's cache folder (per dlib version) loads in ~1 ms and finds the same faces."""
    import os
    import tempfile
    from pathlib import Path

    import dlib

    from faceedit.paths import cache_dir

    path = cache_dir() / "landmark-models" / f"frontal_face_detector-dlib-{dlib.__version__}.svm"
    if path.is_file() and not os.environ.get("FACEEDIT_NO_PREDICTOR_CACHE"):
        try:
            return dlib.fhog_object_detector(str(path))
        except RuntimeError:
            pass  # damaged: built again below
    detector = dlib.get_frontal_face_detector()
    if os.environ.get("FACEEDIT_NO_PREDICTOR_CACHE"):
        return detector
    from faceedit.io.atomic import atomic_write

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as tmp:
            detector.save(os.path.join(tmp, "d.svm"))
            data = Path(tmp, "d.svm").read_bytes()
        with atomic_write(path, "wb") as f:
            f.write(data)
    except (OSError, RuntimeError):
        pass  # a read-only cache: built at every start, as before
    return detector


def load_predictor(location: str):
    """The 68-point predictor in ``location``: its numpy form from the cache when current
    (``tree_predictor``, ~5 ms instead of dlib's ~0.75 s load; the same points), else dlib's
    (``faceedit model install`` builds the cache; the editor, ``convert_models_in_background``)."""
    import dlib

    from faceedit.landmarks import tree_predictor

    fast = tree_predictor.load(location)
    if fast is not None:
        return fast
    return _load_dlib_model(dlib.shape_predictor, location, "the 68-point landmark model")


def convert_models_in_background() -> bool:
    """When the models loaded are dlib's own (no current cache), build the cache in a separate
    process for the next start (the editor calls it; a one-shot command leaves no process behind)
    -> True when one was started."""
    from faceedit.landmarks import tree_predictor

    with _load_lock:
        models = _models
    if models is None or isinstance(models[1], tree_predictor.TreePredictor):
        return False
    location = model_file("shape_predictor_68_face_landmarks.dat")
    return location is not None and tree_predictor.convert_in_background(location)


def prepare_predictor_cache() -> str | None:
    """Convert the 68-point landmark model for fast loading (``tree_predictor.convert``) unless the
    cache is current (``faceedit model install`` runs it) -> what was done, for the user, or None
    (nothing to do, or dlib's models are not installed: the detection reports that)."""
    import os
    import time

    from faceedit.landmarks import tree_predictor

    location = model_file("shape_predictor_68_face_landmarks.dat")
    if location is None or os.environ.get("FACEEDIT_NO_PREDICTOR_CACHE") or tree_predictor.load(location) is not None:
        return None
    t = time.perf_counter()
    try:
        path = tree_predictor.convert(location)
    except (OSError, tree_predictor.PredictorFileError) as exc:
        return f"faceedit: note: the landmark model was not converted for fast loading ({exc})"
    return f"converted the 68-point landmark model for fast loading to {path} ({time.perf_counter() - t:.1f} s)"


def _load_dlib_model(loader, location: str, what: str):
    """``loader(location)``, or ModelError saying ``what`` cannot be loaded and how to fix it."""
    try:
        return loader(location)
    except RuntimeError as exc:
        raise ModelError(f"{what} {location} cannot be loaded ({exc}); reinstall face-recognition-models") from None


def load_cnn_detector():
    """dlib's CNN (MMOD) face detector, loaded on first call and cached; ModelError when missing."""
    global _cnn
    load_models()  # dlib and face_recognition_models are there
    with _load_lock:
        if _cnn is None:
            import dlib

            location = model_file("mmod_human_face_detector.dat")
            if location is None:
                raise ModelError("the CNN face detector model is not installed; install it with "
                                 "`pip install face-recognition-models`")
            _cnn = _load_dlib_model(dlib.cnn_face_detection_model_v1, location, "the CNN face detector model")
        return _cnn


def cnn_box_to_hog(box: Box) -> Box:
    """A CNN (MMOD) detector box ``(x0, y0, x1, y1)`` px -> the box the HOG detector would give
    the same face (the shape predictor's input convention): scaled by ``CNN_BOX_SCALE`` and moved
    by ``(CNN_BOX_DX, CNN_BOX_DY)`` times its side."""
    x0, y0, x1, y1 = box
    side = math.sqrt(max(x1 - x0, 1.0) * max(y1 - y0, 1.0))
    cx = (x0 + x1) / 2 + CNN_BOX_DX * side
    cy = (y0 + y1) / 2 + CNN_BOX_DY * side
    half = CNN_BOX_SCALE * side / 2
    return (cx - half, cy - half, cx + half, cy + half)


def run_cnn_detector(rgb: np.ndarray) -> tuple[list[tuple[Box, float]], float]:
    """The CNN detector on ``rgb`` (a copy at most ``CNN_MAX_SIDE`` px long, level 0) ->
    ``([(hog-style box px, confidence)], milliseconds)``, best confidence first."""
    import time

    import cv2

    rgb = _check_rgb(rgb)
    cnn = load_cnn_detector()
    h, w = rgb.shape[:2]
    s = min(1.0, CNN_MAX_SIDE / max(h, w))
    if s < 1.0:
        small = np.ascontiguousarray(cv2.resize(rgb, (max(1, round(w * s)), max(1, round(h * s))),
                                                interpolation=cv2.INTER_AREA))
    else:
        small = rgb
    sx, sy = small.shape[1] / w, small.shape[0] / h
    t = time.perf_counter()
    with _detect_lock:
        found = cnn(small, 0)
    ms = (time.perf_counter() - t) * 1000
    boxes = [(cnn_box_to_hog((d.rect.left() / sx, d.rect.top() / sy, (d.rect.right() + 1) / sx,
                              (d.rect.bottom() + 1) / sy)), float(d.confidence)) for d in found]
    return sorted(boxes, key=lambda t: -t[1]), ms


def larger_near_misses(boxes: list[tuple[Box, float]]) -> list[tuple[Box, float]]:
    """Of the HOG detector's ``(box px, score)`` found down to ``NEAR_MISS_SCORE``, the near misses
    (score < 0) at least ``NEAR_MISS_AREA`` times the area of the largest confident face (score >= 0)
    and overlapping no confident face (IoU < ``MATCH_IOU``): candidates for a main subject turned
    too far for a confident score (``fixtures/breakingbad.jpg``: the larger face scores -0.12)."""
    conf = [b for b, sc in boxes if sc >= 0.0]
    if not conf:
        return []
    area = max((b[2] - b[0]) * (b[3] - b[1]) for b in conf)
    return [(b, sc) for b, sc in boxes if sc < 0.0 and (b[2] - b[0]) * (b[3] - b[1]) >= NEAR_MISS_AREA * area
            and max(box_iou(b, c) for c in conf) < MATCH_IOU]


def confirm_face(rgb: np.ndarray, box: Box) -> bool:
    """Does dlib's CNN detector find a face matching ``box`` (IoU >= ``MATCH_IOU``) in a crop around
    it (margin half the box side, resampled so the box is ``CONFIRM_BOX`` px)?  About 0.3-0.8 s on
    2 cores, so it runs only for the rare larger near miss (none on HELEN test, 400 LFW photos,
    the London set or the AFLW subset; docs/BENCHMARKS.md)."""
    import cv2

    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = box
    side = max(x1 - x0, y1 - y0, 1.0)
    m = 0.5 * side
    cx0, cy0 = int(max(0, x0 - m)), int(max(0, y0 - m))
    cx1, cy1 = int(min(w, x1 + m)), int(min(h, y1 + m))
    if cx1 - cx0 < 8 or cy1 - cy0 < 8:
        return False
    s = CONFIRM_BOX / side
    crop = cv2.resize(rgb[cy0:cy1, cx0:cx1], None, fx=s, fy=s,
                      interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    cnn = load_cnn_detector()
    with _detect_lock:
        found = cnn(np.ascontiguousarray(crop), 0)
    for d in found:
        b = cnn_box_to_hog((d.rect.left() / s + cx0, d.rect.top() / s + cy0,
                            (d.rect.right() + 1) / s + cx0, (d.rect.bottom() + 1) / s + cy0))
        if box_iou(b, box) >= MATCH_IOU:
            return True
    return False


# --------------------------------------------------------------------------- public API


def main_face(faces) -> int:
    """Index of the main subject among ``faces`` (a sequence of :class:`Face`): the largest
    box (area in px²), the higher detector score on a tie.  The one rule every caller uses
    (``detect_landmarks`` without a box: the editor, ``faceedit fit``/``landmarks``).
    Raises ValueError for no faces."""
    if not len(faces):
        raise ValueError("no faces to choose from")
    return max(range(len(faces)), key=lambda i: (faces[i].width * faces[i].height, faces[i].score))


def detect_faces(rgb: np.ndarray, upsample: int | None = None, variants: int | None = None,
                 detector: str = "auto") -> list[Face]:
    """All faces in ``rgb`` ``(H, W, 3) uint8``, best score first, each with 68 landmarks.

    ``upsample=None`` runs the automatic ladder (0, then 1, then 2 for small images,
    stopping at the first level that finds a face); an int runs that level only.
    ``variants``: predictions averaged per face (:mod:`faceedit.landmarks.refine`; None = the default).
    ``detector``: "auto" (HOG, then the CNN detector when HOG finds nothing), "hog" or "cnn".
    Returns an empty list when no face is found (``detect_landmarks`` raises instead).
    """
    variants = refine.check_variants(variants)
    faces, _, _, _, _ = _search(rgb, upsample, None, detector)
    return [refine_face(rgb, f, variants) for f in faces]


def detect_landmarks(rgb: np.ndarray, box: Box | None = None, upsample: int | None = None,
                     variants: int | None = None, detector: str = "auto") -> Detection:
    """The best face in ``rgb`` ``(H, W, 3) uint8`` -> :class:`Detection` (a Face).

    Without ``box``: the main subject, the largest face (``main_face``).  With ``box``
    ``(x0, y0, x1, y1)`` px (e.g. ``face_box_from_landmarks(annotated_points)``): the
    detected face that overlaps it most (IoU >= ``MATCH_IOU``; the upsample ladder goes
    on while none does), else the predictor is run inside ``box`` itself
    (``source == "box"``).  Several faces are not an error: all are in ``.faces``.
    ``variants``: predictions averaged for the chosen face (:mod:`faceedit.landmarks.refine`;
    None = ``refine.DEFAULT_VARIANTS``, 1 = a single prediction); the other faces in ``.faces``
    keep a single prediction.  ``detector``: "auto" (default: the HOG ladder, then the CNN
    detector when HOG found no face), "hog" or "cnn" (``Detection.detector`` says which found it).

    Raises NoFaceError (saying the image size and the levels tried) when no face is
    found and no box is given; ImageError for an array that is not an RGB image.
    """
    rgb = _check_rgb(rgb)
    h, w = rgb.shape[:2]
    variants = refine.check_variants(variants)
    if box is not None:
        box = _check_box(box)
    faces, tried, detect_size, chosen, cnn_ms = _search(rgb, upsample, box, detector)
    common = dict(image_size=(w, h), detect_size=detect_size, upsample_tried=tried, cnn_ms=cnn_ms)
    if chosen is not None:
        f = faces[chosen] = refine_face(rgb, faces[chosen], variants)
        return Detection(f.box, f.score, f.landmarks, f.upsample, f.source, f.variants, f.detector,
                         faces=tuple(faces), **common)
    if box is not None:
        points = predict_landmarks(rgb, box, variants)
        return Detection(box, math.nan, points, None, "box", variants, "box", faces=tuple(faces), **common)
    raise NoFaceError(_no_face_message(w, h, detect_size, tried, cnn_ms is not None))


def predict_landmarks(rgb: np.ndarray, box: Box, variants: int | None = None) -> np.ndarray:
    """Run the 68-point shape predictor in ``box`` ``(x0, y0, x1, y1)`` px (edges, the
    detector's convention: a square from about the eyebrows to the chin) -> ``(68, 2)
    float64`` px, the mean over ``variants`` inputs (:mod:`faceedit.landmarks.refine`; None = the
    default, 1 = a single prediction).  Raises NoFaceError when the box lies outside the image."""
    rgb = _check_rgb(rgb)
    box = _check_box(box)
    _, predictor = load_models()
    return refine.refine_landmarks(lambda im, b: _predict(predictor, im, b), rgb, box, variants)


def refine_face(rgb: np.ndarray, face: Face, variants: int | None = None) -> Face:
    """``face`` (found in ``rgb``, its landmarks a single prediction) with landmarks averaged over
    ``variants`` predictions in its box; its own landmarks are reused as the first.  A face that
    is already refined, or ``variants=1``, comes back unchanged."""
    variants = refine.check_variants(variants)
    if variants == 1 or face.variants != 1:
        return face
    _, predictor = load_models()
    points = refine.refine_landmarks(lambda im, b: _predict(predictor, im, b), _check_rgb(rgb), face.box,
                                     variants, first=face.landmarks)
    return replace(face, landmarks=points, variants=variants)


def face_box_from_landmarks(points: np.ndarray) -> Box:
    """A detector-style box ``(x0, y0, x1, y1)`` px for 68 landmarks ``(68, 2)`` px.

    The detector's boxes are squares; measured on 326 HELEN and fixture faces
    against the bounding box (w x h) of their annotated points, the median box is
    ``1.05 * sqrt(w * h)`` wide, centred on the points' box horizontally and
    ``0.085 * h`` above its centre.  Use it as ``box=`` for ``detect_landmarks``.
    """
    p = np.asarray(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.isfinite(p).all():
        raise ValueError(f"expected finite (N, 2) points, got {p.shape}")
    x0, y0 = p.min(axis=0)
    x1, y1 = p.max(axis=0)
    w, h = x1 - x0, y1 - y0
    side = 1.05 * math.sqrt(max(w, 1.0) * max(h, 1.0))
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2 - 0.085 * h
    return (cx - side / 2, cy - side / 2, cx + side / 2, cy + side / 2)


def box_iou(a: Box, b: Box) -> float:
    """Intersection over union of two boxes ``(x0, y0, x1, y1)`` (0 when disjoint)."""
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


# --------------------------------------------------------------------------- internals


def _search(rgb, upsample, box, which="auto"):
    """Run the detector ladder -> ``(faces best first, levels tried, detect_size, chosen, cnn_ms)``;
    ``chosen`` indexes ``faces`` (``main_face``, or best match for ``box``), or None."""
    rgb = _check_rgb(rgb)
    if which not in DETECTORS:
        raise ValueError(f"detector must be one of {', '.join(DETECTORS)}, got {which!r}")
    detector, predictor = load_models()
    small, sx, sy = _detection_copy(rgb)
    detect_size = (small.shape[1], small.shape[0])
    if upsample is None:
        levels = [0, 1] + ([2] if max(small.shape[:2]) <= UPSAMPLE2_MAX_SIDE else [])
    else:
        if isinstance(upsample, bool) or not isinstance(upsample, (int, np.integer)) \
                or not 0 <= upsample <= MAX_UPSAMPLE:
            raise ValueError(f"upsample must be an integer 0-{MAX_UPSAMPLE}, got {upsample!r}")
        levels = [int(upsample)]
    if which == "cnn":
        levels = []
    tried: list[int] = []
    found: list[tuple[Box, float, int]] = []
    for level in levels:
        tried.append(level)
        with _detect_lock:
            rects, scores, _ = detector.run(small, level, NEAR_MISS_SCORE)
        boxes = [((r.left() / sx, r.top() / sy, (r.right() + 1) / sx, (r.bottom() + 1) / sy), float(s))
                 for r, s in zip(rects, scores)]
        confident = [(b, sc) for b, sc in boxes if sc >= 0.0]
        if not confident:
            continue
        if which != "hog":  # a larger, turned main subject just below the threshold
            confident += [(b, sc) for b, sc in larger_near_misses(boxes) if confirm_face(rgb, b)]
        found = sorted(((b, sc, level) for b, sc in confident), key=lambda t: -t[1])
        if box is None or max(box_iou(b, box) for b, _, _ in found) >= MATCH_IOU:
            break
    faces = [Face(b, s, _predict(predictor, rgb, b), lvl) for b, s, lvl in found]
    cnn_ms = None
    if which != "hog" and (not faces or (box is not None and max(box_iou(f.box, box) for f in faces) < MATCH_IOU)):
        cnn_found, cnn_ms = run_cnn_detector(rgb)
        if cnn_found:
            faces = [Face(b, s, _predict(predictor, rgb, b), None, detector="cnn") for b, s in cnn_found]
    chosen = None
    if faces:
        if box is None:
            chosen = main_face(faces)
        else:
            ious = [box_iou(f.box, box) for f in faces]
            k = int(np.argmax(ious))
            chosen = k if ious[k] >= MATCH_IOU else None
    return faces, tuple(tried), detect_size, chosen, cnn_ms


def _detection_copy(rgb: np.ndarray) -> tuple[np.ndarray, float, float]:
    """``rgb`` downscaled so its longest side is at most DETECT_MAX_SIDE -> (copy, sx, sy),
    with ``copy_px = original_px * s`` along each axis."""
    h, w = rgb.shape[:2]
    longest = max(h, w)
    if longest <= DETECT_MAX_SIDE:
        return rgb, 1.0, 1.0
    import cv2

    s = DETECT_MAX_SIDE / longest
    nw, nh = max(1, round(w * s)), max(1, round(h * s))
    small = cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(small), nw / w, nh / h


def _predict(predictor, rgb: np.ndarray, box: Box) -> np.ndarray:
    """Shape predictor on a crop around ``box`` (resampled so the box is at least
    PREDICT_MIN_BOX px wide) -> ``(68, 2) float64`` px in ``rgb``'s coordinates."""
    h, w = rgb.shape[:2]
    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    m = PREDICT_MARGIN * max(bw, bh)
    cx0, cy0 = max(0, math.floor(x0 - m)), max(0, math.floor(y0 - m))
    cx1, cy1 = min(w, math.ceil(x1 + m)), min(h, math.ceil(y1 + m))
    if cx1 - cx0 < 2 or cy1 - cy0 < 2 or x1 <= 0 or y1 <= 0 or x0 >= w or y0 >= h:
        raise NoFaceError(f"the face box ({x0:.0f}, {y0:.0f}, {x1:.0f}, {y1:.0f}) lies outside "
                          f"the {w}x{h} image")
    crop = rgb[cy0:cy1, cx0:cx1]
    s = max(1.0, PREDICT_MIN_BOX / min(bw, bh))
    if s > 1.0:
        import cv2

        cw, ch = round((cx1 - cx0) * s), round((cy1 - cy0) * s)
        crop = cv2.resize(crop, (cw, ch), interpolation=cv2.INTER_LINEAR)
        sx, sy = cw / (cx1 - cx0), ch / (cy1 - cy0)
    else:
        sx = sy = 1.0
    crop = np.ascontiguousarray(crop)
    rect = (round((x0 - cx0) * sx), round((y0 - cy0) * sy),
            round((x1 - cx0) * sx) - 1, round((y1 - cy0) * sy) - 1)
    p = _run_predictor(predictor, crop, rect)
    if sx != 1.0 or sy != 1.0:
        p[:, 0] = (p[:, 0] + 0.5) / sx - 0.5
        p[:, 1] = (p[:, 1] + 0.5) / sy - 0.5
    p[:, 0] += cx0
    p[:, 1] += cy0
    return p


def _run_predictor(predictor, img: np.ndarray, rect: tuple[int, int, int, int]) -> np.ndarray:
    """``predictor`` (a ``tree_predictor.TreePredictor`` or dlib's) in the inclusive pixel box
    ``rect`` (left, top, right, bottom) -> (68, 2) float64 px."""
    from faceedit.landmarks.tree_predictor import TreePredictor

    if isinstance(predictor, TreePredictor):
        return predictor(img, rect).astype(np.float64)
    import dlib

    shape = predictor(img, dlib.rectangle(*rect))
    return np.array([(shape.part(i).x, shape.part(i).y) for i in range(shape.num_parts)], np.float64)


def _check_rgb(rgb) -> np.ndarray:
    a = np.asarray(rgb)
    if a.dtype != np.uint8 or a.ndim != 3 or a.shape[2] != 3:
        raise ImageError(f"expected an RGB image as a (H, W, 3) uint8 array, got {a.shape} {a.dtype} "
                         "(load photos with faceedit.io.load_image)")
    if min(a.shape[:2]) < 8:
        raise ImageError(f"the image is only {a.shape[1]}x{a.shape[0]} px, too small to hold a face")
    return np.ascontiguousarray(a)


def _check_box(box) -> Box:
    try:
        b = tuple(float(v) for v in box)
    except (TypeError, ValueError):
        raise ValueError(f"a face box is four numbers (x0, y0, x1, y1), got {box!r}") from None
    if len(b) != 4 or not all(math.isfinite(v) for v in b) or b[2] - b[0] < 2 or b[3] - b[1] < 2:
        raise ValueError(f"a face box is four finite numbers (x0, y0, x1, y1) with x1 > x0 and "
                         f"y1 > y0 (at least 2 px apart), got {box!r}")
    return b  # type: ignore[return-value]


def _no_face_message(w: int, h: int, detect_size: tuple[int, int], tried: tuple[int, ...],
                     cnn: bool = False) -> str:
    if not tried:
        return (f"no face found in the {w}x{h} image: the dlib CNN face detector found none (it searched a "
                f"copy at most {CNN_MAX_SIDE} px long). Place five pins (--pins: both eyes, nose tip, "
                "both mouth corners) or load landmarks from a .pts or .json file")
    names = [str(t) for t in tried]
    levels = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    scale = detect_size[0] / w
    searched = "" if detect_size == (w, h) else f" (searched on a {detect_size[0]}x{detect_size[1]} copy)"
    smallest = HOG_WINDOW / (2 ** max(tried)) / scale  # the detector's window at the last level
    return (
        f"no face found in the {w}x{h} image{searched}: the dlib HOG face detector ran at "
        f"upsample level{'s' if len(tried) > 1 else ''} {levels}; it finds faces that look roughly "
        f"toward the camera (turned less than about 30 degrees) and are at least about "
        f"{smallest:.0f} px wide"
        + ("; the dlib CNN face detector, which finds turned faces, found none either" if cnn else "")
        + ". Try a frontal, well-lit photo where the face is larger, place five pins (both eyes, "
        "nose tip, both mouth corners; `faceedit fit --pins`), or load landmarks from a .pts or .json file"
    )
