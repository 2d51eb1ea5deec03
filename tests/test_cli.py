"""The ``faceedit`` entry point and what every command shares: ``demo`` as IMAGE, a cut pipe,
bad output names refused before the work."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from faceedit.cli import EXIT_BROKEN_PIPE, main
from faceedit.demo import demo_image_path

from datapaths import shared_path


def _env(model_path, tmp_path):
    return dict(os.environ, FACEEDIT_MODEL=str(model_path), XDG_CACHE_HOME=str(tmp_path / "cache"))


def test_a_cut_pipe_ends_quietly(model_path, tmp_path):
    """`faceedit model info | head`: the reader is gone before faceedit writes (a real pipe)."""
    proc = subprocess.Popen([sys.executable, "-m", "faceedit", "model", "info", str(model_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env(model_path, tmp_path))
    proc.stdout.close()  # the reader goes away (as `head` does once it has its lines)
    err = proc.stderr.read().decode()
    rc = proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipe" not in err and "Exception ignored" not in err, err
    assert rc == EXIT_BROKEN_PIPE


def test_a_shell_pipe_into_head_gets_its_lines(model_path, tmp_path):
    proc = subprocess.run(f"'{sys.executable}' -m faceedit model info '{model_path}' | head -n 1",
                          shell=True, capture_output=True, text=True, env=_env(model_path, tmp_path), timeout=120)
    assert proc.returncode == 0 and len(proc.stdout.splitlines()) == 1 and proc.stderr == ""


def test_fit_accepts_demo_as_image(model_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    out = tmp_path / "fit.json"
    rc = main(["fit", "demo", "--json", str(out)])
    assert rc == 0, capsys.readouterr().err
    d = json.loads(out.read_text())
    assert Path(d["image"]) == demo_image_path() and abs(d["pose"]["yaw"]) < 30
    assert capsys.readouterr().out.startswith(str(demo_image_path()))


def test_a_file_called_demo_is_reached_as_dot_slash_demo(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    Path("demo").write_bytes(shared_path("data", "fixtures", "takeo.jpg").read_bytes())
    rc = main(["landmarks", "./demo", "--out", "takeo.pts"])
    assert rc == 0 and "demo:" in capsys.readouterr().out and Path("takeo.pts").is_file()


@pytest.mark.parametrize("argv", [["demo"], ["editor", "demo"]])
def test_the_editor_opens_demo_as_the_demo_photo(monkeypatch, argv):
    """`faceedit demo` used to open the editor on a file called demo ("Cannot read the photo")."""
    import faceedit.gui.app as app

    opened = {}
    monkeypatch.setattr(app, "run_editor", lambda path, **kw: opened.setdefault("path", path) and 0)
    assert main(argv) == 0
    assert opened["path"] == demo_image_path() and opened["path"].is_file()


def test_fit_refuses_a_bad_overlay_name_before_fitting(model_path, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "takeo.jpg")
    rc = main(["fit", str(img), "--landmarks", str(img.with_suffix(".pts")), "--overlay", str(tmp_path / "out.txt")])
    out = capsys.readouterr()
    assert rc == 1 and "out.txt" in out.err and ".png" in out.err
    assert "yaw" not in out.out  # nothing was fitted
    assert list(tmp_path.iterdir()) == []


def test_fit_help_and_mesh_error_list_the_same_formats(model_path, tmp_path, monkeypatch, capsys):
    from faceedit.io.meshes import MESH_SUFFIXES

    with pytest.raises(SystemExit):
        main(["fit", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    listed = ", ".join(MESH_SUFFIXES)
    assert f"({listed})" in help_text and ".gltf" not in help_text
    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    img = shared_path("data", "fixtures", "takeo.jpg")
    rc = main(["fit", str(img), "--landmarks", str(img.with_suffix(".pts")), "--mesh", str(tmp_path / "f.gltf")])
    err = capsys.readouterr().err
    assert rc == 1 and f"use one of {listed}" in err and "f.gltf" in err


def test_readme_shows_every_subcommand_where_faceedit_lives_and_the_licences():
    from faceedit.cli import build_parser

    root = Path(__file__).resolve().parents[1]
    readme = (root / "README.md").read_text(encoding="utf-8")
    commands = build_parser()._subparsers._group_actions[0].choices
    assert set(commands) >= {"model", "landmarks", "fit", "eval", "editor"}
    for name in commands:
        assert f"faceedit {name}" in readme, name
    assert "faceedit demo" in readme
    assert ".venv/bin/faceedit" in readme and ". .venv/bin/activate" in readme
    assert "300-W" in readme and "commercial" in readme and "public domain" in readme
    assert "MIT License" in (root / "LICENSE").read_text() and "FaceEdit contributors" in (root / "LICENSE").read_text()
