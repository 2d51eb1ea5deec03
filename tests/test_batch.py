"""``faceedit batch``: sources, operations, local pool and LocalCluster runs, resumption after a
half-written output, Ctrl+C and a hard kill, on the real fixtures (symlinked, read in place)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from datapaths import shared_path
from faceedit.batch import RUN_COLUMNS, BatchOptions, parse_operations, read_results, read_source, run_batch
from faceedit.batch.records import STATE_DIR
from faceedit.errors import BatchError

FIXTURES = ("einstein", "takeo", "lfpw_image_0010", "breakingbad")


def _link(dst: Path, name: str, pts: bool = True) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.with_suffix(".jpg").symlink_to(shared_path("data", "fixtures", name + ".jpg"))
    if pts:
        dst.with_suffix(".pts").symlink_to(shared_path("data", "fixtures", name + ".pts"))


@pytest.fixture
def tree(tmp_path) -> Path:
    """src/a/einstein.jpg (+ .pts), src/b/c/takeo.jpg (+ .pts), src/b/broken.jpg (not an image)."""
    src = tmp_path / "src"
    _link(src / "a" / "einstein", "einstein")
    _link(src / "b" / "c" / "takeo", "takeo")
    (src / "b" / "broken.jpg").write_bytes(b"this is not a JPEG")
    (src / ".hidden").mkdir()
    (src / ".hidden" / "x.jpg").write_bytes(b"skipped")
    return src


def test_folder_source(tree):
    jobs = read_source(tree)
    assert [j.rel for j in jobs] == ["a/einstein.jpg", "b/broken.jpg", "b/c/takeo.jpg"]
    assert jobs[0].landmarks.endswith("a/einstein.pts") and jobs[1].landmarks is None
    assert all(j.landmarks is None for j in read_source(tree, "detect"))
    (tree.parent / "empty").mkdir()
    with pytest.raises(BatchError, match="empty: no photos"):
        read_source(tree.parent / "empty")
    assert [j.rel for j in read_source(tree, exclude=tree / "b")] == ["a/einstein.jpg"]
    with pytest.raises(BatchError, match="no such folder"):
        read_source(tree / "missing")


def test_manifest_source(tree, tmp_path):
    m = tmp_path / "list.csv"
    m.write_text("identity,path,landmarks\nE,src/a/einstein.jpg,\nT,src/b/c/takeo.jpg,src/a/einstein.pts\n")
    jobs = read_source(m)
    assert [j.rel for j in jobs] == ["src/a/einstein.jpg", "src/b/c/takeo.jpg"]
    assert jobs[0].landmarks == str(tmp_path / "src/a/einstein.pts")  # found beside the photo
    assert jobs[1].landmarks == str(tmp_path / "src/a/einstein.pts")  # the column wins
    m.write_text("file\nsrc/a/einstein.jpg\n")
    with pytest.raises(BatchError, match=r"list\.csv: the manifest needs a column named path"):
        read_source(m)
    m.write_text("path\nsrc/a/einstein.jpg\n./src/a/einstein.jpg\n")
    with pytest.raises(BatchError, match="line 3: ./src/a/einstein.jpg is listed twice"):
        read_source(m)
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(BatchError, match="folder of photos or a .csv manifest"):
        read_source(tmp_path / "notes.txt")


def test_parse_operations():
    assert parse_operations("mesh, fit") == [("fit", None), ("mesh", None)]
    assert parse_operations("synthesize:smiling,fit") == [("fit", None), ("synthesize", "smiling")]
    assert parse_operations("synthesize") == [("synthesize", None)]
    with pytest.raises(BatchError, match="no expression preset 'smile'"):
        parse_operations("fit,synthesize:smile")
    with pytest.raises(BatchError, match="fit is given twice"):
        parse_operations("fit,fit")
    with pytest.raises(BatchError, match="takes no argument"):
        parse_operations("mesh:x")


def _rows(out: Path) -> dict[str, dict]:
    return {r["path"]: r for r in read_results(out / "results.csv")}


def test_local_pool_outputs_failures_and_resume(tree, tmp_path, model_path):
    out = tmp_path / "out"
    opts = BatchOptions(parse_operations("fit,landmarks,mesh,frontalize"), size=128, model=str(model_path))
    summary = run_batch(read_source(tree), out, opts, workers=2)
    assert (summary.total, summary.processed, summary.skipped, summary.failed) == (3, 3, 0, 1)
    rows = _rows(out)
    assert list(rows) == ["a/einstein.jpg", "b/broken.jpg", "b/c/takeo.jpg"]
    bad = rows["b/broken.jpg"]
    assert bad["status"] == "failed" and "broken.jpg" in bad["reason"]
    assert (out / "failures.log").read_text().startswith("b/broken.jpg\tfailed\t")
    for stem in ("a/einstein", "b/c/takeo"):
        row = rows[stem + ".jpg"]
        assert row["status"] == "ok" and row["model_loads"] == "1"  # one load per worker, not per photo
        fit = json.loads((out / (stem + ".fit.json")).read_text())
        assert abs(fit["pose"]["yaw"] - float(row["yaw"])) < 1e-3
        assert float(row["mean_residual_px"]) < 3.0
        assert (out / (stem + ".obj")).stat().st_size > 1_000_000 and (out / (stem + ".mtl")).is_file()
        assert (out / (stem + ".landmarks.pts")).read_text().startswith("version: 1")
        with Image.open(out / (stem + ".frontal.png")) as im:
            assert im.size == (128, 128) and im.mode == "RGBA"
    assert len({rows[p]["worker"] for p in rows}) <= 2
    assert float(rows["a/einstein.jpg"]["yaw"]) < -15 < float(rows["b/c/takeo.jpg"]["yaw"])  # einstein turned

    # rerun: the complete photos are skipped, the failed one is tried again
    obj = out / "b/c/takeo.obj"
    original = obj.read_bytes()
    before = obj.stat().st_mtime_ns
    summary = run_batch(read_source(tree), out, opts, workers=1)
    assert (summary.processed, summary.skipped, summary.failed) == (1, 2, 1)
    assert obj.stat().st_mtime_ns == before
    # a half-written output (a crash without atomic writes) and a stray temporary file: redone, removed
    obj.write_bytes(original[: len(original) // 2])
    (out / "a" / ".einstein.fit.json.abc123.tmp").write_text("{")
    summary = run_batch(read_source(tree), out, opts, workers=1)
    assert (summary.processed, summary.skipped) == (2, 1)
    assert obj.read_bytes() == original and not list(out.rglob("*.tmp"))
    # other options make other outputs: nothing is reused
    opts2 = BatchOptions(parse_operations("fit,landmarks,mesh,frontalize"), size=96, model=str(model_path))
    assert run_batch(read_source(tree), out, opts2, workers=1).skipped == 0


def test_local_cluster_gives_the_same_table(tree, tmp_path, model_path):
    pytest.importorskip("distributed")
    opts = BatchOptions(parse_operations("fit,landmarks"), model=str(model_path))
    local, dask = tmp_path / "local", tmp_path / "dask"
    run_batch(read_source(tree), local, opts, workers=1)
    summary = run_batch(read_source(tree), dask, opts, dask="local", workers=2)
    assert (summary.processed, summary.failed) == (3, 1)
    a, b = _rows(local), _rows(dask)
    assert list(a) == list(b)
    for path in a:
        assert {k: v for k, v in a[path].items() if k not in RUN_COLUMNS} == \
               {k: v for k, v in b[path].items() if k not in RUN_COLUMNS}
        assert b[path]["model_loads"] == "1"
    assert (local / "a/einstein.landmarks.pts").read_bytes() == (dask / "a/einstein.landmarks.pts").read_bytes()
    # resumable there too
    assert run_batch(read_source(tree), dask, opts, dask="local", workers=2).skipped == 2


def _default_sigint() -> None:
    # as in a terminal: a test run started in the background (nohup, CI) inherits SIGINT ignored,
    # and Python then never raises KeyboardInterrupt, so Ctrl+C could not be tested
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(args: list[str], model_path: Path) -> subprocess.Popen:
    env = {**os.environ, "FACEEDIT_MODEL": str(model_path)}
    return subprocess.Popen([sys.executable, "-m", "faceedit", "batch", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=_default_sigint)


def _wait_for_records(out: Path, n: int, proc: subprocess.Popen, timeout: float = 60) -> None:
    end = time.monotonic() + timeout
    while len(list((out / STATE_DIR).rglob("*.json"))) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, "the batch made no progress"
        time.sleep(0.05)


def test_stop_between_photos(tree, tmp_path, model_path):
    opts = BatchOptions([("fit", None)], model=str(model_path))
    seen = []

    def progress(p):
        seen.append((p.done, p.total))
        if p.done == 1:
            raise KeyboardInterrupt  # what Ctrl+C does in the main process
    summary = run_batch(read_source(tree), tmp_path / "out", opts, workers=1, progress=progress)
    assert summary.interrupted and summary.processed == 1 and seen == [(0, 3), (1, 3)]
    assert list(_rows(tmp_path / "out")) == ["a/einstein.jpg"]
    summary = run_batch(read_source(tree), tmp_path / "out", opts, workers=1, should_stop=lambda: True)
    assert summary.interrupted and summary.processed == 1 and summary.skipped == 1


def test_ctrl_c_stops_cleanly_and_a_rerun_finishes(tmp_path, model_path):
    sets = 5  # 20 photos: enough that the stop always comes before the last one (~4 photos/s on a quiet machine)
    workers = "2"  # a pool: the workers ignore the SIGINT, running photos finish, queued ones are cancelled
    src, out = tmp_path / "src", tmp_path / "out"
    for i in range(sets):
        for name in FIXTURES:
            _link(src / f"set{i}" / name, name)
    proc = _cli([str(src), "--out", str(out), "--do", "fit", "--workers", workers], model_path)
    _wait_for_records(out, 2, proc)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl+C in a terminal: the whole process group
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "run the same command again to continue" in stderr
    done = _rows(out)
    assert 2 <= len(done) < 4 * sets and all(r["status"] == "ok" for r in done.values())
    assert not list(out.rglob("*.tmp"))
    summary = run_batch(read_source(src), out, BatchOptions([("fit", None)], model=str(model_path)), workers=1)
    assert (summary.processed, summary.skipped, summary.failed) == (4 * sets - len(done), len(done), 0)
    assert len(_rows(out)) == 4 * sets


def test_hard_kill_then_resume(tmp_path, model_path):
    src, out = tmp_path / "src", tmp_path / "out"
    for name in FIXTURES:
        _link(src / name, name)
    proc = _cli([str(src), "--out", str(out), "--do", "fit,landmarks", "--workers", "1"], model_path)
    _wait_for_records(out, 1, proc)
    os.killpg(proc.pid, signal.SIGKILL)  # no clean-up at all: a photo may be half-done
    proc.communicate(timeout=30)
    recorded = len(list((out / STATE_DIR).rglob("*.json")))
    assert recorded < 4
    summary = run_batch(read_source(src), out, BatchOptions([("fit", None), ("landmarks", None)], model=str(model_path)),
                        workers=1)
    assert (summary.processed, summary.skipped, summary.failed) == (4 - recorded, recorded, 0)
    for path in _rows(out):
        stem = out / Path(path).with_suffix("")
        assert json.loads(stem.with_name(stem.name + ".fit.json").read_text())["method"] == "adaptive"
        assert stem.with_name(stem.name + ".landmarks.pts").read_text().count("\n") == 68 + 4
    assert not list(out.rglob("*.tmp"))


def test_cli_errors(tmp_path, model_path, monkeypatch, capsys):
    from faceedit.cli import main

    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    assert main(["batch", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")]) == 1
    assert "nothing: no such folder or CSV manifest" in capsys.readouterr().err
    assert main(["batch", str(tmp_path), "--out", str(tmp_path / "o"), "--do", "frontalise"]) == 1
    assert "unknown operation 'frontalise'" in capsys.readouterr().err
