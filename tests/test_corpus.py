"""The bad-input corpus (tests/corpus/make_corpus.py) through every reader: each bad file gives
the reader's own FaceEditError, on one line, naming the file; nothing is written anywhere; a
failed model install leaves the installed model byte-identical.  Valid but unusual files
(CMYK, 16-bit, palette + alpha, EXIF orientations) load as Pillow's own reading says."""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import pytest
from corpus.make_corpus import CASES, PENDING, READERS, Context

from faceedit.errors import FaceEditError


def _tree(root: Path) -> dict[str, str]:
    """{relative path: sha256 (or 'dir')} of everything under ``root``."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        out[rel] = "dir" if p.is_dir() and not p.is_symlink() else hashlib.sha256(p.read_bytes()).hexdigest() \
            if p.is_file() else "other"
    return out


@pytest.fixture(scope="module")
def installed(model_path, tmp_path_factory) -> Path:
    """A good compiled model where the failed installs are pointed (a copy of the test model)."""
    folder = tmp_path_factory.mktemp("installed")
    target = folder / "ict-facekit.npz"
    shutil.copyfile(model_path, target)
    return target


@pytest.fixture(scope="module")
def installed_digest(installed) -> str:
    return hashlib.sha256(installed.read_bytes()).hexdigest()


def test_every_reader_has_cases_and_pending_readers_are_named():
    readers = {c.reader for c in CASES}
    assert readers == set(READERS)
    assert len(CASES) >= 40 and len({(c.reader, c.name) for c in CASES}) == len(CASES)
    assert "wrinkle_table" in READERS and "batch_source" in READERS
    assert not set(PENDING) & set(READERS)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c.reader}-{c.name}")
def test_corpus_case(case, tmp_path, installed, installed_digest, monkeypatch):
    work = tmp_path / "work"  # the current folder: a relative ../ member would land beside it
    work.mkdir()
    monkeypatch.chdir(work)
    inputs = tmp_path / "in"
    inputs.mkdir()
    path = case.build(inputs)
    before = _tree(tmp_path)
    installing = case.reader == "model_install"
    installed_before = _tree(installed.parent) if installing else None
    ctx = Context(installed=installed)
    if case.error is None:
        result = READERS[case.reader](path, ctx)
        case.check(result, path)
    else:
        with pytest.raises(FaceEditError) as info:  # any other exception escapes and fails the test
            READERS[case.reader](path, ctx)
        exc = info.value
        assert isinstance(exc, case.error), f"{type(exc).__name__}: {exc}"
        msg = str(exc)
        assert path.name in msg, msg
        assert case.says.lower() in msg.lower(), msg
        assert "\n" not in msg and len(msg) < 600, msg
        assert "Traceback" not in msg
    assert _tree(tmp_path) == before, "the reader wrote files"
    if installing:  # a failed install leaves the installed model byte-identical, and no temporary file
        assert _tree(installed.parent) == installed_before
        assert hashlib.sha256(installed.read_bytes()).hexdigest() == installed_digest
    assert os.listdir(work) == []
