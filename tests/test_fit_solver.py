"""fit_face on synthetic ground truth: recovery, methods, warm start, determinism, errors, results."""

from __future__ import annotations

import json

import numpy as np
import pytest

from faceedit.errors import Cancelled, FitError
from faceedit.fit import ContourRound, FitOptions, FitResult, Pose, fit_face, project
from faceedit.fit.synthetic import synthesize

YAWS = (-60, -45, -30, -15, 0, 15, 30, 45, 60)


def iod(points: np.ndarray) -> float:
    return float(np.linalg.norm(points[36] - points[45]))


@pytest.fixture(scope="module")
def faces(model):
    """Two random faces per yaw (identity ~ N(0,1), 3 random expressions, pitch/roll within 10
    degrees, 300-W style contour from the true silhouette, 1.5 px noise)."""
    rng = np.random.default_rng(2024)
    out = []
    for rep in range(2):
        for yaw in YAWS:
            f = synthesize(model, rng, yaw, rng.uniform(-10, 10), rng.uniform(-10, 10), noise_px=1.5)
            out.append((yaw, f))
    return out


@pytest.fixture(scope="module")
def adaptive_fits(model, faces):
    return [fit_face(model, f.landmarks, "adaptive") for _, f in faces]


def test_adaptive_recovers_yaw_within_3_degrees(faces, adaptive_fits):
    errs = [r.pose.yaw - yaw for (yaw, _), r in zip(faces, adaptive_fits)]
    assert np.max(np.abs(errs)) < 3.0, np.round(errs, 2)


def test_adaptive_recovers_pitch_roll_and_the_landmarks(faces, adaptive_fits):
    for (_, f), r in zip(faces, adaptive_fits):
        t_yaw, t_pitch, t_roll = f.pose.angles
        assert abs(r.pose.roll - t_roll) < 5.0  # at |yaw| 60 roll and pitch couple
        assert abs(r.pose.pitch - t_pitch) < 8.0  # weak perspective: pitch trades with face shape
        scale_err = abs(r.pose.scale / f.pose.scale - 1.0)
        assert scale_err < 0.1
        d = iod(f.clean)
        inner = np.linalg.norm(r.landmarks_2d[17:] - f.clean[17:], axis=1).mean() / d
        contour = np.linalg.norm(r.landmarks_2d[:17] - f.clean[:17], axis=1).mean() / d
        assert inner < 0.03, inner  # noise alone is 1.5 px ~ 0.008
        assert contour < 0.1, contour


def test_adaptive_beats_fixed_at_large_yaw(model, faces, adaptive_fits):
    worse = []
    for (yaw, f), ra in zip(faces, adaptive_fits):
        if abs(yaw) < 45:
            continue
        rf = fit_face(model, f.landmarks, "fixed")
        worse.append(abs(rf.pose.yaw - yaw) - abs(ra.pose.yaw - yaw))
    # the fixed ICT contour vertices cannot follow the silhouette: its yaw error is larger
    assert np.mean(worse) > 2.0, worse


def test_every_method_gives_a_complete_finite_result(model, faces):
    _, f = faces[2]
    for method in ("fixed", "candidates", "adaptive"):
        r = fit_face(model, f.landmarks, method)
        assert isinstance(r, FitResult) and r.method == method
        assert r.identity.shape == (model.n_identity,) and r.expression.shape == (model.n_expression,)
        assert np.all((r.expression >= 0) & (r.expression <= 1))
        assert r.landmark_vertices.shape == (68,) and r.landmarks_2d.shape == (68, 2)
        for a in (r.identity, r.expression, r.landmarks_2d, r.residuals, r.pose.rotation):
            assert np.all(np.isfinite(a))
        assert r.fit_ms > 0 and np.isfinite(r.energy)
        assert np.allclose(r.residuals, np.linalg.norm(r.landmarks_2d - f.landmarks, axis=1))
        # the fitted mesh's landmark vertices, projected, are the reported landmarks
        mesh = model.vertices(r.identity, r.expression)
        assert np.abs(project(mesh[r.landmark_vertices], r.pose) - r.landmarks_2d).max() < 1e-3
        assert len(r.rounds) >= 1 and all(isinstance(x, ContourRound) for x in r.rounds)
        if method == "fixed":
            assert np.array_equal(r.landmark_vertices, model.landmark_vertices) and len(r.rounds) == 1
        if method == "candidates":
            cand = set(model.jawline_right_extended.tolist()) | set(model.jawline_left_extended.tolist())
            assert set(r.landmark_vertices[[*range(8), *range(9, 17)]].tolist()) <= cand
            assert np.array_equal(r.landmark_vertices[17:], model.landmark_vertices[17:])


def test_adaptive_rounds_record_every_step(model, faces):
    _, f = faces[7]  # yaw 45
    r = fit_face(model, f.landmarks, "adaptive")
    assert len(r.rounds) >= 2
    first = r.rounds[0]
    assert first.hull.shape == (0, 2) and np.array_equal(first.landmark_vertices, model.landmark_vertices)
    for rd in r.rounds[1:]:
        assert rd.hull.ndim == 2 and rd.hull.shape[0] >= 3 and rd.hull.shape[1] == 2
        assert rd.normals.shape == (17, 2) and np.allclose(np.linalg.norm(rd.normals, axis=1), 1.0)
        assert rd.contact_points.shape == (17, 2) and rd.chosen_vertices.shape == (17,)
        assert np.array_equal(rd.landmark_vertices[:17], rd.chosen_vertices)
        assert set(rd.chosen_vertices.tolist()) <= set(rd.visible_vertices.tolist())
        assert np.isfinite(rd.energy)
    energies = [rd.energy for rd in r.rounds]
    assert r.energy == pytest.approx(min(energies[1:]))  # the best contour round
    assert energies[1] < energies[0]  # the first contour update helps at 45 degrees


def test_fit_is_deterministic(model, faces):
    _, f = faces[6]
    ref = fit_face(model, f.landmarks, "adaptive")
    for _ in range(4):
        r = fit_face(model, f.landmarks, "adaptive")
        assert np.abs(r.landmarks_2d - ref.landmarks_2d).max() <= 1e-6
        assert np.abs(r.identity - ref.identity).max() <= 1e-6
        assert np.array_equal(r.landmark_vertices, ref.landmark_vertices)


def test_warm_start_converges_to_the_same_result(model, faces):
    _, f = faces[5]
    cold = fit_face(model, f.landmarks, "adaptive")
    warm = fit_face(model, f.landmarks, "adaptive", init=cold)
    assert np.abs(warm.landmarks_2d - cold.landmarks_2d).max() < 0.5
    assert abs(warm.pose.yaw - cold.pose.yaw) < 0.5
    assert warm.energy <= cold.energy * 1.001
    # a dragged landmark: the warm refit follows it like a cold fit does. The contour rounds are a
    # discrete search with several fixed points (energies a few % apart), so the contour
    # correspondences may settle elsewhere; pose, inner landmarks and energy agree closely.
    moved = f.landmarks.copy()
    moved[48] += (6.0, 3.0)
    cold2 = fit_face(model, moved, "adaptive")
    warm2 = fit_face(model, moved, "adaptive", init=cold)
    d = iod(moved)
    assert np.abs(warm2.landmarks_2d[17:] - cold2.landmarks_2d[17:]).max() < 0.02 * d
    assert np.linalg.norm(warm2.landmarks_2d[48] - moved[48]) < np.linalg.norm(cold.landmarks_2d[48] - moved[48])
    assert abs(warm2.pose.yaw - cold2.pose.yaw) < 1.0
    assert abs(warm2.energy - cold2.energy) <= 0.08 * cold2.energy


def test_progress_and_cancel(model, faces):
    _, f = faces[1]
    seen = []
    r = fit_face(model, f.landmarks, "adaptive", progress=lambda k, e: seen.append((k, e)))
    assert [k for k, _ in seen] == list(range(len(r.rounds)))
    assert all(np.isfinite(e) for _, e in seen)
    with pytest.raises(Cancelled):
        fit_face(model, f.landmarks, "adaptive", should_cancel=lambda: True)
    # a cancel at the fit's last poll still stops it (the poll count comes from a full fit)
    polls = []
    fit_face(model, f.landmarks, "adaptive", should_cancel=lambda: polls.append(1) and False)
    assert len(polls) > 3
    calls = []

    def late():
        calls.append(1)
        return len(calls) >= len(polls)

    with pytest.raises(Cancelled):
        fit_face(model, f.landmarks, "adaptive", should_cancel=late)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.full((68, 2), 100.0), "same point"),
        (np.stack([np.arange(68.0), 2 * np.arange(68.0) + 1], axis=1), "one line"),
        (np.zeros((67, 2)), "68"),
        (np.zeros((68, 3)), "shape"),
        (np.zeros(136), "shape"),
        ("not landmarks", "landmarks"),
    ],
)
def test_degenerate_landmarks_are_fit_errors(model, bad, message):
    with pytest.raises(FitError, match=message):
        fit_face(model, bad)


def test_non_finite_landmarks_are_fit_errors(model, faces):
    _, f = faces[0]
    for value in (np.nan, np.inf, -np.inf):
        L = f.landmarks.copy()
        L[30, 1] = value
        with pytest.raises(FitError, match="30"):
            fit_face(model, L)


def test_collinear_inner_landmarks_and_bad_arguments(model, faces):
    _, f = faces[0]
    L = f.landmarks.copy()
    L[17:] = np.stack([np.linspace(300, 700, 51), np.full(51, 500.0)], axis=1)
    with pytest.raises(FitError, match="inner"):
        fit_face(model, L)
    with pytest.raises(FitError, match="method"):
        fit_face(model, f.landmarks, method="magic")
    with pytest.raises(FitError):
        fit_face(model, f.landmarks, init="a previous fit")
    with pytest.raises(FitError):
        FitOptions(identity_prior=-1.0)


def test_result_json_round_trip(model, faces):
    _, f = faces[8]
    r = fit_face(model, f.landmarks, "adaptive")
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    for key in ("pose", "rotation", "identity", "expression", "landmark_vertices", "landmarks_2d", "fit_ms", "rounds"):
        assert key in d
    assert set(d["pose"]) >= {"yaw", "pitch", "roll", "scale", "tx", "ty"}
    assert d["expression"] == r.expression_weights() and len(d["landmark_vertices"]) == 68
    back = FitResult.from_dict(d)
    assert np.allclose(back.pose.rotation, r.pose.rotation) and back.pose.yaw == pytest.approx(r.pose.yaw)
    assert np.allclose(back.identity, r.identity) and np.allclose(back.expression, r.expression)
    assert np.array_equal(back.landmark_vertices, r.landmark_vertices)
    assert len(back.rounds) == len(r.rounds)
    for a, b in zip(back.rounds, r.rounds):
        assert np.allclose(a.hull, b.hull) and np.array_equal(a.chosen_vertices, b.chosen_vertices)
    # a saved result warm-starts a fit
    assert fit_face(model, f.landmarks, "adaptive", init=back).energy <= r.energy * 1.001
    with pytest.raises(FitError):
        FitResult.from_dict({"pose": {}})


def test_pose_from_angles_matches_the_fit_convention(model):
    """A face synthesized at yaw +30 is fitted at yaw ~ +30 (the same convention both ways)."""
    rng = np.random.default_rng(5)
    f = synthesize(model, rng, 30.0, 0.0, 0.0, noise_px=0.0)
    r = fit_face(model, f.landmarks, "adaptive")
    assert isinstance(r.pose, Pose) and r.pose.yaw == pytest.approx(30.0, abs=3.0)


def test_gaze_shapes_are_not_fitted_by_default(model):
    """68 landmarks carry no pupil: the eye-gaze shapes stay 0 unless the options free them."""
    from datapaths import shared_path
    from faceedit.fit.solver import GAZE_SHAPES
    from faceedit.io.landmark_files import read_landmarks

    lm = read_landmarks(shared_path("data", "fixtures", "lfpw_image_0010.pts"))
    r = fit_face(model, lm, "adaptive")
    w = r.expression_weights()
    assert len(GAZE_SHAPES) == 8 and all(w[n] == 0.0 for n in GAZE_SHAPES)
    assert sum(v > 0 for v in w.values()) > 0  # the other shapes are still fitted
    free = fit_face(model, lm, "adaptive", options=FitOptions(unfitted_expressions=()))
    assert max(free.expression_weights()[n] for n in GAZE_SHAPES) > 0.0
