"""The compiled face model: one uncompressed ``.npz`` of float32 arrays in the
user's data folder, so a start-up loads it in a fraction of a second."""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from faceedit.errors import ModelError, ModelNotInstalledError
from faceedit.model.face_model import FaceModel
from faceedit.paths import MODEL_ENV, compiled_model_path

FORMAT = "faceedit-model"
FORMAT_VERSION = 1
_ARRAYS = (
    "neutral", "identity_basis", "expression_basis", "triangles", "uv_coords", "triangle_uvs",
    "landmark_vertices", "jawline_right", "jawline_left", "jawline_right_extended",
    "jawline_left_extended", "symmetry",
)


def save_model(model: FaceModel, path: str | Path) -> Path:
    """Write ``model`` to ``path`` atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "name": model.name,
        "source": model.source,
        "expression_names": list(model.expression_names),
        "masks": sorted(model.vertex_masks),
    }
    arrays = {k: getattr(model, k) for k in _ARRAYS}
    arrays.update({"mask_" + k: v for k, v in model.vertex_masks.items()})
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_model(path: str | Path | None = None) -> FaceModel:
    """Load a compiled model (default: ``compiled_model_path()``) -> FaceModel.

    Raises ModelNotInstalledError when there is none, ModelError when it is damaged.
    """
    path = Path(path) if path is not None else compiled_model_path()
    if not path.exists():
        raise ModelNotInstalledError(
            f"no face model installed at {path}. Install one with "
            "`faceedit model install PATH_TO/ict-facekit(.zip|.tar.xz|folder)` "
            f"(or set {MODEL_ENV} to a compiled model)."
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["meta"]).decode())
            if meta.get("format") != FORMAT:
                raise ModelError(f"{path} is not a FaceEdit model file")
            if meta.get("version") != FORMAT_VERSION:
                raise ModelError(
                    f"{path} is a model file of format version {meta.get('version')}, this FaceEdit reads "
                    f"version {FORMAT_VERSION}: install the model again with `faceedit model install`"
                )
            arrays = {k: z[k] for k in _ARRAYS}
            masks = {k: z["mask_" + k] for k in meta["masks"]}
    except ModelError:
        raise
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"the face model file {path} is damaged ({exc}); install it again with `faceedit model install`") from exc
    model = FaceModel(
        expression_names=tuple(meta["expression_names"]),
        vertex_masks=masks,
        name=meta.get("name", ""),
        source=meta.get("source", ""),
        **arrays,
    )
    _check_consistent(model, path)
    return model


def _check_consistent(model: FaceModel, path: Path) -> None:
    n = model.n_vertices
    problems = []
    if model.identity_basis.shape[1:] != (n, 3) or model.expression_basis.shape[1:] != (n, 3):
        problems.append("basis shapes do not match the neutral mesh")
    if len(model.expression_names) != model.n_expression:
        problems.append("expression names and shapes differ in number")
    if model.triangles.max(initial=0) >= n or model.landmark_vertices.max(initial=0) >= n:
        problems.append("vertex indices out of range")
    if model.symmetry.shape != (n,) or any(m.shape != (n,) for m in model.vertex_masks.values()):
        problems.append("per-vertex arrays have the wrong length")
    if problems:
        raise ModelError(f"the face model file {path} is inconsistent ({'; '.join(problems)}); install it again")
