"""One photo of a batch, in whatever process runs it (the main one, a pool worker, a Dask worker).

The model is loaded once per process (``_model``), not per photo.  ``process_job`` never raises
for a bad photo: it returns the photo's record with ``status`` "failed" and the reason.  Every
output is written atomically and the record last (:mod:`faceedit.batch.records`), so a photo
killed half-way has no record and is redone by the next run."""

from __future__ import annotations

import os
import resource
import socket
import time
import traceback
from pathlib import Path

import numpy as np

from faceedit.batch.operations import OPERATIONS, BatchOptions, PhotoWork, output_paths
from faceedit.batch.records import write_record
from faceedit.errors import FaceEditError

_MODELS: dict[str | None, object] = {}
#: how many times this process loaded a model (the results table shows it: 1 per worker)
_LOADS = 0


def _model(path: str | None):
    global _LOADS
    if path not in _MODELS:
        from faceedit.fit import prepare
        from faceedit.model import load_model

        model = load_model(path) if path else load_model()
        prepare(model)
        _MODELS[path] = model
        _LOADS += 1
    return _MODELS[path]


def init_worker(model_path: str | None) -> None:
    """A pool worker's start: Ctrl+C is the parent's to handle (it lets running photos finish),
    and the model is loaded before the first photo."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _model(model_path)


def process_job(job: dict, options: dict, out: str) -> dict:
    """Run the batch's operations on one job (``Job.to_dict()``), write its outputs under ``out``
    and its record; returns the record (``{"row": ..., "outputs": ..., "key": ...}``)."""
    opts = BatchOptions.from_dict(options)
    t0 = time.perf_counter()
    row: dict = {"path": job["rel"], "status": "ok", "reason": ""}
    warnings: list[str] = []
    files: list[Path] = []
    try:
        model = _model(opts.model)
        row.update(_run(job, opts, Path(out), model, row, warnings))
        files = output_paths(Path(out), job["rel"], opts)
    except FaceEditError as exc:
        row.update(status="failed", reason=str(exc))
    except Exception as exc:  # a bug, not the photo's fault: recorded, the batch goes on
        row.update(status="error", reason=f"{type(exc).__name__}: {exc} "
                                          f"({traceback.extract_tb(exc.__traceback__)[-1].name})")
    row["warnings"] = " | ".join(warnings)
    row["total_ms"] = 1000 * (time.perf_counter() - t0)
    row["rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    row["model_loads"] = _LOADS
    return write_record(Path(out), job["rel"], row, files if row["status"] == "ok" else [], opts.key())


def _run(job: dict, opts: BatchOptions, out: Path, model, row: dict, warnings: list[str]) -> dict:
    from faceedit.fit import fit_face
    from faceedit.landmarks.photo import read_photo_landmarks

    t = time.perf_counter()
    landmarks_file = Path(job["landmarks"]) if job["landmarks"] and opts.landmarks == "auto" else None
    read = read_photo_landmarks(Path(job["photo"]), landmarks_file, opts.variants, opts.detector)
    warnings.extend(read.warnings)
    cols: dict = {"landmarks_source": f"detected ({read.detector})" if read.detected else str(landmarks_file),
                  "load_ms": 1000 * (time.perf_counter() - t)}
    fit = None
    if any(OPERATIONS[name].needs_fit for name, _ in opts.operations):
        fit = fit_face(model, read.landmarks, method=opts.method)
        p = fit.pose
        cols.update(yaw=p.yaw, pitch=p.pitch, roll=p.roll, scale=p.scale,
                    mean_residual_px=float(np.mean(fit.residuals)), max_residual_px=float(np.max(fit.residuals)),
                    energy=float(fit.energy), rounds=len(fit.rounds), fit_ms=float(fit.fit_ms))
    work = PhotoWork(job["photo"], read.rgb, read.landmarks, cols["landmarks_source"], model, fit)
    stem = out / Path(job["rel"]).with_suffix("")
    stem.parent.mkdir(parents=True, exist_ok=True)
    for name, arg in opts.operations:
        extra = OPERATIONS[name].write(work, stem, opts, arg)
        warnings.extend(extra.pop("warnings", []))
        cols.update(extra)
    return cols
