"""The operations a batch runs on each photo, one registry (``OPERATIONS``).

An operation names the files it writes for a photo (``outputs``) and writes them from a
:class:`PhotoWork` (the photo, its landmarks, the fit, the model), returning its timings.
``faceedit batch --do NAME[:ARG]`` picks them.  Expression synthesis (issue 9) is the entry
``synthesize[:PRESET]`` (default neutral: the photo neutralized)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from faceedit.errors import BatchError


@dataclass
class BatchOptions:
    """Everything a worker needs besides the photo (plain data: it travels to other processes).

    ``operations``: ``[(name, arg or None)]`` in the order they run; ``method``: the fit's contour
    method; ``variants``: landmark detection's predictions; ``landmarks``: "auto" (a given file
    when there is one) or "detect"; ``detector``: "auto", "hog" or "cnn" (``detect_landmarks``); ``size``/``background``/``neutral``: frontalization;
    ``mesh_format``: ".obj", ".ply" or ".glb"; ``model``: the compiled model's path (None = the
    installed one, ``$FACEEDIT_MODEL``)."""

    operations: list[tuple[str, str | None]]
    method: str = "adaptive"
    variants: int | None = None
    landmarks: str = "auto"
    detector: str = "auto"
    size: int = 512
    background: str = "none"
    neutral: bool = False
    mesh_format: str = ".obj"
    model: str | None = None

    def __post_init__(self) -> None:
        if self.variants is None:  # the detection default, spelled out (a rerun compares options)
            from faceedit.landmarks.refine import DEFAULT_VARIANTS

            self.variants = DEFAULT_VARIANTS

    def key(self) -> dict:
        """What the outputs depend on (a record made with other options is not reused)."""
        return {"operations": sorted([o[0], o[1] or ""] for o in self.operations), "method": self.method, "variants": self.variants,
                "landmarks": self.landmarks, "detector": self.detector, "size": self.size, "background": self.background,
                "neutral": self.neutral, "mesh_format": self.mesh_format}

    def to_dict(self) -> dict:
        return {**self.key(), "operations": [list(o) for o in self.operations], "model": self.model}

    @classmethod
    def from_dict(cls, d: dict) -> BatchOptions:
        return cls(**{**d, "operations": [tuple(o) for o in d["operations"]]})


@dataclass
class PhotoWork:
    """One photo in a worker: ``rgb (H,W,3) uint8``, ``landmarks (68,2) px``, ``fit``
    (a FitResult, or None when no operation needs one), ``model``, ``photo`` (its path)."""

    photo: str
    rgb: np.ndarray
    landmarks: np.ndarray
    landmarks_source: str
    model: object
    fit: object | None


@dataclass(frozen=True)
class Operation:
    name: str
    help: str
    needs_fit: bool
    #: (output stem, options, arg) -> the files it writes
    outputs: Callable[[Path, BatchOptions, str | None], list[Path]]
    #: (work, output stem, options, arg) -> {column: value} (its timings)
    write: Callable[[PhotoWork, Path, BatchOptions, str | None], dict]
    takes_arg: bool = False
    #: (arg) -> None, raises BatchError for an argument it cannot take (called when the operations are parsed)
    check_arg: Callable[[str | None], None] | None = None


def _fit_outputs(stem, options, arg):
    return [stem.with_name(stem.name + ".fit.json")]


def _write_fit(work, stem, options, arg):
    from faceedit.fit.export import write_json

    d = work.fit.to_dict()
    d["image"] = work.photo
    write_json(_fit_outputs(stem, options, arg)[0], d)
    return {}


def _landmarks_outputs(stem, options, arg):
    return [stem.with_name(stem.name + ".landmarks.pts")]


def _write_landmarks(work, stem, options, arg):
    from faceedit.io.landmark_files import write_landmarks

    write_landmarks(_landmarks_outputs(stem, options, arg)[0], work.landmarks)
    return {}


def _mesh_outputs(stem, options, arg):
    path = stem.with_name(stem.name + options.mesh_format)
    return [path, path.with_suffix(".mtl")] if options.mesh_format == ".obj" else [path]


def _write_mesh(work, stem, options, arg):
    from faceedit.fit.export import write_mesh

    t = time.perf_counter()
    write_mesh(_mesh_outputs(stem, options, arg)[0], work.model, work.fit)
    return {"mesh_ms": 1000 * (time.perf_counter() - t)}


def _frontal_outputs(stem, options, arg):
    suffix = ".png" if options.background == "none" else ".jpg"
    return [stem.with_name(stem.name + ".frontal" + suffix)]


def _write_frontal(work, stem, options, arg):
    from faceedit.io.images import save_image
    from faceedit.render.frontalize import frontalize

    t = time.perf_counter()
    result = frontalize(work.rgb, work.model, work.fit, neutral=options.neutral, size=options.size,
                        background=options.background)
    save_image(_frontal_outputs(stem, options, arg)[0], result.image)
    return {"frontalize_ms": 1000 * (time.perf_counter() - t), "filled_fraction": float(result.filled_fraction),
            "warnings": list(result.warnings)}


def _synth_preset(arg):
    return arg or "neutral"


def _check_synth_arg(arg):
    from faceedit.errors import ExpressionError
    from faceedit.expression.presets import load_preset

    try:
        load_preset(_synth_preset(arg))
    except ExpressionError as exc:
        raise BatchError(f"--do synthesize:{arg}: {exc}") from None


def _synth_outputs(stem, options, arg):
    return [stem.with_name(f"{stem.name}.{_synth_preset(arg)}.png")]


def _write_synth(work, stem, options, arg):
    from faceedit.expression.presets import load_preset, weights_vector
    from faceedit.expression.synthesize import synthesize
    from faceedit.io.images import save_image

    t = time.perf_counter()
    weights = weights_vector(load_preset(_synth_preset(arg)).weights, work.model.expression_names)
    result = synthesize(work.rgb, work.model, work.fit, weights)
    save_image(_synth_outputs(stem, options, arg)[0], result.image)
    return {"synthesize_ms": 1000 * (time.perf_counter() - t), "warnings": list(result.warnings)}


#: every operation, in the order a photo's operations run
OPERATIONS: dict[str, Operation] = {op.name: op for op in (
    Operation("landmarks", "the 68 landmarks used (given or detected) as NAME.landmarks.pts", False,
              _landmarks_outputs, _write_landmarks),
    Operation("fit", "the fit (pose, identity, expression, residuals) as NAME.fit.json", True,
              _fit_outputs, _write_fit),
    Operation("mesh", "the fitted mesh in model space (cm) as NAME.obj (or --mesh-format)", True,
              _mesh_outputs, _write_mesh),
    Operation("frontalize", "the frontal face as NAME.frontal.png (.jpg with --background photo)", True,
              _frontal_outputs, _write_frontal),
    Operation("synthesize", "the photo with a preset's expression as NAME.PRESET.png (synthesize:PRESET, "
              "default neutral; see `faceedit presets`)", True, _synth_outputs, _write_synth, takes_arg=True,
              check_arg=_check_synth_arg),
)}


def parse_operations(text: str) -> list[tuple[str, str | None]]:
    """``"fit,frontalize"`` -> ``[("fit", None), ("frontalize", None)]`` in registry order;
    ``NAME:ARG`` for operations that take an argument.  BatchError for an unknown or repeated name."""
    chosen: dict[str, str | None] = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        name, _, arg = part.partition(":")
        name = name.strip().lower()
        if name not in OPERATIONS:
            raise BatchError(f"--do {text}: unknown operation {name!r}; choose from {', '.join(OPERATIONS)}")
        if name in chosen:
            raise BatchError(f"--do {text}: {name} is given twice")
        if arg and not OPERATIONS[name].takes_arg:
            raise BatchError(f"--do {text}: {name} takes no argument (':{arg}')")
        chosen[name] = arg or None
        if OPERATIONS[name].check_arg is not None:
            OPERATIONS[name].check_arg(chosen[name])
    if not chosen:
        raise BatchError("--do: name at least one operation: " + ", ".join(OPERATIONS))
    return [(name, chosen[name]) for name in OPERATIONS if name in chosen]


def output_paths(out: Path, rel: str, options: BatchOptions) -> list[Path]:
    """Every file a photo's operations write, under ``out`` mirroring ``rel`` (its suffix dropped)."""
    stem = out / Path(rel).with_suffix("")
    paths: list[Path] = []
    for name, arg in options.operations:
        paths.extend(OPERATIONS[name].outputs(stem, options, arg))
    return paths
