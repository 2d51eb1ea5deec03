"""File > Export of the fit itself: the mesh (OBJ, PLY, GLB with morph targets), the landmarks
(.pts / .json) and the photo with its overlays; registered as File > Export actions
(``gui/panels.register_action`` with menu "Export"), so the main window only builds the menu.
The result docks add their own image exports beside these (``gui/image_dock.add_export_action``).

Every write is atomic; a failure is reported through the window's dialogs and writes nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtGui import QImage
from PySide6.QtWidgets import QFileDialog

from faceedit.errors import FaceEditError
from faceedit.gui.panels import ActionSpec, register_action

MESH_FILTERS = {"Wavefront OBJ with texture (*.obj)": ".obj", "PLY with vertex colours (*.ply)": ".ply",
                "glTF binary (*.glb)": ".glb"}
OVERLAY_SUFFIXES = (".png", ".jpg", ".jpeg")


def qimage_rgb(img: QImage) -> np.ndarray:
    """A QImage -> (H, W, 3) uint8 RGB copy."""
    img = img.convertToFormat(QImage.Format_RGB888)
    w, h = img.width(), img.height()
    return np.array(img.constBits(), np.uint8).reshape(h, img.bytesPerLine())[:, : 3 * w].reshape(h, w, 3).copy()


def _stem(window) -> str:
    s = window.controller.session
    return Path(s.image_path).stem if s.image_path else "face"


def _ask(window, title: str, name: str, filters: str) -> tuple[str, str]:
    return QFileDialog.getSaveFileName(window, title, str(window.last_dir() / name), filters)


# -- mesh -------------------------------------------------------------------------------------------
def export_mesh_dialog(window) -> None:
    path, chosen = _ask(window, "Export mesh", f"{_stem(window)}.obj", ";;".join(MESH_FILTERS))
    if path:
        if not Path(path).suffix and chosen in MESH_FILTERS:
            path += MESH_FILTERS[chosen]
        export_mesh_to(window, path)


def export_mesh(window):
    """The mesh as shown -> ExportMesh (``faceedit.fit.export.fitted_mesh``: the skin textured,
    the eyes and mouth interior coloured — always, also when the 3D view hides them, so an
    opened mouth in a viewer is never a hole — the expression shapes as the GLB's morph targets)."""
    from faceedit.fit.export import fitted_mesh

    ctrl = window.controller
    s = ctrl.session
    tex = ctrl.texture
    texture = None if tex is None else (tex.texture, tex.interior_colors)
    return fitted_mesh(window.model, s.fit, texture=texture, expression=s.expression())


def export_mesh_to(window, path: str | Path) -> list[Path]:
    """Write :func:`export_mesh` to ``path`` (its format from the suffix) -> the files written
    ([] after an error, which the window's dialogs report)."""
    from faceedit.io.meshes import save_mesh

    try:
        written = save_mesh(path, export_mesh(window))
    except (FaceEditError, OSError) as exc:
        window.dialogs.exception(exc, "export the mesh")
        return []
    window.status_label.setText("Exported " + ", ".join(p.name for p in written))
    return written


# -- landmarks --------------------------------------------------------------------------------------
def export_landmarks_dialog(window) -> None:
    path, _ = _ask(window, "Export landmarks", f"{_stem(window)}.pts",
                   "300-W landmarks (*.pts);;FaceEdit landmarks (*.json)")
    if path:
        export_landmarks_to(window, path)


def export_landmarks_to(window, path: str | Path) -> Path | None:
    """The current 68 landmarks to ``path`` (.pts, or FaceEdit .json) -> the path, None after an error."""
    from faceedit.io.landmark_files import write_landmarks

    s = window.controller.session
    try:
        h, w = s.image.shape[:2]
        out = write_landmarks(path, s.landmarks, image_path=s.image_path, image_size=(w, h),
                              source="faceedit editor")
    except (FaceEditError, OSError) as exc:
        window.dialogs.exception(exc, "export the landmarks")
        return None
    window.status_label.setText(f"Exported {out}")
    return out


# -- the photo with its overlays ----------------------------------------------------------------------
def export_overlay_dialog(window) -> None:
    path, _ = _ask(window, "Export overlay image", f"{_stem(window)}_overlay.png", "PNG image (*.png);;JPEG image (*.jpg)")
    if path:
        export_overlay_to(window, path)


def export_overlay_to(window, path: str | Path) -> Path | None:
    """The photo with the visible overlays, at the photo's resolution (atomic write; another
    suffix than .png/.jpg becomes .png) -> the path, None after an error."""
    from faceedit.io.images import save_image

    path = Path(path)
    if path.suffix.lower() not in OVERLAY_SUFFIXES:
        path = path.with_suffix(".png")
    try:
        written = save_image(path, qimage_rgb(window.photo_view.render_overlay_image()))
    except (FaceEditError, OSError) as exc:
        window.dialogs.exception(exc, "export the overlay image")
        return None
    window.status_label.setText(f"Exported {written}")
    return written


register_action(ActionSpec("export_mesh", "Export", "&Mesh (OBJ, PLY, GLB)…", export_mesh_dialog, "Ctrl+E", 10))
register_action(ActionSpec("export_landmarks", "Export", "&Landmarks (.pts)…", export_landmarks_dialog, None, 20))
register_action(ActionSpec("export_overlay", "Export", "&Overlay Image…", export_overlay_dialog, None, 30))

__all__ = ["MESH_FILTERS", "export_landmarks_to", "export_mesh", "export_mesh_to", "export_overlay_to", "qimage_rgb"]
