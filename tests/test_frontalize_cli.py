"""``faceedit frontalize`` end to end: a photo with landmarks, a .faceedit project, bad input."""

from __future__ import annotations

import numpy as np
from PIL import Image

from datapaths import shared_path
from faceedit.cli import main


def test_frontalize_photo_rgba_and_photo_background(model_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "einstein.jpg")
    pts = shared_path("data", "fixtures", "einstein.pts")
    out = tmp_path / "front.png"
    assert main(["frontalize", str(img), "--landmarks", str(pts), "--size", "256", "--out", str(out)]) == 0
    assert "filled from the mirror side" in capsys.readouterr().out
    with Image.open(out) as im:
        assert im.mode == "RGBA" and im.size == (256, 256)
        a = np.asarray(im)
    assert 0.2 < (a[:, :, 3] > 0).mean() < 0.9 and a[:, :, 3][0, 0] == 0
    out2 = tmp_path / "front.jpg"
    assert main(["frontalize", str(img), "--landmarks", str(pts), "--neutral", "--background", "photo",
                 "--out", str(out2)]) == 0
    with Image.open(out2) as im:
        assert im.mode == "RGB" and im.size == (512, 512)


def test_frontalize_a_project(model, model_path, tmp_path, monkeypatch):
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.session import Session, save_project

    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "takeo.jpg")
    s = Session(model.expression_names)
    s.set_image(load_image(img).rgb, img)
    lm = read_landmarks(img.with_suffix(".pts"))
    s.set_detected(lm)
    s.set_fit(fit_face(model, lm))
    project = save_project(s, tmp_path / "takeo.faceedit")
    out = tmp_path / "p.png"
    assert main(["frontalize", str(project), "--out", str(out)]) == 0
    with Image.open(out) as im:
        assert im.size == (512, 512) and (np.asarray(im)[:, :, 3] > 0).mean() > 0.2


def test_frontalize_errors_name_the_file(model_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "einstein.jpg")
    pts = shared_path("data", "fixtures", "einstein.pts")
    assert main(["frontalize", str(img), "--landmarks", str(pts), "--out", str(tmp_path / "x.jpg")]) == 1
    assert "x.jpg" in capsys.readouterr().err
    assert main(["frontalize", str(img), "--landmarks", str(pts), "--out", str(tmp_path / "x.gif2")]) == 1
    assert "x.gif2" in capsys.readouterr().err
    missing = tmp_path / "nope.jpg"
    assert main(["frontalize", str(missing), "--out", str(tmp_path / "y.png")]) == 1
    assert "nope.jpg" in capsys.readouterr().err
    bad = tmp_path / "bad.faceedit"
    bad.write_bytes(b"not a zip")
    assert main(["frontalize", str(bad), "--out", str(tmp_path / "z.png")]) == 1
    assert "bad.faceedit" in capsys.readouterr().err
    # landmarks of a bigger photo: the fit does not belong to this image
    big = tmp_path / "big.pts"
    from faceedit.io.landmark_files import read_landmarks, write_landmarks

    write_landmarks(big, read_landmarks(pts) * 4.0)
    assert main(["frontalize", str(img), "--landmarks", str(big), "--out", str(tmp_path / "w.png")]) == 1
    err = capsys.readouterr().err
    assert "einstein.jpg" in err and "another size" in err
