"""``faceedit fit --mesh X.glb`` read by real glTF consumers: the Khronos glTF validator (npm
gltf-validator) and three.js's GLTFLoader in a headless Chromium (Debian's
chromium-headless-shell driven by npm playwright-core), both from tests/js (``npm ci`` there,
which ``make test`` runs).  Missing node, node_modules or Chromium is a skip, which
FACEEDIT_NO_SKIP=1 (make test, CI) turns into a failure."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import numpy as np
import pygltflib
import pytest

from faceedit.cli import main

from datapaths import ROOT, shared_path

JS = ROOT / "tests" / "js"
INSTALL = "apt-get install nodejs npm chromium-headless-shell, then make test (npm ci in tests/js)"


def _node() -> str:
    node = shutil.which("node")
    if node is None:
        pytest.skip(f"node not found: {INSTALL}")
    for package in ("gltf-validator", "three", "playwright-core"):
        if not (JS / "node_modules" / package / "package.json").is_file():
            pytest.skip(f"{JS / 'node_modules' / package} missing: {INSTALL}")
    return node


def _chromium() -> str:
    path = os.environ.get("CHROMIUM") or shutil.which("chromium-headless-shell")
    if path is None:
        pytest.skip(f"chromium-headless-shell not found: {INSTALL}")
    return path


def _run(args: list[str], timeout: float) -> dict:
    done = subprocess.run(args, cwd=JS, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout)


@pytest.fixture(scope="module")
def cli_glb(model_path, tmp_path_factory):
    """The GLB ``faceedit fit PHOTO --mesh face.glb`` writes for a colour fixture photo."""
    out = tmp_path_factory.mktemp("consumers") / "face.glb"
    img = shared_path("data", "fixtures", "lfpw_image_0010.jpg")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FACEEDIT_MODEL", str(model_path))
        assert main(["fit", str(img), "--landmarks", str(img.with_suffix(".pts")), "--mesh", str(out)]) == 0
    return out


def test_khronos_validator_reports_no_errors_or_warnings(cli_glb):
    report = _run([_node(), "validate.mjs", str(cli_glb)], timeout=120)
    issues = report["issues"]
    found = [(m["code"], m["pointer"], m["message"]) for m in issues["messages"][:20]]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, found
    info = report["info"]
    assert info["hasMorphTargets"] and info["hasTextures"] and info["drawCallCount"] == 2
    assert info["resources"][1]["image"]["format"] == "rgb"


def test_threejs_loads_53_named_morph_targets_a_texture_and_vertex_colours(model, cli_glb):
    node, chromium = _node(), _chromium()
    r = _run([node, "load_three.mjs", str(cli_glb), chromium], timeout=180)
    assert r["errors"] == []
    names = list(model.expression_names)
    weights = pygltflib.GLTF2.load(str(cli_glb)).meshes[0].weights
    assert len(weights) == 53 and max(weights) > 0.05  # the fit's own expression
    meshes = {m["material"]["name"]: m for m in r["meshes"]}
    assert sorted(meshes) == ["interior", "skin"]
    for m in meshes.values():
        assert m["morphTargetDictionary"] == {n: i for i, n in enumerate(names)}
        np.testing.assert_allclose(m["morphTargetInfluences"], weights, atol=1e-6)
        assert m["morphPositions"] == 53 and m["morphNormals"] == 53
        assert "normal" in m["attributes"]
    skin, inner = meshes["skin"], meshes["interior"]
    assert skin["map"] == {"width": 1024, "height": 512, "colorSpace": "srgb"} and "uv" in skin["attributes"]
    assert inner["material"]["vertexColors"] and "color" in inner["attributes"] and inner["map"] is None
    # WebGL (SwiftShader): the face is drawn in colour, and jawOpen opens the mouth
    render = r["render"]
    assert "error" not in render, render.get("error")
    n = render["size"]
    shots = {k: np.asarray(render[k], np.uint8).reshape(n, n, 4)[::-1, :, :3].astype(int) for k in
             ("before", "neutral", "open")}
    face = shots["neutral"].sum(2) > 0
    assert face.mean() > 0.3
    rgb = shots["neutral"][face]
    assert (rgb.max(1) - rgb.min(1)).mean() > 30  # not grey: the photo's skin colour
    changed = np.abs(shots["open"] - shots["neutral"]).sum(2) > 30
    mouth = changed[int(0.55 * n):int(0.8 * n), int(0.4 * n):int(0.6 * n)]
    assert mouth.mean() > 0.3 and not changed[:n // 4].any()  # the mouth opens, the forehead stays
    assert (np.abs(shots["before"] - shots["neutral"]).sum(2) > 30).sum() > 20  # the default weights are used


def test_validator_accepts_dense_and_empty_targets_and_plain_colours(model, tmp_path):
    from faceedit.io.meshes import save_mesh

    from test_gltf import synthetic_morph_mesh

    path = save_mesh(tmp_path / "synthetic.glb", synthetic_morph_mesh(model))[0]
    issues = _run([_node(), "validate.mjs", str(path)], timeout=120)["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:20]
