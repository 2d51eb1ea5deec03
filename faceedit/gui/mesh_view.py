"""The 3D view: the fitted mesh in a pyvistaqt QtInteractor, textured with the photo.

Actors are built once per model; a new shape or expression only overwrites the points and
normals arrays of the existing pyvista meshes in place (no actor is rebuilt).

- skin: face + head_neck triangles, split along UV seams (one texture coordinate per point),
  textured with the projected photo (tiles 0-1 side by side);
- interior: eyeballs, teeth, gums/tongue, mouth socket, coloured per vertex (hidden by default);
- landmark vertices: the fit's 68 correspondence vertices as points.
Camera: parallel projection (the fit's camera is weak perspective), reset to frontal or to the
photo's pose.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtWidgets import QVBoxLayout, QWidget

from faceedit.render.texture import unweld_uv

BACKGROUND = (0.18, 0.19, 0.22)
INTERIOR_KEEP = 0.4  # share of the mouth interior triangles drawn (teeth, gums, socket)
SKIN_COLOR = (0.85, 0.72, 0.64)


class MeshView(QWidget):
    """``set_vertices(V (N,3))`` updates every actor; ``set_texture(ProjectedTexture|None)``."""

    def __init__(self, model, skin_triangles: np.ndarray, interior_triangles: np.ndarray,
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        import pyvista as pv
        from pyvistaqt import QtInteractor

        self.model = model
        self._pv = pv
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        # auto_update off: we render when something changed, never on a timer
        self.plotter = QtInteractor(self, auto_update=False, multi_samples=1)
        self.plotter.set_background(BACKGROUND)
        layout.addWidget(self.plotter.interactor)
        self.plotter.enable_parallel_projection()
        # two lights that follow the camera, Gouraud shading: a software GL renders this fast
        self.plotter.remove_all_lights()
        self.plotter.add_light(pv.Light(light_type="headlight", intensity=0.62))
        self.plotter.add_light(pv.Light(position=(-1.0, 1.0, 1.0), light_type="camera light", intensity=0.42))
        tris = model.triangles
        # skin, split along the UV seams
        self._skin_tris = tris[skin_triangles]
        vid, uvid, new_tris = unweld_uv(self._skin_tris, model.triangle_uvs[skin_triangles])
        self._skin_vid = vid
        uv = np.asarray(model.uv_coords, np.float64)[uvid].copy()
        uv[:, 0] /= 2.0  # tiles 0 and 1 side by side (see controller.texture_layout)
        self._skin_uv_ids = uvid
        faces = np.hstack([np.full((len(new_tris), 1), 3, np.int64), new_tris]).ravel()
        neutral = np.asarray(model.neutral, np.float32)
        self.skin = pv.PolyData(neutral[vid].copy(), faces)
        self.skin.active_texture_coordinates = uv
        self.skin.point_data["Normals"] = np.zeros((len(vid), 3), np.float32)
        self.skin.point_data.active_normals_name = "Normals"
        # interior, welded (per-vertex colours), decimated: it is mostly hidden behind the skin
        # and a software OpenGL pays per triangle
        inner = tris[interior_triangles]
        eyes = np.zeros(model.n_vertices, bool)
        for name in ("eyeball_left", "eyeball_right"):
            eyes |= model.vertex_masks.get(name, np.zeros(model.n_vertices, bool))
        is_eye = eyes[inner].all(1)
        self._int_tris = np.concatenate([  # the eyes stay detailed: their colours show the iris
            inner[is_eye], decimate_keeping_vertices(inner[~is_eye], neutral, INTERIOR_KEEP)])
        used, inv = np.unique(self._int_tris, return_inverse=True)
        self._int_vid = used
        faces = np.hstack([np.full((len(self._int_tris), 1), 3, np.int64), inv.reshape(-1, 3)]).ravel()
        self.interior = pv.PolyData(neutral[used].copy(), faces)
        self.interior.point_data["Normals"] = np.zeros((len(used), 3), np.float32)
        self.interior.point_data.active_normals_name = "Normals"
        self.interior.point_data["RGB"] = np.full((len(used), 3), 200, np.uint8)
        # landmark vertices
        self._lm_ids = np.asarray(model.landmark_vertices, np.int64).copy()
        self.landmarks = pv.PolyData(neutral[self._lm_ids].copy())
        self._face_ids = np.flatnonzero(model.vertex_masks["face"])
        self._all_tris = np.concatenate([self._skin_tris, self._int_tris])
        self._normals = _NormalSolver(self._all_tris, model.n_vertices)
        self._texture = None
        self._textured = True
        self.skin_actor = self.plotter.add_mesh(self.skin, color=SKIN_COLOR, smooth_shading=False,
                                                name="skin", reset_camera=False)
        self.skin_actor.prop.interpolation = "gouraud"
        self.interior_actor = self.plotter.add_mesh(self.interior, scalars="RGB", rgb=True, smooth_shading=False,
                                                    name="interior", reset_camera=False)
        self.interior_actor.prop.interpolation = "gouraud"
        self.interior_actor.visibility = True
        self.landmark_actor = self.plotter.add_mesh(self.landmarks, color=(1.0, 0.25, 0.2), point_size=7,
                                                    render_points_as_spheres=True, name="landmarks",
                                                    reset_camera=False)
        self.landmark_actor.visibility = False
        self.renders = 0
        self.set_vertices(neutral, render=False)
        self.reset_camera_frontal(render=False)

    # -- data ----------------------------------------------------------------------------
    def set_vertices(self, vertices: np.ndarray, render: bool = True) -> None:
        """Move every actor to the mesh ``vertices`` (N,3) cm (in place; normals recomputed)."""
        v = np.asarray(vertices, np.float32)
        normals = self._normals(v)
        self.skin.points[:] = v[self._skin_vid]
        self.skin.point_data["Normals"][:] = normals[self._skin_vid]
        self.skin.Modified()
        if self.interior_actor.visibility:
            self._update_interior(v, normals)
        else:
            self._interior_stale = (v, normals)
        self.landmarks.points[:] = v[self._lm_ids]
        self.landmarks.Modified()
        self._vertices = v
        if render:
            self.render()

    def _update_interior(self, v: np.ndarray, normals: np.ndarray) -> None:
        self.interior.points[:] = v[self._int_vid]
        self.interior.point_data["Normals"][:] = normals[self._int_vid]
        self.interior.Modified()
        self._interior_stale = None

    def set_landmark_vertices(self, ids: np.ndarray) -> None:
        """Which model vertices (68,) the landmark markers sit on (the fit's correspondences)."""
        ids = np.asarray(ids, np.int64).ravel()
        if ids.shape == self._lm_ids.shape and np.array_equal(ids, self._lm_ids):
            return
        self._lm_ids = ids.copy()
        self.landmarks.points[:] = self._vertices[self._lm_ids]
        self.landmarks.Modified()

    def set_texture(self, image: np.ndarray | None, render: bool = True) -> None:
        """The skin texture (H, W, 3) uint8 (tiles 0-1 side by side), or None for plain skin colour."""
        if image is None:
            self._texture = None
        else:
            self._texture = self._pv.Texture(np.ascontiguousarray(image))
            self._texture.interpolate = True
        self._apply_texture()
        if render:
            self.render()

    def set_interior_colors(self, colors: np.ndarray | None) -> None:
        """Per-vertex colours (N,3) uint8 of the whole model; the interior actor uses its vertices."""
        if colors is None:
            self.interior.point_data["RGB"][:] = 200
        else:
            self.interior.point_data["RGB"][:] = np.asarray(colors, np.uint8)[self._int_vid]
        self.interior.Modified()

    def _apply_texture(self) -> None:
        if self._textured and self._texture is not None:
            self.skin_actor.texture = self._texture
            self.skin_actor.prop.color = (1.0, 1.0, 1.0)
        else:
            self.skin_actor.texture = None
            self.skin_actor.prop.color = SKIN_COLOR

    # -- display toggles -----------------------------------------------------------------
    def set_textured(self, on: bool) -> None:
        self._textured = bool(on)
        self._apply_texture()
        self.render()

    def set_smooth(self, on: bool) -> None:
        for a in (self.skin_actor, self.interior_actor):
            a.prop.interpolation = "gouraud" if on else "flat"
        self.render()

    def set_wireframe(self, on: bool) -> None:
        for a in (self.skin_actor, self.interior_actor):
            a.prop.show_edges = bool(on)
            a.prop.edge_color = (0.1, 0.1, 0.1)
        self.render()

    def set_landmarks_visible(self, on: bool) -> None:
        self.landmark_actor.visibility = bool(on)
        self.render()

    def set_interior_visible(self, on: bool) -> None:
        self.interior_actor.visibility = bool(on)
        if on and getattr(self, "_interior_stale", None) is not None:
            self._update_interior(*self._interior_stale)
        self.render()

    # -- camera -----------------------------------------------------------------------------
    def _frame(self) -> tuple[np.ndarray, float]:
        pts = self._vertices[self._face_ids]
        lo, hi = pts.min(0), pts.max(0)
        return (lo + hi) / 2.0, float(np.linalg.norm(hi - lo))

    def reset_camera_frontal(self, render: bool = True) -> None:
        """Look at the face from the front (+z), y up."""
        self._look(np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), render)

    def reset_camera_to_pose(self, rotation: np.ndarray, render: bool = True) -> None:
        """Look at the mesh as the photo's camera did: ``rotation`` (3,3) the fit's R."""
        r = np.asarray(rotation, np.float64)
        self._look(r.T @ np.array([0.0, 0.0, 1.0]), r.T @ np.array([0.0, 1.0, 0.0]), render)

    def _look(self, direction: np.ndarray, up: np.ndarray, render: bool) -> None:
        center, size = self._frame()
        cam = self.plotter.camera
        cam.focal_point = tuple(center)
        cam.position = tuple(center + direction * size * 3.0)
        cam.up = tuple(up)
        cam.parallel_scale = size * 0.45
        self.plotter.reset_camera_clipping_range()
        if render:
            self.render()

    # -- output -----------------------------------------------------------------------------
    def render(self) -> None:
        """Draw now (synchronously)."""
        self.renders += 1
        self.plotter._render()

    def screenshot(self) -> np.ndarray:
        """What the view shows -> (H, W, 3) uint8."""
        self.render()
        return np.asarray(self.plotter.screenshot(return_img=True))[:, :, :3].copy()

    def close_plotter(self) -> None:
        try:
            self.plotter.close()
        except Exception:  # noqa: BLE001 - shutting down
            pass


class _NormalSolver:
    """Area-weighted unit vertex normals of a fixed triangle set, as one sparse product
    (vertex x triangle incidence) per update: ``solver(vertices (N,3)) -> (N,3) float32``."""

    def __init__(self, triangles: np.ndarray, n_vertices: int) -> None:
        from scipy import sparse

        t = np.asarray(triangles, np.int64)
        rows = t.ravel()
        cols = np.repeat(np.arange(len(t)), 3)
        self.tris = t
        self.incidence = sparse.csr_matrix((np.ones(rows.size, np.float32), (rows, cols)),
                                           shape=(n_vertices, len(t)))

    def __call__(self, v: np.ndarray) -> np.ndarray:
        t = self.tris
        a = v[t[:, 0]]
        fn = np.cross(v[t[:, 1]] - a, v[t[:, 2]] - a)
        n = np.asarray(self.incidence @ fn, np.float32)
        length = np.sqrt((n * n).sum(1))
        empty = length < 1e-12
        n[empty] = (0.0, 0.0, 1.0)
        length[empty] = 1.0
        n /= length[:, None]
        return n


def decimate_keeping_vertices(triangles: np.ndarray, vertices: np.ndarray, keep: float) -> np.ndarray:
    """Fewer triangles (about ``keep`` of ``triangles`` (F,3)) over a subset of the same vertex ids
    (vtkDecimatePro collapses edges onto existing points, so every kept point is an original
    vertex and the result still deforms with the model).  Returns (F',3) model vertex ids."""
    import pyvista as pv
    from scipy.spatial import cKDTree

    tris = np.asarray(triangles, np.int64)
    if keep >= 1.0 or len(tris) < 1000:
        return tris
    used, inv = np.unique(tris, return_inverse=True)
    pts = np.asarray(vertices, np.float64)[used]
    poly = pv.PolyData(pts, np.hstack([np.full((len(tris), 1), 3), inv.reshape(-1, 3)]).ravel())
    dec = poly.decimate_pro(1.0 - keep, preserve_topology=True)
    if dec.n_cells == 0:
        return tris
    dist, idx = cKDTree(pts).query(np.asarray(dec.points))
    if dist.max() > 1e-6:  # not a subset after all: draw everything
        return tris
    faces = np.asarray(dec.faces).reshape(-1, 4)[:, 1:]
    return used[idx[faces]]
