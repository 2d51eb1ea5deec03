"""Mesh export (faceedit.io.meshes): OBJ + MTL + texture, PLY with colours, GLB; atomic writes."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

import faceedit.io.atomic as atomic
from faceedit.io.meshes import MESH_SUFFIXES, ExportMesh, MeshExportError, MeshPart, save_mesh


@pytest.fixture(scope="module")
def face_mesh(model):
    """The ICT skin with a texture whose left half is red and right half blue, plus the teeth."""
    m = model.vertex_masks
    skin = (m["face"] | m["head_neck"])[model.triangles].all(1)
    teeth = m["teeth"][model.triangles].all(1)
    tex = np.zeros((64, 128, 3), np.uint8)
    tex[:, :64] = (220, 30, 30)   # tile 0 (face)
    tex[:, 64:] = (30, 30, 220)   # tile 1 (head, neck)
    uv = model.uv_coords.astype(np.float64).copy()
    uv[:, 0] /= 2.0
    v = model.vertices(np.linspace(-1, 1, model.n_identity) * 0.5, None)
    return ExportMesh(v, [MeshPart("skin", model.triangles[skin], uv, model.triangle_uvs[skin], tex),
                          MeshPart("teeth", model.triangles[teeth], color=(240, 235, 220))])


def test_obj_with_mtl_and_texture_reads_back(face_mesh, tmp_path):
    written = save_mesh(tmp_path / "face.obj", face_mesh)
    assert [p.name for p in written] == ["face_skin.png", "face.mtl", "face.obj"]
    mtl = (tmp_path / "face.mtl").read_text()
    assert "map_Kd face_skin.png" in mtl and "newmtl teeth" in mtl
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "face_skin.png")), face_mesh.parts[0].texture)
    scene = trimesh.load(tmp_path / "face.obj", process=False, maintain_order=True)
    geoms = scene.geometry if hasattr(scene, "geometry") else {"one": scene}
    n_faces = sum(len(g.faces) for g in geoms.values())
    assert n_faces == sum(len(p.triangles) for p in face_mesh.parts)
    # the textured part has its image and texture coordinates
    textured = [g for g in geoms.values() if getattr(g.visual, "uv", None) is not None and len(g.visual.uv)]
    assert textured
    g = textured[0]
    assert g.visual.material.image is not None
    # every vertex trimesh read is one of ours (positions written to 6 decimals)
    ours = face_mesh.vertices.astype(np.float64)
    tree = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(ours)
    d, _ = tree.query(g.vertices)
    assert d.max() < 1e-5
    # the text itself: 1-based indices, v/vt/vn triples
    text = (tmp_path / "face.obj").read_text()
    assert text.count("\nv ") == len(ours) and "mtllib face.mtl" in text
    first_face = next(line for line in text.splitlines() if line.startswith("f "))
    assert all(len(c.split("/")) == 3 for c in first_face.split()[1:])


def test_ply_has_positions_and_texture_colours(face_mesh, model, tmp_path):
    save_mesh(tmp_path / "face.ply", face_mesh)
    mesh = trimesh.load(tmp_path / "face.ply", process=False)
    np.testing.assert_allclose(mesh.vertices, face_mesh.vertices, atol=1e-5)
    assert len(mesh.faces) == sum(len(p.triangles) for p in face_mesh.parts)
    col = np.asarray(mesh.visual.vertex_colors)[:, :3]
    nose = int(model.landmark_vertices[30])  # a face vertex: tile 0, red
    assert tuple(col[nose]) == (220, 30, 30)
    neck = int(np.flatnonzero(model.vertex_masks["head_neck"] & ~model.vertex_masks["face"])[0])
    assert tuple(col[neck]) == (30, 30, 220)
    tooth = int(np.unique(face_mesh.parts[1].triangles)[0])
    assert tuple(col[tooth]) == (240, 235, 220)
    # unit normals, the same the OBJ writes (the nose tip's points forward)
    from faceedit.render.texture import vertex_normals

    normals = np.asarray(mesh.vertex_normals)
    want = vertex_normals(face_mesh.vertices, np.concatenate([p.triangles for p in face_mesh.parts]))
    used = np.unique(np.concatenate([p.triangles for p in face_mesh.parts]))
    np.testing.assert_allclose(normals[used], want[used], atol=1e-5)
    assert normals[nose, 2] > 0.8


def test_glb_holds_both_parts_and_the_texture(face_mesh, tmp_path):
    out = save_mesh(tmp_path / "face.glb", face_mesh)
    assert out == [tmp_path / "face.glb"]
    assert (tmp_path / "face.glb").read_bytes()[:4] == b"glTF"
    scene = trimesh.load(tmp_path / "face.glb")
    assert len(scene.geometry) == 2
    total = sum(len(g.faces) for g in scene.geometry.values())
    assert total == sum(len(p.triangles) for p in face_mesh.parts)
    skin = max(scene.geometry.values(), key=lambda g: len(g.faces))
    img = np.asarray(skin.visual.material.baseColorTexture.convert("RGB"))
    np.testing.assert_array_equal(img, face_mesh.parts[0].texture)


def test_bad_input_and_failed_writes(face_mesh, tmp_path, monkeypatch):
    with pytest.raises(MeshExportError, match="use one of"):
        save_mesh(tmp_path / "face.stl", face_mesh)
    with pytest.raises(MeshExportError, match="no triangles"):
        save_mesh(tmp_path / "e.ply", ExportMesh(face_mesh.vertices, []))
    with pytest.raises(MeshExportError, match="ids below"):
        save_mesh(tmp_path / "e.ply", ExportMesh(face_mesh.vertices[:10], face_mesh.parts))
    bad = MeshPart("x", face_mesh.parts[0].triangles, face_mesh.parts[0].uv, face_mesh.parts[0].triangle_uvs[:5],
                   face_mesh.parts[0].texture)
    with pytest.raises(MeshExportError, match="triangle_uvs"):
        save_mesh(tmp_path / "e.obj", ExportMesh(face_mesh.vertices, [bad]))
    # an interrupted write leaves the earlier file as it was, and no temporary behind
    target = tmp_path / "keep.ply"
    save_mesh(target, face_mesh)
    before = target.read_bytes()

    def fail(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", fail)
    with pytest.raises(MeshExportError, match="No space left"):
        save_mesh(target, face_mesh)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.ply"]


def test_unwritable_folder_is_a_clear_error(face_mesh, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(MeshExportError, match="Choose another folder"):
        save_mesh(blocker / "sub" / "face.ply", face_mesh)


@pytest.mark.parametrize("name", ["face.gltf", "face.stl", "face"])
def test_an_unknown_mesh_format_is_refused_with_the_one_list(face_mesh, tmp_path, name):
    with pytest.raises(MeshExportError) as err:
        save_mesh(tmp_path / name, face_mesh)
    msg = str(err.value)
    assert str(tmp_path / name) in msg and f"use one of {', '.join(MESH_SUFFIXES)}" in msg
    assert ".gltf" not in MESH_SUFFIXES and list(tmp_path.iterdir()) == []
