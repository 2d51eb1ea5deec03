"""Weak perspective camera, angle convention, closed-form pose, energy and its gradients."""

from __future__ import annotations

import numpy as np
import pytest

from faceedit.errors import FitError
from faceedit.fit.camera import (P, Pose, angles_from_rotation, initial_pose, nearest_rotation, project,
                                 rotation_from_angles)
from faceedit.fit.energy import LandmarkEnergy, Priors, ShapeRows, face_size
from faceedit.fit.solver import Preconditioner


def test_angles_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = (rng.uniform(-89, 89), rng.uniform(-89, 89), rng.uniform(-179, 179))
        R = rotation_from_angles(*a)
        assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
        assert np.allclose(angles_from_rotation(R), a)


def test_angle_signs_in_words():
    nose = np.array([0.0, 0.0, 1.0])
    left_eye = np.array([1.0, 0.0, 0.0])  # the subject's left: x > 0
    # positive yaw: the nose moves to the image left
    p = project(nose[None], Pose.from_angles(30, 0, 0, 1.0, (0, 0)))[0]
    assert p[0] < 0
    # positive pitch: the nose moves up in the image (smaller image y)
    p = project(nose[None], Pose.from_angles(0, 30, 0, 1.0, (0, 0)))[0]
    assert p[1] < 0
    # positive roll: the subject's left eye (image right) moves down (larger image y)
    p = project(left_eye[None], Pose.from_angles(0, 0, 30, 1.0, (0, 0)))[0]
    assert p[0] > 0 and p[1] > 0


def test_project_is_scaled_orthographic_with_y_down():
    pose = Pose.from_angles(0, 0, 0, 10.0, (100.0, 50.0))
    v = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    assert np.allclose(project(v, pose), [[110.0, 30.0], [100.0, 50.0]])
    R = rotation_from_angles(20, -10, 5)
    pose = Pose(3.0, R, (1.0, 2.0))
    assert np.allclose(project(v, pose), 3.0 * v @ (P @ R).T + [1.0, 2.0])


def test_pose_rejects_bad_values():
    with pytest.raises(FitError):
        Pose(-1.0, np.eye(3), (0, 0))
    with pytest.raises(FitError):
        Pose(1.0, np.eye(3) * 2, (0, 0))
    with pytest.raises(FitError):
        Pose(1.0, np.diag([1.0, 1.0, -1.0]), (0, 0))  # a reflection
    with pytest.raises(FitError):
        Pose(1.0, np.eye(3), (np.nan, 0))


def test_pose_dict_round_trip():
    pose = Pose.from_angles(-41.0, 12.0, 7.5, 17.0, (320.5, 211.0))
    back = Pose.from_dict(pose.to_dict())
    assert np.allclose(back.rotation, pose.rotation) and back.scale == pose.scale
    assert np.allclose(back.translation, pose.translation)
    d = pose.to_dict()
    del d["rotation"]
    assert np.allclose(Pose.from_dict(d).rotation, pose.rotation)


def test_nearest_rotation():
    R = rotation_from_angles(10, 20, 30)
    assert np.allclose(nearest_rotation(R + 1e-3 * np.ones((3, 3))), R, atol=2e-3)
    assert np.linalg.det(nearest_rotation(-np.eye(3))) == pytest.approx(1.0)


def test_initial_pose_recovers_an_exact_pose(model):
    X = model.neutral[model.landmark_vertices[17:]].astype(np.float64)
    for yaw, pitch, roll in [(0, 0, 0), (45, -10, 20), (-70, 25, -15)]:
        pose = Pose.from_angles(yaw, pitch, roll, 23.0, (400.0, 300.0))
        est = initial_pose(X, project(X, pose))
        assert np.allclose(est.rotation, pose.rotation, atol=1e-9)
        assert est.scale == pytest.approx(23.0) and np.allclose(est.translation, pose.translation)


def test_initial_pose_of_collinear_points_is_a_fit_error():
    X = np.random.default_rng(0).normal(size=(10, 3))
    x = np.stack([np.arange(10.0), 2 * np.arange(10.0)], axis=1)
    with pytest.raises(FitError):
        initial_pose(X, x)


def _energy(model, seed=0, weights=None):
    rng = np.random.default_rng(seed)
    rows = ShapeRows.from_basis(model.restrict(model.landmark_vertices))
    pose = Pose.from_angles(25.0, -8.0, 4.0, 21.0, (310.0, 240.0))
    L = project(rows.vertices(rng.normal(size=model.n_identity) * 0.5, rng.uniform(0, 0.4, model.n_expression)), pose)
    L += rng.normal(size=L.shape) * 2.0
    ref = initial_pose(rows.neutral[17:], L[17:])
    return LandmarkEnergy(rows, L, ref, face_size(L), Priors(2e-3, 1e-3), weights), rng


def test_gradient_matches_finite_differences(model):
    w = np.ones(68)
    w[:17] = 0.5
    energy, rng = _energy(model, weights=w)
    for _ in range(3):
        theta = rng.normal(size=energy.n_params) * 0.1
        theta[6 + energy.k_id:] = rng.uniform(0.05, 0.95, energy.k_exp)
        e, g = energy.value_and_grad(theta)
        num = np.empty_like(g)
        h = 1e-6
        for i in range(theta.size):
            tp, tm = theta.copy(), theta.copy()
            tp[i] += h
            tm[i] -= h
            num[i] = (energy.value_and_grad(tp)[0] - energy.value_and_grad(tm)[0]) / (2 * h)
        assert np.abs(num - g).max() <= 1e-6 * max(1.0, np.abs(g).max())
        # the energy is the documented sum
        r = energy.residuals(theta)
        wid, wexp = energy.split(theta)
        expect = np.sum(w[:, None] * r**2) / energy.size**2 + 2e-3 * wid @ wid + 1e-3 * wexp.sum()
        assert e == pytest.approx(expect, rel=1e-12)


def test_jacobian_matches_finite_differences(model):
    energy, rng = _energy(model, seed=3)
    theta = rng.normal(size=energy.n_params) * 0.1
    J = energy.jacobian(theta)
    h = 1e-6
    num = np.empty_like(J)
    for i in range(theta.size):
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        num[:, i] = (energy.residuals(tp).ravel() - energy.residuals(tm).ravel()) / (2 * h)
    assert np.abs(num - J).max() <= 1e-5 * np.abs(J).max()


def test_energy_is_resolution_independent(model):
    """Scaling the image (landmarks and pose) by k leaves the energy unchanged."""
    energy, rng = _energy(model, seed=5)
    theta = rng.normal(size=energy.n_params) * 0.1
    k = 3.7
    ref = energy.reference
    big = LandmarkEnergy(ShapeRows.from_basis(model.restrict(model.landmark_vertices)), energy.targets * k,
                         Pose(ref.scale * k, ref.rotation, ref.translation * k), energy.size * k, energy.priors)
    assert big.value_and_grad(theta)[0] == pytest.approx(energy.value_and_grad(theta)[0], rel=1e-10)


def test_pack_and_pose_invert_each_other(model):
    energy, rng = _energy(model, seed=2)
    pose = Pose.from_angles(31.0, -5.0, 9.0, 19.0, (300.0, 250.0))
    wid = rng.normal(size=energy.k_id)
    wexp = rng.uniform(0, 1, energy.k_exp)
    theta = energy.pack(wid, wexp, pose)
    back = energy.pose(theta)
    assert np.allclose(back.rotation, pose.rotation) and back.scale == pytest.approx(pose.scale)
    assert np.allclose(back.translation, pose.translation)
    assert np.allclose(energy.split(theta)[0], wid) and np.allclose(energy.split(theta)[1], wexp)


def test_preconditioner_whitens_the_gauss_newton_hessian(model):
    energy, rng = _energy(model, seed=4)
    theta = np.zeros(energy.n_params)
    H = energy.gauss_newton_hessian(theta)
    n_u = 6 + energy.k_id
    pre = Preconditioner(H, theta, n_u)
    T = np.stack([pre.theta(e) - theta for e in np.eye(energy.n_params)], axis=1)
    Hz = T.T @ H @ T
    assert np.allclose(Hz[:n_u, :n_u], np.eye(n_u), atol=1e-6)
    assert np.abs(Hz[:n_u, n_u:]).max() < 1e-6
    d = np.diag(Hz)[n_u:]
    assert np.all((d < 1.0 + 1e-6) | (np.diag(H)[n_u:] < 1e-9))
    # the chain rule of the change of variables
    g = rng.normal(size=energy.n_params)
    assert np.allclose(pre.gradient(g), T.T @ g)
