"""The compiled kernels of faceedit.fit (faceedit/fit/_kernels.c) against their numpy reference
code, on the contour rounds of real fits (HELEN test annotations from ../shared) and on hand-made
edge cases.  The numpy path is what runs with FACEEDIT_NO_KERNELS=1 (or where the extension is not
built)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from datapaths import shared_path

N_FACES = 12


@pytest.fixture(autouse=True)
def kernels_on(monkeypatch):
    """Every test starts with the kernels on (also under FACEEDIT_NO_KERNELS=1 in the environment)."""
    monkeypatch.setenv("FACEEDIT_NO_KERNELS", "0")


@pytest.fixture
def numpy_only(monkeypatch):
    """Run a block on the numpy reference code: call it with True, then False to restore."""
    def switch(on: bool):
        monkeypatch.setenv("FACEEDIT_NO_KERNELS", "1" if on else "0")
    return switch


def _require_kernels():
    from faceedit.fit import kernels

    if not kernels.AVAILABLE:
        pytest.skip("faceedit.fit._kernels is not built (no C compiler at install?)")


def test_the_fit_kernels_are_built():
    from faceedit.fit import kernels

    _require_kernels()
    assert kernels.native() is not None


@pytest.fixture(scope="module")
def helen():
    from faceedit.io.landmark_files import read_landmarks

    files = sorted(Path(shared_path("data", "helen-test")).glob("*.pts"))[:: 330 // N_FACES][:N_FACES]
    return [read_landmarks(f) for f in files]


@pytest.fixture(scope="module")
def round_states(model, helen):
    """(fit basis, targets, state) before every contour round of the adaptive fits of the faces."""
    import os

    from faceedit.fit import solver as S

    old = os.environ.get("FACEEDIT_NO_KERNELS")
    os.environ["FACEEDIT_NO_KERNELS"] = "1"
    seen = []
    orig = S.adaptive_update

    def record(fb, targets, state, options):
        seen.append((fb, targets, state, options))
        return orig(fb, targets, state, options)

    S.adaptive_update = record
    try:
        for L in helen:
            S.fit_face(model, L, "adaptive")
    finally:
        S.adaptive_update = orig
        if old is None:
            del os.environ["FACEEDIT_NO_KERNELS"]
        else:
            os.environ["FACEEDIT_NO_KERNELS"] = old
    assert len(seen) >= 2 * N_FACES
    return seen


def test_vertex_normals_kernel_is_the_numpy_code(round_states, numpy_only):
    from faceedit.fit import contour as C

    _require_kernels()
    for fb, _, state, _ in round_states:
        verts = fb.stencil_vertices(state.identity, state.expression)
        numpy_only(True)
        ref = C.vertex_normals(verts, fb.candidates.stencil_triangles)
        numpy_only(False)
        got = C.vertex_normals(verts, fb.candidates.stencil_triangles)
        assert np.array_equal(got, ref)  # same operations in the same order: bit-identical


def test_vertex_normals_kernel_refuses_bad_indices():
    from faceedit.fit import kernels

    _require_kernels()
    v = np.zeros((3, 3))
    with pytest.raises(IndexError):
        kernels.native().vertex_normals(v, np.array([[0, 1, 3]], np.int64), np.empty_like(v))
    with pytest.raises(ValueError):
        kernels.native().vertex_normals(v, np.array([[0, 1, 2]], np.int64), np.empty((2, 3)))


def _same_cycle(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two rows of hull vertices (H,) or hull points (H,2) are one cycle from another start."""
    if a.shape != b.shape or a.size == 0:
        return False
    i = np.flatnonzero(np.all((a == b[0]).reshape(a.shape[0], -1), axis=1))
    return i.size == 1 and np.array_equal(np.roll(a, -i[0], axis=0), b)


def test_hull_kernel_is_qhull_on_the_projected_candidates(round_states, numpy_only):
    from faceedit.fit import contour as C
    from faceedit.fit.solver import candidate_geometry

    _require_kernels()
    for fb, _, state, _ in round_states:
        projected, _ = candidate_geometry(fb, state)
        numpy_only(True)
        ref = C.convex_hull(projected)
        numpy_only(False)
        got = C.convex_hull(projected)
        assert _same_cycle(ref, got)
        assert projected[got, 0].argmin() == 0  # starts at the smallest x


@pytest.mark.parametrize("seed", range(6))
def test_hull_kernel_is_qhull_on_hard_point_sets(seed, numpy_only):
    """Integer grids (many collinear and repeated points), a circle (every point on the hull),
    a thin sliver, random clouds."""
    from faceedit.fit import contour as C

    _require_kernels()
    rng = np.random.default_rng(seed)
    sets = [
        rng.integers(0, 6, size=(200, 2)).astype(np.float64),
        np.stack([np.cos(t := np.sort(rng.uniform(0, 2 * np.pi, 300))), np.sin(t)], 1) * 200 + 300,
        np.stack([rng.uniform(0, 1000, 100), rng.uniform(0, 1e-3, 100)], 1),
        rng.normal(size=(1546, 2)) * [80, 120] + [400, 300],
        rng.uniform(-1, 1, size=(5, 2)),
    ]
    for k, pts in enumerate(sets):
        numpy_only(True)
        ref = C.convex_hull(pts)
        numpy_only(False)
        got = C.convex_hull(pts)
        # the same points in the same order (of repeated points either may be named)
        assert _same_cycle(pts[ref], pts[got]), (k, ref, got)


def test_contact_and_nearest_visible_kernels_are_the_numpy_code(round_states, numpy_only):
    """Every step after the hull of every round: the same contact points and vertices, bit for bit."""
    from faceedit.fit import contour as C
    from faceedit.fit.energy import face_size
    from faceedit.fit.solver import CONTOUR, INNER, candidate_geometry

    _require_kernels()
    for fb, targets, state, options in round_states:
        projected, normals3 = candidate_geometry(fb, state)
        hull = projected[C.convex_hull(projected)]
        nrm = C.contour_normals(targets[CONTOUR], targets[INNER].mean(0))
        visible = C.visible_mask(normals3, state.pose.rotation)
        out = {}
        for off in (True, False):
            numpy_only(off)
            for dist in (None, options.max_contact_distance * face_size(targets), 0.02 * face_size(targets)):
                contacts = C.contact_points(targets[CONTOUR], nrm, hull, max_distance=dist)
                out[off, dist] = (contacts, C.nearest_visible(contacts, projected, visible))
        for (off, dist), (contacts, chosen) in out.items():
            ref_contacts, ref_chosen = out[True, dist]
            assert np.array_equal(contacts, ref_contacts) and np.array_equal(chosen, ref_chosen)


def test_contact_kernel_on_hand_made_cases(numpy_only):
    """Landmarks inside, outside and on a square hull; normals that miss it; a far hit."""
    from faceedit.fit import contour as C

    _require_kernels()
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    pts = np.array([[5.0, 5.0], [12.0, 5.0], [5.0, -3.0], [10.0, 5.0], [20.0, 20.0], [0.0, 0.0], [5.0, 5.0]])
    nrm = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0], [1.0, 0.0], [-0.6, -0.8], [0.6, 0.8]])
    for dist in (None, 4.0, -1.0):
        numpy_only(True)
        ref = C.contact_points(pts, nrm, square, max_distance=dist)
        numpy_only(False)
        got = C.contact_points(pts, nrm, square, max_distance=dist)
        assert np.array_equal(got, ref), dist
    vis = np.array([False, True, True, False])
    numpy_only(False)
    assert C.nearest_visible(pts, square, vis).tolist() == [1, 1, 1, 1, 2, 1, 1]
    with pytest.raises(Exception, match="faces the camera"):
        C.nearest_visible(pts, square, np.zeros(4, bool))


def test_energy_kernel_is_the_numpy_energy(model, round_states):
    """Value and gradient at the start of every round and at random points around it."""
    from faceedit.fit.energy import LandmarkEnergy, Priors, face_size
    from faceedit.fit.solver import _weights

    _require_kernels()
    rng = np.random.default_rng(1)
    for fb, targets, state, options in round_states:
        for weights in (_weights(options), None):
            energy = LandmarkEnergy(fb.take(state.landmark_vertices), targets, state.pose, face_size(targets),
                                    Priors(options.identity_prior, options.expression_prior), weights)
            assert energy._kernel is not None
            theta0 = energy.pack(state.identity, state.expression)
            for theta in (theta0, theta0 + rng.normal(size=theta0.size) * 0.05):
                e, g = energy.value_and_grad(theta)
                e_ref, g_ref = energy.value_and_grad_numpy(theta)
                assert e == pytest.approx(e_ref, rel=1e-12)
                assert np.abs(g - g_ref).max() <= 1e-11 * np.abs(g_ref).max()


def test_energy_kernel_refuses_malformed_input(model, round_states):
    from faceedit.fit.energy import LandmarkEnergy, Priors, face_size

    _require_kernels()
    fb, targets, state, options = round_states[0]
    energy = LandmarkEnergy(fb.take(state.landmark_vertices), targets, state.pose, face_size(targets), Priors(1e-3, 1e-2))
    theta = energy.pack(state.identity, state.expression)
    k, g = energy._kernel, np.empty(theta.size)
    with pytest.raises(ValueError):
        k.energy(energy._plan[:-1], energy.shape_matrix, theta, g)
    with pytest.raises(ValueError):
        k.energy(energy._plan, energy.shape_matrix[:-1], theta, g)
    with pytest.raises(ValueError):
        k.energy(energy._plan, energy.shape_matrix, theta[:-1], g)
    with pytest.raises(ValueError):
        k.energy(energy._plan, energy.shape_matrix, theta.astype(np.float32), g)


def test_adaptive_fits_are_the_same_with_the_kernels(model, helen, numpy_only):
    from faceedit.fit import fit_face

    _require_kernels()
    for L in helen[:6]:
        numpy_only(True)
        ref = fit_face(model, L, "adaptive")
        numpy_only(False)
        got = fit_face(model, L, "adaptive")
        # the energy's sums run in another order: L-BFGS-B may stop an iterate apart (over all 330
        # HELEN test faces: median 2e-13 px, at most 0.064 px, the same correspondences)
        assert np.array_equal(got.landmark_vertices, ref.landmark_vertices)
        assert np.abs(got.landmarks_2d - ref.landmarks_2d).max() < 0.1
        assert got.energy == pytest.approx(ref.energy, rel=1e-4)
        assert len(got.rounds) == len(ref.rounds)
