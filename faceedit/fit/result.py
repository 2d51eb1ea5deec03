"""What a fit returns: :class:`FitResult` with its recorded :class:`ContourRound` s, JSON-safe."""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass, field

import numpy as np

from faceedit.errors import FitError
from faceedit.fit.camera import Pose, project

METHODS = ("adaptive", "fixed", "candidates")


def _arr(x, dtype, shape=None) -> np.ndarray:
    a = np.array(x, dtype=dtype)
    if shape is not None:
        a = a.reshape(shape)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class ContourRound:
    """One round of the contour update (Algorithm 1), recorded so the editor can draw it.

    ``hull`` (H,2) px the convex hull of the projected candidates; ``normals`` (17,2) unit normals
    of the target contour; ``contact_points`` (17,2) px where they meet the hull; ``chosen_vertices``
    (17,) model vertex ids assigned to iBUG 0-16 after this round; ``visible_vertices`` (M,) the
    candidates that faced the camera; ``landmark_vertices`` (68,) all correspondences used for the
    refit of this round; ``energy`` the energy after that refit. For the ``fixed``/``candidates``
    methods hull/normals/contact points are empty (0,2) arrays and visible_vertices (0,).
    """

    hull: np.ndarray
    normals: np.ndarray
    contact_points: np.ndarray
    chosen_vertices: np.ndarray
    visible_vertices: np.ndarray
    landmark_vertices: np.ndarray
    energy: float

    def __post_init__(self):
        object.__setattr__(self, "hull", _arr(self.hull, np.float64, (-1, 2)))
        object.__setattr__(self, "normals", _arr(self.normals, np.float64, (-1, 2)))
        object.__setattr__(self, "contact_points", _arr(self.contact_points, np.float64, (-1, 2)))
        object.__setattr__(self, "chosen_vertices", _arr(self.chosen_vertices, np.int64, (-1,)))
        object.__setattr__(self, "visible_vertices", _arr(self.visible_vertices, np.int64, (-1,)))
        object.__setattr__(self, "landmark_vertices", _arr(self.landmark_vertices, np.int64, (-1,)))
        object.__setattr__(self, "energy", float(self.energy))

    def to_dict(self) -> dict:
        return {
            "hull": self.hull.tolist(),
            "normals": self.normals.tolist(),
            "contact_points": self.contact_points.tolist(),
            "chosen_vertices": self.chosen_vertices.tolist(),
            "visible_vertices": self.visible_vertices.tolist(),
            "landmark_vertices": self.landmark_vertices.tolist(),
            "energy": self.energy,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ContourRound":
        return cls(**{k: d[k] for k in (
            "hull", "normals", "contact_points", "chosen_vertices", "visible_vertices", "landmark_vertices", "energy"
        )})


#: cached_mesh_vertices' last fitted meshes: (id(fit), id(model)) -> (weakref fit, weakref model, (N,3))
_MESH_CACHE: dict = {}
_MESH_CACHE_SIZE = 4
_MESH_LOCK = threading.Lock()


@dataclass(frozen=True)
class FitResult:
    """A fitted face: pose, weights, correspondences and the recorded contour rounds.

    ``identity`` (K_id,) std units; ``expression`` (K_exp,) in [0,1] named by ``expression_names``;
    ``landmark_vertices`` (68,) model vertex ids the 68 landmarks correspond to at the end;
    ``target_landmarks`` (68,2) px the input; ``landmarks_2d`` (68,2) px the projection of the fitted
    mesh's ``landmark_vertices`` with ``pose``; ``residuals`` (68,) px their distances to the targets;
    ``energy`` the final (normalized) energy; ``fit_ms`` wall time of the fit in ms.
    The fitted mesh in model space is ``model.vertices(identity, expression)``.
    """

    pose: Pose
    identity: np.ndarray
    expression: np.ndarray
    expression_names: tuple[str, ...]
    method: str
    landmark_vertices: np.ndarray
    target_landmarks: np.ndarray
    landmarks_2d: np.ndarray
    residuals: np.ndarray
    energy: float
    rounds: list[ContourRound] = field(default_factory=list)
    fit_ms: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "identity", _arr(self.identity, np.float64, (-1,)))
        object.__setattr__(self, "expression", _arr(self.expression, np.float64, (-1,)))
        object.__setattr__(self, "expression_names", tuple(self.expression_names))
        object.__setattr__(self, "landmark_vertices", _arr(self.landmark_vertices, np.int64, (-1,)))
        object.__setattr__(self, "target_landmarks", _arr(self.target_landmarks, np.float64, (-1, 2)))
        object.__setattr__(self, "landmarks_2d", _arr(self.landmarks_2d, np.float64, (-1, 2)))
        object.__setattr__(self, "residuals", _arr(self.residuals, np.float64, (-1,)))
        object.__setattr__(self, "energy", float(self.energy))
        object.__setattr__(self, "fit_ms", float(self.fit_ms))
        object.__setattr__(self, "rounds", list(self.rounds))
        if self.method not in METHODS:
            raise FitError(f"unknown fit method {self.method!r}; use one of {', '.join(METHODS)}")
        if len(self.expression_names) != self.expression.shape[0]:
            raise FitError("expression_names and expression weights differ in length")
        for name in ("identity", "expression", "target_landmarks", "landmarks_2d", "residuals"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise FitError(f"the fit produced non-finite {name}")
        if not np.isfinite(self.energy):
            raise FitError("the fit produced a non-finite energy")

    def expression_weights(self) -> dict[str, float]:
        """{expression name: weight} for all expression shapes."""
        return {n: float(w) for n, w in zip(self.expression_names, self.expression)}

    def mesh_vertices(self, model) -> np.ndarray:
        """The fitted mesh in model space (N,3) cm."""
        return model.vertices(self.identity, self.expression)

    def cached_mesh_vertices(self, model) -> np.ndarray:
        """:meth:`mesh_vertices`, computed once for this fit and model and shared (read-only (N,3)
        float32 cm): the editor's texture and frontal workers both need the fitted mesh of each new
        fit (~7 ms of memory-bound identity/expression sums each); the last few are kept."""
        key = (id(self), id(model))
        with _MESH_LOCK:  # a second worker waits for the first's sum instead of repeating it
            hit = _MESH_CACHE.get(key)
            if hit is not None and hit[0]() is self and hit[1]() is model:
                return hit[2]
            from faceedit.fit._blas import single_threaded_blas

            with single_threaded_blas():  # a second BLAS thread only burns the other core's CPU here
                v = model.vertices(self.identity, self.expression)
            v.flags.writeable = False
            _MESH_CACHE[key] = (weakref.ref(self), weakref.ref(model), v)
            while len(_MESH_CACHE) > _MESH_CACHE_SIZE:
                _MESH_CACHE.pop(next(iter(_MESH_CACHE)))
            return v

    def project_model(self, model, indices=None) -> np.ndarray:
        """Project the fitted mesh (or its vertices ``indices``) into the image -> (n,2) px."""
        return project(model.vertices(self.identity, self.expression, indices), self.pose)

    def to_dict(self) -> dict:
        """A JSON-safe dict (lists, floats, ints, strings only)."""
        return {
            "method": self.method,
            "pose": self.pose.to_dict(),
            "rotation": self.pose.rotation.tolist(),
            "identity": self.identity.tolist(),
            "expression": self.expression_weights(),
            "landmark_vertices": self.landmark_vertices.tolist(),
            "target_landmarks": self.target_landmarks.tolist(),
            "landmarks_2d": self.landmarks_2d.tolist(),
            "residuals": self.residuals.tolist(),
            "energy": self.energy,
            "fit_ms": self.fit_ms,
            "rounds": [r.to_dict() for r in self.rounds],
        }

    @classmethod
    def from_dict(cls, d: dict) -> "FitResult":
        """Inverse of :meth:`to_dict` (raises FitError on a malformed dict)."""
        try:
            pose_d = dict(d["pose"])
            if "rotation" in d and "rotation" not in pose_d:
                pose_d["rotation"] = d["rotation"]
            expr = d["expression"]
            if isinstance(expr, dict):
                names, weights = tuple(expr), [float(v) for v in expr.values()]
            else:
                names, weights = tuple(d["expression_names"]), list(expr)
            return cls(
                pose=Pose.from_dict(pose_d),
                identity=d["identity"],
                expression=weights,
                expression_names=names,
                method=d["method"],
                landmark_vertices=d["landmark_vertices"],
                target_landmarks=d["target_landmarks"],
                landmarks_2d=d["landmarks_2d"],
                residuals=d["residuals"],
                energy=d["energy"],
                rounds=[ContourRound.from_dict(r) for r in d.get("rounds", [])],
                fit_ms=d.get("fit_ms", 0.0),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise FitError(f"not a saved fit result: {exc}") from None
