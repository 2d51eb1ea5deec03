"""Face models: the linear ICT-FaceKit model, a multilinear (HOSVD) model, their compiled store."""

from faceedit.model.face_model import FaceModel, LinearBasis
from faceedit.model.store import load_model, save_model

__all__ = ["FaceModel", "LinearBasis", "load_model", "save_model"]
