"""The 3D view: the fitted mesh in a pyvistaqt QtInteractor, textured with the photo.

Actors are built once per model; a new shape or expression only overwrites the points and
normals arrays of the existing pyvista meshes in place (no actor is rebuilt).

- skin: face + head_neck triangles, split along UV seams (one texture coordinate per point),
  textured with the projected photo (tiles 0-1 side by side);
- interior: eyeballs, teeth, gums/tongue, mouth socket, coloured per vertex (hidden by default);
- landmark vertices: the fit's 68 correspondence vertices as points.
Camera: parallel projection (the fit's camera is weak perspective), reset to frontal or to the
photo's pose.

Start-up (issue 13): importing pyvista/pyvistaqt takes ~0.9 s (it imports matplotlib) and the
meshes ~0.3 s more, so the view is built *after* the window is shown.  The widget starts as a
placeholder; a background thread imports pyvista (``preload_pyvista``; the UI thread stays free
between its bytecodes) and prepares the meshes (``_prepare``: UV-seam split, interior decimation,
normal solver; numpy arrays only, no VTK object and no OpenGL); after the first paint a
``QTimer.singleShot`` chain waits for that thread without blocking the event loop, then
:meth:`MeshView.build` creates the VTK meshes, the plotter and the actors on the UI thread.  Until then every setter only records its state (shape, texture, colours, toggles,
camera), applied by ``build``; anything that needs the real view (``plotter``, ``skin``,
``screenshot()`` ...) builds it at once.

Latency (issue 8/9): a software-GL redraw holds the UI thread (and the interpreter lock) for
30-100 ms, so the editor does not redraw on every change.  :meth:`MeshView.update_later` marks the
scene changed and redraws at the end of the event-loop pass, coalescing every change made
meanwhile; while ``defer_while()`` is true (a result dock is computing: ``MainWindow.foreground_busy``)
the redraw waits, at most ``DEFER_MAX_MS``, so the result is shown first and the redraw does not
compete with its worker.  A Qt paint of the widget that is not a resize and comes while the scene
is unchanged (or a deferred redraw is due) shows the last frame again (``vtkRenderWindow.Frame``,
< 1 ms) instead of rendering the scene anew: window relayouts (the status bar's progress bar, the
docks) used to re-render it each time.  A paint within ``FRAME_AGAIN_MS`` of the last such one is not
answered: the buffer swap of ``Frame`` itself makes X and Qt send another paint (a loop of ~30 paints
a second that slowed the result docks' worker down 1.5-2x).  ``current`` says whether what is shown
is the scene.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import shiboken6
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from faceedit.gui.workers import Deferred
from faceedit.render.texture import unweld_uv

BACKGROUND = (0.18, 0.19, 0.22)
INTERIOR_KEEP = 0.4  # share of the mouth interior triangles drawn (teeth, gums, socket)
SKIN_COLOR = (0.85, 0.72, 0.64)


_preload: threading.Thread | None = None
_first_build_logged = False
_preload_lock = threading.Lock()


def preload_pyvista() -> threading.Thread:
    """Import pyvista, pyvistaqt (and what building the view imports: VTK's interaction modules,
    scipy.sparse) in a background thread, once per process -> the thread."""
    global _preload
    with _preload_lock:
        if _preload is None:
            def work():
                try:
                    import pyvista  # noqa: F401
                    import pyvistaqt  # noqa: F401
                    import scipy.sparse  # noqa: F401
                    import vtkmodules.vtkInteractionWidgets  # noqa: F401
                    import vtkmodules.vtkViewsContext2D  # noqa: F401
                except Exception:  # noqa: BLE001 - build() imports again and reports it
                    pass

            _preload = threading.Thread(target=work, name="faceedit-import-pyvista", daemon=True)
            _preload.start()
        return _preload


#: what only exists once the view is built (asking for one builds it)
_BUILT = frozenset({"plotter", "skin", "interior", "landmarks", "skin_actor", "interior_actor",
                    "landmark_actor", "_skin_vid", "_int_vid", "_skin_uv_ids", "_int_tris", "_pv",
                    "_normals", "_skin_tris", "_all_tris"})

_INTERACTOR = None


def _interactor_class():
    """pyvistaqt's QtInteractor whose paint shows the last frame again when the scene did not change
    (see the module docstring; the view decides: :meth:`MeshView._paint_reuses_frame`)."""
    global _INTERACTOR
    if _INTERACTOR is None:
        from pyvistaqt import QtInteractor

        class _Interactor(QtInteractor):
            mesh_view = None

            def paintEvent(self, ev):  # noqa: N802 - Qt API
                view = self.mesh_view
                if view is not None and view._paint_reuses_frame():
                    view._show_last_frame()
                    return
                if view is not None:
                    view._flush_vertices()
                super().paintEvent(ev)
                if view is not None:
                    view._drawn()

        _INTERACTOR = _Interactor
    return _INTERACTOR


class MeshView(QWidget):
    """``set_vertices(V (N,3))`` updates every actor; ``set_texture(ProjectedTexture|None)``.
    Built after the first paint (see the module docstring); ``built`` says whether it is.
    Setters given ``render=False`` leave the redraw to :meth:`update_later` or :meth:`render`;
    ``renders`` counts the redraws (not the paints that show the last frame again)."""

    rendered = Signal()   # the scene was drawn by render() (not a paint showing the last frame)

    DEFER_MAX_MS = 1000.0  # a deferred redraw waits at most this long for ``defer_while`` (a safety net: during a
    #                        slider drag with the Result dock computing, the 3D view redraws about once a second)
    DEFER_POLL_MS = 8     # how often a deferred redraw looks again

    def __init__(self, model, skin_triangles: np.ndarray, interior_triangles: np.ndarray,
                 parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model
        self._skin_rows = skin_triangles
        self._interior_rows = interior_triangles
        self.built = False
        self.renders = 0
        self._vertices = np.asarray(model.neutral, np.float32)
        self._vertices_pending = False  # set_vertices(later=True) recorded vertices the actors do not have yet
        self._lm_ids = np.asarray(model.landmark_vertices, np.int64).copy()
        self._face_ids = np.flatnonzero(model.vertex_masks["face"])
        self._texture_image = None
        self._interior_colors = None
        self._textured = True
        self._flags = {"smooth": True, "wireframe": False, "landmarks": False, "interior": True}
        self._camera: tuple = ("frontal",)
        self._build_scheduled = False
        self._stale = True
        self._drawn_size = None
        self._framed_at = 0.0
        self._later = Deferred(self._render_due, None, self.DEFER_MAX_MS, self.DEFER_POLL_MS, self)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self._placeholder = _Placeholder(self._schedule_build)
        layout.addWidget(self._placeholder)
        self._prep = threading.Thread(target=self._prepare_in_background, name="faceedit-3d-view", daemon=True)
        self._prep.start()

    def __getattr__(self, name):
        if name in _BUILT and not self.__dict__.get("built", True) and not self.__dict__.get("_building"):
            self.build()
            return getattr(self, name)
        raise AttributeError(f"'{type(self).__name__}' object has no attribute '{name}'")

    def _schedule_build(self) -> None:
        """After the first paint: build once pyvista is imported, polling from the event loop."""
        if self._build_scheduled or self.built:
            return
        self._build_scheduled = True

        def step():
            # the window may have closed (and Qt deleted this widget) before pyvista was imported
            if not shiboken6.isValid(self) or self.built:
                return
            if self._prep.is_alive():
                QTimer.singleShot(10, step)
            else:
                self.build()

        QTimer.singleShot(0, step)

    def build(self) -> None:
        """Create the plotter and the actors now (imports pyvista if the preload has not), then apply
        the state recorded meanwhile and draw."""
        if self.built:
            return
        import time

        from faceedit.startup_log import STARTUP

        t = time.perf_counter()
        self._building = True
        try:
            self._build()
        finally:
            self._building = False
        self.built = True
        self.layout().removeWidget(self._placeholder)
        self._placeholder.deleteLater()
        self._placeholder = None
        self.plotter.interactor.show()
        self.set_vertices(self._vertices, render=False)
        if self._interior_colors is not None:
            self.set_interior_colors(self._interior_colors)
        self.set_texture(self._texture_image, render=False)
        self._apply_flags()
        if self._camera[0] == "frontal":
            self.reset_camera_frontal(render=False)
        else:
            self.reset_camera_to_pose(self._camera[1], render=False)
        self.render()
        global _first_build_logged
        if not _first_build_logged:
            _first_build_logged = True
            STARTUP.step("3D view built (plotter and actors; pyvista and the meshes prepared in the background)",
                         time.perf_counter() - t)

    def _prepare_in_background(self) -> None:
        """The prepare thread: pyvista imported, then the meshes (no OpenGL, no widget)."""
        preload_pyvista().join()
        try:
            self._prepare()
        except Exception as exc:  # noqa: BLE001 - build() prepares again and raises it there
            self._prepare_error = exc

    def _prepare(self) -> None:
        """The meshes' arrays (skin split along the UV seams, decimated interior, landmark points)
        and the normal solver: numpy only, no VTK object (VTK's objects are made on the UI thread,
        :meth:`_make_meshes`), no OpenGL context, no widget."""
        model = self.model
        skin_triangles, interior_triangles = self._skin_rows, self._interior_rows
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
        arrays = {"skin": (neutral[vid].copy(), faces, uv)}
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
        arrays["interior"] = (neutral[used].copy(), faces)
        self._mesh_arrays = arrays
        self._all_tris = np.concatenate([self._skin_tris, self._int_tris])
        self._normals = _NormalSolver(self._all_tris, model.n_vertices)
        self._prepared = True

    def _make_meshes(self, pv) -> None:
        """The pyvista meshes from :meth:`_prepare`'s arrays (UI thread: VTK objects are made on one
        thread only)."""
        points, faces, uv = self._mesh_arrays["skin"]
        self.skin = pv.PolyData(points, faces)
        self.skin.active_texture_coordinates = uv
        self.skin.point_data["Normals"] = np.zeros((len(points), 3), np.float32)
        self.skin.point_data.active_normals_name = "Normals"
        points, faces = self._mesh_arrays["interior"]
        self.interior = pv.PolyData(points, faces)
        self.interior.point_data["Normals"] = np.zeros((len(points), 3), np.float32)
        self.interior.point_data.active_normals_name = "Normals"
        self.interior.point_data["RGB"] = np.full((len(points), 3), 200, np.uint8)
        self.landmarks = pv.PolyData(self._vertices[self._lm_ids].copy())

    def _build(self) -> None:
        """The plotter and the actors (UI thread; the meshes from ``_prepare``)."""
        import pyvista as pv
        if self._prep.is_alive():
            self._prep.join()
        if not self.__dict__.get("_prepared"):
            self._prepare()
        self._make_meshes(pv)
        self._pv = pv
        # auto_update off: we render when something changed, never on a timer
        self.plotter = _interactor_class()(self, auto_update=False, multi_samples=1)
        self.plotter.mesh_view = self
        self.plotter.set_background(BACKGROUND)
        self.layout().addWidget(self.plotter.interactor)
        self.plotter.enable_parallel_projection()
        # two lights that follow the camera, Gouraud shading: a software GL renders this fast
        self.plotter.remove_all_lights()
        self.plotter.add_light(pv.Light(light_type="headlight", intensity=0.62))
        self.plotter.add_light(pv.Light(position=(-1.0, 1.0, 1.0), light_type="camera light", intensity=0.42))
        self._texture = None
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

    def _apply_flags(self) -> None:
        f = self._flags
        for a in (self.skin_actor, self.interior_actor):
            a.prop.interpolation = "gouraud" if f["smooth"] else "flat"
            a.prop.show_edges = f["wireframe"]
            a.prop.edge_color = (0.1, 0.1, 0.1)
        self.landmark_actor.visibility = f["landmarks"]
        self.set_interior_visible(f["interior"], render=False)

    # -- data ----------------------------------------------------------------------------
    def set_vertices(self, vertices: np.ndarray, render: bool = True, later: bool = False) -> None:
        """Move every actor to the mesh ``vertices`` (N,3) cm (in place; normals recomputed).
        ``later``: only record them (the array, not a copy: changed in place after this call, the
        actors take what it holds then); the actors move at the next redraw (:meth:`update_later`,
        :meth:`render` or a paint), so a slider move does its 3D work (normals, ~8 ms) after the
        result docks have started, not before."""
        v = np.asarray(vertices, np.float32)
        self._stale = True
        if not self.built or later:
            self._vertices = v
            self._vertices_pending = self.built
            return
        self._vertices_pending = False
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

    def _flush_vertices(self) -> None:
        """Apply vertices recorded by ``set_vertices(later=True)`` (before a redraw)."""
        if self._vertices_pending and self.built:
            self.set_vertices(self._vertices, render=False)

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
        self._stale = True
        if not self.built:
            return
        self.landmarks.points[:] = self._vertices[self._lm_ids]
        self.landmarks.Modified()

    def set_texture(self, image: np.ndarray | None, render: bool = True) -> None:
        """The skin texture (H, W, 3) uint8 (tiles 0-1 side by side), or None for plain skin colour."""
        self._texture_image = image
        self._stale = True
        if not self.built:
            return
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
        self._interior_colors = colors
        self._stale = True
        if not self.built:
            return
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
        self._stale = True
        if self.built:
            self._apply_texture()
            self.render()

    def _set_flag(self, key: str, on: bool) -> None:
        self._flags[key] = bool(on)
        self._stale = True
        if self.built:
            self._apply_flags()
            self.render()

    def set_smooth(self, on: bool) -> None:
        self._set_flag("smooth", on)

    def set_wireframe(self, on: bool) -> None:
        self._set_flag("wireframe", on)

    def set_landmarks_visible(self, on: bool) -> None:
        self._set_flag("landmarks", on)

    def set_interior_visible(self, on: bool, render: bool = True) -> None:
        self._flags["interior"] = bool(on)
        self._stale = True
        if not self.built:
            return
        self.interior_actor.visibility = bool(on)
        if on and getattr(self, "_interior_stale", None) is not None:
            self._update_interior(*self._interior_stale)
        if render:
            self.render()

    # -- camera -----------------------------------------------------------------------------
    def _frame(self) -> tuple[np.ndarray, float]:
        pts = self._vertices[self._face_ids]
        lo, hi = pts.min(0), pts.max(0)
        return (lo + hi) / 2.0, float(np.linalg.norm(hi - lo))

    def reset_camera_frontal(self, render: bool = True) -> None:
        """Look at the face from the front (+z), y up."""
        self._camera = ("frontal",)
        self._look(np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), render)

    def reset_camera_to_pose(self, rotation: np.ndarray, render: bool = True) -> None:
        """Look at the mesh as the photo's camera did: ``rotation`` (3,3) the fit's R."""
        r = np.asarray(rotation, np.float64)
        self._camera = ("pose", r.copy())
        self._look(r.T @ np.array([0.0, 0.0, 1.0]), r.T @ np.array([0.0, 1.0, 0.0]), render)

    def _look(self, direction: np.ndarray, up: np.ndarray, render: bool) -> None:
        self._stale = True
        if not self.built:
            return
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
        """Draw now (synchronously; nothing before the view is built)."""
        if not self.built:
            return
        self._later.cancel()
        self._flush_vertices()
        self.renders += 1
        self.plotter._render()
        self._drawn()
        self.rendered.emit()

    def update_later(self) -> None:
        """Redraw at the end of this event-loop pass (one redraw for every change made until then),
        later while ``defer_while()`` is true (at most ``DEFER_MAX_MS`` after this call)."""
        self._stale = True
        if self.built:
            self._later.request()

    def _render_due(self) -> None:
        if self._stale and shiboken6.isValid(self):
            self.render()

    @property
    def defer_while(self):
        """() -> bool: while true, :meth:`update_later`'s redraw waits (at most DEFER_MAX_MS)."""
        return self._later.wait_while

    @defer_while.setter
    def defer_while(self, fn) -> None:
        self._later.wait_while = fn

    @property
    def redraw_pending(self) -> bool:
        """An :meth:`update_later` redraw is due."""
        return self._later.pending

    @property
    def current(self) -> bool:
        """What the view shows is the scene as set (no change waits for a redraw)."""
        return not self.built or not self._stale

    def _drawn(self) -> None:
        """The scene was rendered (by :meth:`render` or a paint)."""
        self._stale = False
        self._drawn_size = tuple(self.plotter.render_window.GetSize())

    #: a paint this soon after the last frame was shown again is not answered: showing it
    #: (``Frame``, a buffer swap) makes X and Qt send another paint, ~30 a second otherwise
    FRAME_AGAIN_MS = 150.0

    def _show_last_frame(self) -> None:
        now = time.perf_counter()
        if (now - self._framed_at) * 1000.0 < self.FRAME_AGAIN_MS:
            return
        self._framed_at = now
        self.plotter.render_window.Frame()

    def _paint_reuses_frame(self) -> bool:
        """A paint shows the last frame again: the window was drawn at this size and the scene did
        not change since, or it changed and a deferred redraw is due (it draws it)."""
        if self._drawn_size is None or tuple(self.plotter.render_window.GetSize()) != self._drawn_size:
            return False
        return not self._stale or self._later.pending

    def screenshot(self) -> np.ndarray:
        """What the view shows -> (H, W, 3) uint8."""
        self.render()
        return np.asarray(self.plotter.screenshot(return_img=True))[:, :, :3].copy()

    def close_plotter(self) -> None:
        self._later.cancel()
        if not self.built:
            return
        try:
            self.plotter.close()
        except Exception:  # noqa: BLE001 - shutting down
            pass


class _Placeholder(QLabel):
    """What the 3D view shows until it is built; its first paint starts the build."""

    def __init__(self, painted) -> None:
        super().__init__("Preparing the 3D view…")
        self.setAlignment(Qt.AlignCenter)
        self.setObjectName("mesh-view-placeholder")
        r, g, b = (int(c * 255) for c in BACKGROUND)
        self.setStyleSheet(f"background: rgb({r}, {g}, {b}); color: #bbb;")
        self._painted = painted

    def paintEvent(self, event) -> None:
        super().paintEvent(event)
        self._painted()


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

    tris = np.asarray(triangles, np.int64)
    if keep >= 1.0 or len(tris) < 1000:
        return tris
    used, inv = np.unique(tris, return_inverse=True)
    pts = np.asarray(vertices, np.float64)[used]
    poly = pv.PolyData(pts, np.hstack([np.full((len(tris), 1), 3), inv.reshape(-1, 3)]).ravel())
    dec = poly.decimate_pro(1.0 - keep, preserve_topology=True)
    if dec.n_cells == 0:
        return tris
    # which original point each kept point is: exact matches (a KD-tree would import scipy.spatial,
    # ~0.1-0.3 s of the start)
    kept = np.asarray(dec.points, np.float64)
    both = np.concatenate([pts, kept])
    _, first, inverse = np.unique(both, axis=0, return_index=True, return_inverse=True)
    idx = first[inverse.ravel()[len(pts):]]
    if (idx >= len(pts)).any():  # not a subset after all: draw everything
        return tris
    faces = np.asarray(dec.faces).reshape(-1, 4)[:, 1:]
    return used[idx[faces]]
