"""Weak perspective camera: pose, projection, angle conventions, closed-form initial pose.

A model point ``v`` (3,) cm maps to the image point ``p = s * P @ R @ v + t`` (2,) px, with
``s`` the scale in px/cm, ``R`` a 3x3 rotation, ``t`` the 2D translation in px and
``P = [[1, 0, 0], [0, -1, 0]]`` (orthographic; model +y is up, image y is down).

Angle convention (``Pose.yaw/pitch/roll``, degrees) is the one of AFLW2000-3D's ``pose.json``
(3DDFA's ``RotationMatrix``): ``R = Rx(pitch) @ Ry(yaw) @ Rz(roll)`` with

    Rx(a) = [[1, 0, 0], [0, cos a, sin a], [0, -sin a, cos a]]
    Ry(b) = [[cos b, 0, -sin b], [0, 1, 0], [sin b, 0, cos b]]
    Rz(c) = [[cos c, sin c, 0], [-sin c, cos c, 0], [0, 0, 1]]

In words (the model looks along +z with +y up; the signs agree with AFLW2000-3D's pose.json on
all 8 faces of the shared subset, e.g. image00251 yaw -54.7 and image02616 yaw +38.0, see
tests/test_fit_real.py): positive yaw turns the face toward the image left (the subject's own
right; the nose tip moves to smaller image x and the subject's left cheek faces the camera);
positive pitch raises the face (the nose tip moves up in the image, the face looks up);
positive roll turns the face clockwise on screen (the subject's left eye, on the image right,
moves down).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from faceedit.errors import FitError

# orthographic projection with the image y axis pointing down
P = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def rot_x(a: float) -> np.ndarray:
    """AFLW/3DDFA Rx(a), a in radians -> (3,3)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def rot_y(b: float) -> np.ndarray:
    """AFLW/3DDFA Ry(b), b in radians -> (3,3)."""
    c, s = np.cos(b), np.sin(b)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def rot_z(c_: float) -> np.ndarray:
    """AFLW/3DDFA Rz(c), c in radians -> (3,3)."""
    c, s = np.cos(c_), np.sin(c_)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_from_angles(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Yaw, pitch, roll in degrees (AFLW2000-3D convention) -> rotation (3,3)."""
    y, p, r = np.radians([yaw, pitch, roll])
    return rot_x(p) @ rot_y(y) @ rot_z(r)


def angles_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    """Rotation (3,3) -> (yaw, pitch, roll) in degrees, inverse of :func:`rotation_from_angles`.

    Yaw is in [-90, 90]; at |yaw| = 90 (gimbal lock) the roll is set to 0.
    """
    R = np.asarray(R, dtype=np.float64)
    sb = float(np.clip(-R[0, 2], -1.0, 1.0))
    yaw = np.arcsin(sb)
    if abs(sb) < 1.0 - 1e-12:
        roll = np.arctan2(R[0, 1], R[0, 0])
        pitch = np.arctan2(R[1, 2], R[2, 2])
    else:  # gimbal lock: only pitch - roll (or pitch + roll) is defined
        roll = 0.0
        pitch = np.arctan2(-R[2, 1], R[1, 1])
    return float(np.degrees(yaw)), float(np.degrees(pitch)), float(np.degrees(roll))


def nearest_rotation(M: np.ndarray) -> np.ndarray:
    """The rotation (3,3) nearest in Frobenius norm to a 3x3 matrix (SVD, det +1)."""
    U, _, Vt = np.linalg.svd(np.asarray(M, np.float64))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    return U @ D @ Vt


@dataclass(frozen=True)
class Pose:
    """Weak perspective pose: ``scale`` px/cm, ``rotation`` (3,3), ``translation`` (2,) px."""

    scale: float
    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self):
        R = np.array(self.rotation, dtype=np.float64).reshape(3, 3)
        t = np.array(self.translation, dtype=np.float64).reshape(2)
        s = float(self.scale)
        if not (np.isfinite(s) and s > 0):
            raise FitError(f"pose scale must be a positive finite number, got {s}")
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
            raise FitError("pose rotation and translation must be finite")
        if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
            raise FitError("pose rotation must be a proper rotation matrix")
        R.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "scale", s)

    @classmethod
    def from_angles(cls, yaw: float, pitch: float, roll: float, scale: float, translation) -> "Pose":
        """A pose from yaw/pitch/roll in degrees (AFLW2000-3D convention), scale px/cm, translation (2,) px."""
        return cls(scale, rotation_from_angles(yaw, pitch, roll), translation)

    @property
    def angles(self) -> tuple[float, float, float]:
        """(yaw, pitch, roll) in degrees."""
        return angles_from_rotation(self.rotation)

    @property
    def yaw(self) -> float:
        return self.angles[0]

    @property
    def pitch(self) -> float:
        return self.angles[1]

    @property
    def roll(self) -> float:
        return self.angles[2]

    @property
    def camera_matrix(self) -> np.ndarray:
        """The 2x3 matrix ``s * P @ R`` (px/cm): ``project(v) = camera_matrix @ v + t``."""
        return self.scale * (P @ self.rotation)

    def view_direction_model(self) -> np.ndarray:
        """The direction toward the camera in model space (3,): ``R.T @ [0, 0, 1]``."""
        return self.rotation[2].copy()

    def to_dict(self) -> dict:
        yaw, pitch, roll = self.angles
        return {
            "yaw": yaw,
            "pitch": pitch,
            "roll": roll,
            "scale": self.scale,
            "tx": float(self.translation[0]),
            "ty": float(self.translation[1]),
            "rotation": self.rotation.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Pose":
        """Inverse of :meth:`to_dict`; the rotation matrix wins over the angles when present."""
        t = (d["tx"], d["ty"])
        if "rotation" in d:
            return cls(d["scale"], nearest_rotation(np.asarray(d["rotation"], np.float64)), t)
        return cls.from_angles(d["yaw"], d["pitch"], d["roll"], d["scale"], t)


def project(vertices: np.ndarray, pose: Pose) -> np.ndarray:
    """Project model points (N,3) cm -> image points (N,2) px: ``s * P @ R @ v + t``."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    return v @ pose.camera_matrix.T + pose.translation


def initial_pose(model_points: np.ndarray, image_points: np.ndarray) -> Pose:
    """Closed-form weak perspective pose from 3D-2D correspondences.

    ``model_points`` (n,3) cm, ``image_points`` (n,2) px, n >= 4 and not coplanar/collinear in
    the image. Solves the affine camera ``x = A @ [v, 1]`` by linear least squares, then takes
    the nearest scaled rotation of the 2x3 part (SVD: equal singular values, orthonormal rows)
    and refits the translation. Raises FitError when the points do not determine a pose.
    """
    X = np.asarray(model_points, np.float64).reshape(-1, 3)
    x = np.asarray(image_points, np.float64).reshape(-1, 2)
    if X.shape[0] != x.shape[0] or X.shape[0] < 4:
        raise FitError("the initial pose needs at least 4 matching model and image points")
    Xc = X - X.mean(0)
    xc = x - x.mean(0)
    # least squares xc = Xc @ M.T  (M 2x3)
    Mt, *_ = np.linalg.lstsq(Xc, xc, rcond=None)
    M = Mt.T
    U, S, Vt = np.linalg.svd(M, full_matrices=False)
    if not np.all(np.isfinite(S)) or S[1] <= 1e-9 * max(S[0], 1e-300):
        raise FitError("the landmarks do not determine a camera pose (they are collinear or coincide)")
    rows = U @ Vt  # 2x3 with orthonormal rows, nearest to M / s
    r0 = rows[0]
    r1 = -rows[1]  # undo the image y flip of P
    r2 = np.cross(r0, r1)
    R = np.stack([r0, r1, r2])
    # scale: least squares of the residual with the rotation fixed
    B = (P @ R) @ Xc.T  # 2 x n
    s = float(np.sum(B * xc.T) / max(np.sum(B * B), 1e-300))
    if not (np.isfinite(s) and s > 0):
        # the mirrored solution; flip the depth axis sign of the rotation rows
        raise FitError("the landmarks do not determine a camera pose (degenerate scale)")
    t = x.mean(0) - s * (P @ R) @ X.mean(0)
    return Pose(s, nearest_rotation(R), t)
