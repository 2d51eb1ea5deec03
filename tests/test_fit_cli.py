"""``faceedit fit`` end to end on a fixture: JSON, mesh and overlay files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from faceedit.cli import main

from datapaths import shared_path


def test_fit_command_writes_json_mesh_and_overlay(model_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "breakingbad.jpg")
    pts = shared_path("data", "fixtures", "breakingbad.pts")
    out_json, out_mesh, out_png = tmp_path / "fit.json", tmp_path / "face.ply", tmp_path / "overlay.png"
    rc = main(["fit", str(img), "--landmarks", str(pts), "--json", str(out_json), "--mesh", str(out_mesh),
               "--overlay", str(out_png)])
    assert rc == 0
    assert "yaw" in capsys.readouterr().out
    d = json.loads(out_json.read_text())
    assert set(d["pose"]) >= {"yaw", "pitch", "roll", "scale", "tx", "ty"}
    assert np.asarray(d["rotation"]).shape == (3, 3)
    assert len(d["identity"]) == 100 and len(d["expression"]) == 53 and isinstance(d["expression"], dict)
    assert len(d["landmark_vertices"]) == 68 and np.asarray(d["landmarks_2d"]).shape == (68, 2)
    assert d["fit_ms"] > 0 and len(d["rounds"]) >= 2 and d["method"] == "adaptive"
    assert d["pose"]["yaw"] > 25  # breakingbad looks to the image left
    import trimesh

    mesh = trimesh.load(out_mesh, process=False)
    assert mesh.vertices.shape[0] == 26719
    from PIL import Image

    with Image.open(out_png) as im, Image.open(img) as src:
        assert im.size == src.size
        over = np.asarray(im.convert("RGB")).astype(int)
        assert np.abs(over - np.asarray(src.convert("RGB")).astype(int)).sum() > 0  # something was drawn


def test_fit_command_meshes_carry_the_photo_texture_and_coloured_eyes(model, model_path, tmp_path, monkeypatch):
    """--mesh X.obj / X.ply: the filled photo texture on the skin, the eyes and mouth in their
    colours (not one flat beige); X.glb is checked by real consumers in test_gltf_consumers.py."""
    import trimesh
    from PIL import Image

    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "lfpw_image_0010.jpg")
    for name in ("face.obj", "face.ply"):
        assert main(["fit", str(img), "--landmarks", str(img.with_suffix(".pts")), "--mesh", str(tmp_path / name)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["face.mtl", "face.obj", "face.ply", "face_skin.png"]
    with Image.open(tmp_path / "face_skin.png") as im:
        tex = np.asarray(im.convert("RGB")).astype(int)
    assert im.size == (1024, 512) and tex.std() > 20 and (tex.max(2) - tex.min(2)).mean() > 15  # a colour photo
    obj_lines = [line.split() for line in (tmp_path / "face.obj").read_text().splitlines() if line.startswith("v ")]
    assert len(obj_lines) == model.n_vertices and all(len(v) == 7 for v in obj_lines)  # x y z r g b
    obj_rgb = np.asarray([v[4:] for v in obj_lines], float)
    ply = np.asarray(trimesh.load(tmp_path / "face.ply", process=False).visual.vertex_colors)[:, :3].astype(float)
    for region in ("eyeball_left", "eyeball_right"):
        ids = np.flatnonzero(model.vertex_masks[region])
        for c in (obj_rgb[ids] * 255, ply[ids]):
            lum = c.mean(1)
            assert np.percentile(lum, 95) - np.percentile(lum, 5) > 40, region  # iris and sclera
        np.testing.assert_allclose(obj_rgb[ids] * 255, ply[ids], atol=0.6)


def test_fit_command_reports_a_bad_landmark_file(model_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    bad = tmp_path / "bad.pts"
    bad.write_text("version: 1\nn_points: 3\n{\n1 2\n3 4\n5 6\n}\n")
    rc = main(["fit", str(shared_path("data", "fixtures", "takeo.jpg")), "--landmarks", str(bad)])
    assert rc == 1
    assert "error" in capsys.readouterr().err


@pytest.mark.parametrize("method", ["fixed", "candidates"])
def test_fit_command_methods(model_path, tmp_path, monkeypatch, method):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    out = tmp_path / "fit.json"
    rc = main(["fit", str(shared_path("data", "fixtures", "takeo.jpg")), "--landmarks",
               str(shared_path("data", "fixtures", "takeo.pts")), "--method", method, "--json", str(out)])
    assert rc == 0 and json.loads(out.read_text())["method"] == method


def test_fit_command_rejects_a_mesh_format_before_fitting(model_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "takeo.jpg")
    rc = main(["fit", str(img), "--landmarks", str(img.with_suffix(".pts")), "--mesh", str(tmp_path / "face.stl")])
    out = capsys.readouterr()
    assert rc == 1 and "use one of .obj" in out.err
    assert "yaw" not in out.out  # nothing was fitted
    assert list(tmp_path.iterdir()) == []


def test_fit_overlay_markers_follow_the_face_not_the_photo_size(model, tmp_path):
    """The same face on a 3x larger canvas gets the same markers (they used to grow with the photo)."""
    from faceedit.fit import fit_face
    from faceedit.fit.export import draw_overlay
    from faceedit.io import load_image, read_landmarks

    rgb = load_image(shared_path("data", "fixtures", "takeo.jpg")).rgb
    pts = read_landmarks(shared_path("data", "fixtures", "takeo.pts"))
    result = fit_face(model, pts)
    h, w = rgb.shape[:2]
    big = np.zeros((3 * h, 3 * w, 3), np.uint8)
    big[:h, :w] = rgb
    on_photo = draw_overlay(rgb, model, result)
    on_big = draw_overlay(big, model, result)[:h, :w]
    assert np.abs(on_photo.astype(int) - rgb.astype(int)).sum() > 0
    np.testing.assert_array_equal(on_big, on_photo)
