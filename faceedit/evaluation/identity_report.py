"""report.md, report.json and identity.png of ``faceedit eval-identity`` (:mod:`.identity`).

Tables: rows = conditions (probe as it is, frontalized, frontalized + neutral geometry), columns
= |yaw| bins and overall; cells on the *common* probes (embedded under every condition).  Every
file is written atomically.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

from faceedit.errors import FaceEditError
from faceedit.evaluation.embedding import CHIP_SIZE, SAME_PERSON_DISTANCE
from faceedit.evaluation.identity import CONDITION_TITLES
from faceedit.evaluation.report import grouped_bars, json_safe


class ReportWriteError(FaceEditError):
    """A report file could not be written."""


def _pct(v: float) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{100.0 * v:.1f}"


def _dist(v: float) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4f}"


def metric_table(summary: dict, key: str, fmt, n_key: str | None = None) -> str:
    """One Markdown table of the summary cell ``key`` (rows = conditions, columns = bins, overall;
    headers count the common probes); ``n_key`` adds that count of each cell to it."""
    bins = summary["bins"]
    head = ["condition", *[f"\\|yaw\\| {b}° (n={summary['rows'][summary['conditions'][0]]['bins'][b]['n_common']})"
                           for b in bins], f"overall (n={summary['n_common']})"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for c in summary["conditions"]:
        row = summary["rows"][c]
        cells = [row["bins"][b] for b in bins] + [row["overall"]]
        cells = [fmt(x[key]) + (f" (n={x[n_key]})" if n_key else "") for x in cells]
        lines.append("| " + " | ".join([CONDITION_TITLES[c], *cells]) + " |")
    return "\n".join(lines)


def failure_table(summary: dict) -> str:
    """Probes per condition: embedded, without a face, failed (per bin: no face + failed)."""
    bins = summary["bins"]
    head = ["condition", "embedded", "no face", "failed",
            *[f"lost at {b}° (of {summary['bin_counts'][b]})" for b in bins]]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for c in summary["conditions"]:
        o = summary["rows"][c]["overall"]
        lost = [summary["rows"][c]["bins"][b]["n_no_face"] + summary["rows"][c]["bins"][b]["n_failed"] for b in bins]
        lines.append("| " + " | ".join([CONDITION_TITLES[c], str(o["n_embedded"]), str(o["n_no_face"]),
                                         str(o["n_failed"]), *map(str, lost)]) + " |")
    return "\n".join(lines)


def summary_table(summary: dict) -> str:
    """One compact Markdown table: per condition and |yaw| bin, "rank-1 % / mean same-identity
    distance" on the common probes (n in the header)."""
    first = summary["conditions"][0]
    bins = [b for b in summary["bins"]]
    head = ["condition", *[f"{b}° (n={summary['rows'][first]['bins'][b]['n_common']})" for b in bins],
            f"overall (n={summary['n_common']})"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + ["---:"] * (len(head) - 1)) + "|"]
    for c in summary["conditions"]:
        row = summary["rows"][c]
        cells = [f"{_pct(x['rank1'])} / {_dist(x['mean_same_distance'])}"
                 for x in [row["bins"][b] for b in bins] + [row["overall"]]]
        lines.append("| " + " | ".join([CONDITION_TITLES[c], *cells]) + " |")
    return "\n".join(lines)


def tables_markdown(summary: dict) -> str:
    """The tables of report.md (rank-1, mean same-identity distance, closer than original, losses)."""
    parts = [
        "### Rank-1 (%) / mean same-identity distance, common probes\n\n" + summary_table(summary),
        "### Rank-1 identification (%), common probes\n\n" + metric_table(summary, "rank1", _pct),
        "### Mean same-identity distance (lower is better), common probes\n\n"
        + metric_table(summary, "mean_same_distance", _dist),
    ]
    if len(summary["conditions"]) > 1:
        parts.append("### Probes nearer their own gallery photo than as they are (%)\n\n"
                     + metric_table(summary, "closer_than_original", _pct))
    parts.append("### Rank-1 (%) on every probe each condition embedded\n\n"
                 + metric_table(summary, "rank1_embedded", _pct, n_key="n_embedded"))
    parts.append("### Probes without a face or failed\n\n" + failure_table(summary))
    return "\n\n".join(parts)


def report_markdown(summary: dict, rows: list[dict]) -> str:
    """The whole report.md text."""
    s = summary["settings"]
    lines = [
        f"# FaceEdit identity evaluation: {Path(summary['manifest']).name}",
        "",
        f"- manifest: `{summary['manifest']}`: {summary['n_identities']} identities, {summary['n_gallery']} gallery "
        f"photos ({len(summary['gallery_failures'])} without a face), {summary['n_probes']} probes; "
        f"{summary['n_common']} probes embedded under every condition (the common probes the tables use)",
        f"- recognizer: dlib face-recognition ResNet v1 (128-d) on dlib's aligned {CHIP_SIZE} px chips "
        f"(5-point alignment, padding {s['padding']:g}); Euclidean distance (dlib's same-person threshold "
        f"{SAME_PERSON_DISTANCE}); rank-1 = the nearest gallery photo is the same person",
        f"- frontalization: {s['size']} px, background `{s['background']}`"
        + (f" composited on grey {s['fill']}" if s["background"] == "none" else "")
        + f", fit method `{s['method']}`; the frontal image is searched by the same HOG detector",
        "- gallery: " + ("the gallery photos frontalized alike for each frontal condition (`--frontal-gallery`)"
                         if s.get("frontal_gallery") else "the gallery photos as they are (the paper's protocol)"),
        "- |yaw| bins: the manifest's yaw, else the fit's",
        f"- run: {summary['workers']} worker process(es), {summary['wall_s']:.0f} s wall, "
        f"{summary['n_cached']} embeddings from the cache; median ms per stage: "
        + ", ".join(f"{k} {v:.0f}" for k, v in summary["median_ms"].items()),
    ]
    if summary.get("n_unexpected_errors"):
        lines.append(f"- **{summary['n_unexpected_errors']} unexpected error(s)** (a bug in a step, not bad input): "
                     "see the failures below")
    lines += ["", tables_markdown(summary)]
    lost = [(r["path"], c, v["kind"], v["error"]) for r in rows for c, v in r["conditions"].items() if "error" in v]
    if lost or summary["gallery_failures"]:
        lines += ["", "### Failures (first 30)", ""]
        for g in summary["gallery_failures"][:30]:
            lines.append(f"- gallery `{g['path']}`: {g.get('kind')}: {g.get('error')}")
        for path, c, kind, err in lost[:30]:
            lines.append(f"- `{path}` ({c}): {kind}: {err}")
    return "\n".join(lines) + "\n"


def plot_identity(summary: dict) -> bytes:
    """Rank-1 and mean same-identity distance per |yaw| bin per condition (two panels) -> PNG bytes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    bins = [b for b in summary["bins"] if summary["bin_counts"][b] > 0]
    first = summary["conditions"][0]
    groups = [f"{b}°\n(n={summary['rows'][first]['bins'][b]['n_common']})" for b in bins]
    fig = Figure(figsize=(11, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    for k, (key, label, scale) in enumerate((("rank1", "rank-1 identification (%)", 100.0),
                                             ("mean_same_distance", "mean same-identity distance", 1.0))):
        ax = fig.add_subplot(1, 2, k + 1)
        grouped_bars(ax, groups, {CONDITION_TITLES[c]: [summary["rows"][c]["bins"][b][key] * scale for b in bins]
                                  for c in summary["conditions"]})
        ax.set_xlabel("|yaw|")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
        if k == 0:
            ax.legend(fontsize="small", loc="lower left")
    fig.suptitle(f"{Path(summary['manifest']).name}: dlib ResNet identity, common probes")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def write_identity_report(out_dir: str | Path, summary: dict, rows: list[dict], records: list[dict]) -> dict[str, Path]:
    """Write report.json (summary, per-probe rows, per-image warnings and times; no descriptors),
    report.md and identity.png into ``out_dir`` (atomically).  Raises ReportWriteError."""
    from faceedit.io.atomic import atomic_write

    out = Path(out_dir).expanduser()
    paths = {"json": out / "report.json", "markdown": out / "report.md", "figure": out / "identity.png"}
    images = [{"path": r["path"], "identity": r["identity"], "role": r["role"], "fit_yaw": r["fit_yaw"],
               "times_ms": r["times_ms"], "warnings": r["warnings"]} for r in records]
    payload = json.dumps(json_safe({"summary": summary, "probes": rows, "images": images}), indent=1, allow_nan=False)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with atomic_write(paths["json"], "w") as f:
            f.write(payload)
        with atomic_write(paths["markdown"], "w") as f:
            f.write(report_markdown(summary, rows))
        with atomic_write(paths["figure"], "wb") as f:
            f.write(plot_identity(summary))
    except OSError as exc:
        raise ReportWriteError(f"cannot write the report into {out}: {exc.strerror or exc}") from None
    return paths
