"""The fitting energy (Hong et al. 2020, Eq. 4, plus priors) and its analytic gradient.

    E(theta) = (1 / d^2) * sum_k c_k * || s P R v_k(w_id, w_exp) + t - l_k ||^2
               + lambda_id * ||w_id||^2 + lambda_exp * sum_j w_exp_j

``l_k`` (68,2) px are the target landmarks, ``v_k`` the model vertices they correspond to
(the model restricted to those 68 vertices, a :class:`~faceedit.model.LinearBasis`),
``c_k`` per-landmark weights (default 1), ``d`` the face size in px (:func:`face_size`), so the
data term is unitless and the same prior weights work at any image resolution. Identity weights
are in std units (the ridge is the Gaussian prior); expression weights are bounded to [0, 1] by
the solver, so the L1 sparsity prior is the linear term ``lambda_exp * sum w_exp``.

Parameter vector ``theta`` (6 + K_id + K_exp,), chosen so that every entry is O(1):

    theta[0:3]  local rotation angles (a, b, c) in radians: R = R0 @ Rx(a) @ Ry(b) @ Rz(c)
    theta[3]    log scale change: s = s0 * exp(theta[3])
    theta[4:6]  translation change in face sizes: t = t0 + d * theta[4:6]
    theta[6:6+K_id]        identity weights (std units)
    theta[6+K_id:]         expression weights ([0, 1])

``R0, s0, t0`` is a reference pose (the closed-form initial pose or a previous fit), so the
rotation parametrization is smooth (no gimbal lock for any corrections below 90 degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from faceedit.errors import FitError
from faceedit.fit.camera import P, Pose, angles_from_rotation, nearest_rotation, rot_x, rot_y, rot_z
from faceedit.fit.kernels import native
from faceedit.model.face_model import LinearBasis

N_POSE = 6


def face_size(landmarks: np.ndarray) -> float:
    """Face size in px from landmarks (n,2): the RMS distance of the points from their centroid.

    Unlike the inter-ocular distance it hardly changes with yaw, so a normalized energy
    means the same at any pose and image resolution.
    """
    L = np.asarray(landmarks, np.float64)
    return float(np.sqrt(np.mean(np.sum((L - L.mean(0)) ** 2, axis=1))))


def _d_rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[0.0, 0.0, 0.0], [0.0, -s, c], [0.0, -c, -s]])


def _d_rot_y(b: float) -> np.ndarray:
    c, s = np.cos(b), np.sin(b)
    return np.array([[-s, 0.0, -c], [0.0, 0.0, 0.0], [c, 0.0, -s]])


def _d_rot_z(c_: float) -> np.ndarray:
    c, s = np.cos(c_), np.sin(c_)
    return np.array([[-s, c, 0.0], [-c, -s, 0.0], [0.0, 0.0, 0.0]])


@dataclass(frozen=True)
class Priors:
    """Prior weights of the energy (unitless, the data term is normalized by the face size)."""

    identity: float
    expression: float


@dataclass(frozen=True)
class ShapeRows:
    """The linear model restricted to some vertices, laid out for the fitter.

    ``vertex_ids`` (n,) model vertex ids; ``neutral`` (n,3) cm; ``matrix`` (n,3,K) cm per unit
    weight with K = K_id + K_exp (identity modes first), float64, C-contiguous; ``k_id`` = K_id.
    A vertex is ``neutral[i] + matrix[i] @ concat(w_id, w_exp)``.
    """

    vertex_ids: np.ndarray
    neutral: np.ndarray
    matrix: np.ndarray
    k_id: int

    @classmethod
    def from_basis(cls, basis: LinearBasis) -> "ShapeRows":
        k_id = basis.identity.shape[0]
        matrix = np.concatenate([basis.identity, basis.expression]).transpose(1, 2, 0)
        return cls(np.asarray(basis.vertex_ids, np.int64), np.ascontiguousarray(basis.neutral, np.float64),
                   np.ascontiguousarray(matrix, np.float64), k_id)

    @property
    def k_exp(self) -> int:
        return self.matrix.shape[2] - self.k_id

    def take(self, rows: np.ndarray) -> "ShapeRows":
        """The rows (k,) (positions in this set, not vertex ids) as a new ShapeRows."""
        r = np.asarray(rows, np.int64)
        return ShapeRows(self.vertex_ids[r], self.neutral[r], self.matrix[r], self.k_id)

    def vertices(self, identity: np.ndarray, expression: np.ndarray) -> np.ndarray:
        """(n,3) cm for the weights."""
        w = np.concatenate([np.asarray(identity, np.float64), np.asarray(expression, np.float64)])
        return self.neutral + self.matrix @ w


class LandmarkEnergy:
    """Eq. 4 with priors for fixed correspondences; ``value_and_grad(theta) -> (E, dE/dtheta)``.

    ``rows``: the model restricted to the corresponding vertices (:class:`ShapeRows`, or a
    :class:`~faceedit.model.LinearBasis`), one per target in landmark order; ``targets`` (n,2) px;
    ``weights`` (n,) >= 0; ``reference`` the pose that theta[0:6] = 0 stands for; ``size`` the
    face size d in px.
    """

    def __init__(
        self,
        rows: "ShapeRows | LinearBasis",
        targets: np.ndarray,
        reference: Pose,
        size: float,
        priors: Priors,
        weights: np.ndarray | None = None,
    ):
        if isinstance(rows, LinearBasis):
            rows = ShapeRows.from_basis(rows)
        n = rows.neutral.shape[0]
        self.targets = np.asarray(targets, np.float64).reshape(n, 2)
        self.weights = np.ones(n) if weights is None else np.asarray(weights, np.float64).reshape(n)
        self.reference = reference
        self.size = float(size)
        if not (np.isfinite(self.size) and self.size > 0):
            raise FitError("face size must be positive")
        self.priors = priors
        self.k_id = rows.k_id
        self.k_exp = rows.k_exp
        self.neutral = rows.neutral.reshape(-1)
        # (3n, K_id + K_exp): one matrix-vector product evaluates the shape
        self.shape_matrix = np.ascontiguousarray(rows.matrix.reshape(3 * n, -1))
        self.n_params = N_POSE + self.k_id + self.k_exp
        self._inv_d2 = 1.0 / self.size**2
        # constants of value_and_grad
        self._PR0 = P @ self.reference.rotation  # (2,3)
        self._s0 = self.reference.scale
        self._base = self.reference.translation - self.targets  # (n,2)
        self._weighted = not np.all(self.weights == 1.0)
        self._w2 = self.weights[:, None].copy()
        # the compiled value_and_grad (faceedit.fit.kernels), or None: the numpy code below
        self._kernel = native()
        if self._kernel is not None:
            self._plan = np.concatenate([
                (n, self.k_id + self.k_exp, self.k_id, 0.0), self.neutral, self.weights, self._base.reshape(-1),
                self._PR0.reshape(-1), (self._s0, self.size, self._inv_d2, priors.identity, priors.expression)])

    # -- parameter <-> pose ------------------------------------------------
    def pose(self, theta: np.ndarray) -> Pose:
        """The pose encoded by theta[0:6]."""
        a, b, c = theta[0:3]
        R = self.reference.rotation @ rot_x(a) @ rot_y(b) @ rot_z(c)
        # re-orthonormalize against round-off (R is a product of exact rotations)
        U, _, Vt = np.linalg.svd(R)
        s = self.reference.scale * float(np.exp(theta[3]))
        t = self.reference.translation + self.size * np.asarray(theta[4:6])
        return Pose(s, U @ Vt, t)

    def pack(self, identity: np.ndarray, expression: np.ndarray, pose: Pose | None = None) -> np.ndarray:
        """theta for weights and a pose (default: the reference pose)."""
        theta = np.zeros(self.n_params)
        if pose is not None:
            Rl = nearest_rotation(self.reference.rotation.T @ pose.rotation)
            # local angles of Rl = Rx(a) Ry(b) Rz(c) (same decomposition as the AFLW angles)
            yaw, pitch, roll = np.radians(angles_from_rotation(Rl))
            theta[0:3] = (pitch, yaw, roll)
            theta[3] = np.log(pose.scale / self.reference.scale)
            theta[4:6] = (pose.translation - self.reference.translation) / self.size
        theta[N_POSE : N_POSE + self.k_id] = identity
        theta[N_POSE + self.k_id :] = expression
        return theta

    def split(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(identity (K_id,), expression (K_exp,)) of theta."""
        return theta[N_POSE : N_POSE + self.k_id].copy(), theta[N_POSE + self.k_id :].copy()

    # -- evaluation -------------------------------------------------------
    def vertices(self, theta: np.ndarray) -> np.ndarray:
        """The corresponding model vertices (n,3) cm for theta."""
        return (self.neutral + self.shape_matrix @ theta[N_POSE:]).reshape(-1, 3)

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """Projected minus target landmarks (n,2) px."""
        pose = self.pose(theta)
        return self.vertices(theta) @ pose.camera_matrix.T + pose.translation - self.targets

    def value_and_grad(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """E(theta) and its exact gradient (n_params,) (compiled where built: the same formulas,
        sums in another order, ~5x faster; :meth:`value_and_grad_numpy` is the reference)."""
        if self._kernel is not None:
            grad = np.empty(self.n_params)
            e = self._kernel.energy(self._plan, self.shape_matrix, np.ascontiguousarray(theta, np.float64), grad)
            return e, grad
        return self.value_and_grad_numpy(theta)

    def value_and_grad_numpy(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """E(theta) and its exact gradient (n_params,) in numpy."""
        a, b, c = float(theta[0]), float(theta[1]), float(theta[2])
        ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
        # Rx, dRx, Ry, dRy, Rz, dRz in one array
        Q = np.array((
            ((1.0, 0.0, 0.0), (0.0, ca, sa), (0.0, -sa, ca)),
            ((0.0, 0.0, 0.0), (0.0, -sa, ca), (0.0, -ca, -sa)),
            ((cb, 0.0, -sb), (0.0, 1.0, 0.0), (sb, 0.0, cb)),
            ((-sb, 0.0, -cb), (0.0, 0.0, 0.0), (cb, 0.0, -sb)),
            ((cc, sc, 0.0), (-sc, cc, 0.0), (0.0, 0.0, 1.0)),
            ((-sc, cc, 0.0), (-cc, -sc, 0.0), (0.0, 0.0, 0.0)),
        ))
        s = self._s0 * math.exp(theta[3])
        A = self._PR0 @ Q[0]  # P R0 Rx (2,3)
        B = Q[2] @ Q[4]  # Ry Rz
        M = (A @ B) * s  # s P R (2,3)
        shape = theta[N_POSE:]
        V = (self.neutral + self.shape_matrix @ shape).reshape(-1, 3)
        r = V @ M.T
        r += self._base + self.size * theta[4:6]  # (n,2) residuals: + t - targets
        cr = r * self._w2 if self._weighted else r
        inv = self._inv_d2
        w_id = shape[: self.k_id]
        e = inv * float(np.vdot(cr, r)) + self.priors.identity * float(w_id @ w_id) + self.priors.expression * float(shape[self.k_id:].sum())

        grad = np.empty(self.n_params)
        cr2 = cr * (2.0 * inv)
        grad[N_POSE:] = (cr2 @ M).reshape(-1) @ self.shape_matrix
        grad[N_POSE: N_POSE + self.k_id] += (2.0 * self.priors.identity) * w_id
        grad[N_POSE + self.k_id:] += self.priors.expression
        dM = cr2.T @ V  # (2,3) dE/dM
        K = dM * s  # dE/d(P R), the rows of dE/dR that P keeps
        grad[0] = np.vdot(K, (self._PR0 @ Q[1]) @ B)
        AQ2 = A @ Q[2]
        grad[1] = np.vdot(K, (A @ Q[3]) @ Q[4])
        grad[2] = np.vdot(K, AQ2 @ Q[5])
        grad[3] = np.vdot(dM, M)
        grad[4:6] = cr2.sum(0) * self.size
        return e, grad

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """d residuals / d theta -> (2n, n_params), rows ordered (x0, y0, x1, y1, ...)."""
        theta = np.asarray(theta, np.float64)
        a, b, c = theta[0:3]
        Rx, Ry, Rz = rot_x(a), rot_y(b), rot_z(c)
        R0 = self.reference.rotation
        s = self.reference.scale * np.exp(theta[3])
        V = self.vertices(theta)  # (n,3)
        n = V.shape[0]
        J = np.empty((n, 2, self.n_params))
        for k, dR in enumerate((R0 @ _d_rot_x(a) @ Ry @ Rz, R0 @ Rx @ _d_rot_y(b) @ Rz, R0 @ Rx @ Ry @ _d_rot_z(c))):
            J[:, :, k] = V @ (s * (P @ dR)).T
        M = s * (P @ (R0 @ Rx @ Ry @ Rz))
        J[:, :, 3] = V @ M.T
        J[:, :, 4] = (self.size, 0.0)
        J[:, :, 5] = (0.0, self.size)
        S = self.shape_matrix.reshape(n, 3, -1)
        J[:, :, N_POSE:] = np.matmul(M, S)  # (2,3) @ (n,3,K) -> (n,2,K)
        return J.reshape(2 * n, self.n_params)

    def gauss_newton_hessian(self, theta: np.ndarray) -> np.ndarray:
        """Gauss-Newton approximation (n_params, n_params) of the Hessian of E at theta
        (exact for the shape block: E is quadratic in the identity weights and linear-plus-
        quadratic in the expression weights for a fixed pose)."""
        J = self.jacobian(theta)
        w = np.repeat(self.weights, 2)
        H = (2.0 * self._inv_d2) * (J.T * w) @ J
        i = np.arange(N_POSE, N_POSE + self.k_id)
        H[i, i] += 2.0 * self.priors.identity
        return H
