"""The multilinear (HOSVD) face model, checked on a data tensor sampled from the real
ICT-FaceKit model and written/read as a FaceWarehouse-like dataset of OBJ files."""

from __future__ import annotations

import numpy as np
import pytest

from faceedit.errors import ModelError
from faceedit.model.multilinear import (
    MultilinearModel,
    build_multilinear,
    hosvd_spectra,
    load_multilinear,
    rank_for_energy,
    read_facewarehouse_like,
    read_obj_mesh,
    truncation_bounds,
    write_facewarehouse_like,
)

N_PEOPLE, N_EXPR = 8, 6
PEOPLE = [f"id_{i}" for i in range(N_PEOPLE)]
EXPRS = ["e0_neutral"] + [f"e{k}" for k in range(1, N_EXPR)]


# -- data -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sampled(model):
    """I=8 random identities (N(0,1) over the 100 modes) x E=6 expressions (neutral +
    5 sparse random weight vectors in [0,1]) of the ICT model on its face region."""
    rng = np.random.default_rng(20200)
    ids = model.region("face")
    w_id = rng.standard_normal((N_PEOPLE, model.n_identity))
    w_exp = np.zeros((N_EXPR, model.n_expression))
    for e in range(1, N_EXPR):
        active = rng.choice(model.n_expression, size=4, replace=False)
        w_exp[e, active] = rng.uniform(0.0, 1.0, size=4)
    n = ids.size
    # the ICT model is additive: mesh(i, e) = neutral + identity part(i) + expression part(e)
    id_part = w_id @ model.identity_basis[:, ids].reshape(model.n_identity, -1).astype(np.float64)
    exp_part = w_exp @ model.expression_basis[:, ids].reshape(model.n_expression, -1).astype(np.float64)
    neutral = model.neutral[ids].reshape(-1).astype(np.float64)
    tensor = (neutral + id_part[:, None] + exp_part[None]).reshape(N_PEOPLE, N_EXPR, n, 3).astype(np.float32)
    # spot-check the additive shortcut against the model's own evaluation
    np.testing.assert_allclose(tensor[3, 2], model.vertices(w_id[3], w_exp[2], ids), atol=1e-4)
    keep = np.isin(model.triangles, ids).all(axis=1)
    local = np.full(model.n_vertices, -1, np.int64)
    local[ids] = np.arange(n)
    triangles = local[model.triangles[keep]].astype(np.int32)
    landmarks = local[model.landmark_vertices]
    assert (landmarks >= 0).all()
    return tensor, triangles, landmarks


@pytest.fixture(scope="module")
def dataset(sampled, tmp_path_factory):
    tensor, triangles, _ = sampled
    root = tmp_path_factory.mktemp("facewarehouse_like")
    write_facewarehouse_like(root, tensor, triangles, PEOPLE, EXPRS)
    return read_facewarehouse_like(root)


@pytest.fixture(scope="module")
def full(dataset, sampled):
    tensor, people, exprs, triangles = dataset
    return build_multilinear(
        tensor, N_PEOPLE, N_EXPR, triangles=triangles, person_names=people, expression_names=exprs,
        landmark_vertices=sampled[2], metadata={"source": "ICT samples"},
    )


def _unfolding_spectra(tensor: np.ndarray, center: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reference singular values of the three unfoldings, straight from np.linalg.svd."""
    d = tensor.astype(np.float64)
    if center:
        d = d - d.mean(axis=(0, 1))
    i, e = d.shape[:2]
    s_id = np.linalg.svd(d.reshape(i, -1), compute_uv=False)
    s_exp = np.linalg.svd(d.transpose(1, 0, 2, 3).reshape(e, -1), compute_uv=False)
    s_vert = np.linalg.svd(d.reshape(i * e, -1), compute_uv=False)
    return s_id, s_exp, s_vert


def _reconstruction_error(m: MultilinearModel, tensor: np.ndarray) -> tuple[float, float]:
    """(Frobenius error, max abs error) of the model over every data sample, via weights_of."""
    sub = m.restrict(np.arange(m.n_vertices))
    err2, worst = 0.0, 0.0
    for i in range(tensor.shape[0]):
        for e in range(tensor.shape[1]):
            diff = sub.vertices(*m.weights_of(i, e)) - tensor[i, e]
            err2 += float(np.sum(diff**2))
            worst = max(worst, float(np.abs(diff).max()))
    return float(np.sqrt(err2)), worst


# -- the dataset layout -------------------------------------------------------------------
def test_dataset_reads_back_exactly(dataset, sampled):
    tensor, people, exprs, triangles = dataset
    assert people == PEOPLE and exprs == EXPRS
    assert tensor.shape == sampled[0].shape and tensor.dtype == np.float32
    np.testing.assert_array_equal(tensor, sampled[0])  # %.9g round-trips float32 exactly
    np.testing.assert_array_equal(triangles, sampled[1])


# -- full rank ----------------------------------------------------------------------------
@pytest.mark.parametrize("center", [False, True])
def test_full_rank_reproduces_every_sample(dataset, center):
    tensor = dataset[0]
    m = build_multilinear(tensor, N_PEOPLE, N_EXPR, center=center, triangles=dataset[3])
    assert m.core.shape == (3 * tensor.shape[2], N_PEOPLE, N_EXPR) and m.core.dtype == np.float32
    assert (m.mean is not None) == center
    err, worst = _reconstruction_error(m, tensor)
    assert worst < 1e-4, worst  # cm
    assert m.relative_error < 1e-6 and m.rms_error < 1e-5
    # the float32 evaluation path agrees too
    for i, e in [(0, 0), (7, 5), (3, 2)]:
        np.testing.assert_allclose(m.vertices(*m.weights_of(i, e)), tensor[i, e], atol=1e-4)
    # the HOSVD spectra are those of the unfoldings (independent reference: np.linalg.svd)
    s_id, s_exp, _ = _unfolding_spectra(tensor, center)
    np.testing.assert_allclose(m.sv_id, s_id, atol=1e-6 * s_id[0])
    np.testing.assert_allclose(m.sv_exp, s_exp, atol=1e-6 * s_exp[0])
    # factor matrices are orthonormal
    np.testing.assert_allclose(m.U_id.T @ m.U_id, np.eye(N_PEOPLE), atol=1e-10)
    np.testing.assert_allclose(m.U_exp.T @ m.U_exp, np.eye(N_EXPR), atol=1e-10)


def test_defaults_are_the_data_average(dataset, full):
    tensor = dataset[0]
    average = tensor.astype(np.float64).mean(axis=(0, 1))
    np.testing.assert_allclose(full.vertices(), average, atol=1e-4)
    centred = build_multilinear(tensor, N_PEOPLE, N_EXPR, center=True)
    np.testing.assert_allclose(centred.vertices(), average, atol=1e-4)
    np.testing.assert_allclose(centred.vertices(np.zeros(N_PEOPLE), np.zeros(N_EXPR)), average, atol=1e-4)


# -- truncation -----------------------------------------------------------------------------
@pytest.mark.parametrize("center", [False, True])
def test_truncation_degrades_gracefully(dataset, center):
    tensor = dataset[0]
    s_id, s_exp, _ = _unfolding_spectra(tensor, center)
    ranks = [(8, 6), (8, 4), (6, 6), (6, 4), (4, 4), (4, 2), (2, 2), (2, 1), (1, 1)]
    errors = {}
    for r_id, r_exp in ranks:
        m = build_multilinear(tensor, r_id, r_exp, center=center)
        err, _ = _reconstruction_error(m, tensor)
        errors[r_id, r_exp] = err
        tail_id, tail_exp = np.sum(s_id[r_id:] ** 2), np.sum(s_exp[r_exp:] ** 2)
        # Eckart-Young on each unfolding (lower) and the HOSVD bound (upper)
        slack = 1e-6 * s_id[0]
        assert np.sqrt(max(tail_id, tail_exp)) - slack <= err <= np.sqrt(tail_id + tail_exp) + slack
        lo, hi = truncation_bounds(m.sv_id, m.sv_exp, r_id, r_exp)
        assert lo - slack <= err <= hi + slack
        if r_id == N_PEOPLE or r_exp == N_EXPR:  # one mode truncated: exactly the optimum
            assert err == pytest.approx(np.sqrt(tail_id + tail_exp), rel=1e-5, abs=1e-3)
        # the model reports the error it achieves
        variation = np.sqrt(np.sum((tensor.astype(np.float64) - tensor.mean(axis=(0, 1), dtype=np.float64)) ** 2))
        assert m.relative_error == pytest.approx(err / variation, rel=1e-4, abs=1e-7)
    # monotone: dropping rank in either mode never lowers the error ...
    for p, q in [(p, q) for p in ranks for q in ranks if q != p and q[0] <= p[0] and q[1] <= p[1]]:
        assert errors[q] >= errors[p] - 1e-6 * s_id[0], (p, q, errors)
    # ... and along this chain it always raises it (ties elsewhere are possible: the ICT data are
    # additive, so once the centred identity subspace drops the constant vector the expression
    # mode of what remains has rank 1, e.g. (2, 2) and (2, 1) tie for the centred model)
    chain = [(8, 6), (8, 4), (6, 4), (4, 4), (4, 2), (2, 2), (1, 1)]
    for p, q in zip(chain, chain[1:]):
        assert errors[q] > errors[p] + 1e-3, (p, q, errors)
    assert errors[8, 6] < 1e-3 < errors[8, 4]


def test_truncated_factors_are_leading_columns(dataset, full):
    m = build_multilinear(dataset[0], 3, 2)
    np.testing.assert_allclose(m.U_id, full.U_id[:, :3], atol=1e-9)
    np.testing.assert_allclose(m.U_exp, full.U_exp[:, :2], atol=1e-9)
    np.testing.assert_allclose(m.core.reshape(-1, 3, 2), full.core[:, :3, :2], atol=1e-4)


def test_vertex_mode_truncation(dataset):
    tensor = dataset[0]
    _, _, s_vert = _unfolding_spectra(tensor, False)
    untruncated = build_multilinear(tensor, 6, 4)
    same = build_multilinear(tensor, 6, 4, r_vert=N_PEOPLE * N_EXPR)
    np.testing.assert_allclose(same.core, untruncated.core, atol=2e-4)
    assert same.relative_error == pytest.approx(untruncated.relative_error, rel=1e-4)
    m = build_multilinear(tensor, 6, 4, r_vert=10)
    np.testing.assert_allclose(m.sv_vert, s_vert, atol=1e-6 * s_vert[0])
    err, _ = _reconstruction_error(m, tensor)
    lo, hi = truncation_bounds(m.sv_id, m.sv_exp, 6, 4, m.sv_vert, 10)
    assert lo - 1e-3 <= err <= hi + 1e-3
    assert err > _reconstruction_error(untruncated, tensor)[0] + 1e-3


def test_spectra_and_rank_choice(dataset, full):
    s_id, s_exp = hosvd_spectra(dataset[0])
    np.testing.assert_allclose(s_id, full.sv_id, rtol=1e-9)
    np.testing.assert_allclose(s_exp, full.sv_exp, rtol=1e-9)
    assert rank_for_energy([3.0, 2.0, 1.0], 0.5) == 1  # 9/14
    assert rank_for_energy([3.0, 2.0, 1.0], 0.9) == 2  # 13/14
    assert rank_for_energy([3.0, 2.0, 1.0], 1.0) == 3
    r = rank_for_energy(full.sv_exp, 0.99)
    kept = np.sum(full.sv_exp[:r] ** 2) / np.sum(full.sv_exp**2)
    assert kept >= 0.99 > np.sum(full.sv_exp[: r - 1] ** 2) / np.sum(full.sv_exp**2)
    with pytest.raises(ModelError):
        rank_for_energy([1.0], 1.5)


# -- evaluation ------------------------------------------------------------------------------
@pytest.mark.parametrize("center", [False, True])
def test_subset_and_restrict_match_full_evaluation(dataset, center):
    m = build_multilinear(dataset[0], 5, 4, center=center)
    rng = np.random.default_rng(1)
    w_id, w_exp = rng.standard_normal(5) * 0.3, rng.uniform(0, 1, 4) * 0.3
    whole = m.vertices(w_id, w_exp)
    assert whole.shape == (m.n_vertices, 3) and whole.dtype == np.float32
    idx = rng.choice(m.n_vertices, 300, replace=False)
    np.testing.assert_allclose(m.vertices(w_id, w_exp, idx), whole[idx], atol=1e-6)
    mask = np.zeros(m.n_vertices, bool)
    mask[idx] = True
    np.testing.assert_allclose(m.vertices(w_id, w_exp, mask), whole[np.sort(idx)], atol=1e-6)
    sub = m.restrict(idx)
    assert sub.core.shape == (300, 3, 5, 4) and sub.core.dtype == np.float64
    np.testing.assert_allclose(sub.vertices(w_id, w_exp), whole[idx], atol=1e-5)
    np.testing.assert_allclose(sub.vertices(), m.vertices(indices=idx), atol=1e-5)


@pytest.mark.parametrize("center", [False, True])
def test_jacobians_match_finite_differences(dataset, sampled, center):
    m = build_multilinear(dataset[0], 6, 5, center=center)
    sub = m.restrict(sampled[2])  # the 68 landmark vertices
    rng = np.random.default_rng(2)
    w_id, w_exp = m.weights_of(4, 3)
    w_id, w_exp = w_id + 0.05 * rng.standard_normal(6), w_exp + 0.05 * rng.standard_normal(5)
    j_id, j_exp = sub.jacobians(w_id, w_exp)
    assert j_id.shape == (68, 3, 6) and j_exp.shape == (68, 3, 5)
    h = 1e-4
    for k in range(6):
        step = np.zeros(6)
        step[k] = h
        fd = (sub.vertices(w_id + step, w_exp) - sub.vertices(w_id - step, w_exp)) / (2 * h)
        np.testing.assert_allclose(j_id[:, :, k], fd, rtol=1e-6, atol=1e-6)
    for k in range(5):
        step = np.zeros(5)
        step[k] = h
        fd = (sub.vertices(w_id, w_exp + step) - sub.vertices(w_id, w_exp - step)) / (2 * h)
        np.testing.assert_allclose(j_exp[:, :, k], fd, rtol=1e-6, atol=1e-6)
    # bilinear: each Jacobian reproduces the mesh
    v = sub.vertices(w_id, w_exp)
    np.testing.assert_allclose(sub.mean + j_id @ w_id, v, atol=1e-9)
    np.testing.assert_allclose(sub.mean + j_exp @ w_exp, v, atol=1e-9)
    # the model-level call and the LinearBasis views agree
    mj_id, mj_exp = m.jacobians(w_id, w_exp, sampled[2])
    np.testing.assert_allclose(mj_id, j_id, atol=1e-12)
    np.testing.assert_allclose(mj_exp, j_exp, atol=1e-12)
    np.testing.assert_allclose(sub.fix_expression(w_exp).vertices(identity=w_id), v, atol=1e-9)
    np.testing.assert_allclose(sub.fix_identity(w_id).vertices(expression=w_exp), v, atol=1e-9)


def test_weights_of_and_bad_inputs(full):
    a = full.weights_of("id_3", "e2")
    b = full.weights_of(3, 2)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(full.weights_of(-1, -1)[0], full.U_id[-1])
    bad_calls = [
        lambda: full.weights_of("nobody", 0),
        lambda: full.weights_of(0, "no_such_expression"),
        lambda: full.weights_of(N_PEOPLE, 0),
        lambda: full.weights_of(0, 1.5),
        lambda: full.vertices(np.zeros(N_PEOPLE + 1), np.zeros(N_EXPR)),
        lambda: full.vertices(np.zeros(N_PEOPLE), np.full(N_EXPR, np.nan)),
        lambda: full.vertices(indices=[0, full.n_vertices]),
        lambda: full.vertices(indices=[-1]),
        lambda: full.vertices(indices=np.array([0.5])),
        lambda: full.vertices(indices=np.ones(3, bool)),
        lambda: full.restrict([full.n_vertices + 5]),
        lambda: full.restrict([0, 1]).jacobians(np.zeros(2), np.zeros(N_EXPR)),
    ]
    for call in bad_calls:
        with pytest.raises(ModelError):
            call()


def test_build_rejects_bad_input(dataset):
    tensor = dataset[0]
    for args in [(tensor, 0, 1), (tensor, 9, 1), (tensor, 1, 7), (tensor, 2.0, 1), (tensor[..., :2], 1, 1),
                 (tensor[0], 1, 1), (tensor[:, :0], 1, 1)]:
        with pytest.raises(ModelError):
            build_multilinear(*args)
    broken = tensor[:2, :2, :50].copy()
    broken[1, 1, 7, 2] = np.nan
    with pytest.raises(ModelError, match="non-finite"):
        build_multilinear(broken, 2, 2)
    with pytest.raises(ModelError):
        build_multilinear(tensor[:2, :2, :50], 2, 2, r_vert=5, person_names=["a"])


# -- storage -----------------------------------------------------------------------------------
def test_save_load_round_trip(full, tmp_path):
    path = full.save(tmp_path / "sub" / "ml.npz")
    assert sorted(p.name for p in path.parent.iterdir()) == ["ml.npz"]  # no temporary left behind
    back = load_multilinear(path)
    for k in ("core", "U_id", "U_exp", "triangles", "sv_id", "sv_exp", "sv_vert", "landmark_vertices"):
        np.testing.assert_array_equal(getattr(back, k), getattr(full, k))
    assert back.mean is None
    assert back.person_names == full.person_names and back.expression_names == full.expression_names
    assert back.metadata == {"source": "ICT samples"} and back.name == full.name
    assert back.relative_error == full.relative_error and back.rms_error == full.rms_error
    w = full.weights_of(2, 4)
    np.testing.assert_array_equal(back.vertices(*w), full.vertices(*w))


def test_save_load_centred_and_damaged(dataset, tmp_path):
    m = build_multilinear(dataset[0][:, :, :500], 4, 3, center=True)
    back = MultilinearModel.load(m.save(tmp_path / "c.npz"))
    np.testing.assert_array_equal(back.mean, m.mean)
    assert back.landmark_vertices is None and back.triangles.shape == (0, 3)
    (tmp_path / "junk.npz").write_bytes(b"not a zip file at all")
    np.savez(tmp_path / "foreign.npz", a=np.zeros(3))
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes((tmp_path / "c.npz").read_bytes()[:2000])
    for p in ["junk.npz", "foreign.npz", "truncated.npz", "missing.npz"]:
        with pytest.raises(ModelError):
            load_multilinear(tmp_path / p)


# -- reader errors and OBJ variants ------------------------------------------------------------
def _tiny(tmp_path, people=2, exprs=3):
    rng = np.random.default_rng(3)
    tensor = rng.standard_normal((people, exprs, 5, 3))
    tris = np.array([[0, 1, 2], [0, 2, 3], [3, 2, 4]])
    root = tmp_path / "tiny"
    write_facewarehouse_like(root, tensor, tris)
    return root, tensor, tris


def test_reader_errors_name_the_offending_file(tmp_path):
    root, tensor, tris = _tiny(tmp_path)
    t, people, exprs, tri = read_facewarehouse_like(root)
    assert people == ["person_000", "person_001"] and exprs == ["expr_0", "expr_1", "expr_2"]
    np.testing.assert_allclose(t, tensor, rtol=1e-6)  # float32 by default
    np.testing.assert_allclose(read_facewarehouse_like(root, dtype=np.float64)[0], tensor, rtol=1e-8)

    # mismatched vertex count
    bad = root / "person_001" / "expr_1.obj"
    original = bad.read_text()
    bad.write_text(original + "v 1 2 3\n")
    with pytest.raises(ModelError, match=r"person_001.expr_1\.obj has 6 vertices"):
        read_facewarehouse_like(root)
    # different faces
    bad.write_text(original.replace("f 1 3 4", "f 1 4 3"))
    with pytest.raises(ModelError, match=r"person_001.expr_1\.obj has different faces"):
        read_facewarehouse_like(root)
    # malformed vertex line
    bad.write_text(original.replace("v ", "v x", 1))
    with pytest.raises(ModelError, match=r"expr_1\.obj: malformed vertex"):
        read_facewarehouse_like(root)
    # missing expression file
    bad.unlink()
    with pytest.raises(ModelError, match=r"person_001.expr_1\.obj is missing"):
        read_facewarehouse_like(root)
    # an expression the first person lacks
    bad.write_text(original)
    (root / "person_001" / "smile.obj").write_text(original)
    with pytest.raises(ModelError, match=r"smile\.obj has no counterpart"):
        read_facewarehouse_like(root)
    # a person folder without OBJs
    (root / "person_001" / "smile.obj").unlink()
    (root / "person_002").mkdir()
    (root / "person_002" / "notes.txt").write_text("no meshes here")
    with pytest.raises(ModelError, match=r"person_002 holds no \.obj"):
        read_facewarehouse_like(root)
    # empty and missing dataset folders
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "README.txt").write_text("loose files are not people")
    with pytest.raises(ModelError, match="no person folders"):
        read_facewarehouse_like(tmp_path / "empty")
    with pytest.raises(ModelError, match="does not exist"):
        read_facewarehouse_like(tmp_path / "nowhere")
    with pytest.raises(ModelError, match="no 'TrainingPose' subfolder"):
        read_facewarehouse_like(tmp_path / "empty" / ".." / "tiny", subdir="TrainingPose")


def test_writer_validates_and_reader_sorts_naturally(tmp_path):
    tensor = np.random.default_rng(4).standard_normal((2, 11, 4, 3))
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    root = write_facewarehouse_like(tmp_path / "fw", tensor, tris, ["Tester_10", "Tester_2"],
                                    [f"pose_{k}" for k in range(11)], subdir="TrainingPose")
    t, people, exprs, _ = read_facewarehouse_like(root, subdir="TrainingPose", dtype=np.float64)
    assert people == ["Tester_2", "Tester_10"]
    assert exprs == [f"pose_{k}" for k in range(11)]  # pose_10 after pose_9
    np.testing.assert_allclose(t[0], tensor[1], rtol=1e-8)
    for people_names in (["a", "a"], ["a", "b/c"], ["a", ".hidden"], ["a"]):
        with pytest.raises(ModelError):
            write_facewarehouse_like(tmp_path / "bad", tensor, tris, people_names)
    with pytest.raises(ModelError):
        write_facewarehouse_like(tmp_path / "bad", tensor, np.array([[0, 1, 4]]))


def test_obj_variants(tmp_path):
    p = tmp_path / "variants.obj"
    p.write_text(
        "# comment\nmtllib x.mtl\n"
        "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\nv 0 1 0 1 1 1\nv 0.5 0.5 1 0 0 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n"
        "usemtl skin\nf 1/1/1 2/2/1 3/3/1 4/1/1\nf -1//1 -5//1 -4//1\n"
    )
    verts, tris = read_obj_mesh(p)
    np.testing.assert_array_equal(verts[4], [0.5, 0.5, 1.0])
    np.testing.assert_array_equal(tris, [[0, 1, 2], [0, 2, 3], [4, 0, 1]])
    p.write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
    with pytest.raises(ModelError, match="outside"):
        read_obj_mesh(p)
    p.write_text("f 1 2 3\n")
    with pytest.raises(ModelError, match="no vertices"):
        read_obj_mesh(p)
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n")
    with pytest.raises(ModelError, match="malformed face"):
        read_obj_mesh(p)
