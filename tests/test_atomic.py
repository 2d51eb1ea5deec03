"""atomic_write: a failed write leaves the old file and no temporary behind."""

from __future__ import annotations

import os
import stat

import pytest

from faceedit.io import atomic
from faceedit.io.atomic import atomic_write


def test_writes_text_and_bytes_with_usual_permissions(tmp_path):
    with atomic_write(tmp_path / "a.txt", "w") as f:
        f.write("héllo\n")
    with atomic_write(tmp_path / "b.bin") as f:
        f.write(b"\x00\x01")
    assert (tmp_path / "a.txt").read_text(encoding="utf-8") == "héllo\n"
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    mode = stat.S_IMODE((tmp_path / "a.txt").stat().st_mode)
    assert mode == 0o666 & ~atomic._umask()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]


def test_an_error_while_writing_keeps_the_old_file(tmp_path):
    target = tmp_path / "keep.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_write(target, "w") as f:
            f.write("half of the new")
            raise RuntimeError("crash in the middle")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_a_failed_rename_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "keep.txt"
    target.write_text("old")

    def full_disk(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", full_disk)
    with pytest.raises(OSError, match="No space"):
        with atomic_write(target, "w") as f:
            f.write("new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_missing_folder_and_bad_mode_are_errors(tmp_path):
    with pytest.raises(OSError):
        with atomic_write(tmp_path / "no" / "such" / "x.txt", "w"):
            pass
    with pytest.raises(ValueError):
        with atomic_write(tmp_path / "x", "a"):
            pass


_WRITER = """
import sys, time
from faceedit.io.atomic import atomic_write
with atomic_write(sys.argv[1], "w") as f:
    f.write("half of a project")
    f.flush()
    print("writing", flush=True)
    time.sleep(120)
"""


def _start_writer(target):
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(target)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    return proc


def _temporaries(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_a_killed_writer_leaves_a_temporary_the_next_write_removes(tmp_path):
    """A real process killed (SIGKILL) in the middle of a write: the old file is intact, its
    temporary stays until the next write of the same target, which removes it; a write while
    the writer still runs keeps the writer's file, and other targets' temporaries stay."""
    import signal

    target = tmp_path / "project.faceedit"
    target.write_text("old")
    other = tmp_path / "other.faceedit"
    running = _start_writer(target)
    try:
        busy = _temporaries(tmp_path)
        assert len(busy) == 1 and busy[0].startswith(f".project.faceedit.{running.pid}.")
        with atomic_write(target, "w") as f:  # the writer still runs: its file is not stale
            f.write("new 1")
        assert _temporaries(tmp_path) == busy
    finally:
        running.send_signal(signal.SIGKILL)
        running.wait(30)
        running.stdout.close()
    assert running.returncode == -signal.SIGKILL
    assert target.read_text() == "new 1"
    assert _temporaries(tmp_path) == busy  # nobody cleaned up after the killed process
    killed_other = _start_writer(other)
    killed_other.kill()
    killed_other.wait(30)
    killed_other.stdout.close()
    assert len(_temporaries(tmp_path)) == 2
    with atomic_write(target, "w") as f:
        f.write("new 2")
    assert target.read_text() == "new 2"
    left = _temporaries(tmp_path)
    assert len(left) == 1 and left[0].startswith(f".other.faceedit.{killed_other.pid}.")  # another target's
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".tmp")) == ["project.faceedit"]


def test_old_style_and_aged_temporaries_are_stale(tmp_path):
    target = tmp_path / "a.json"
    old_style = tmp_path / ".a.json.k2j_8x0q.tmp"  # the name before the pid was in it
    mine = tmp_path / f".a.json.{os.getpid()}.abc123.tmp"  # this process: running
    unrelated = tmp_path / ".a.json.notes"
    for p in (old_style, mine, unrelated):
        p.write_text("x")
    assert atomic.remove_stale_temporaries(target) == []  # all fresh, the pid runs
    later = os.path.getmtime(old_style) + atomic.STALE_AGE_S + 1
    removed = atomic.remove_stale_temporaries(target, now=later)
    assert sorted(p.name for p in removed) == sorted([old_style.name, mine.name])
    assert unrelated.exists()
