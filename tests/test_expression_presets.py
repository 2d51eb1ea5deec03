"""Expression presets: the shipped eight, user presets, scale/mix, weights by name."""

from __future__ import annotations

import json

import numpy as np
import pytest

from faceedit.errors import ExpressionError, FaceEditError
from faceedit.expression import presets as P
from faceedit.model.facs import load_facs


def test_builtin_presets_cover_the_papers_eight_over_facs_shapes():
    names = load_facs().shape_names
    listed = P.list_presets(user_dir=None)
    assert [p.name for p in listed[:8]] == list(P.PRESET_NAMES)
    for p in listed[:8]:
        assert p.builtin and p.description
        v = P.weights_vector(p.weights, names)  # every name is a FACS shape
        assert v.shape == (53,) and np.all((v >= 0) & (v <= 1))
        assert (v.sum() == 0) == (p.name == "neutral")
    # the expressions differ in what they use: a smile pulls the lip corners, surprise opens the eyes
    w = {p.name: p.weights for p in listed}
    assert w["smiling"]["mouthSmile_L"] > 0.5 and "mouthSmile_L" not in w["sad"]
    assert w["surprised"]["eyeWide_R"] > 0.5 and w["screaming"]["jawOpen"] > w["surprised"]["jawOpen"]
    assert w["angry"]["browDown_L"] > 0.5 and w["sad"]["browInnerUp_L"] > 0.5
    assert w["sad"]["mouthFrown_L"] > 0.5 and w["disgusted"]["noseSneer_L"] > 0.5


def test_user_presets_save_load_list_delete(tmp_path):
    path = P.save_user_preset("my grin", {"mouthSmile_L": 0.7, "mouthSmile_R": 0.6}, tmp_path, "mine")
    assert path == tmp_path / "my grin.json"
    data = json.loads(path.read_text())
    assert data["format"] == P.FORMAT and data["version"] == 1 and data["name"] == "my grin"
    p = P.load_preset("my grin", tmp_path)
    assert not p.builtin and p.weights == {"mouthSmile_L": 0.7, "mouthSmile_R": 0.6} and p.description == "mine"
    assert P.load_preset("MY GRIN", tmp_path).name == "my grin"
    assert [q.name for q in P.list_presets(tmp_path)][8:] == ["my grin"]
    P.save_user_preset("my grin", {"jawOpen": 0.2}, tmp_path)  # replaces
    assert P.load_preset("my grin", tmp_path).weights == {"jawOpen": 0.2}
    assert not list(tmp_path.glob(".*tmp"))  # atomic: no temporaries left
    P.delete_user_preset("my grin", tmp_path)
    assert not path.exists() and len(P.list_presets(tmp_path)) == 8
    with pytest.raises(ExpressionError, match="no expression preset 'my grin'"):
        P.load_preset("my grin", tmp_path)


def test_builtin_names_and_bad_values_are_refused(tmp_path):
    for name in ("smiling", "Sad"):
        with pytest.raises(ExpressionError, match="built-in"):
            P.save_user_preset(name, {"jawOpen": 0.1}, tmp_path)
        with pytest.raises(ExpressionError, match="built-in"):
            P.delete_user_preset(name, tmp_path)
    for bad in ("", " x", "../evil", "a/b", "x" * 65):
        with pytest.raises(ExpressionError, match="cannot be a preset name"):
            P.save_user_preset(bad, {}, tmp_path)
    for weights in ({"jawOpen": 1.5}, {"jawOpen": float("nan")}, {"jawOpen": "0.2"}, {"jawOpen": True}, [0.1]):
        with pytest.raises(ExpressionError):
            P.save_user_preset("ok", weights, tmp_path)
    assert not list(tmp_path.iterdir())
    assert issubclass(ExpressionError, FaceEditError)


def test_damaged_user_preset_is_named_and_skipped_in_listing(tmp_path):
    (tmp_path / "broken.json").write_text("{not json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "something else"}))
    (tmp_path / "future.json").write_text(json.dumps({"format": P.FORMAT, "version": 9, "name": "future", "weights": {}}))
    with pytest.raises(ExpressionError, match=r"broken\.json is damaged"):
        P.load_preset("broken", tmp_path)
    with pytest.raises(ExpressionError, match="not a FaceEdit expression preset"):
        P.load_preset("other", tmp_path)
    with pytest.raises(ExpressionError, match="version 9"):
        P.load_preset("future", tmp_path)
    assert len(P.list_presets(tmp_path)) == 8
    problems = P.user_preset_problems(tmp_path)
    assert len(problems) == 3 and any("broken.json" in m for m in problems)


def test_unknown_preset_lists_the_known_ones():
    with pytest.raises(ExpressionError, match="smiling"):
        P.load_preset("grinning")


def test_scale_and_mix():
    smile = P.load_preset("smiling").weights
    half = P.scale(smile, 0.5)
    assert half["mouthSmile_L"] == pytest.approx(smile["mouthSmile_L"] / 2)
    assert max(P.scale(smile, 3.0).values()) == 1.0 and P.scale(smile, 0.0)["mouthSmile_L"] == 0.0
    with pytest.raises(ExpressionError):
        P.scale(smile, -1)
    sad = P.load_preset("sad").weights
    m = P.mix(smile, sad, 0.25)
    assert set(m) == set(smile) | set(sad)
    assert m["mouthSmile_L"] == pytest.approx(0.75 * smile["mouthSmile_L"])
    assert m["mouthFrown_L"] == pytest.approx(0.25 * sad["mouthFrown_L"])
    assert P.mix(smile, sad, 0.0) == {k: smile.get(k, 0.0) for k in m}
    with pytest.raises(ExpressionError):
        P.mix(smile, sad, 1.5)


def test_weights_vector_and_dict_round_trip():
    names = load_facs().shape_names
    w = P.load_preset("surprised").weights
    v = P.weights_vector(w, names)
    assert v.dtype == np.float64
    back = P.weights_dict(v, names)
    assert {k: x for k, x in back.items() if x} == w
    with pytest.raises(ExpressionError, match="no expression shape 'smileBig'"):
        P.weights_vector({"smileBig": 0.3}, names)
    with pytest.raises(ExpressionError, match="52 expression weights"):
        P.weights_dict(np.zeros(52), names)


def test_default_user_dir_follows_xdg(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert P.user_preset_dir() == tmp_path / "faceedit" / "presets"
    P.save_user_preset("x", {"jawOpen": 0.3})
    assert (tmp_path / "faceedit" / "presets" / "x.json").is_file()
    assert P.load_preset("x").weights == {"jawOpen": 0.3}
