"""The failure inspector's engine (issue 11): read a ``faceedit eval`` report, order its faces
worst first, and rebuild one face's evidence (ground truth, detection, each method's fit with
its contour rounds) as numpy overlays.  No Qt: ``faceedit/gui/inspector.py`` shows it.

A report is the folder ``faceedit eval`` wrote (or its ``report.json``): ``summary`` (dataset,
convention, primary metric, methods, detector, variants) and ``images`` (one record per face,
see :func:`faceedit.evaluation.runner.evaluate_sample`).  A face is rebuilt by running the
same steps again (:func:`faceedit.evaluation.runner.prepare_sample` and ``fit_face``): the
report holds scores, not points.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from faceedit.errors import FaceEditError
from faceedit.evaluation.dataset import IMAGE_SUFFIXES, Sample

#: colours (RGB) of the overlay layers; each method has its own
GROUND_TRUTH_COLOR = (0, 230, 0)
DETECTION_COLOR = (255, 255, 255)
METHOD_COLORS = {"adaptive": (255, 40, 40), "fixed": (255, 150, 0), "candidates": (220, 60, 255)}
HULL_COLOR = (0, 220, 255)
CONTACT_COLOR = (255, 220, 0)
LAYERS = ("ground truth", "detection", "fits", "rounds")


class ReportError(FaceEditError):
    """An evaluation report is missing, not JSON, or not one ``faceedit eval`` wrote."""


@dataclass(frozen=True)
class ReportRow:
    """One face of a report: ``name``, ``image`` path, ``yaw_deg`` (None when unknown), ``yaw_bin``
    label, ``errors`` {row name: primary-metric error or NaN (that row failed)}, ``failure``:
    why the face was left out (no face detected), else None."""

    name: str
    image: Path
    yaw_deg: float | None
    yaw_bin: str | None
    errors: dict
    failure: str | None = None


@dataclass(frozen=True)
class Report:
    """A loaded report: ``path`` (report.json), ``metric`` (the primary metric's key), ``columns``
    (row names with errors, in the report's order), ``methods`` (fit methods evaluated),
    ``detector``, ``variants``, ``rows``."""

    path: Path
    summary: dict
    metric: str
    columns: tuple[str, ...]
    methods: tuple[str, ...]
    detector: str
    variants: int
    rows: tuple[ReportRow, ...]


def load_report(path: str | Path) -> Report:
    """Read ``path`` (a report folder or its report.json) -> :class:`Report`; ReportError naming
    the file and what is wrong otherwise."""
    p = Path(path).expanduser()
    if p.is_dir():
        p = p / "report.json"
    if not p.exists():
        raise ReportError(f"{p}: no evaluation report there (run `faceedit eval DATASET_DIR --out FOLDER` "
                          "and open FOLDER or FOLDER/report.json)")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ReportError(f"{p}: cannot read the report ({exc})") from None
    except json.JSONDecodeError as exc:
        raise ReportError(f"{p}: not a JSON file (line {exc.lineno}: {exc.msg})") from None
    if not isinstance(data, dict) or not isinstance(data.get("summary"), dict) \
            or not isinstance(data.get("images"), list):
        raise ReportError(f"{p}: not a report written by `faceedit eval` (no summary and images)")
    s = data["summary"]
    metric = str(s.get("primary_metric", "contour"))
    columns = tuple(str(c) for c in s.get("rows_order", ()))
    rows = []
    for k, rec in enumerate(data["images"]):
        if not isinstance(rec, dict) or "name" not in rec or "image" not in rec:
            raise ReportError(f"{p}: image record {k + 1} has no name or image")
        scores = rec.get("rows") or {}
        errors = {c: _number((scores.get(c) or {}).get(metric)) for c in columns}
        yaw = rec.get("yaw_deg")
        rows.append(ReportRow(str(rec["name"]), _resolve_image(p, s, rec), None if yaw is None else float(yaw),
                              rec.get("yaw_bin"), errors, rec.get("error")))
    return Report(p, s, metric, columns, tuple(s.get("methods") or ()), str(s.get("detector") or "auto"),
                  int(s.get("variants") or 1), tuple(rows))


def worst_first(report: Report, column: str | None = None) -> list[int]:
    """Row indices of ``report`` by ``column``'s error (default: the first fit method, else the
    first column), largest first; faces without a score (failed) come first, as the worst."""
    col = column or (report.methods[0] if report.methods else (report.columns[0] if report.columns else None))

    def key(i):
        e = report.rows[i].errors.get(col, math.nan) if col else math.nan
        return (0, 0.0) if not math.isfinite(e) else (1, -e)

    return sorted(range(len(report.rows)), key=key)


@dataclass
class Inspection:
    """One face rebuilt: ``rgb`` (H,W,3) uint8, ``annotation`` (68,2) px, ``detected`` (68,2) px and
    its ``box`` (x0,y0,x1,y1) px, ``detect_source`` ("detector", "cnn" or "box"), ``fits``
    {method: FitResult}, ``failures`` {method: message} for fits that raised."""

    row: ReportRow
    rgb: np.ndarray
    annotation: np.ndarray
    detected: np.ndarray | None
    box: tuple | None
    detect_source: str
    fits: dict = field(default_factory=dict)
    failures: dict = field(default_factory=dict)


def inspect_row(report: Report, row: ReportRow, model, methods=None, should_cancel=None) -> Inspection:
    """Rebuild ``row``'s evidence with the report's detector and variants: detection on the
    annotation's box, then each of ``methods`` (default: the report's) fitted.  A face without a
    detectable face comes back with ``detected`` None and no fits."""
    from faceedit.errors import FitError, NoFaceError
    from faceedit.evaluation.runner import prepare_sample
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    pts = row.image.with_suffix(".pts")
    sample = Sample(row.name, row.image, pts)
    rgb = load_image(row.image).rgb
    ann = np.asarray(read_landmarks(pts), np.float64)
    try:
        inp = prepare_sample(sample, variants=report.variants, detector=report.detector)
    except NoFaceError as exc:
        return Inspection(row, rgb, ann, None, None, "none", {}, {"detection": str(exc)})
    detected = inp.refined if inp.refined is not None else inp.detected
    insp = Inspection(row, rgb, ann, detected, inp.box, inp.detect_source)
    for method in methods if methods is not None else report.methods:
        if should_cancel is not None and should_cancel():
            break
        try:
            insp.fits[method] = fit_face(model, detected, method=method)
        except FitError as exc:
            insp.failures[method] = str(exc)
    return insp


def inspection_overlay(insp: Inspection, layers=LAYERS, methods=None, round_index: int | None = None) -> np.ndarray:
    """``insp``'s photo with the chosen ``layers`` drawn -> (H,W,3) uint8: the ground truth (green),
    the detection (white points and box), each method's fitted points in its own colour
    (``METHOD_COLORS``), and for each fit with contour rounds the hull (cyan) and contact points
    (yellow) of round ``round_index`` (None: every round, older ones thinner)."""
    from faceedit.render import overlay as ov

    canvas = np.ascontiguousarray(np.array(insp.rgb, np.uint8, copy=True))
    size = ov.marker_size(ov.face_size(insp.annotation))
    r, width = size.radius, size.line_width
    layers = set(layers)
    fits = {m: f for m, f in insp.fits.items() if methods is None or m in methods}
    if "rounds" in layers:
        for fit in fits.values():
            rounds = [k for k, rd in enumerate(fit.rounds) if rd.hull.shape[0] >= 2]
            if round_index is not None:
                rounds = [k for k in rounds if k == round_index]
            for j, k in enumerate(rounds):
                rd = fit.rounds[k]
                last = j == len(rounds) - 1
                ov.draw_polyline(canvas, rd.hull, HULL_COLOR, width if last else max(1, width // 2), closed=True)
                ov.draw_points(canvas, rd.contact_points, CONTACT_COLOR, r * (1.0 if last else 0.6),
                               filled=False, thickness=max(1, width // (1 if last else 2)))
    if "detection" in layers and insp.detected is not None:
        ov.draw_box(canvas, insp.box, DETECTION_COLOR, width)
        ov.draw_points(canvas, insp.detected, DETECTION_COLOR, 0.9 * r, filled=False, thickness=width)
    if "ground truth" in layers:
        ov.draw_points(canvas, insp.annotation, GROUND_TRUTH_COLOR, r)
    if "fits" in layers:
        for m, fit in fits.items():
            ov.draw_points(canvas, fit.landmarks_2d, METHOD_COLORS.get(m, (255, 0, 0)), 0.7 * r)
    return canvas


def face_region(insp: Inspection, margin: float = 0.5) -> tuple[int, int, int, int]:
    """The part of the photo the inspector shows: the box around the annotation, the detection and
    the fits, grown by ``margin`` of its size, clipped to the photo -> (x0, y0, x1, y1) px (edges)."""
    h, w = insp.rgb.shape[:2]
    pts = [insp.annotation] + ([insp.detected] if insp.detected is not None else []) \
        + [f.landmarks_2d for f in insp.fits.values()]
    p = np.concatenate(pts)
    p = p[np.isfinite(p).all(axis=1)]
    (x0, y0), (x1, y1) = p.min(axis=0), p.max(axis=0)
    m = margin * max(x1 - x0, y1 - y0, 1.0)
    return (max(0, int(x0 - m)), max(0, int(y0 - m)), min(w, int(math.ceil(x1 + m))), min(h, int(math.ceil(y1 + m))))


def _number(v) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return math.nan
    return f


def _resolve_image(report_path: Path, summary: dict, rec: dict) -> Path:
    """The record's image: as written, else relative to the report folder, else in the dataset folder."""
    image = Path(rec["image"])
    if image.is_absolute() or image.exists():
        return image
    for base in (report_path.parent, Path(str(summary.get("dataset", "")))):
        cand = base / image
        if cand.exists():
            return cand
    root = Path(str(summary.get("dataset", "")))
    for suffix in IMAGE_SUFFIXES:
        cand = root / f"{rec['name']}{suffix}"
        if cand.exists():
            return cand
    return image
