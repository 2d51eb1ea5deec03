"""A batch's bookkeeping under ``OUT/.faceedit-batch/``: one record per photo (its results row,
the SHA-256 of every output, the options they were made with), written atomically after the
outputs; the results table (CSV, and Parquet when pyarrow is installed) and the failure log.

A rerun reuses a photo only when its record says "ok", was made with the same options and
every output it lists is there with the same checksum (checked, not assumed); anything else
(no record: killed half-way; a changed, truncated or missing output; a failure) is redone."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from faceedit.errors import BatchError
from faceedit.io.atomic import atomic_write
from faceedit.io.digest import file_digest

STATE_DIR = ".faceedit-batch"
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
FAILURES_LOG = "failures.log"

#: the results table's columns, in order
COLUMNS = ("path", "status", "reason", "yaw", "pitch", "roll", "scale", "mean_residual_px", "max_residual_px",
           "energy", "rounds", "landmarks_source", "filled_fraction", "warnings", "load_ms", "fit_ms",
           "frontalize_ms", "mesh_ms", "synthesize_ms", "total_ms", "rss_mb", "model_loads", "worker")
#: columns that differ from run to run (timings, memory, which process); the rest is the result
RUN_COLUMNS = ("load_ms", "fit_ms", "frontalize_ms", "mesh_ms", "synthesize_ms", "total_ms", "rss_mb", "model_loads", "worker")


def record_path(out: Path, rel: str) -> Path:
    return out / STATE_DIR / "records" / (rel + ".json")


def write_record(out: Path, rel: str, row: dict, files: list[Path], key: dict) -> dict:
    """Write the photo's record (after its outputs) and return it."""
    record = {"row": row, "key": key, "outputs": {p.relative_to(out).as_posix(): file_digest(p) for p in files}}
    path = record_path(out, rel)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, "w") as f:
        json.dump(record, f, indent=1, allow_nan=True)
    return record


def complete_record(out: Path, rel: str, key: dict, expected: list[Path]) -> dict | None:
    """The photo's record when its outputs are complete (see the module doc), else None."""
    try:
        record = json.loads(record_path(out, rel).read_text(encoding="utf-8"))
        if record.get("key") != key or record["row"].get("status") != "ok":
            return None
        listed = record["outputs"]
        if sorted(listed) != sorted(p.relative_to(out).as_posix() for p in expected):
            return None
        for name, digest in listed.items():
            if file_digest(out / name) != digest:
                return None
        return record
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def remove_partial_files(out: Path) -> int:
    """Remove temporary files an interrupted atomic write left (``.NAME.XXXX.tmp``); returns how many."""
    n = 0
    for tmp in out.rglob(".*.tmp"):
        if tmp.is_file():
            tmp.unlink(missing_ok=True)
            n += 1
    return n


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def write_results(out: Path, rows: list[dict]) -> list[Path]:
    """The results table: ``OUT/results.csv`` (every column of ``COLUMNS``, one row per photo in
    source order) and ``OUT/results.parquet`` when pyarrow is installed; both atomic."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(row.get(c)) for c in COLUMNS])
    written = [out / RESULTS_CSV]
    _write_text(written[0], buf.getvalue())
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    table = pa.Table.from_pylist([{c: row.get(c) for c in COLUMNS} for row in rows])
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    with atomic_write(out / RESULTS_PARQUET) as f:
        f.write(sink.getvalue().to_pybytes())
    written.append(out / RESULTS_PARQUET)
    return written


def write_failures(out: Path, rows: list[dict]) -> Path:
    """``OUT/failures.log``: one line per failed photo, ``PATH<TAB>STATUS<TAB>REASON`` (empty when none failed)."""
    lines = [f"{r['path']}\t{r['status']}\t{' '.join(str(r.get('reason', '')).split())}\n"
             for r in rows if r.get("status") != "ok"]
    path = out / FAILURES_LOG
    _write_text(path, "".join(lines))
    return path


def read_results(path: Path) -> list[dict]:
    """The rows of a results CSV (all values as text)."""
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _write_text(path: Path, text: str) -> None:
    try:
        with atomic_write(path, "w") as f:
            f.write(text)
    except OSError as exc:
        raise BatchError(f"cannot write {path}: {exc.strerror or exc}") from None
