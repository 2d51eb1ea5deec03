"""Write a fitted face: the mesh in model space, the result as JSON, an overlay on the photo."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from faceedit.errors import FaceEditError
from faceedit.fit.result import FitResult
from faceedit.io.atomic import atomic_write


def fitted_mesh(model, result: FitResult):
    """The fitted mesh in model space (cm) as a :class:`faceedit.io.meshes.ExportMesh`
    (all model triangles, one part, the model's UVs without texture)."""
    from faceedit.io.meshes import ExportMesh, MeshPart

    vertices = model.vertices(result.identity, result.expression).astype(np.float64)
    part = MeshPart("face", np.asarray(model.triangles, np.int64))
    return ExportMesh(vertices, [part])


def write_mesh(path: str | Path, model, result: FitResult) -> list[Path]:
    """Write the fitted mesh (.obj, .ply or .glb by suffix); returns the files written."""
    from faceedit.io.meshes import save_mesh

    return save_mesh(path, fitted_mesh(model, result))


def write_json(path: str | Path, data: dict) -> Path:
    """Write ``data`` as indented JSON atomically (``faceedit.io.atomic_write``)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_write(path, "w") as f:
            json.dump(data, f, indent=1, allow_nan=False)
    except OSError as exc:
        raise FaceEditError(f"cannot write {path}: {exc.strerror or exc}") from None
    return path


def overlay_layers(model, result: FitResult) -> dict[str, np.ndarray]:
    """What the fit overlay draws, in image px: ``targets`` (68,2) input landmarks, ``fitted``
    (68,2) projected fitted landmarks, ``hull`` (H,2) and ``contacts`` (17,2) of the last
    adaptive round (empty (0,2) otherwise), ``contour`` (17,2) the fitted contour."""
    last = next((r for r in reversed(result.rounds) if r.hull.shape[0]), None)
    empty = np.zeros((0, 2))
    return {
        "targets": result.target_landmarks,
        "fitted": result.landmarks_2d,
        "hull": last.hull if last is not None else empty,
        "contacts": last.contact_points if last is not None else empty,
        "contour": result.landmarks_2d[:17],
    }


def draw_overlay(rgb: np.ndarray, model, result: FitResult) -> np.ndarray:
    """The photo (H,W,3) uint8 with the input landmarks (green), the fitted landmarks (red), the
    hull (cyan, closed) and the contact points (yellow rings) joined to their targets
    -> a new (H,W,3) uint8 array.  Markers scale with the face (``overlay.marker_size``)."""
    from faceedit.render import overlay as ov

    lay = overlay_layers(model, result)
    canvas = np.array(rgb, dtype=np.uint8, copy=True)
    if canvas.ndim == 2:
        canvas = np.repeat(canvas[..., None], 3, axis=2)
    canvas = np.ascontiguousarray(canvas)
    size = ov.marker_size(ov.face_size(lay["targets"]))
    r, width = size.radius, size.line_width
    if lay["hull"].shape[0] >= 2:
        ov.draw_polyline(canvas, lay["hull"], (0, 220, 255), width, closed=True)
    n = lay["contacts"].shape[0]
    if n:
        ov.draw_segments(canvas, lay["targets"][:n], lay["contacts"], (255, 220, 0), width)
        ov.draw_points(canvas, lay["contacts"], (255, 220, 0), r, filled=False, thickness=width)
    ov.draw_points(canvas, lay["targets"], (0, 230, 0), r)
    ov.draw_points(canvas, lay["fitted"], (255, 40, 40), 0.8 * r)
    return canvas
