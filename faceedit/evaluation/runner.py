"""Run the evaluation: detect, fit with each method (and eos), score every image.

For each image of a :class:`~faceedit.evaluation.dataset.Dataset`:

1. read the photo and its 68 annotated points (px);
2. detect 68 landmarks with dlib on the box of the annotated points
   (``detect_landmarks(rgb, box=face_box_from_landmarks(annotation))``: the detected face that
   overlaps that box, else the shape predictor run in the box itself; so the annotated face is
   the one used, not another face in the photo), a single prediction -> the "detector" row;
   with ``variants`` > 1 also the refined landmarks in the same box (the mean of ``variants``
   predictions, :mod:`faceedit.landmarks.refine`) -> the "detector refined" row;
3. fit each FaceEdit method (``fit_face``) and, when given, eos to the *detected* points, and
   again to the refined points (rows "METHOD refined", "eos refined");
4. score (Eq. 8-9, :mod:`faceedit.evaluation.metrics`), each error divided by the annotation's
   outer-eye-corner distance:

   - ``contour``: the 17 annotated contour points vs the fit's projected contour
     (the projection of ``FitResult.landmark_vertices[0:17]`` with the fitted pose and shape);
   - ``all68``: the same over all 68 points (the fit's final correspondences);
   - ``fixed68``: all 68 points vs the projection of the model's FIXED semantic landmark
     vertices (``model.landmark_vertices``) with the fitted pose and shape -- the measure for
     datasets whose jawline follows the 3D convention (AFLW2000-3D);
   - ``yaw_error_deg``: fitted yaw - ``pose.json`` yaw (AFLW2000-3D convention), when known.

The yaw that bins an image is, in this order of preference: ``pose.json``; the adaptive fit's
estimated yaw; the yaw of the first other FaceEdit method that fitted; eos's yaw (converted to
the AFLW2000-3D sign).  ``yaw_source`` in each image record says which.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from faceedit.errors import FaceEditError, FitError, NoFaceError
from faceedit.evaluation import metrics
from faceedit.evaluation.dataset import Dataset, Sample

DETECTOR = "detector"
EOS = "eos"
#: suffix of the rows computed on refined landmarks ("detector refined", "adaptive refined", ...)
REFINED = " refined"


def refined_row(name: str) -> str:
    """The row name of ``name`` (detector, a method, eos) on refined landmarks."""
    return name + REFINED
# eos's yaw is positive when the subject looks to her left (we see her right cheek); the
# AFLW2000-3D / FaceEdit yaw is positive when the face turns toward the image left (we see her
# left cheek).  Checked on aflw2000-subset (tests/test_evaluation.py).
EOS_YAW_SIGN = -1.0


@dataclass(frozen=True)
class SampleInput:
    """What one image contributes before any fit: image size (px), annotation and detection (68,2) px,
    detection time (ms) and how the face was found ("detector", or "box" when no detected face
    matched the annotation's box and the predictor ran in the box); ``refined`` (68,2) px the mean
    of ``variants`` predictions in the same box and ``refine_ms`` the detection time with them
    (None without refinement)."""

    width: int
    height: int
    annotation: np.ndarray
    detected: np.ndarray
    detect_ms: float
    detect_source: str
    refined: np.ndarray | None = None
    refine_ms: float | None = None
    variants: int = 1
    box: tuple | None = None  # (x0, y0, x1, y1) px: the detected (or given) face box


def prepare_sample(sample: Sample, variants: int = 1, detector: str = "auto") -> SampleInput:
    """Read a sample's image and annotation and detect its landmarks on the annotation's box
    (a single prediction, and with ``variants`` > 1 also the refined landmarks of that face).

    ``detector``: "auto" (HOG, then dlib's CNN detector when HOG finds no face matching the box),
    "hog" or "cnn".  ``detect_source`` is "detector" (HOG), "cnn" or "box".
    Raises ImageError / LandmarkFileError for unreadable files, NoFaceError when dlib finds no face.
    """
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.landmarks.detect import detect_landmarks, face_box_from_landmarks, refine_face

    rgb = load_image(sample.image_path).rgb
    ann = np.asarray(read_landmarks(sample.landmarks_path), np.float64)
    if ann.shape != (metrics.N_LANDMARKS, 2):
        raise FaceEditError(f"{sample.landmarks_path}: expected 68 points, got {ann.shape[0]}")
    t0 = time.perf_counter()
    face = detect_landmarks(rgb, box=face_box_from_landmarks(ann), variants=1, detector=detector)
    detect_ms = (time.perf_counter() - t0) * 1000.0
    refined = refine_ms = None
    if variants > 1:
        # the same face, its single prediction reused: time = detection + the extra predictions
        t0 = time.perf_counter()
        refined = np.asarray(refine_face(rgb, face.face, variants).landmarks, np.float64)
        refine_ms = detect_ms + (time.perf_counter() - t0) * 1000.0
    h, w = rgb.shape[:2]
    return SampleInput(int(w), int(h), ann, np.asarray(face.landmarks, np.float64), detect_ms,
                       "cnn" if face.detector == "cnn" else str(face.source), refined, refine_ms,
                       int(variants), tuple(float(v) for v in face.box))


def score_points(dynamic: np.ndarray, fixed: np.ndarray, annotation: np.ndarray) -> dict:
    """Errors of one fitted point set: dynamic (68,2) and fixed-semantic (68,2) px vs annotation (68,2)."""
    return {
        "contour": metrics.contour_error(dynamic, annotation),
        "all68": metrics.all_points_error(dynamic, annotation),
        "fixed68": metrics.all_points_error(fixed, annotation),
        "fixed_contour": metrics.contour_error(fixed, annotation),
    }


def score_detector(inp: SampleInput, refined: bool = False) -> dict:
    """The detector row: the detected (or ``refined``) points themselves vs the annotation."""
    points = inp.refined if refined else inp.detected
    rec = score_points(points, points, inp.annotation)
    rec["time_ms"] = inp.refine_ms if refined else inp.detect_ms
    rec["source"] = inp.detect_source
    return rec


def score_fit(model, inp: SampleInput, method: str, gt_yaw: float | None, refined: bool = False) -> dict:
    """Fit ``method`` to the detected (or ``refined``) points and score it (module docstring)."""
    from faceedit.fit import fit_face, project

    t0 = time.perf_counter()
    fit = fit_face(model, inp.refined if refined else inp.detected, method=method)
    wall_ms = (time.perf_counter() - t0) * 1000.0
    lv = np.asarray(fit.landmark_vertices, np.int64)
    dynamic = project(model.vertices(fit.identity, fit.expression, indices=lv), fit.pose)
    fixed = project(model.vertices(fit.identity, fit.expression,
                                   indices=np.asarray(model.landmark_vertices, np.int64)), fit.pose)
    rec = score_points(dynamic, fixed, inp.annotation)
    rec.update(
        time_ms=wall_ms,
        fit_ms_reported=float(fit.fit_ms),
        yaw_deg=float(fit.pose.yaw),
        pitch_deg=float(fit.pose.pitch),
        roll_deg=float(fit.pose.roll),
        # how far FitResult.landmarks_2d is from our own projection (a contract check, px)
        landmarks_2d_max_diff_px=float(np.max(np.abs(np.asarray(fit.landmarks_2d) - dynamic))),
        contour_vertices=lv[:17].tolist(),
    )
    if gt_yaw is not None:
        rec["yaw_error_deg"] = metrics.angle_difference(rec["yaw_deg"], gt_yaw)
    return rec


def score_eos(eos_fitter, inp: SampleInput, gt_yaw: float | None, refined: bool = False) -> dict:
    """Fit eos to the detected (or ``refined``) points and score it.  eos defines no vertex for
    iBUG 60 and 64 (0-based) and no fixed contour vertices except the chin, so ``all68`` averages
    66 points and ``fixed68`` the 50 the landmark mapper defines (NaN points are left out of the mean)."""
    ef = eos_fitter.fit(inp.refined if refined else inp.detected, inp.width, inp.height)
    rec = score_points(ef.dynamic_2d, ef.semantic_2d, inp.annotation)
    rec.update(
        time_ms=ef.fit_ms,
        yaw_deg=EOS_YAW_SIGN * ef.yaw_deg,
        pitch_deg=ef.pitch_deg,
        roll_deg=ef.roll_deg,
        eos_yaw_deg=ef.yaw_deg,
        contour_vertices=ef.contour_vertices.tolist(),
    )
    if gt_yaw is not None:
        rec["yaw_error_deg"] = metrics.angle_difference(rec["yaw_deg"], gt_yaw)
    return rec


def binning_yaw(sample: Sample, rows: dict[str, dict], methods: Sequence[str]) -> tuple[float | None, str]:
    """The yaw (deg) that bins an image and where it came from (module docstring)."""
    if sample.pose is not None:
        return sample.pose.yaw_deg, "pose.json"
    order = ["adaptive", *[m for m in methods if m != "adaptive"], EOS]
    for name in order:
        row = rows.get(name)
        if row and "yaw_deg" in row and np.isfinite(row["yaw_deg"]):
            return float(row["yaw_deg"]), f"{name} fit"
    return None, "none"


def evaluate_sample(sample: Sample, model, methods: Sequence[str], eos_fitter=None, variants: int = 1,
                    detector: str = "auto") -> dict:
    """Everything measured on one image -> a JSON-safe record.

    ``rows`` maps "detector", each method and "eos" to its scores, or to ``{"error": message}``
    when that step failed (a fit that raises FitError, eos raising); with ``variants`` > 1 the same
    rows on refined landmarks too (:func:`refined_row` names).  A failed detection (NoFaceError)
    leaves only ``error`` at the top level.  The yaw bin comes from the single-prediction rows.
    """
    rec: dict = {"name": sample.name, "image": str(sample.image_path)}
    if sample.pose is not None:
        rec["pose_gt"] = {"yaw_deg": sample.pose.yaw_deg, "pitch_deg": sample.pose.pitch_deg,
                          "roll_deg": sample.pose.roll_deg}
    try:
        inp = prepare_sample(sample, variants, detector)
    except NoFaceError as exc:
        rec["error"] = f"detection failed: {exc}"
        return rec
    gt_yaw = sample.pose.yaw_deg if sample.pose is not None else None
    rec.update(width=inp.width, height=inp.height,
               outer_eye_distance_px=metrics.outer_eye_distance(inp.annotation))
    rows: dict[str, dict] = {}
    for refined in (False, True) if inp.refined is not None else (False,):
        row = refined_row if refined else (lambda name: name)
        rows[row(DETECTOR)] = score_detector(inp, refined)
        for method in methods:
            try:
                rows[row(method)] = score_fit(model, inp, method, gt_yaw, refined)
            except FitError as exc:
                rows[row(method)] = {"error": str(exc)}
        if eos_fitter is not None:
            try:
                rows[row(EOS)] = score_eos(eos_fitter, inp, gt_yaw, refined)
            except (RuntimeError, ValueError) as exc:
                rows[row(EOS)] = {"error": f"eos failed: {exc}"}
    yaw, source = binning_yaw(sample, rows, methods)
    rec["yaw_deg"] = yaw
    rec["yaw_source"] = source
    rec["yaw_bin"] = metrics.YAW_BIN_LABELS[metrics.yaw_bin(yaw)] if yaw is not None else None
    rec["variants"] = inp.variants
    rec["rows"] = rows
    return rec


def evaluate(dataset: Dataset, model, methods: Sequence[str], eos_fitter=None,
             progress: bool = True, on_image: Callable[[dict], None] | None = None,
             variants: int = 1, detector: str = "auto") -> list[dict]:
    """:func:`evaluate_sample` for every sample of ``dataset`` (tqdm progress on stderr)."""
    from tqdm import tqdm

    records = []
    bar = tqdm(dataset.samples, desc=f"eval {dataset.name}", unit="img", disable=not progress, leave=False)
    for sample in bar:
        rec = evaluate_sample(sample, model, methods, eos_fitter, variants, detector)
        records.append(rec)
        if on_image is not None:
            on_image(rec)
    bar.close()
    return records
