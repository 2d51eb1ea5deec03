"""Benchmarks of the fit on annotated photos (Hong et al. 2020, Eq. 8-9 and Figure 17).

``run_evaluation(dataset_dir, ...)`` is what ``faceedit eval`` calls: read the dataset
(:mod:`.dataset`), detect/fit/score every image (:mod:`.runner`, :mod:`.metrics`, optionally
eos via :mod:`.eos_runner`) and write report.json / report.md / figure.png (:mod:`.report`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from faceedit.evaluation.dataset import Dataset, DatasetError, Sample, load_dataset
from faceedit.evaluation.eos_runner import EosFitter, EosUnavailableError, eos_available
from faceedit.evaluation.report import summarise, tables_markdown, write_report
from faceedit.evaluation.runner import DETECTOR, EOS, evaluate, evaluate_sample
from faceedit.fit.result import METHODS
from faceedit.landmarks.refine import DEFAULT_VARIANTS

DEFAULT_METHODS = METHODS

__all__ = [
    "DEFAULT_METHODS", "DETECTOR", "EOS", "Dataset", "DatasetError", "EosFitter", "EosUnavailableError",
    "EvaluationOutcome", "Sample", "eos_available", "evaluate", "evaluate_sample", "load_dataset",
    "run_evaluation", "summarise", "tables_markdown", "write_report",
]


@dataclass(frozen=True)
class EvaluationOutcome:
    """What :func:`run_evaluation` produced: the summary, the per-image records and the files written."""

    summary: dict
    records: list
    paths: dict


def run_evaluation(dataset_dir: str | Path, out_dir: str | Path, methods=DEFAULT_METHODS,
                   eos_model_dir: str | Path | None = None, convention: str | None = None,
                   limit: int | None = None, model=None, model_path: str | Path | None = None,
                   eos_iterations: int = 5, progress: bool = True,
                   variants: int = DEFAULT_VARIANTS, detector: str = "auto") -> EvaluationOutcome:
    """Evaluate ``methods`` (and eos when ``eos_model_dir`` is given) on a dataset folder.

    Every row is computed on dlib's single prediction and, when ``variants`` > 1, again on the
    refined landmarks (the mean of ``variants`` predictions, :mod:`faceedit.landmarks.refine`).

    ``model`` a loaded FaceModel, else it is loaded from ``model_path`` / the installed default
    (only when ``methods`` is not empty).  ``detector``: "auto" (HOG, then dlib's CNN detector as a
    fallback), "hog" or "cnn" (:func:`faceedit.landmarks.detect.detect_landmarks`).  Raises DatasetError, EosUnavailableError,
    ModelNotInstalledError, FitError (unknown method) before any image is processed.
    """
    from faceedit.errors import FitError
    from faceedit.landmarks.refine import check_variants

    variants = check_variants(variants)
    methods = tuple(methods)
    known = set(DEFAULT_METHODS)
    bad = [m for m in methods if m not in known]
    if bad:
        raise FitError(f"unknown fit method(s) {', '.join(bad)}; use {', '.join(DEFAULT_METHODS)}")
    dataset = load_dataset(dataset_dir, convention=convention, limit=limit)
    eos_fitter = EosFitter(eos_model_dir, num_iterations=eos_iterations) if eos_model_dir else None
    if methods and model is None:
        from faceedit.model import load_model

        model = load_model(model_path)
    records = evaluate(dataset, model, methods, eos_fitter, progress=progress, variants=variants,
                       detector=detector)
    extra = {"methods": list(methods), "detector": detector, "eos_model": str(eos_model_dir) if eos_model_dir else None,
             "eos_iterations": eos_iterations if eos_fitter else None}
    summary = summarise(records, dataset, methods, eos_fitter is not None, extra, variants=variants)
    paths = write_report(out_dir, summary, records)
    return EvaluationOutcome(summary, records, paths)
