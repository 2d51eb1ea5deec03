"""Face models: the linear ICT-FaceKit model, a multilinear (HOSVD) model, their compiled store.

``load_model`` and ``FaceModel`` are imported eagerly (numpy only, so that
``import faceedit.model`` stays cheap); the reader, installer and FACS table
are imported on first use.
"""

from faceedit.model.face_model import FaceModel, LinearBasis
from faceedit.model.store import ModelInfo, load_model, model_info, save_model

_LAZY = {
    "read_ict": "faceedit.model.ict",
    "install_model": "faceedit.model.install",
    "download_upstream": "faceedit.model.install",
    "InstallResult": "faceedit.model.install",
    "load_facs": "faceedit.model.facs",
    "FacsTable": "faceedit.model.facs",
    "symmetry_map": "faceedit.model.symmetry",
}

__all__ = ["FaceModel", "LinearBasis", "ModelInfo", "load_model", "model_info", "save_model", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'faceedit.model' has no attribute {name!r}")
