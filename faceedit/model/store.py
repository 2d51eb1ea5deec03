"""The compiled face model: one uncompressed ``.npz`` of float32 arrays in the
user's data folder, so a start-up loads it in a fraction of a second.

Layout: one array per ``FaceModel`` array field, ``mask_<name>`` per vertex mask,
``cache_<name>`` per start-up cache array, and ``meta``, the UTF-8 bytes of a JSON object
``{"format": "faceedit-model", "version": 2, "name", "source", "expression_names", "masks",
"created", "faceedit_version", "caches"}``.

Start-up caches (version 2): arrays derived from the model that the fitter and the texture
projection would otherwise compute at every start (``faceedit.precompute`` builds and checks
them; this module only stores them).  ``meta["caches"]`` is null or the JSON object describing
them (their own version and parameters); ``load_model`` puts them, unread by the model, in
``model._cache[CACHES_KEY] = (caches_meta, {name: array})``.  Version 1 files (no caches) still
load; the caches are then computed at start-up, as before.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from faceedit.errors import ModelError, ModelNotInstalledError, one_line
from faceedit.io.atomic import atomic_write
from faceedit.model.face_model import FaceModel
from faceedit.paths import MODEL_ENV, compiled_model_path

FORMAT = "faceedit-model"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
#: where ``load_model`` leaves the stored start-up caches: ``model._cache[CACHES_KEY] = (meta, arrays)``
CACHES_KEY = "store.caches"
_CACHE_PREFIX = "cache_"
#: ``model._cache[PATH_KEY]``: the file ``load_model`` read the model from
PATH_KEY = "store.path"
_ARRAYS = (
    "neutral", "identity_basis", "expression_basis", "triangles", "uv_coords", "triangle_uvs",
    "landmark_vertices", "jawline_right", "jawline_left", "jawline_right_extended",
    "jawline_left_extended", "symmetry",
)
_READ_ERRORS = (OSError, ValueError, KeyError, TypeError, AttributeError, zipfile.BadZipFile, EOFError)


def save_model(model: FaceModel, path: str | Path, caches: tuple[dict, dict] | None = None) -> Path:
    """Write ``model`` to ``path`` atomically (temporary file in the same folder, then rename).

    ``caches``: ``(meta, {name: array})`` start-up caches to store with it (JSON-safe ``meta``;
    see ``faceedit.precompute.build_caches``)."""
    from faceedit import __version__

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "name": model.name,
        "source": model.source,
        "expression_names": list(model.expression_names),
        "masks": sorted(model.vertex_masks),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "faceedit_version": __version__,
        "caches": None,
    }
    arrays = {k: getattr(model, k) for k in _ARRAYS}
    arrays.update({"mask_" + k: v for k, v in model.vertex_masks.items()})
    if caches is not None:
        cache_meta, cache_arrays = caches
        meta["caches"] = dict(cache_meta, arrays=sorted(cache_arrays))
        arrays.update({_CACHE_PREFIX + k: np.asarray(v) for k, v in cache_arrays.items()})
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    with atomic_write(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def _not_installed(path: Path) -> ModelNotInstalledError:
    return ModelNotInstalledError(
        f"no face model installed at {path}. Install one with "
        "`faceedit model install` (downloads ICT-FaceKit) or "
        "`faceedit model install PATH_TO/ict-facekit(.zip|.tar.xz|folder)` "
        f"(or set {MODEL_ENV} to a compiled model)."
    )


def _damaged(path: Path, why: object) -> ModelError:
    return ModelError(f"the face model file {path} is damaged ({one_line(why)}); "
                      "install it again with `faceedit model install`")


def _read_meta(z, path: Path) -> dict:
    """The checked ``meta`` object of an open npz."""
    meta = json.loads(bytes(z["meta"]).decode("utf-8"))
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ModelError(f"{path} is not a FaceEdit model file")
    if meta.get("version") not in READABLE_VERSIONS:
        raise ModelError(
            f"{path} is a model file of format version {meta.get('version')}, this FaceEdit reads "
            f"versions {', '.join(map(str, READABLE_VERSIONS))}: install the model again with `faceedit model install`"
        )
    names, masks = meta.get("expression_names"), meta.get("masks")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise _damaged(path, "expression names missing")
    if not isinstance(masks, list) or not all(isinstance(n, str) for n in masks):
        raise _damaged(path, "mask names missing")
    return meta


def load_model(path: str | Path | None = None) -> FaceModel:
    """Load a compiled model (default: ``compiled_model_path()``) -> FaceModel.

    Raises ModelNotInstalledError when there is none, ModelError when it is damaged.
    """
    path = Path(path) if path is not None else compiled_model_path()
    if not path.exists():
        raise _not_installed(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = _read_meta(z, path)
            arrays = {k: z[k] for k in _ARRAYS}
            masks = {k: z["mask_" + k] for k in meta["masks"]}
            caches = _read_caches(z, meta)
    except ModelError:
        raise
    except (*_READ_ERRORS, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise _damaged(path, exc) from exc
    model = FaceModel(
        expression_names=tuple(meta["expression_names"]),
        vertex_masks=masks,
        name=str(meta.get("name", "")),
        source=str(meta.get("source", "")),
        **arrays,
    )
    _check_consistent(model, path)
    if caches is not None:
        model._cache[CACHES_KEY] = caches
    model._cache[PATH_KEY] = path
    return model


def _read_caches(z, meta: dict) -> tuple[dict, dict] | None:
    """The stored start-up caches ``(meta, arrays)``, or None (version 1, none stored, or listed
    arrays missing: the caches are then computed, so a damaged cache never stops a start)."""
    cmeta = meta.get("caches")
    if not isinstance(cmeta, dict) or not isinstance(cmeta.get("arrays"), list):
        return None
    names = cmeta["arrays"]
    if not all(isinstance(n, str) and _CACHE_PREFIX + n in z.files for n in names):
        return None
    return cmeta, {n: z[_CACHE_PREFIX + n] for n in names}


def _check_consistent(model: FaceModel, path: Path) -> None:
    n = model.n_vertices
    problems = []
    if model.neutral.ndim != 2 or model.neutral.shape[1:] != (3,):
        problems.append("the neutral mesh is not (N,3)")
    if model.identity_basis.shape[1:] != (n, 3) or model.expression_basis.shape[1:] != (n, 3):
        problems.append("basis shapes do not match the neutral mesh")
    if len(model.expression_names) != model.n_expression:
        problems.append("expression names and shapes differ in number")
    if model.triangles.ndim != 2 or model.triangles.shape[1:] != (3,) or model.triangle_uvs.shape != model.triangles.shape:
        problems.append("triangle arrays have the wrong shape")
    index_arrays = (model.triangles, model.landmark_vertices, model.symmetry, model.jawline_right, model.jawline_left,
                    model.jawline_right_extended, model.jawline_left_extended)
    if any(a.size and (a.min() < 0 or a.max() >= n) for a in index_arrays):
        problems.append("vertex indices out of range")
    if model.triangle_uvs.size and model.triangle_uvs.max() >= len(model.uv_coords):
        problems.append("texture coordinate indices out of range")
    if model.landmark_vertices.shape != (68,):
        problems.append("there are not 68 landmark vertices")
    if model.symmetry.shape != (n,) or any(m.shape != (n,) or m.dtype != bool for m in model.vertex_masks.values()):
        problems.append("per-vertex arrays have the wrong length")
    if problems:
        raise ModelError(f"the face model file {path} is inconsistent ({'; '.join(problems)}); install it again")


@dataclass(frozen=True)
class ModelInfo:
    """What a compiled model file holds (``faceedit model info``)."""

    path: Path
    size_bytes: int
    name: str
    source: str
    format_version: int
    created: str
    faceedit_version: str
    n_vertices: int
    n_triangles: int
    n_identity: int
    n_expression: int
    n_landmarks: int
    masks: tuple[str, ...]
    caches: str = "none"

    def lines(self) -> list[str]:
        """Human-readable ``label: value`` lines."""
        return [
            f"path:            {self.path}",
            f"size:            {self.size_bytes / 1e6:.1f} MB",
            f"name:            {self.name}",
            f"source:          {self.source or '(unknown)'}",
            f"format:          {FORMAT} version {self.format_version}",
            f"installed:       {self.created or '(unknown)'}"
            + (f" by FaceEdit {self.faceedit_version}" if self.faceedit_version else ""),
            f"vertices:        {self.n_vertices}",
            f"triangles:       {self.n_triangles}",
            f"identity modes:  {self.n_identity}",
            f"expressions:     {self.n_expression}",
            f"landmarks:       {self.n_landmarks}",
            f"vertex masks:    {', '.join(self.masks)}",
            f"start-up caches: {self.caches}",
        ]


def model_info(path: str | Path | None = None) -> ModelInfo:
    """Describe the compiled model at ``path`` (default ``compiled_model_path()``) -> ModelInfo.

    Loads and checks the whole file, so a damaged one raises ModelError;
    ModelNotInstalledError when there is none.
    """
    path = Path(path) if path is not None else compiled_model_path()
    model = load_model(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = _read_meta(z, path)
    except ModelError:
        raise
    except (*_READ_ERRORS, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise _damaged(path, exc) from exc
    return ModelInfo(
        path=path.resolve(),
        size_bytes=path.stat().st_size,
        name=model.name,
        source=model.source,
        format_version=int(meta["version"]),
        created=str(meta.get("created", "")),
        faceedit_version=str(meta.get("faceedit_version", "")),
        n_vertices=model.n_vertices,
        n_triangles=model.n_triangles,
        n_identity=model.n_identity,
        n_expression=model.n_expression,
        n_landmarks=int(model.landmark_vertices.shape[0]),
        masks=tuple(sorted(model.vertex_masks)),
        caches=_describe_caches(meta),
    )


def _describe_caches(meta: dict) -> str:
    c = meta.get("caches")
    if not isinstance(c, dict):
        return "none (computed at each start; `faceedit model install` again stores them)"
    return f"version {c.get('version')}: {', '.join(c.get('arrays', []))}"
