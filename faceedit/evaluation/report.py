"""Summaries of an evaluation: report.json, report.md (Markdown tables) and figure.png.

Rows are "detector" (the dlib landmarks themselves), each FaceEdit method, and "eos", each
followed by the same row on refined landmarks ("detector refined", ...) when the evaluation
averaged several predictions (``variants`` > 1);
columns are the |yaw| bins of :data:`~faceedit.evaluation.metrics.YAW_BINS`, the overall
mean and the median fit time per image (ms; detection excluded; the detector row shows the
detection time).  Every error is the mean over the images of Eq. 8-9 (a fraction of the
annotation's outer-eye-corner distance).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from faceedit.evaluation import metrics
from faceedit.evaluation.dataset import Dataset
from faceedit.evaluation.runner import DETECTOR, EOS, refined_row
from faceedit.io.atomic import atomic_write

METRIC_TITLES = {
    "contour": "Contour error (iBUG 0-16 vs the fitted projected contour, Eq. 8-9)",
    "all68": "All 68 points (the fit's final correspondences)",
    "fixed68": "All 68 points vs the model's fixed semantic landmark vertices (3D convention)",
}
PRIMARY_METRIC = {"300w": "contour", "3d": "fixed68"}
# rows that average fewer points than the metric's title says (eos defines no vertex for iBUG
# 60 and 64, and no fixed vertex for the contour except the chin)
POINT_NOTES = {(EOS, "all68"): "66 pts", (EOS, "fixed68"): "50 mapped pts, no contour"}
POINT_NOTES.update({(refined_row(name), metric): note for (name, metric), note in list(POINT_NOTES.items())})
DETECTOR_ROWS = (DETECTOR, refined_row(DETECTOR))


def row_order(methods, has_eos: bool, refined: bool = False) -> list[str]:
    """Table rows: detector, the FaceEdit methods in the given order, eos; with ``refined``
    each followed by its row on refined landmarks."""
    plain = [DETECTOR, *methods, *([EOS] if has_eos else [])]
    return [r for name in plain for r in ((name, refined_row(name)) if refined else (name,))]


def row_label(name: str, variants: int | None = None) -> str:
    """The table label of a row: the detector rows say what they are."""
    if name == DETECTOR:
        return "detector (dlib)"
    if name == refined_row(DETECTOR):
        return f"detector refined (dlib, mean of {variants})" if variants else "detector refined (dlib)"
    return name


def _row(rec: dict, name: str) -> dict | None:
    row = rec.get("rows", {}).get(name)
    return row if row and "error" not in row else None


def summarise(records: list[dict], dataset: Dataset, methods, has_eos: bool, extra: dict | None = None,
              variants: int = 1) -> dict:
    """Aggregate per-image records (``runner.evaluate``) into per-row, per-bin means.

    Returns a JSON-safe dict: ``bins`` labels, ``bin_counts`` images per bin, ``rows`` ->
    {metric: {"bins": {label: {"mean", "n"}}, "overall": {"mean", "n"}}, "median_time_ms",
    "n_failed", "failures", and with poses "median_abs_yaw_error_deg" (+ per bin)}, and ``variants``
    (the predictions averaged for the refined rows; 1: no refined rows).
    """
    rows = row_order(methods, has_eos, variants > 1)
    evaluated = [r for r in records if "rows" in r]
    bin_counts = {lab: sum(1 for r in evaluated if r.get("yaw_bin") == lab) for lab in metrics.YAW_BIN_LABELS}
    out_rows = {}
    for name in rows:
        entry: dict = {}
        for metric in METRIC_TITLES:
            per_bin = {}
            for lab in metrics.YAW_BIN_LABELS:
                vals = [_row(r, name)[metric] for r in evaluated if r.get("yaw_bin") == lab and _row(r, name)]
                per_bin[lab] = {"mean": metrics.finite_mean(vals), "n": int(np.isfinite(np.asarray(vals, float)).sum())}
            vals = [_row(r, name)[metric] for r in evaluated if _row(r, name)]
            entry[metric] = {"bins": per_bin, "overall": {"mean": metrics.finite_mean(vals),
                                                          "n": int(np.isfinite(np.asarray(vals, float)).sum())}}
        times = [_row(r, name)["time_ms"] for r in evaluated if _row(r, name)]
        entry["median_time_ms"] = metrics.finite_median(times)
        failures = [{"name": r["name"], "error": r["rows"][name]["error"]}
                    for r in evaluated if name in r["rows"] and "error" in r["rows"][name]]
        entry["n_failed"] = len(failures)
        entry["failures"] = failures
        if name not in DETECTOR_ROWS:
            yaw_err = [(r.get("yaw_bin"), abs(_row(r, name)["yaw_error_deg"])) for r in evaluated
                       if _row(r, name) and "yaw_error_deg" in _row(r, name)]
            if yaw_err:
                entry["median_abs_yaw_error_deg"] = metrics.finite_median(e for _, e in yaw_err)
                entry["median_abs_yaw_error_deg_bins"] = {
                    lab: metrics.finite_median(e for b, e in yaw_err if b == lab) for lab in metrics.YAW_BIN_LABELS
                }
        out_rows[name] = entry
    yaw_sources: dict[str, int] = {}
    for r in evaluated:
        yaw_sources[r["yaw_source"]] = yaw_sources.get(r["yaw_source"], 0) + 1
    detect_sources: dict[str, int] = {}
    for r in evaluated:
        src = r["rows"][DETECTOR].get("source", "detector")
        detect_sources[src] = detect_sources.get(src, 0) + 1
    summary = {
        "dataset": str(dataset.root),
        "dataset_name": dataset.name,
        "convention": dataset.convention,
        "convention_source": dataset.convention_source,
        "primary_metric": PRIMARY_METRIC[dataset.convention],
        "n_images": len(records),
        "n_images_in_folder": dataset.n_total,
        "n_evaluated": len(evaluated),
        "detection_failures": [{"name": r["name"], "error": r["error"]} for r in records if "rows" not in r],
        "bins": list(metrics.YAW_BIN_LABELS),
        "bin_counts": bin_counts,
        "yaw_sources": yaw_sources,
        "detection_sources": detect_sources,
        "rows_order": rows,
        "rows": out_rows,
        "variants": int(variants),
    }
    if extra:
        summary.update(extra)
    return summary


def _fmt(cell: dict, bin_n: int) -> str:
    m, n = cell["mean"], cell["n"]
    if n == 0 or not math.isfinite(m):
        return "-"
    return f"{m:.4f}" if n == bin_n else f"{m:.4f} (n={n})"


def markdown_table(summary: dict, metric: str) -> str:
    """One Markdown table of ``metric`` (rows = detector/methods/eos, columns = yaw bins, overall, time)."""
    bins, counts = summary["bins"], summary["bin_counts"]
    with_yaw = any("median_abs_yaw_error_deg" in summary["rows"][r] for r in summary["rows_order"])
    head = ["method", *[f"\\|yaw\\| {b}° (n={counts[b]})" for b in bins], f"overall (n={summary['n_evaluated']})"]
    if with_yaw:
        head.append("median \\|yaw err\\| °")
    head.append("median fit ms")
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for name in summary["rows_order"]:
        row = summary["rows"][name]
        cells = [_fmt(row[metric]["bins"][b], counts[b]) for b in bins]
        cells.append(_fmt(row[metric]["overall"], summary["n_evaluated"]))
        if with_yaw:
            y = row.get("median_abs_yaw_error_deg")
            cells.append(f"{y:.1f}" if y is not None and math.isfinite(y) else "-")
        t = row["median_time_ms"]
        label = row_label(name, summary.get("variants"))
        if (name, metric) in POINT_NOTES:
            label += f" [{POINT_NOTES[(name, metric)]}]"
        tcell = f"{t:.1f}" if math.isfinite(t) else "-"
        if name in DETECTOR_ROWS:
            tcell += " (detection)"
        if row["n_failed"]:
            label += f" ({row['n_failed']} failed)"
        lines.append("| " + " | ".join([label, *cells, tcell]) + " |")
    return "\n".join(lines)


def tables_markdown(summary: dict) -> str:
    """All tables, the dataset's primary metric first, each under a heading."""
    primary = summary["primary_metric"]
    order = [primary, *[m for m in METRIC_TITLES if m != primary]]
    parts = []
    for i, metric in enumerate(order):
        tag = " (primary)" if i == 0 else ""
        parts.append(f"### {METRIC_TITLES[metric]}{tag}\n\n{markdown_table(summary, metric)}")
    return "\n\n".join(parts)


def report_markdown(summary: dict) -> str:
    """The whole report.md text."""
    notes = [
        f"# FaceEdit evaluation: {summary['dataset_name']}",
        "",
        f"- dataset: `{summary['dataset']}` ({summary['n_images']} of {summary['n_images_in_folder']} images; "
        f"{summary['n_evaluated']} evaluated, {len(summary['detection_failures'])} without a detected face)",
        f"- contour convention: **{summary['convention']}** (from {summary['convention_source']}); "
        f"primary metric: `{summary['primary_metric']}`",
        "- errors: mean over images of Eq. 8-9, the mean point distance divided by the annotation's "
        "outer-eye-corner distance (iBUG 36-45)",
        "- landmarks: dlib on the box of the annotated points; every fit uses the detected points ("
        + ", ".join(f"{v} by {k}" for k, v in summary.get("detection_sources", {}).items())
        + "; 'box' = no detected face matched the box, the shape predictor ran in the box itself)",
        *([f"- refined rows: the landmarks are the mean of {summary['variants']} shape-predictor runs in the "
           "same box (photo, mirrored photo, shifted and scaled boxes; faceedit.landmarks.refine); their "
           "detection time includes the single prediction's"] if summary.get("variants", 1) > 1 else []),
        "- yaw bins: " + ", ".join(f"{k}: {v} images" for k, v in summary["yaw_sources"].items())
        + " (the yaw of an image comes from pose.json if present, else the adaptive fit's yaw)",
        "- fit time: wall time of the fit call only (detection excluded)",
    ]
    if EOS in summary["rows"]:
        notes.append("- eos: eos-py with the Surrey Face Model, fit_shape_and_pose(num_iterations="
                     f"{summary.get('eos_iterations', 5)}); contour = eos's own contour correspondences at the "
                     "final pose; all68 uses the 66 points eos defines, fixed68 its 50 mapped vertices; "
                     "eos's yaw is negated to the AFLW2000-3D sign")
    return "\n".join(notes) + "\n\n" + tables_markdown(summary) + "\n"


def grouped_bars(ax, groups: list[str], series: dict[str, list[float]]) -> None:
    """Grouped bars on a matplotlib ``ax``: one group per label of ``groups`` (x ticks), one bar
    per entry of ``series`` {legend name: a value per group} in each group; None/NaN draw as 0."""
    width = 0.8 / max(len(series), 1)
    x = np.arange(len(groups))
    for i, (name, values) in enumerate(series.items()):
        vals = [v if v is not None and math.isfinite(v) else 0.0 for v in values]
        ax.bar(x + (i - (len(series) - 1) / 2) * width, vals, width, label=name)
    ax.set_xticks(x)
    ax.set_xticklabels(groups)


def plot_figure(summary: dict, path: Path, metric: str | None = None) -> None:
    """Error per yaw bin per row as grouped bars (like the paper's Figure 17) -> PNG at ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    metric = metric or summary["primary_metric"]
    bins = [b for b in summary["bins"] if summary["bin_counts"][b] > 0]
    rows = summary["rows_order"]
    fig = Figure(figsize=(8, 4.5), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    grouped_bars(ax, [f"{b}°\n(n={summary['bin_counts'][b]})" for b in bins],
                 {name: [summary["rows"][name][metric]["bins"][b]["mean"] for b in bins] for name in rows})
    ax.set_xlabel("|yaw|")
    ax.set_ylabel("normalised error (/ outer-eye distance)")
    ax.set_title(f"{summary['dataset_name']}: {metric} error per yaw bin")
    ax.legend(fontsize="small")
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    with atomic_write(path, "wb") as out:
        fig.savefig(out, format="png")


def json_safe(obj):
    """Replace non-finite floats with None and numpy scalars/arrays with Python values, recursively."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_report(out_dir: str | Path, summary: dict, records: list[dict]) -> dict[str, Path]:
    """Write report.json (summary + per-image records), report.md and figure.png into ``out_dir``,
    each atomically (an interrupted run leaves the previous report whole)."""
    out = Path(out_dir).expanduser()
    out.mkdir(parents=True, exist_ok=True)
    paths = {"json": out / "report.json", "markdown": out / "report.md", "figure": out / "figure.png"}
    text = json.dumps(json_safe({"summary": summary, "images": records}), indent=1, allow_nan=False)
    with atomic_write(paths["json"], "w", encoding="utf-8") as out:
        out.write(text)
    with atomic_write(paths["markdown"], "w", encoding="utf-8") as out:
        out.write(report_markdown(summary))
    plot_figure(summary, paths["figure"])
    return paths
