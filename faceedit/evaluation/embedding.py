"""Face identity embeddings with dlib's face-recognition ResNet, on dlib's aligned face chips.

No Qt.  The models come with ``face_recognition_models`` (already a dependency for the 68-point
landmarks): ``shape_predictor_5_face_landmarks.dat`` (eye corners and nose base, which
``dlib.get_face_chip`` aligns on) and ``dlib_face_recognition_resnet_model_v1.dat`` (a 128-d
descriptor; two photos of one person are usually closer than 0.6 in Euclidean distance).

Pipeline of :meth:`FaceEmbedder.descriptor`: a face box ``(x0, y0, x1, y1)`` px (pixel edges, the
detector's convention, as in :mod:`faceedit.landmarks.detect`) -> 5 points -> an aligned
``CHIP_SIZE`` x ``CHIP_SIZE`` RGB chip (``padding`` = the margin around the face as a fraction of
its size; dlib's recognition model was trained with 0.25) -> the descriptor ``(128,) float64``.
One descriptor costs about 0.2-0.5 s on this project's 2-core machine; the chip and the 5 points
take under 2 ms.
"""

from __future__ import annotations

import threading

import numpy as np

from faceedit.errors import ModelError

#: side (px) of the aligned chip the ResNet sees (the size it was trained on)
CHIP_SIZE = 150
#: default margin of the chip around the face, as a fraction of the face size (dlib's default)
CHIP_PADDING = 0.25
#: length of a descriptor
DESCRIPTOR_SIZE = 128
#: dlib's decision threshold: two descriptors closer than this are usually the same person
SAME_PERSON_DISTANCE = 0.6

_lock = threading.Lock()
_models: tuple | None = None


def load_recognition_models():
    """``(shape_predictor_5, face_recognition_resnet)``, loaded on first call and cached per
    process.  Raises ModelError when dlib or the model files are missing."""
    global _models
    with _lock:
        if _models is None:
            try:
                import dlib
                import face_recognition_models as frm
            except ImportError as exc:
                raise ModelError(f"face recognition needs dlib and face-recognition-models ({exc}); "
                                 "install them with `pip install dlib-bin face-recognition-models`") from None
            paths = (frm.pose_predictor_five_point_model_location(), frm.face_recognition_model_location())
            try:
                _models = (dlib.shape_predictor(paths[0]), dlib.face_recognition_model_v1(paths[1]))
            except RuntimeError as exc:
                raise ModelError(f"the face recognition models {paths[0]} / {paths[1]} cannot be loaded "
                                 f"({exc}); reinstall face-recognition-models") from None
        return _models


def _rect(box):
    import dlib

    x0, y0, x1, y1 = (float(v) for v in box)
    if not all(np.isfinite([x0, y0, x1, y1])) or x1 - x0 < 2 or y1 - y0 < 2:
        raise ValueError(f"a face box is four finite numbers (x0, y0, x1, y1) with x1 > x0, y1 > y0, got {box!r}")
    # dlib rectangles are inclusive pixel indices; the box has pixel edges
    return dlib.rectangle(int(round(x0)), int(round(y0)), int(round(x1)) - 1, int(round(y1)) - 1)


def five_points(rgb: np.ndarray, box) -> np.ndarray:
    """dlib's 5 alignment points in ``box`` of ``rgb`` ``(H, W, 3) uint8`` -> ``(5, 2) float64`` px
    (outer and inner corner of one eye, of the other, the base of the nose)."""
    shape = load_recognition_models()[0](np.ascontiguousarray(rgb), _rect(box))
    return np.array([(shape.part(i).x, shape.part(i).y) for i in range(shape.num_parts)], np.float64)


def face_chip(rgb: np.ndarray, box, padding: float = CHIP_PADDING) -> np.ndarray:
    """The aligned face chip ``(CHIP_SIZE, CHIP_SIZE, 3) uint8`` of the face in ``box``
    (``dlib.get_face_chip`` on the 5-point shape: eyes level, face at a fixed size)."""
    import dlib

    img = np.ascontiguousarray(rgb)
    shape = load_recognition_models()[0](img, _rect(box))
    return np.asarray(dlib.get_face_chip(img, shape, size=CHIP_SIZE, padding=float(padding)))


def chip_descriptor(chip: np.ndarray) -> np.ndarray:
    """The ResNet descriptor ``(128,) float64`` of an aligned chip ``(CHIP_SIZE, CHIP_SIZE, 3) uint8``."""
    c = np.ascontiguousarray(chip, dtype=np.uint8)
    if c.shape != (CHIP_SIZE, CHIP_SIZE, 3):
        raise ValueError(f"expected a ({CHIP_SIZE}, {CHIP_SIZE}, 3) uint8 chip, got {c.shape}")
    return np.asarray(load_recognition_models()[1].compute_face_descriptor(c), np.float64)


def face_descriptor(rgb: np.ndarray, box, padding: float = CHIP_PADDING) -> np.ndarray:
    """:func:`chip_descriptor` of :func:`face_chip`: the identity descriptor ``(128,) float64``
    of the face in ``box`` ``(x0, y0, x1, y1)`` px of ``rgb`` ``(H, W, 3) uint8``."""
    return chip_descriptor(face_chip(rgb, box, padding))
