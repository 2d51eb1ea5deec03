"""The face model: reading the real ICT Face Model Light (folder, .zip, .tar.xz), its
annotations against ICT's README, symmetry, evaluation, the compiled store, the
FACS table and the `faceedit model` command.

The 26 MB tar.xz is decompressed twice per session: once by ``read_ict`` (the
tar path under test) and once to extract a folder from which the folder, zip and
broken variants are derived (symlinks, so they cost no copying)."""

from __future__ import annotations

import functools
import http.server
import json
import re
import socket
import tarfile
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.cli import main as cli_main
from faceedit.errors import ModelError, ModelNotInstalledError
from faceedit.model import load_model, save_model
from faceedit.model.facs import load_facs, parse_facs
from faceedit.model.ict import N_IDENTITY, NEUTRAL, read_ict
from faceedit.model.install import download_upstream, install_model
from faceedit.model.store import model_info
from faceedit.model.symmetry import mirror_vectors, symmetric_error, symmetry_map

ARRAYS = ("neutral", "identity_basis", "expression_basis", "triangles", "uv_coords", "triangle_uvs",
          "landmark_vertices", "jawline_right", "jawline_left", "jawline_right_extended",
          "jawline_left_extended", "symmetry")

# Apple ARKit ARFaceAnchor.BlendShapeLocation, the 52 names ICT's README says it follows.
ARKIT = (
    "eyeBlinkLeft eyeLookDownLeft eyeLookInLeft eyeLookOutLeft eyeLookUpLeft eyeSquintLeft eyeWideLeft "
    "eyeBlinkRight eyeLookDownRight eyeLookInRight eyeLookOutRight eyeLookUpRight eyeSquintRight eyeWideRight "
    "jawForward jawLeft jawRight jawOpen mouthClose mouthFunnel mouthPucker mouthLeft mouthRight "
    "mouthSmileLeft mouthSmileRight mouthFrownLeft mouthFrownRight mouthDimpleLeft mouthDimpleRight "
    "mouthStretchLeft mouthStretchRight mouthRollLower mouthRollUpper mouthShrugLower mouthShrugUpper "
    "mouthPressLeft mouthPressRight mouthLowerDownLeft mouthLowerDownRight mouthUpperUpLeft mouthUpperUpRight "
    "browDownLeft browDownRight browInnerUp browOuterUpLeft browOuterUpRight cheekPuff cheekSquintLeft "
    "cheekSquintRight noseSneerLeft noseSneerRight tongueOut"
).split()

# ICT README "Multi-PIE 68 point facial landmarks indices" (the documented expected value).
MULTI_PIE_68 = (
    1225, 1888, 1052, 367, 1719, 1722, 2199, 1447, 966, 3661, 4390, 3927, 3924, 2608, 3272, 4088, 3443, 268,
    493, 1914, 2044, 1401, 3615, 4240, 4114, 2734, 2509, 978, 4527, 4942, 4857, 1140, 2075, 1147, 4269, 3360,
    1507, 1542, 1537, 1528, 1518, 1511, 3742, 3751, 3756, 3721, 3725, 3732, 5708, 5695, 2081, 0, 4275, 6200,
    6213, 6346, 6461, 5518, 5957, 5841, 5702, 5711, 5533, 6216, 6207, 6470, 5517, 5966,
)

# iBUG 68-point mirror table (0-based): each point and its left-right counterpart.
IBUG_MIRROR = (
    [(i, 16 - i) for i in range(17)]                      # jaw 0-16, 8 on the midline
    + [(17 + i, 26 - i) for i in range(10)]               # brows 17-26
    + [(27, 27), (28, 28), (29, 29), (30, 30)]            # nose bridge
    + [(31, 35), (32, 34), (33, 33), (34, 32), (35, 31)]  # nostrils
    + [(36, 45), (37, 44), (38, 43), (39, 42), (40, 47), (41, 46)]  # right eye <-> left eye
    + [(45, 36), (44, 37), (43, 38), (42, 39), (47, 40), (46, 41)]
    + [(48 + i, 54 - i) for i in range(7)]                # upper outer lip 48-54
    + [(55, 59), (56, 58), (57, 57), (58, 56), (59, 55)]  # lower outer lip
    + [(60, 64), (61, 63), (62, 62), (63, 61), (64, 60)]  # upper inner lip
    + [(65, 67), (66, 66), (67, 65)]                      # lower inner lip
)

# README topology rows -> our vertex mask names
README_MASKS = {
    "face": "Face", "narrow_face": "Narrow face area", "head_neck": "Head and Neck",
    "mouth_socket": "Mouth socket", "eye_socket_left": "Eye socket left", "eye_socket_right": "Eye socket right",
    "gums_tongue": "Gums and tongue", "teeth": "Teeth", "eyeball_left": "Eyeball left",
    "eyeball_right": "Eyeball right", "lacrimal_fluid_left": "Lacrimal fluid left",
    "lacrimal_fluid_right": "Lacrimal fluid right", "eye_blend_left": "Eye blend left",
    "eye_blend_right": "Eye blend right", "eye_occlusion_left": "Eye occlusion left",
    "eye_occlusion_right": "Eye occlusion right", "eyelashes_left": "Eyelashes left",
    "eyelashes_right": "Eyelashes right", "sclera_left": "Sclera left", "iris_left": "Iris left",
    "sclera_right": "Sclera right", "iris_right": "Iris right",
}


# -- session fixtures -----------------------------------------------------------------
@pytest.fixture(scope="session")
def model_archive() -> Path:
    return shared_path("models", "ict-facekit.tar.xz")


@pytest.fixture(scope="session")
def tar_read(model_archive):
    """(model read from the real tar.xz, the progress calls it made)."""
    calls = []
    model = read_ict(model_archive, progress=lambda done, total, what: calls.append((done, total, what)))
    return model, calls


@pytest.fixture(scope="session")
def tar_model(tar_read):
    return tar_read[0]


@pytest.fixture(scope="session")
def ict_tree(tmp_path_factory, model_archive) -> Path:
    """The archive extracted once: ``<root>/FaceXModel/...``, ``<root>/README.md``."""
    root = tmp_path_factory.mktemp("ict")
    with tarfile.open(model_archive) as tf:
        tf.extractall(root, filter="data")
    return root


@pytest.fixture(scope="session")
def readme(ict_tree) -> str:
    return (ict_tree / "README.md").read_text(encoding="utf-8")


@pytest.fixture(scope="session")
def index_json(ict_tree) -> dict:
    return json.loads((ict_tree / "FaceXModel" / "vertex_indices.json").read_text())


@pytest.fixture(scope="session")
def stored_zip(tmp_path_factory, ict_tree) -> Path:
    """A .zip laid out like upstream's download: ICT-FaceKit-master/FaceXModel/..."""
    path = tmp_path_factory.mktemp("zip") / "ICT-FaceKit-master.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as zf:
        zf.write(ict_tree / "README.md", "ICT-FaceKit-master/README.md")
        for f in sorted((ict_tree / "FaceXModel").iterdir()):
            zf.write(f, f"ICT-FaceKit-master/FaceXModel/{f.name}")
    return path


def variant(tmp_path: Path, ict_tree: Path, replace: dict[str, bytes | None]) -> Path:
    """A folder like ``ict_tree`` whose FaceXModel/ links to the real files, except the
    ones in ``replace`` (new content, or None: left out)."""
    dst = tmp_path / "src" / "FaceXModel"
    dst.mkdir(parents=True)
    for f in (ict_tree / "FaceXModel").iterdir():
        if f.name not in replace:
            (dst / f.name).symlink_to(f)
    for name, data in replace.items():
        if data is not None:
            (dst / name).write_bytes(data)
    return dst.parent


def real_bytes(ict_tree: Path, name: str) -> bytes:
    return (ict_tree / "FaceXModel" / name).read_bytes()


def readme_list(readme: str, heading: str) -> list[int]:
    """The comma-separated integers on the first indented line after ``heading``."""
    after = readme[readme.index(heading) + len(heading):]
    line = next(ln for ln in after.splitlines() if ln.strip())
    return [int(x) for x in line.split(",")]


def assert_same_model(a, b):
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and np.array_equal(x, y), k
    assert a.expression_names == b.expression_names
    assert sorted(a.vertex_masks) == sorted(b.vertex_masks)
    for k in a.vertex_masks:
        assert np.array_equal(a.vertex_masks[k], b.vertex_masks[k]), k


# -- the model against ICT's own documentation ---------------------------------------
def test_counts(model, readme):
    assert model.n_vertices == 26719
    assert model.n_identity == 100
    assert model.n_expression == 53
    assert model.identity_basis.shape == (100, 26719, 3) and model.expression_basis.shape == (53, 26719, 3)
    assert model.neutral.dtype == np.float32
    # README: "| #Expression blend shapes | 53 | 53 |", "| n/a | All | [0:26718] | ... | 26719 |"
    assert re.search(r"#Expression blend shapes\s*\|\s*53\s*\|", readme)
    assert re.search(r"\|\s*All\s*\|\s*\[0:26718\]", readme)
    assert model.triangles.shape[1] == 3 and 0 <= model.triangles.min() and model.triangles.max() < 26719
    assert model.triangle_uvs.max() < len(model.uv_coords)
    # UDIM-style tiles: u in [0, 7), v in [0, 1]
    assert 0 <= model.uv_coords[:, 0].min() and model.uv_coords[:, 0].max() < 7
    assert 0 <= model.uv_coords[:, 1].min() and model.uv_coords[:, 1].max() <= 1


def test_expression_names_follow_index_and_arkit(model, index_json):
    assert model.expression_names == tuple(index_json["expressions"])
    # README: ARKit names with Left/Right as _L/_R, browInnerUp and cheekPuff split in two
    as_arkit = set()
    for name in model.expression_names:
        if name in ("browInnerUp_L", "browInnerUp_R", "cheekPuff_L", "cheekPuff_R"):
            as_arkit.add(name[:-2])
        elif name.endswith("_L"):
            as_arkit.add(name[:-2] + "Left")
        elif name.endswith("_R"):
            as_arkit.add(name[:-2] + "Right")
        else:
            as_arkit.add(name)
    assert as_arkit == set(ARKIT) - {"tongueOut"}


def test_landmarks_are_the_readme_multipie_list(model, readme, index_json):
    from_readme = readme_list(readme, "Multi-PIE 68 point facial landmarks indices:")
    assert tuple(from_readme) == MULTI_PIE_68
    assert model.landmark_vertices.tolist() == list(MULTI_PIE_68)
    assert index_json["idx_to_landmark_verts"] == list(MULTI_PIE_68)


def test_jawlines_are_the_readme_lists(model, readme):
    assert model.jawline_right.tolist() == readme_list(readme, "Right jawline (substitutes 0-7 in Multi PIE):")
    assert model.jawline_left.tolist() == readme_list(readme, "Left jawline (substitutes 9-16 in Multi PIE):")
    right_ext = readme_list(readme, "Right extended jawline (superset of right jawline):")
    left_ext = readme_list(readme, "Left extended jawline (superset of left jawline):")
    assert model.jawline_right_extended.tolist() == right_ext
    assert model.jawline_left_extended.tolist() == left_ext
    assert set(model.jawline_right) <= set(right_ext) and set(model.jawline_left) <= set(left_ext)
    # the right jaw is on the subject's right (x < 0)
    assert (model.neutral[model.jawline_right_extended, 0] < 0).all()
    assert (model.neutral[model.jawline_left_extended, 0] > 0).all()


def test_vertex_masks_match_readme_tables(tar_model, readme):
    rows = {m.group(1): (int(m.group(2)), int(m.group(3)) + 1)
            for m in re.finditer(r"^\|\s*#\d+\s*\|\s*([^|]+?)\s*\|\s*\[(\d+):(\d+)\]", readme, re.M)}
    for mask, row in README_MASKS.items():
        ids = tar_model.region(mask)
        assert (ids[0], ids[-1] + 1) == rows[row], mask
        assert ids.size == rows[row][1] - rows[row][0], mask  # contiguous
    masks = tar_model.vertex_masks
    assert np.array_equal(masks["eyes"], masks["eyeball_left"] | masks["eyeball_right"] | masks["lacrimal_fluid"]
                          | masks["eye_blend"] | masks["eye_occlusion"] | masks["eyelashes"])
    assert np.array_equal(masks["lacrimal_fluid"], masks["lacrimal_fluid_left"] | masks["lacrimal_fluid_right"])
    # "left" is the subject's left: x > 0
    assert tar_model.neutral[masks["eyeball_left"], 0].min() > 0 > tar_model.neutral[masks["eyeball_right"], 0].max()


# -- symmetry -------------------------------------------------------------------------
def test_symmetry_pairs_landmarks_per_ibug_mirror_table(tar_model, model):
    lm = tar_model.landmark_vertices
    for m in (tar_model, model):
        for a, b in IBUG_MIRROR:
            assert m.symmetry[lm[a]] == lm[b], (a, b)


def test_symmetry_is_an_involution_within_mirrored_groups(tar_model):
    s = tar_model.symmetry
    n = tar_model.n_vertices
    assert np.array_equal(s[s], np.arange(n))
    masks = tar_model.vertex_masks
    for name in ("face", "head_neck", "mouth_socket", "gums_tongue", "teeth", "eyelashes_left", "eyeball_right"):
        mirrored = name.replace("left", "@").replace("right", "left").replace("@", "right")
        assert masks[mirrored][s[masks[name]]].all(), name
    err = symmetric_error(tar_model.neutral, s)
    assert err.mean() < 1e-4  # cm; ICT's mesh is symmetric to ~1e-5 cm
    assert np.percentile(err, 99.9) < 0.01
    on_plane = np.abs(tar_model.neutral[:, 0]) < 1e-6
    assert np.array_equal(s[on_plane], np.flatnonzero(on_plane))


def test_left_expressions_mirror_into_right_ones(tar_model):
    """Mirroring e.g. browDown_L's displacements through the symmetry map gives browDown_R."""
    names = tar_model.expression_names
    pairs = [(n, n[:-2] + "_R") for n in names if n.endswith("_L")]
    assert len(pairs) == 20
    for left, right in pairs:
        L = tar_model.expression_basis[names.index(left)]
        R = tar_model.expression_basis[names.index(right)]
        mirrored = mirror_vectors(L, tar_model.symmetry)
        assert np.linalg.norm(mirrored - R) < 0.1 * np.linalg.norm(R), left
        assert np.linalg.norm(L - R) > 0.5 * np.linalg.norm(R), left  # they are not the same shape
        # _L acts on the subject's left (x > 0)
        moved = np.linalg.norm(L, axis=1)
        assert (moved * tar_model.neutral[:, 0]).sum() > 0, left


def test_symmetry_map_keeps_partners_in_mirrored_groups():
    # group A: a vertex at (1,0,0) and (-1,0,0); group B has a vertex exactly at A's (-1,0,0)
    v = np.array([[1.0, 0, 0], [-1.0, 0, 0], [-1.0, 0, 0], [3.0, 1, 0], [-3.0, 1, 0]])
    plain = symmetry_map(v)
    grouped = symmetry_map(v, groups=[(0, 2, 0, 2), (2, 3, 2, 3), (3, 5, 3, 5)])
    assert grouped.tolist() == [1, 0, 2, 4, 3]
    assert plain[0] in (1, 2)
    with pytest.raises(ValueError):
        symmetry_map(v, groups=[(0, 9, 0, 9)])


def test_symmetry_map_breaks_ties_between_coincident_vertices_by_neighbours():
    # two strips meeting at x=0 with coincident vertices 2 and 3 (and their mirrors 6, 7)
    v = np.array([[1, 0, 0], [1, 1, 0], [0.5, 0, 0], [0.5, 0, 0], [2, 0, 0],
                  [-1, 0, 0], [-1, 1, 0], [-0.5, 0, 0], [-0.5, 0, 0], [-2, 0, 0]], float)
    tri = np.array([[0, 1, 2], [3, 4, 0], [5, 6, 7], [8, 9, 5]])
    s = symmetry_map(v, tri)
    assert s.tolist() == [5, 6, 7, 8, 9, 0, 1, 2, 3, 4]


# -- evaluation -----------------------------------------------------------------------
def test_subset_evaluation_equals_full_evaluation(model):
    rng = np.random.default_rng(7)
    ident = rng.normal(size=model.n_identity)
    expr = rng.uniform(0, 1, size=model.n_expression) * (rng.uniform(size=model.n_expression) < 0.3)
    full = model.vertices(ident, expr)
    idx = rng.choice(model.n_vertices, 500, replace=False)
    np.testing.assert_allclose(model.vertices(ident, expr, indices=idx), full[idx], rtol=0, atol=2e-5)
    np.testing.assert_allclose(model.vertices(None, None, indices=idx), model.neutral[idx])
    restricted = model.restrict(idx)
    assert restricted.neutral.dtype == np.float64 and restricted.identity.shape == (100, 500, 3)
    np.testing.assert_allclose(restricted.vertices(ident, expr), full[idx], rtol=0, atol=1e-4)
    # one identity mode at +1 std is that OBJ's displacement
    e = np.zeros(model.n_identity)
    e[3] = 1.0
    np.testing.assert_allclose(model.vertices(e) - model.neutral, model.identity_basis[3], atol=1e-5)
    with pytest.raises(ValueError):
        model.vertices(np.zeros(5))


# -- reading sources ------------------------------------------------------------------
def test_tar_read_reports_progress_in_bytes(tar_read, model_archive):
    _, calls = tar_read
    total = model_archive.stat().st_size
    assert len(calls) > 150
    dones = [c[0] for c in calls]
    assert dones == sorted(dones) and calls[-1][0] == calls[-1][1] == total
    assert {c[1] for c in calls} == {total}
    assert any(c[2] == "identity042.obj" for c in calls)


def test_folder_zip_and_tar_give_the_same_model(tar_model, model, ict_tree, stored_zip):
    calls = []
    from_dir = read_ict(ict_tree, progress=lambda *c: calls.append(c))
    assert_same_model(from_dir, tar_model)
    assert calls[-1][0] == calls[-1][1] and len(calls) == 1 + N_IDENTITY + 53
    from_zip = read_ict(stored_zip)
    assert_same_model(from_zip, tar_model)
    assert from_zip.source == str(stored_zip.resolve())
    # the installed model holds the same data
    for k in ("neutral", "identity_basis", "expression_basis", "triangles", "landmark_vertices"):
        assert np.array_equal(getattr(model, k), getattr(tar_model, k)), k


def test_missing_source(tmp_path):
    with pytest.raises(ModelError, match="not found"):
        read_ict(tmp_path / "nope.zip")


def test_not_an_archive(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("hello")
    with pytest.raises(ModelError, match="neither a folder, a .zip nor a .tar"):
        read_ict(f)


def test_folder_without_the_model(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "x.obj").write_text("v 0 0 0\n")
    with pytest.raises(ModelError, match=f"no {NEUTRAL} found"):
        read_ict(tmp_path)


def test_folder_lacking_an_identity_obj(tmp_path, ict_tree):
    src = variant(tmp_path, ict_tree, {"identity042.obj": None})
    with pytest.raises(ModelError, match=r"lacks 1 of the 100 identity OBJs.*identity042\.obj"):
        read_ict(src)


def test_obj_with_wrong_vertex_count(tmp_path, ict_tree):
    data = real_bytes(ict_tree, "identity001.obj")
    last = data.rindex(b"\nv ")
    broken = data[:last] + data[data.index(b"\n", last + 1):]  # drop the last vertex line
    src = variant(tmp_path, ict_tree, {"identity001.obj": broken})
    with pytest.raises(ModelError, match=r"identity001\.obj has 26718 vertices, generic_neutral_mesh\.obj has 26719"):
        read_ict(src)


def test_obj_with_different_faces(tmp_path, ict_tree):
    data = real_bytes(ict_tree, "identity000.obj")
    data = data.replace(b"\nf 874/1 12/2 871/3 873/4\n", b"\nf 12/2 874/1 871/3 873/4\n", 1)
    src = variant(tmp_path, ict_tree, {"identity000.obj": data})
    with pytest.raises(ModelError, match=r"identity000\.obj connects its vertices differently"):
        read_ict(src)


def test_malformed_vertex_line(tmp_path, ict_tree):
    data = real_bytes(ict_tree, "identity002.obj").replace(b"\nv ", b"\nv x", 1)
    src = variant(tmp_path, ict_tree, {"identity002.obj": data})
    with pytest.raises(ModelError, match=r"identity002\.obj: malformed vertex lines"):
        read_ict(src)


def test_index_naming_a_missing_expression(tmp_path, ict_tree, index_json):
    index = dict(index_json, expressions=index_json["expressions"] + ["tongueOut"])
    src = variant(tmp_path, ict_tree, {"vertex_indices.json": json.dumps(index).encode()})
    with pytest.raises(ModelError, match=r"expressions named in vertex_indices\.json have no OBJ.*tongueOut"):
        read_ict(src)


@pytest.mark.parametrize("content, message", [
    (b'{"expressions": ["jawOpen",', "not valid JSON"),
    (b"[1, 2]", "not a JSON object"),
    (b'{"expressions": [], "idx_to_landmark_verts": []}', "lists no expressions"),
    (b'{"expressions": ["jawOpen"], "idx_to_landmark_verts": [1, 2]}', "68 integer landmark vertices"),
])
def test_bad_index_file(tmp_path, ict_tree, content, message):
    src = variant(tmp_path, ict_tree, {"vertex_indices.json": content})
    with pytest.raises(ModelError, match=message):
        read_ict(src)


def test_small_tar_lacking_identities_and_truncated_tar(tmp_path, ict_tree):
    path = tmp_path / "part.tar.gz"
    with tarfile.open(path, "w:gz", compresslevel=1) as tf:
        for name in (NEUTRAL, "vertex_indices.json", "jawOpen.obj"):
            tf.add(ict_tree / "FaceXModel" / name, f"FaceXModel/{name}")
    with pytest.raises(ModelError, match="lacks 100 of the 100 identity OBJs"):
        read_ict(path)
    cut = tmp_path / "cut.tar.gz"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(ModelError, match="cannot read face model source"):
        read_ict(cut)


def test_failed_install_keeps_the_previous_model(tmp_path, ict_tree):
    dest = tmp_path / "model.npz"
    dest.write_bytes(b"previous")
    src = variant(tmp_path, ict_tree, {"identity099.obj": None})
    with pytest.raises(ModelError):
        install_model(src, dest)
    assert dest.read_bytes() == b"previous"
    with pytest.raises(ModelError, match="is a folder"):
        install_model(ict_tree, tmp_path)


# -- the compiled store ---------------------------------------------------------------
def test_damaged_compiled_files(tmp_path, model_path):
    data = model_path.read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    noise = tmp_path / "noise.npz"
    noise.write_bytes(np.random.default_rng(0).bytes(4096))
    for path in (truncated, noise, tmp_path):
        with pytest.raises(ModelError, match="damaged"):
            load_model(path)


def test_compiled_file_format_checks(tmp_path):
    def npz(name, meta, **arrays):
        path = tmp_path / name
        np.savez(path, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8), **arrays)
        return path

    with pytest.raises(ModelError, match="format version 99"):
        load_model(npz("v99.npz", {"format": "faceedit-model", "version": 99}))
    with pytest.raises(ModelError, match="not a FaceEdit model file"):
        load_model(npz("other.npz", {"format": "something-else", "version": 1}))
    with pytest.raises(ModelError, match="not a FaceEdit model file"):
        load_model(npz("list.npz", [1, 2]))
    with pytest.raises(ModelError, match="damaged"):
        load_model(npz("empty.npz", {"format": "faceedit-model", "version": 1, "expression_names": [], "masks": []}))


def test_inconsistent_compiled_file(tmp_path, model):
    import dataclasses

    bad = dataclasses.replace(model, landmark_vertices=np.array([0, 1, 99999] + [0] * 65, np.int64))
    path = save_model(bad, tmp_path / "bad.npz")
    with pytest.raises(ModelError, match="inconsistent.*out of range"):
        load_model(path)


def test_load_model_missing_path(tmp_path, monkeypatch):
    with pytest.raises(ModelNotInstalledError, match="faceedit model install"):
        load_model(tmp_path / "none.npz")
    monkeypatch.setenv("FACEEDIT_MODEL", str(tmp_path / "elsewhere.npz"))
    with pytest.raises(ModelNotInstalledError, match="elsewhere.npz"):
        load_model()


# -- download (offline: a local HTTP server, a refused port) ----------------------------
@pytest.fixture
def http_dir(tmp_path, monkeypatch):
    for var in ("http_proxy", "HTTP_PROXY", "https_proxy", "HTTPS_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(var, raising=False)
    root = tmp_path / "www"
    root.mkdir()
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    yield root, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def test_download_saves_the_archive(http_dir, tmp_path, ict_tree):
    root, base = http_dir
    with zipfile.ZipFile(root / "m.zip", "w") as zf:
        zf.write(ict_tree / "README.md", "ICT-FaceKit-master/README.md")
    calls = []
    cache = tmp_path / "cache"
    path = download_upstream(f"{base}/m.zip", cache, progress=lambda *c: calls.append(c))
    assert path.parent == cache and zipfile.is_zipfile(path)
    assert path.read_bytes() == (root / "m.zip").read_bytes()
    assert calls[-1][0] == calls[-1][1] == (root / "m.zip").stat().st_size
    assert download_upstream(f"{base}/gone.zip", cache) == path  # a complete download is reused


def test_download_failures_say_how_to_install_locally(http_dir, tmp_path):
    root, base = http_dir
    (root / "page.zip").write_text("<html>not a zip</html>")
    with pytest.raises(ModelError, match=r"not a \.zip archive.*faceedit model install PATH"):
        download_upstream(f"{base}/page.zip", tmp_path / "c1")
    with pytest.raises(ModelError, match=r"could not download.*faceedit model install PATH"):
        download_upstream(f"{base}/missing.zip", tmp_path / "c2")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ModelError, match=r"could not download.*faceedit model install PATH"):
        download_upstream(f"http://127.0.0.1:{port}/x.zip", tmp_path / "c3", timeout=5)
    assert not any((tmp_path / "c1").iterdir()) and not any((tmp_path / "c2").iterdir())


# -- FACS table -----------------------------------------------------------------------
def test_facs_table_matches_readme_and_model(model, readme):
    facs = load_facs()
    assert facs.check(model.expression_names) == []
    facs.require_match(model.expression_names)
    assert sorted(facs.shape_names) == sorted(model.expression_names)
    assert len(facs.shape_names) == len(set(facs.shape_names)) == 53
    assert [r.name for r in facs.regions] == ["brows", "eyes", "cheeks", "nose", "mouth", "jaw"]
    rows = re.findall(r"^\|\s*(AU\d+)\s+([^|]+?)\s*\|\s*([^|]+?)\s*\|\s*$", readme, re.M)
    assert len(rows) == 29
    assert [(a.code, a.name, a.shapes) for a in facs.action_units] == [
        (code, name, tuple(s.strip() for s in shapes.split("+"))) for code, name, shapes in rows
    ]
    in_au = {s: a for a in facs.action_units for s in a.shapes}
    for shape in facs.shapes:
        assert shape.au is in_au.get(shape.name), shape.name
        assert shape.region in {r.name for r in facs.regions}
    assert facs.shape("jawLeft").au_label == "AU30 Jaw sideways (left)"
    assert facs.shape("mouthSmile_R").au_label == "AU12 Lip corner puller" and facs.shape("mouthSmile_R").side == "right"
    assert facs.shape("mouthClose").au is None and facs.shape("mouthClose").side is None
    # every action unit says what it does, in words (the editor's slider tooltips)
    assert all(len(a.effect) > 3 for a in facs.action_units)
    assert facs.shape("mouthSmile_L").au.description == "AU12 lip corner puller: smile"
    assert {s.name for s in facs.region("brows").shapes} == {n for n in model.expression_names if n.startswith("brow")}
    assert {s.name for s in facs.region("jaw").shapes} == {n for n in model.expression_names if n.startswith("jaw")}


def test_facs_check_and_validation():
    facs = load_facs()
    names = [n for n in facs.shape_names if n != "jawOpen"] + ["tongueOut"]
    problems = facs.check(names)
    assert any("tongueOut" in p for p in problems) and any("jawOpen" in p for p in problems)
    with pytest.raises(ModelError, match="does not match the FACS table"):
        facs.require_match(names)
    data = json.loads((Path(__file__).resolve().parents[1] / "resources" / "facs.json").read_text())
    data["regions"][0]["shapes"].append(data["regions"][1]["shapes"][0])
    with pytest.raises(ModelError, match="more than one place"):
        parse_facs(data)
    with pytest.raises(ModelError, match="not a faceedit-facs file"):
        parse_facs({"format": "x"})
    with pytest.raises(ModelError, match="missing or malformed"):
        parse_facs({"format": "faceedit-facs", "version": 1, "action_units": [{}], "regions": []})


# -- the command line -----------------------------------------------------------------
def test_cli_model_info(model_path, capsys, monkeypatch, tmp_path):
    assert cli_main(["model", "info", str(model_path)]) == 0
    out = capsys.readouterr().out
    assert "vertices:        26719" in out and "identity modes:  100" in out and "expressions:     53" in out
    assert "landmarks:       68" in out and "format:          faceedit-model version 2" in out
    assert "start-up caches: version 2: atlas_corner_px" in out and "candidate_ids" in out
    assert str(model_path.resolve()) in out
    monkeypatch.setenv("FACEEDIT_MODEL", str(tmp_path / "none.npz"))
    assert cli_main(["model", "info"]) == 1
    err = capsys.readouterr().err
    assert "no face model installed" in err and "none.npz" in err
    assert cli_main(["model"]) == 2


def test_cli_model_install_then_load(ict_tree, tar_model, tmp_path, capsys):
    dest = tmp_path / "sub" / "m.npz"
    src = ict_tree / "FaceXModel"
    assert cli_main(["model", "install", str(src), "--dest", str(dest)]) == 0
    captured = capsys.readouterr()
    assert "reading" in captured.err and "100%" in captured.err  # the progress bar
    assert f"to {dest}" in captured.out and "26719 vertices" in captured.out
    loaded = load_model(dest)
    assert_same_model(loaded, tar_model)
    assert loaded.name == "ICT Face Model Light" and loaded.source == str(src.resolve())
    assert [p.name for p in dest.parent.iterdir()] == ["m.npz"]  # no temporary left behind
    info = model_info(dest)
    assert (info.n_vertices, info.n_identity, info.n_expression, info.n_landmarks) == (26719, 100, 53, 68)
    assert info.size_bytes == dest.stat().st_size and info.format_version == 2
    assert cli_main(["model", "install", str(tmp_path / "missing"), "--dest", str(tmp_path / "x.npz"), "-q"]) == 1
    captured = capsys.readouterr()
    assert "face model source not found" in captured.err and captured.err.count("\n") == 1


def test_import_of_faceedit_model_stays_light():
    import subprocess
    import sys

    code = "import sys, faceedit.model; print(sorted({'scipy', 'tarfile', 'tqdm', 'urllib.request'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
