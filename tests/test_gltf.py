"""The GLB writer (faceedit.io.gltf) on a real fit: read back with pygltflib (morph targets, sparse
accessors, normals, texture, vertex colours) and trimesh (the base mesh)."""

from __future__ import annotations

import io

import numpy as np
import pygltflib
import pytest
import trimesh
from PIL import Image

from faceedit.fit import fit_face
from faceedit.fit.export import face_texture, fitted_mesh
from faceedit.io.gltf import CM_TO_M, NORMAL_EPS, POSITION_EPS_CM, split_part
from faceedit.io.images import load_image
from faceedit.io.landmark_files import read_landmarks
from faceedit.io.meshes import MeshExportError, save_mesh
from faceedit.render.texture import vertex_normals

from datapaths import shared_path

_DTYPES = {5126: "<f4", 5121: "u1", 5123: "<u2", 5125: "<u4"}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def read_accessor(g: pygltflib.GLTF2, blob: bytes, index: int) -> np.ndarray:
    """An accessor's elements (count, k) as glTF defines them: the buffer view (or zeros), then
    the sparse substitutions."""
    acc = g.accessors[index]
    k = _WIDTH[acc.type]
    if acc.bufferView is None:
        out = np.zeros((acc.count, k), _DTYPES[acc.componentType])
    else:
        view = g.bufferViews[acc.bufferView]
        start = view.byteOffset + (acc.byteOffset or 0)
        out = np.frombuffer(blob, _DTYPES[acc.componentType], acc.count * k, start).reshape(acc.count, k).copy()
    if acc.sparse is not None:
        s = acc.sparse
        iv, vv = g.bufferViews[s.indices.bufferView], g.bufferViews[s.values.bufferView]
        idx = np.frombuffer(blob, _DTYPES[s.indices.componentType], s.count, iv.byteOffset + (s.indices.byteOffset or 0))
        assert np.all(np.diff(idx.astype(np.int64)) > 0), "sparse indices must increase strictly"
        vals = np.frombuffer(blob, _DTYPES[acc.componentType], s.count * k, vv.byteOffset + (s.values.byteOffset or 0))
        out[idx] = vals.reshape(s.count, k)
    return out


def stored_elements(g: pygltflib.GLTF2, index: int) -> int:
    """How many elements an accessor stores (sparse: its count; none: 0; dense: all)."""
    acc = g.accessors[index]
    if acc.sparse is not None:
        return acc.sparse.count
    return 0 if acc.bufferView is None else acc.count


@pytest.fixture(scope="module")
def fitted(model):
    rgb = load_image(shared_path("data", "fixtures", "breakingbad.jpg")).rgb
    fit = fit_face(model, read_landmarks(shared_path("data", "fixtures", "breakingbad.pts")))
    expression = fit.expression.copy()
    expression[model.expression_index("jawOpen")] = 0.35  # an edited expression, as the editor exports
    texture = face_texture(model, fit, rgb)
    return fit, expression, texture


@pytest.fixture(scope="module")
def glb(model, fitted, tmp_path_factory):
    fit, expression, texture = fitted
    mesh = fitted_mesh(model, fit, texture=texture, expression=expression)
    path = tmp_path_factory.mktemp("glb") / "face.glb"
    assert save_mesh(path, mesh) == [path]
    g = pygltflib.GLTF2.load(str(path))
    return path, mesh, g, g.binary_blob()


def test_morph_targets_are_the_models_shapes_on_this_identity(model, fitted, glb):
    fit, expression, _ = fitted
    path, mesh, g, blob = glb
    gmesh = g.meshes[0]
    assert gmesh.extras["targetNames"] == list(model.expression_names) and len(gmesh.extras["targetNames"]) == 53
    np.testing.assert_allclose(gmesh.weights, expression, atol=1e-7)
    assert g.nodes[0].scale == [CM_TO_M] * 3  # cm data, metres in the scene
    base_all = model.vertices(fit.identity, None)  # this person, every expression weight 0
    assert len(gmesh.primitives) == len(mesh.parts) == 2
    for part, prim in zip(mesh.parts, gmesh.primitives):
        vid, _, tris = split_part(part)
        np.testing.assert_array_equal(read_accessor(g, blob, prim.attributes.POSITION), base_all[vid])
        np.testing.assert_array_equal(read_accessor(g, blob, prim.indices).reshape(-1, 3), tris)
        assert len(prim.targets) == 53
        for k, target in enumerate(prim.targets):
            acc = g.accessors[target["POSITION"]]
            got = read_accessor(g, blob, target["POSITION"])
            want = model.expression_basis[k][vid]
            # every delta larger than the threshold is stored exactly, the rest are dropped
            big = np.abs(want).max(1) > POSITION_EPS_CM
            np.testing.assert_array_equal(got[big], want[big])
            assert np.abs(got[~big]).max(initial=0) == 0 and np.abs(want[~big]).max(initial=0) <= POSITION_EPS_CM
            # min/max over all elements, the implicit zeros included
            np.testing.assert_allclose(acc.min, got.min(0), rtol=0, atol=0)
            np.testing.assert_allclose(acc.max, got.max(0), rtol=0, atol=0)


def test_weights_reproduce_the_exported_shape_and_sparse_storage_is_small(model, fitted, glb):
    fit, expression, _ = fitted
    path, mesh, g, blob = glb
    shown = model.vertices(fit.identity, expression)
    dense = stored = 0
    for part, prim in zip(mesh.parts, g.meshes[0].primitives):
        vid, _, _ = split_part(part)
        v = read_accessor(g, blob, prim.attributes.POSITION).astype(np.float64)
        for w, target in zip(g.meshes[0].weights, prim.targets):
            v += w * read_accessor(g, blob, target["POSITION"])
            dense += 2 * len(vid)
            stored += stored_elements(g, target["POSITION"]) + stored_elements(g, target["NORMAL"])
        # what a viewer shows at the file's weights is the exported expression (to the dropped deltas)
        assert np.abs(v - shown[vid]).max() < 53 * POSITION_EPS_CM
    assert stored < 0.35 * dense  # most shapes move few vertices
    size = path.stat().st_size
    assert 2e6 < size < 14e6, size


def test_normals_and_normal_targets_follow_the_shapes(model, fitted, glb):
    fit, _, _ = fitted
    path, mesh, g, blob = glb
    base = model.vertices(fit.identity, None)
    all_tris = np.concatenate([p.triangles for p in mesh.parts])
    skin, prim = mesh.parts[0], g.meshes[0].primitives[0]
    vid, _, _ = split_part(skin)
    n0 = read_accessor(g, blob, prim.attributes.NORMAL)
    np.testing.assert_allclose(np.linalg.norm(n0, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(n0, vertex_normals(base, all_tris)[vid], atol=1e-5)
    for name in ("jawOpen", "eyeBlink_L", "mouthSmile_R"):
        k = model.expression_index(name)
        moved = model.expression_basis[k] * (np.abs(model.expression_basis[k]).max(1) > POSITION_EPS_CM)[:, None]
        truth = vertex_normals(base + moved, all_tris)[vid]
        got = n0 + read_accessor(g, blob, prim.targets[k]["NORMAL"])
        assert np.abs(got - truth).max() < 2 * NORMAL_EPS, name
        assert stored_elements(g, prim.targets[k]["NORMAL"]) > 100, name


def test_texture_and_coloured_eyes_and_mouth(model, fitted, glb):
    _, _, (skin_tex, colors) = fitted
    path, mesh, g, blob = glb
    skin_mat, inner_mat = (g.materials[p.material] for p in g.meshes[0].primitives)
    tex = g.textures[skin_mat.pbrMetallicRoughness.baseColorTexture.index]
    view = g.bufferViews[g.images[tex.source].bufferView]
    img = np.asarray(Image.open(io.BytesIO(blob[view.byteOffset:view.byteOffset + view.byteLength])).convert("RGB"))
    np.testing.assert_array_equal(img, skin_tex.image)  # the filled texture the editor shows
    inner = g.meshes[0].primitives[1]
    assert inner.attributes.COLOR_0 is not None and inner_mat.pbrMetallicRoughness.baseColorFactor == [1, 1, 1, 1]
    vid, _, _ = split_part(mesh.parts[1])
    rgba = read_accessor(g, blob, inner.attributes.COLOR_0)
    np.testing.assert_array_equal(rgba[:, :3], colors[vid])
    m = model.vertex_masks
    for region in ("eyeball_left", "eyeball_right", "teeth"):
        c = rgba[m[region][vid], :3].astype(np.float64)
        lum = c.mean(1)
        # not one flat colour: a dark iris/pupil (or gaps between teeth) and a light sclera (teeth)
        assert np.percentile(lum, 95) - np.percentile(lum, 5) > 40, region
        assert np.abs(c.mean(0) - (235, 225, 215)).max() > 10, region


def test_trimesh_reads_the_base_mesh(model, fitted, glb):
    fit, _, _ = fitted
    path, mesh, g, blob = glb
    scene = trimesh.load(path)
    geoms = list(scene.geometry.values())
    assert sum(len(x.faces) for x in geoms) == sum(len(p.triangles) for p in mesh.parts)
    dumped = scene.to_mesh()  # the node scale applied: metres
    base = model.vertices(fit.identity, None).astype(np.float64) * CM_TO_M
    used = np.unique(np.concatenate([p.triangles for p in mesh.parts]))
    d, _ = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(base[used]).query(dumped.vertices)
    assert d.max() < 1e-7
    textured = [x for x in geoms if x.visual.material.baseColorTexture is not None]
    assert len(textured) == 1 and len(textured[0].faces) == len(mesh.parts[0].triangles)
    assert textured[0].visual.uv.shape == (len(textured[0].vertices), 2)


def test_inconsistent_morph_targets_are_refused(model, fitted, tmp_path):
    fit, expression, texture = fitted
    mesh = fitted_mesh(model, fit, texture=texture, expression=expression)
    mesh.morph.weights = mesh.morph.weights[:10]
    with pytest.raises(MeshExportError, match="morph targets"):
        save_mesh(tmp_path / "bad.glb", mesh)
    assert list(tmp_path.iterdir()) == []


def synthetic_morph_mesh(model):
    """The model's skin (untextured) and interior (plain colour) with three made-up shapes: one
    moving every vertex (stored dense), one moving none (no data), one moving a single vertex."""
    from faceedit.io.meshes import ExportMesh, MeshPart, MorphTargets
    from faceedit.render.atlas import interior_triangles, skin_triangles

    base = model.vertices(None, None)
    deltas = np.zeros((3, *base.shape), np.float32)
    deltas[0] = (0.0, 0.5, 0.0)
    nose = int(model.landmark_vertices[30])
    deltas[2, nose] = (0.0, 0.0, 0.8)
    morph = MorphTargets(base=base, deltas=deltas, names=("up", "none", "nose"), weights=np.array([0.0, 0.0, 0.5]))
    shown = base + 0.5 * deltas[2]
    parts = [MeshPart("skin", model.triangles[skin_triangles(model)]),
             MeshPart("interior", model.triangles[interior_triangles(model)], color=(200, 60, 60))]
    return ExportMesh(shown, parts, morph)


def test_dense_empty_and_single_vertex_targets_round_trip(model, tmp_path):
    mesh = synthetic_morph_mesh(model)
    path = save_mesh(tmp_path / "s.glb", mesh)[0]
    g = pygltflib.GLTF2.load(str(path))
    blob = g.binary_blob()
    nose = int(model.landmark_vertices[30])
    assert g.meshes[0].extras["targetNames"] == ["up", "none", "nose"] and g.meshes[0].weights == [0, 0, 0.5]
    for part, prim in zip(mesh.parts, g.meshes[0].primitives):
        vid, uv, _ = split_part(part)
        assert uv is None and prim.attributes.TEXCOORD_0 is None and prim.attributes.COLOR_0 is None
        up, none, single = (g.accessors[t["POSITION"]] for t in prim.targets)
        assert up.sparse is None and up.bufferView is not None  # every vertex moves: dense
        assert none.sparse is None and none.bufferView is None and none.min == none.max == [0, 0, 0]
        for k, target in enumerate(prim.targets):
            np.testing.assert_array_equal(read_accessor(g, blob, target["POSITION"]), mesh.morph.deltas[k][vid])
        if nose in vid:
            assert single.sparse.count == 1 and single.max == [0, 0, pytest.approx(0.8)]
            # the nose's normal and its neighbours' turn; nothing else
            n_single = read_accessor(g, blob, prim.targets[2]["NORMAL"])
            assert 1 <= int((np.abs(n_single).max(1) > 0).sum()) < 40
        # translating every vertex leaves the normals as they are
        assert read_accessor(g, blob, prim.targets[0]["NORMAL"]).max() == 0
    colour = g.materials[g.meshes[0].primitives[1].material].pbrMetallicRoughness.baseColorFactor
    np.testing.assert_allclose(colour, [200 / 255, 60 / 255, 60 / 255, 1.0])
