"""``faceedit synthesize`` and ``faceedit presets`` end to end, and the batch's synthesize operation."""

from __future__ import annotations

import json

import numpy as np
from PIL import Image

from datapaths import shared_path
from faceedit.cli import main


def _read(path):
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"))


def test_synthesize_round_trip_matches_the_engine(model, model_path, tmp_path, monkeypatch, capsys):
    from faceedit.expression.presets import load_preset, weights_vector
    from faceedit.expression.synthesize import synthesize
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "takeo.jpg")
    pts = shared_path("data", "fixtures", "takeo.pts")
    out = tmp_path / "smile.png"
    assert main(["synthesize", str(img), "--landmarks", str(pts), "--preset", "smiling", "--intensity", "0.8",
                 "--out", str(out)]) == 0
    said = capsys.readouterr().out
    assert "preset smiling x 0.8" in said and "changed" in said
    rgb = load_image(img).rgb
    fit = fit_face(model, read_landmarks(pts))
    from faceedit.expression.presets import scale

    expected = synthesize(rgb, model, fit, weights_vector(scale(load_preset("smiling").weights, 0.8), model.expression_names))
    np.testing.assert_array_equal(_read(out), expected.image)
    # the same weights from a file, neutral, transfer, frontal
    weights = tmp_path / "w.json"
    weights.write_text(json.dumps({"mouthSmile_L": 0.6, "mouthSmile_R": 0.6}))
    for extra, name in ((["--weights", str(weights)], "w.png"), (["--neutral"], "n.png"),
                        (["--from", str(shared_path("data", "fixtures", "einstein.jpg"))], "t.png"),
                        (["--preset", "sad", "--frontal", "--size", "128"], "f.png")):
        assert main(["synthesize", str(img), "--landmarks", str(pts), *extra, "--out", str(tmp_path / name)]) == 0
        result = _read(tmp_path / name)
        assert result.shape == ((128, 128, 3) if "--frontal" in extra else rgb.shape)
        if "--frontal" not in extra:
            assert np.any(result != rgb)


def test_synthesize_errors_say_what_is_wrong(model_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = str(shared_path("data", "fixtures", "takeo.jpg"))
    out = str(tmp_path / "o.png")
    cases = [
        (["--preset", "grin"], "no expression preset 'grin'"),
        (["--preset", "sad", "--neutral"], "exactly one of"),
        ([], "exactly one of"),
        (["--neutral", "--intensity", "0.5"], "no effect with --neutral"),
        (["--preset", "sad", "--intensity", "-1"], "--intensity"),
        (["--weights", str(tmp_path / "missing.json")], "does not exist"),
    ]
    bad = tmp_path / "bad.json"
    bad.write_text('{"mouthSmile_L": 3}')
    cases.append((["--weights", str(bad)], "expression weights lie in [0, 1]"))
    unknown = tmp_path / "unknown.json"
    unknown.write_text('{"smileBig": 0.5}')
    cases.append((["--weights", str(unknown)], "no expression shape 'smileBig'"))
    for extra, message in cases:
        assert main(["synthesize", img, *extra, "--out", out]) == 1
        assert message in capsys.readouterr().err
    assert main(["synthesize", img, "--neutral", "--out", str(tmp_path / "o.xyz")]) == 1
    assert "o.xyz" in capsys.readouterr().err
    assert not list(tmp_path.glob("o.*"))


def test_presets_lists_builtin_and_user_presets(tmp_path, monkeypatch, capsys):
    from faceedit.expression.presets import PRESET_NAMES, save_user_preset

    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    save_user_preset("my grin", {"mouthSmile_L": 0.5})
    (tmp_path / "faceedit" / "presets" / "broken.json").write_text("{")
    assert main(["presets"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert [ln.split()[0] for ln in lines[:8]] == list(PRESET_NAMES)
    assert lines[8].startswith("my grin") and "user" in lines[8]
    assert "broken.json" in captured.err
    assert main(["presets", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert [p["name"] for p in data] == [*PRESET_NAMES, "my grin"] and data[3]["weights"]["mouthSmile_L"] > 0.5


def test_batch_synthesize_operation(model_path, tmp_path):
    from faceedit.batch import BatchOptions, parse_operations, read_results, read_source, run_batch

    src = tmp_path / "src"
    src.mkdir()
    for name in ("takeo", "einstein"):
        for ext in (".jpg", ".pts"):
            (src / (name + ext)).symlink_to(shared_path("data", "fixtures", name + ext))
    out = tmp_path / "out"
    opts = BatchOptions(parse_operations("synthesize:surprised"), model=str(model_path))
    summary = run_batch(read_source(src), out, opts, workers=1)
    assert (summary.processed, summary.failed) == (2, 0)
    rows = {r["path"]: r for r in read_results(out / "results.csv")}
    for name in ("takeo", "einstein"):
        assert rows[name + ".jpg"]["status"] == "ok" and float(rows[name + ".jpg"]["synthesize_ms"]) > 0
        result = _read(out / f"{name}.surprised.png")
        photo = _read(src / (name + ".jpg"))
        assert result.shape == photo.shape and np.any(result != photo)
    assert run_batch(read_source(src), out, opts, workers=1).skipped == 2
