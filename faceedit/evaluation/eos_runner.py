"""Run the peer fitter eos (eos-py, Huber et al. 2016) beside FaceEdit, for benchmarks only.

eos fits the Surrey Face Model (SFM, 3448 vertices, 6 expression blendshapes) to 68 iBUG
landmarks with ``eos.fitting.fit_shape_and_pose``.  Its Python binding returns the mesh and
the camera but not the 2D-3D contour correspondences it used, so :func:`eos_contour`
re-derives them from the final mesh and camera exactly the way eos selects them in each
iteration (include/eos/fitting/{fitting,contour_correspondence,closest_edge_fitting}.hpp):

- the face side turned toward the camera (eos yaw >= 0: iBUG contour points 1-8, else 10-17,
  1-based): for each landmark, the model-contour vertex (``sfm_model_contours.json``) whose
  projection is nearest to the landmark;
- the chin (iBUG 9): the vertex the landmark mapper assigns to it;
- the side turned away: the visible occluding-boundary vertices of the mesh under the fitted
  rotation (edges whose two faces' normals differ in the sign of z, minus self-occluded
  vertices); for each landmark the one whose projection is nearest, if it lies within eos's
  edge-matching threshold (squared distance <= 180 * scale px^2, ``fitting.hpp`` passes
  180, ``closest_edge_fitting.hpp`` multiplies by the orthographic scale).  A landmark eos
  leaves unmatched (no occluding vertex that close, e.g. the far side of a frontal face,
  where the SFM mesh does not turn away) gets the nearest away-side model-contour vertex.

The projections of those vertices are "the eos fitted contour" compared with the annotation.

The model files are the user's (non-commercial licence): FaceEdit never ships or needs them.
"""

from __future__ import annotations

import json
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from faceedit.errors import FaceEditError

N_LANDMARKS = 68
EDGE_DISTANCE_THRESHOLD = 180.0  # fitting.hpp: find_occluding_edge_correspondences(..., 180.0f)
EOS_FILES = {
    "model": "sfm_shape_3448.bin",
    "blendshapes": "expression_blendshapes_3448.bin",
    "mapper": "ibug_to_sfm.txt",
    "edge_topology": "sfm_3448_edge_topology.json",
    "contours": "sfm_model_contours.json",
}


class EosUnavailableError(FaceEditError):
    """eos-py cannot be imported, or the Surrey Face Model files are missing or unreadable."""


def eos_available() -> bool:
    """True when ``import eos`` works."""
    try:
        import eos  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class EosFit:
    """One eos fit, in image pixels (origin top-left, y down).

    contour_2d (17,2): the eos fitted contour for iBUG 0-16 (see the module docstring);
    contour_vertices (17,) int: the SFM vertex behind each contour point;
    semantic_2d (68,2): the projection of the landmark mapper's fixed vertices; NaN where the
      mapper defines none (iBUG 0-7, 9-16, 60, 64 0-based);
    dynamic_2d (68,2): ``semantic_2d`` with rows 0-16 replaced by ``contour_2d``;
    yaw_deg, pitch_deg, roll_deg: eos's angles (``get_yaw_pitch_roll``; eos: positive yaw =
      subject looking to her left, we see her right cheek);
    fit_ms: wall time of ``fit_shape_and_pose`` alone, ms.
    """

    contour_2d: np.ndarray
    contour_vertices: np.ndarray
    semantic_2d: np.ndarray
    dynamic_2d: np.ndarray
    yaw_deg: float
    pitch_deg: float
    roll_deg: float
    fit_ms: float


def project_eos(vertices: np.ndarray, modelview: np.ndarray, projection: np.ndarray,
                width: int, height: int) -> np.ndarray:
    """glm::project with eos's OpenCV viewport (0, h, w, -h): (n,3) model units -> (n,2) px."""
    v = np.asarray(vertices, dtype=np.float64)
    hom = np.concatenate([v, np.ones((v.shape[0], 1))], axis=1)
    clip = hom @ (np.asarray(projection, np.float64) @ np.asarray(modelview, np.float64)).T
    ndc = clip[:, :3] / clip[:, 3:4]
    x = (ndc[:, 0] * 0.5 + 0.5) * width
    y = height - (ndc[:, 1] * 0.5 + 0.5) * height
    return np.stack([x, y], axis=1)


def occluding_boundary_vertices(vertices: np.ndarray, triangles: np.ndarray, adjacent_faces: np.ndarray,
                                adjacent_vertices: np.ndarray, rotation: np.ndarray,
                                self_occlusion_check: bool = True) -> np.ndarray:
    """eos's ``occluding_boundary_vertices``: vertex ids (sorted, unique) on occluding edges.

    vertices (N,3) model units; triangles (F,3) 0-based; adjacent_faces / adjacent_vertices
    (E,2) 1-based as in the edge-topology file (face 0 = mesh border, skipped); rotation (3,3).
    With ``self_occlusion_check`` a vertex is dropped when a ray from it toward the camera
    (+z after rotation) hits any triangle further than 1e-4 along the ray.
    """
    rv = np.asarray(vertices, np.float64) @ np.asarray(rotation, np.float64).T
    tri = np.asarray(triangles, np.int64)
    v0, v1, v2 = rv[tri[:, 0]], rv[tri[:, 1]], rv[tri[:, 2]]
    nz = np.cross(v1 - v0, v2 - v0)[:, 2]
    af = np.asarray(adjacent_faces, np.int64)
    inner = af[:, 0] != 0
    e = np.flatnonzero(inner)
    flips = np.sign(nz[af[e, 0] - 1]) != np.sign(nz[af[e, 1] - 1])
    edges = e[flips]
    ids = np.unique(np.asarray(adjacent_vertices, np.int64)[edges].ravel() - 1)
    if not self_occlusion_check or ids.size == 0:
        return ids
    visible = np.array([not _ray_hits_mesh(rv[i], v0, v1, v2) for i in ids], dtype=bool)
    return ids[visible]


def _ray_hits_mesh(origin: np.ndarray, v0: np.ndarray, v1: np.ndarray, v2: np.ndarray) -> bool:
    """Moller-Trumbore for the ray origin + t (0,0,1), t > 1e-4, against (F,3) triangles (no culling)."""
    eps = 1e-6
    e1 = v1 - v0
    e2 = v2 - v0
    d = np.array([0.0, 0.0, 1.0])
    pvec = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, pvec)
    ok = np.abs(det) >= eps
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = origin - v0
    u = np.einsum("ij,ij->i", tvec, pvec) * inv
    qvec = np.cross(tvec, e1)
    v = (qvec @ d) * inv
    t = np.einsum("ij,ij->i", e2, qvec) * inv
    hit = ok & (u >= 0) & (u <= 1) & (v >= 0) & (u + v <= 1) & (t > 1e-4)
    return bool(hit.any())


def _nearest(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """For each target (m,2), the index of the nearest of ``points`` (n,2)."""
    d = np.linalg.norm(targets[:, None, :] - points[None, :, :], axis=2)
    return np.argmin(d, axis=1)


class EosFitter:
    """eos-py 1.5 with the Surrey Face Model read from ``model_dir`` (the files of :data:`EOS_FILES`).

    Raises :class:`EosUnavailableError` when eos-py is not installed or a file is missing.
    """

    def __init__(self, model_dir: str | Path, num_iterations: int = 5):
        try:
            import eos
        except ImportError as exc:
            raise EosUnavailableError(
                "eos-py is not installed (pip install eos-py); the eos comparison row needs it"
            ) from exc
        self._eos = eos
        self.model_dir = Path(model_dir)
        missing = [f for f in EOS_FILES.values() if not (self.model_dir / f).is_file()]
        if missing:
            raise EosUnavailableError(f"{self.model_dir} lacks the eos model file(s): {', '.join(missing)}")
        self.num_iterations = int(num_iterations)
        f = {k: str(self.model_dir / v) for k, v in EOS_FILES.items()}
        try:
            sfm = eos.morphablemodel.load_model(f["model"])
            blendshapes = eos.morphablemodel.load_blendshapes(f["blendshapes"])
            self.model = eos.morphablemodel.MorphableModel(
                sfm.get_shape_model(), blendshapes, color_model=eos.morphablemodel.PcaModel(),
                vertex_definitions=None, texture_coordinates=sfm.get_texture_coordinates())
            self.mapper = eos.core.LandmarkMapper(f["mapper"])
            self.edge_topology = eos.morphablemodel.load_edge_topology(f["edge_topology"])
            self.contour_landmarks = eos.fitting.ContourLandmarks.load(f["mapper"])
            self.model_contour = eos.fitting.ModelContour.load(f["contours"])
            with open(f["mapper"], "rb") as fh:
                cl = tomllib.load(fh)["contour_landmarks"]
            with open(f["contours"], encoding="utf-8") as fh:
                mc = json.load(fh)["model_contour"]
        except (RuntimeError, OSError, KeyError, ValueError, tomllib.TOMLDecodeError) as exc:
            raise EosUnavailableError(f"could not read the eos model files in {self.model_dir}: {exc}") from exc
        # 0-based iBUG indices of the contour landmarks of each side, and the model's contour vertices
        self.right_landmarks = np.asarray(cl["right"], np.int64) - 1
        self.left_landmarks = np.asarray(cl["left"], np.int64) - 1
        self.right_contour = np.asarray(mc["right_contour"], np.int64)
        self.left_contour = np.asarray(mc["left_contour"], np.int64)
        # fixed iBUG -> SFM vertex map (0-based iBUG index -> vertex id)
        self.semantic = {int(k) - 1: int(v) for k, v in self.mapper.get_mappings().items()}
        self.adjacent_faces = np.asarray(self.edge_topology.adjacent_faces, np.int64)
        self.adjacent_vertices = np.asarray(self.edge_topology.adjacent_vertices, np.int64)

    def fit(self, landmarks: np.ndarray, image_width: int, image_height: int) -> EosFit:
        """Fit eos to (68,2) px landmarks of an image of the given size -> :class:`EosFit`."""
        eos = self._eos
        lm = np.asarray(landmarks, dtype=np.float64)
        if lm.shape != (N_LANDMARKS, 2) or not np.all(np.isfinite(lm)):
            raise ValueError(f"eos needs (68,2) finite landmarks, got shape {lm.shape}")
        eos_lms = [eos.core.Landmark(str(i + 1), [float(x), float(y)]) for i, (x, y) in enumerate(lm)]
        t0 = time.perf_counter()
        mesh, pose, _shape, _expr = eos.fitting.fit_shape_and_pose(
            self.model, eos_lms, self.mapper, int(image_width), int(image_height), self.edge_topology,
            self.contour_landmarks, self.model_contour, num_iterations=self.num_iterations)
        fit_ms = (time.perf_counter() - t0) * 1000.0
        verts = np.asarray(mesh.vertices, dtype=np.float64)
        tris = np.asarray(mesh.tvi, dtype=np.int64)
        mv = np.asarray(pose.get_modelview(), np.float64)
        pr = np.asarray(pose.get_projection(), np.float64)
        yaw, pitch, roll = (float(a) for a in np.asarray(pose.get_yaw_pitch_roll()).ravel()[:3])
        proj = project_eos(verts, mv, pr, image_width, image_height)

        scale = float(pr[0, 0]) * image_width / 2.0  # = image_width / frustum.r, px per model unit
        contour_v = self.contour_vertices(lm, verts, tris, proj, mv[:3, :3], yaw, scale)
        contour_2d = proj[contour_v]
        semantic = np.full((N_LANDMARKS, 2), np.nan)
        for i, v in self.semantic.items():
            semantic[i] = proj[v]
        dynamic = semantic.copy()
        dynamic[:17] = contour_2d
        return EosFit(contour_2d, contour_v, semantic, dynamic, yaw, pitch, roll, fit_ms)

    def contour_vertices(self, landmarks: np.ndarray, vertices: np.ndarray, triangles: np.ndarray,
                         projected: np.ndarray, rotation: np.ndarray, yaw_deg: float,
                         scale: float) -> np.ndarray:
        """The (17,) SFM vertex ids eos corresponds to iBUG contour points 0-16 (module docstring).

        landmarks (68,2) px; vertices (N,3) and triangles (F,3) of the fitted mesh; projected (N,2) px;
        rotation (3,3) of the fitted camera; yaw_deg eos's yaw; scale px per model unit.
        """
        out = np.empty(17, np.int64)
        if yaw_deg >= 0.0:
            front_lm, front_c, away_lm, away_c = (self.right_landmarks, self.right_contour,
                                                  self.left_landmarks, self.left_contour)
        else:
            front_lm, front_c, away_lm, away_c = (self.left_landmarks, self.left_contour,
                                                  self.right_landmarks, self.right_contour)
        out[front_lm] = front_c[_nearest(projected[front_c], landmarks[front_lm])]
        occluding = occluding_boundary_vertices(vertices, triangles, self.adjacent_faces,
                                                self.adjacent_vertices, rotation)
        out[away_lm] = away_c[_nearest(projected[away_c], landmarks[away_lm])]
        if occluding.size:
            near = occluding[_nearest(projected[occluding], landmarks[away_lm])]
            d2 = np.sum((projected[near] - landmarks[away_lm]) ** 2, axis=1)
            matched = d2 <= EDGE_DISTANCE_THRESHOLD * scale
            out[away_lm[matched]] = near[matched]
        out[8] = self.semantic[8]
        return out
