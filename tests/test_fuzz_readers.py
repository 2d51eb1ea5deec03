"""Property-based fuzzing of every parser: arbitrary bytes and structure-aware mutations of valid
files.  The only allowed outcomes are a valid result or a FaceEditError whose message names the
file (one line); any other exception fails the test.

Deterministic in ``make test`` / CI: derandomized, a fixed example budget per test (the module
runs in well under a minute).  ``make fuzz`` sets ``FACEEDIT_FUZZ=long``: random seeds and 40x the
budget.  The wrinkle-table rows get their property test when the wrinkle table lands (see
``PENDING`` in tests/corpus/make_corpus.py).
"""

from __future__ import annotations

import io
import json
import math
import os
import tarfile
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
from corpus.make_corpus import (
    N_EXPR_NAMES,
    encoded,
    ibug_points,
    ict_index,
    landmark_json,
    noise_rgb,
    pts_text,
    valid_project_bytes,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from faceedit.errors import FaceEditError

LONG = os.environ.get("FACEEDIT_FUZZ") == "long"
_SCALE = 40 if LONG else 1
_WORK = Path(tempfile.mkdtemp(prefix="faceedit-fuzz-"))  # inputs are written here (one file per test)


def budget(n: int):
    """Hypothesis settings: ``n`` examples (x40 under ``make fuzz``), derandomized unless long."""
    return settings(max_examples=n * _SCALE, derandomize=not LONG, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


def outcome(fn, name: str):
    """``fn()``'s result, or None when it raised a FaceEditError naming ``name`` on one line.
    Any other exception propagates (the test fails)."""
    try:
        return fn()
    except FaceEditError as exc:
        msg = str(exc)
        assert name in msg, msg
        assert "\n" not in msg and len(msg) < 1000, msg
        return None


def put(name: str, data: bytes) -> Path:
    p = _WORK / name
    p.write_bytes(data)
    return p


# -- generic mutations ----------------------------------------------------------------------------
WEIRD_TOKENS = ["nan", "NaN", "inf", "-inf", "1e400", "-1e400", "", "x", "1,2", "0x10", "\u0661\u0662", "1_0",
                "{", "}", "n_points: 3", "version: 1", "9" * 5000, "\x00", "\ufeff", "-0", "1e-400"]


@st.composite
def text_mutation(draw, base: str) -> str:
    """``base`` with 1-4 line/token edits: delete, duplicate, swap, replace a token, insert, truncate."""
    lines = base.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        if not lines:
            lines = [""]
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["delete", "duplicate", "swap", "token", "insert", "truncate"]))
        if op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "token":
            tokens = lines[i].split() or [""]
            k = draw(st.integers(0, len(tokens) - 1))
            tokens[k] = draw(st.one_of(st.sampled_from(WEIRD_TOKENS), st.text(max_size=8)))
            lines[i] = " ".join(tokens)
        elif op == "insert":
            lines.insert(i, draw(st.one_of(st.sampled_from(WEIRD_TOKENS), st.text(max_size=30))))
        else:
            lines = lines[:i] + [lines[i][: draw(st.integers(0, len(lines[i])))]]
    return "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n"]))


@st.composite
def byte_mutation(draw, base: bytes) -> bytes:
    """``base`` cut short, with bytes flipped, or with a run of bytes inserted or removed."""
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["truncate", "flip", "insert", "remove"]))
        at = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "truncate":
            del data[at:]
        elif op == "flip" and data:
            data[at] ^= draw(st.integers(1, 255))
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        else:
            del data[at: at + draw(st.integers(1, 64))]
    return bytes(data)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=10),
    lambda children: st.lists(children, max_size=5) | st.dictionaries(st.text(max_size=8), children, max_size=5),
    max_leaves=20,
)


@st.composite
def json_mutation(draw, base: dict, keys: list[str]) -> dict:
    """``base`` (a JSON object) with some of ``keys`` (or a new key) deleted or replaced by arbitrary JSON."""
    doc = json.loads(json.dumps(base))
    for _ in range(draw(st.integers(1, 3))):
        key = draw(st.one_of(st.sampled_from(keys), st.text(max_size=6)))
        if draw(st.booleans()) and key in doc:
            del doc[key]
        else:
            doc[key] = draw(JSON)
    return doc


# -- .pts -----------------------------------------------------------------------------------------
def _check_points(points, n=68):
    if points is not None:
        assert points.shape == (n, 2) and points.dtype == np.float64 and np.isfinite(points).all()


@budget(300)
@given(st.text())
def test_pts_arbitrary_text(text):
    from faceedit.io.landmark_files import parse_pts

    points = outcome(lambda: parse_pts(text, source="fuzz.pts"), "fuzz.pts")
    if points is not None:
        assert points.ndim == 2 and points.shape[1] == 2 and len(points) >= 1 and np.isfinite(points).all()


@budget(150)
@given(st.binary(max_size=2000))
def test_pts_arbitrary_bytes_file(data):
    from faceedit.io.landmark_files import read_landmarks

    p = put("bytes.pts", data)
    _check_points(outcome(lambda: read_landmarks(p), "bytes.pts"))


PTS_BASE = pts_text(ibug_points())


@budget(300)
@given(text_mutation(PTS_BASE))
def test_pts_mutations(text):
    from faceedit.io.landmark_files import read_landmarks

    p = put("mutated.pts", text.encode("utf-8", "surrogatepass"))
    _check_points(outcome(lambda: read_landmarks(p), "mutated.pts"))


def test_pts_mutation_base_is_valid():
    """The mutations start from a file the reader accepts (so they test more than the first check)."""
    from faceedit.io.landmark_files import parse_pts

    np.testing.assert_allclose(parse_pts(PTS_BASE), ibug_points(), atol=1e-9)
    assert parse_landmarks_json_ok(landmark_json())


# -- JSON landmarks -------------------------------------------------------------------------------
def parse_landmarks_json_ok(text: str) -> bool:
    from faceedit.io.landmark_files import parse_landmarks_json

    return parse_landmarks_json(text, "base.json").shape == (68, 2)


LM_DOC = json.loads(landmark_json())


@budget(300)
@given(JSON)
def test_landmark_json_arbitrary_documents(doc):
    from faceedit.io.landmark_files import parse_landmarks_json

    points = outcome(lambda: parse_landmarks_json(json.dumps(doc), "fuzz.json"), "fuzz.json")
    if points is not None:
        assert np.isfinite(points).all() and points.shape[1] == 2


@budget(300)
@given(st.one_of(
    json_mutation(LM_DOC, ["format", "version", "points", "convention", "units", "image", "faces"]),
    st.builds(lambda doc, k, v: {**doc, "points": doc["points"][:k] + [v] + doc["points"][k + 1:]},
              st.just(LM_DOC), st.integers(0, 67), JSON),
))
def test_landmark_json_mutations(doc):
    from faceedit.io.landmark_files import read_landmarks

    p = put("mutated.json", json.dumps(doc).encode())
    _check_points(outcome(lambda: read_landmarks(p), "mutated.json"))


@budget(100)
@given(text_mutation(json.dumps(LM_DOC, indent=1)))
def test_landmark_json_text_mutations(text):
    from faceedit.io.landmark_files import read_landmarks

    p = put("text.json", text.encode("utf-8", "surrogatepass"))
    _check_points(outcome(lambda: read_landmarks(p), "text.json"))


# -- project files --------------------------------------------------------------------------------
PROJECT = valid_project_bytes()
_MANIFEST = json.loads(zipfile.ZipFile(io.BytesIO(PROJECT)).read("project.json"))
_PHOTO = zipfile.ZipFile(io.BytesIO(PROJECT)).read("photo.png")
IMAGE_KEYS = ["width", "height", "embedded", "path", "relative_path", "sha256"]


def _project(manifest: dict | bytes, photo: bytes | None = _PHOTO) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as z:
        z.writestr("project.json", manifest if isinstance(manifest, bytes) else json.dumps(manifest))
        if photo is not None:
            z.writestr("photo.png", photo)
    return out.getvalue()


def _load(path: Path):
    from faceedit.session import load_project

    return load_project(path, N_EXPR_NAMES)


def _check_session(result):
    if result is None:
        return
    session, info = result
    if session.landmarks is not None:
        assert session.landmarks.shape == (68, 2) and np.isfinite(session.landmarks).all()
    if session.image is not None:
        assert session.image.dtype == np.uint8 and session.image.ndim == 3 and session.image.shape[2] == 3
    assert all(0.0 <= w <= 1.0 for w in session.overrides.values())
    assert session.method in ("adaptive", "fixed", "candidates")


def test_project_mutation_base_is_valid():
    session, info = _load(put("base.faceedit", _project(_MANIFEST)))
    assert session.image.shape == (160, 200, 3) and session.overrides == {N_EXPR_NAMES[0]: 0.25}


@budget(250)
@given(st.one_of(
    json_mutation(_MANIFEST, list(_MANIFEST)),
    st.builds(lambda m, img: {**m, "image": img}, st.just(_MANIFEST),
              json_mutation(_MANIFEST["image"], IMAGE_KEYS)),
))
def test_project_manifest_mutations(manifest):
    p = put("manifest.faceedit", _project(manifest))
    _check_session(outcome(lambda: _load(p), "manifest.faceedit"))


@budget(100)
@given(byte_mutation(PROJECT))
def test_project_byte_mutations(data):
    p = put("bytes.faceedit", data)
    _check_session(outcome(lambda: _load(p), "bytes.faceedit"))


@budget(60)
@given(byte_mutation(_PHOTO))
def test_project_embedded_photo_mutations(photo):
    p = put("photo.faceedit", _project(_MANIFEST, photo))
    _check_session(outcome(lambda: _load(p), "photo.faceedit"))


# -- model archives: index, OBJ lines, archive listings ------------------------------------------
_INDEX = json.loads(ict_index())


@budget(300)
@given(st.one_of(JSON, json_mutation(_INDEX, ["expressions", "idx_to_landmark_verts"]),
                 st.builds(lambda doc, k, v: {**doc, "idx_to_landmark_verts":
                                              doc["idx_to_landmark_verts"][:k] + [v] + doc["idx_to_landmark_verts"][k + 1:]},
                           st.just(_INDEX), st.integers(0, 67), JSON)))
def test_model_index_documents(doc):
    from faceedit.model.ict import _parse_index

    index = outcome(lambda: _parse_index(json.dumps(doc).encode(), "fuzz.zip"), "fuzz.zip")
    if index is not None:
        assert index.landmarks.shape == (68,) and len(index.expressions) >= 1


OBJ_BASE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\nusemtl skin\nf 1/1 2/2 3/3\nf 2/2 4/4 3/3\n"


@budget(300)
@given(st.one_of(text_mutation(OBJ_BASE), st.text(max_size=300)))
def test_obj_lines(text):
    from faceedit.model.ict import _Assembler, _split_obj

    data = text.encode("utf-8", "surrogatepass")
    asm = _Assembler("fuzz.zip", eager=False)
    asm.add("identity000.obj", data, _split_obj(data))  # only ModelError is kept (as asm.errors)
    v = asm.vertices["identity000.obj"]
    assert v.ndim == 2 and v.shape[1] == 3


MEMBER_NAMES = ["generic_neutral_mesh.obj", "vertex_indices.json", "identity000.obj", "jawOpen.obj", "README.md"]
PREFIXES = ["", "FaceXModel/", "ICT-FaceKit-master/FaceXModel/", "../", "../../FaceXModel/", "/tmp/", "./FaceXModel/",
            "a/b/c/d/FaceXModel/", "FaceXModel/../"]
CONTENTS = [b"", b"v 0 0 0\n", OBJ_BASE.encode(), ict_index(), b"{}", b"\xff\xfe", b"[" * 3000]


@st.composite
def archive_listing(draw):
    """(kind, [(name, type, data)]) of a small tar or zip with ICT-like and hostile member names."""
    members = []
    for _ in range(draw(st.integers(0, 8))):
        name = draw(st.one_of(st.builds(str.__add__, st.sampled_from(PREFIXES), st.sampled_from(MEMBER_NAMES)),
                              st.text(min_size=1, max_size=20)))
        kind = draw(st.sampled_from(["file", "file", "file", "dir", "symlink", "hardlink"]))
        members.append((name, kind, draw(st.one_of(st.sampled_from(CONTENTS), st.binary(max_size=64)))))
    return draw(st.sampled_from(["tar", "tar.gz", "zip"])), members


def _write_archive(kind: str, members) -> Path:
    seen: set[str] = set()
    members = [m for m in members if not (m[0] in seen or seen.add(m[0]))]  # one member per name
    out = io.BytesIO()
    if kind == "zip":
        with zipfile.ZipFile(out, "w") as z:
            for name, typ, data in members:
                info = zipfile.ZipInfo(name.rstrip("/") + ("/" if typ == "dir" else "") or "x")
                if typ in ("symlink", "hardlink"):
                    info.external_attr = 0o120777 << 16
                    data = b"../../etc/passwd"
                z.writestr(info, b"" if typ == "dir" else data)
    else:
        with tarfile.open(fileobj=out, mode="w:gz" if kind == "tar.gz" else "w") as t:
            for name, typ, data in members:
                info = tarfile.TarInfo(name)
                if typ == "file":
                    info.size = len(data)
                    t.addfile(info, io.BytesIO(data))
                    continue
                info.type = {"dir": tarfile.DIRTYPE, "symlink": tarfile.SYMTYPE, "hardlink": tarfile.LNKTYPE}[typ]
                info.linkname = "../../etc/passwd"
                t.addfile(info)
    return put("fuzz." + kind, out.getvalue())


@budget(120)
@given(archive_listing())
def test_model_archive_listings(archive):
    from faceedit.model.ict import read_ict

    kind, members = archive
    path = _write_archive(kind, members)
    before = sorted(os.listdir(_WORK))
    model = outcome(lambda: read_ict(path), path.name)
    assert model is None  # none of these small archives holds a 26719-vertex model
    assert sorted(os.listdir(_WORK)) == before  # nothing unpacked


def _small_store() -> bytes:
    """A compiled-model .npz with every array present but a 3-vertex mesh (never a valid model)."""
    meta = {"format": "faceedit-model", "version": 1, "name": "tiny", "source": "", "expression_names": ["jawOpen"],
            "masks": ["face"]}
    arrays = {"neutral": np.zeros((3, 3), np.float32), "identity_basis": np.zeros((1, 3, 3), np.float32),
              "expression_basis": np.zeros((1, 3, 3), np.float32), "triangles": np.array([[0, 1, 2]]),
              "uv_coords": np.zeros((3, 2), np.float32), "triangle_uvs": np.array([[0, 1, 2]]),
              "landmark_vertices": np.zeros(68, np.int64), "symmetry": np.arange(3),
              **{k: np.zeros(8, np.int64) for k in ("jawline_right", "jawline_left", "jawline_right_extended",
                                                   "jawline_left_extended")},
              "mask_face": np.ones(3, bool), "meta": np.frombuffer(json.dumps(meta).encode(), np.uint8)}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


_STORE = _small_store()


@budget(100)
@given(byte_mutation(_STORE))
def test_model_store_bytes(data):
    from faceedit.model.store import load_model

    p = put("store.npz", data)
    model = outcome(lambda: load_model(p), "store.npz")
    assert model is None or model.n_vertices == 3


# -- images and dataset poses ---------------------------------------------------------------------
_JPEG = encoded(noise_rgb(64, 48), "JPEG")
_PNG = encoded(noise_rgb(64, 48), "PNG")


@budget(150)
@given(st.one_of(byte_mutation(_JPEG), byte_mutation(_PNG), st.binary(max_size=512)),
       st.sampled_from([".jpg", ".png", ".tif", ".bmp", ".gif", ".webp"]))
def test_image_bytes(data, suffix):
    from faceedit.io.images import load_image

    p = put("photo" + suffix, data)
    loaded = outcome(lambda: load_image(p), p.name)
    if loaded is not None:
        assert loaded.rgb.dtype == np.uint8 and loaded.rgb.shape[2] == 3 and min(loaded.size) >= 40


@budget(150)
@given(st.one_of(JSON, st.lists(json_mutation({"name": "face0", "yaw_deg": 1.0, "pitch_deg": 2.0, "roll_deg": 3.0},
                                              ["name", "yaw_deg", "pitch_deg", "roll_deg"]), max_size=3)))
def test_dataset_pose_documents(doc):
    from faceedit.evaluation.dataset import read_poses

    p = put("pose.json", json.dumps(doc).encode())
    poses = outcome(lambda: read_poses(p), "pose.json")
    if poses is not None:
        assert all(math.isfinite(v) for pose in poses.values() for v in (pose.yaw_deg, pose.pitch_deg, pose.roll_deg))


# -- identity-eval manifest ------------------------------------------------------------------------
_IDENT = _WORK / "identity"
_IDENT.mkdir()
for _k, _img in enumerate(("a.png", "b.png", "c.png")):
    (_IDENT / _img).write_bytes(encoded(noise_rgb(64, 48, seed=_k), "PNG"))
(_IDENT / "photos").mkdir()
MANIFEST_BASE = ("identity,path,role,yaw,face_x,face_y,face_w,face_h\n"
                 "Ann,a.png,gallery,0,1,2,30,40\nAnn,b.png,probe,-35.5,,,,\nBob,c.png,gallery,,4,5,20,20\n")


def _check_manifest(entries):
    from faceedit.evaluation.identity import ROLES

    if entries is None:
        return
    assert entries and all(e.role in ROLES and e.identity and e.path.is_file() for e in entries)
    assert all(e.yaw is None or math.isfinite(e.yaw) for e in entries)
    assert all(e.box is None or (all(map(math.isfinite, e.box)) and e.box[2] > e.box[0] and e.box[3] > e.box[1])
               for e in entries)
    assert len({e.path for e in entries}) == len(entries)
    gallery = {e.identity for e in entries if e.role == "gallery"}
    assert any(e.role == "probe" for e in entries) and all(e.identity in gallery for e in entries if e.role == "probe")


def test_manifest_mutation_base_is_valid():
    from faceedit.evaluation.identity import read_manifest

    p = _IDENT / "base.csv"
    p.write_text(MANIFEST_BASE)
    assert [e.role for e in read_manifest(p)] == ["gallery", "probe", "gallery"]


def csv_bytes(base: str):
    """Arbitrary bytes, or ``base`` (a CSV) with line, cell or byte mutations."""
    return st.one_of(st.binary(max_size=1000),
                     text_mutation(base).map(lambda t: t.encode("utf-8", "surrogatepass")),
                     # cells as tokens: mutated with the commas as spaces, then put back
                     text_mutation(base.replace(",", " ")).map(
                         lambda t: t.replace(" ", ",").encode("utf-8", "surrogatepass")),
                     byte_mutation(base.encode()))


@budget(300)
@given(csv_bytes(MANIFEST_BASE))
def test_identity_manifest_bytes(data):
    from faceedit.evaluation.identity import read_manifest

    p = _IDENT / "manifest.csv"
    p.write_bytes(data)
    _check_manifest(outcome(lambda: read_manifest(p), "manifest.csv"))


# -- batch source manifest ------------------------------------------------------------------------
_BATCH = _WORK / "batch"
(_BATCH / "sub").mkdir(parents=True)
for _k, _img in enumerate(("a.png", "sub/b.jpg", "c.png")):
    (_BATCH / _img).write_bytes(encoded(noise_rgb(32, 24, seed=_k), "PNG"))
(_BATCH / "a.pts").write_text(pts_text(ibug_points()))
(_BATCH / "photos").mkdir()
BATCH_BASE = "path,landmarks,note\na.png,,x\nsub/b.jpg,a.pts,\"y, z\"\nc.png,./a.pts,\n"


def _check_batch_jobs(jobs):
    if jobs is None:
        return
    assert jobs and [j.index for j in jobs] == list(range(len(jobs)))
    assert all(Path(j.photo).is_file() and (j.landmarks is None or Path(j.landmarks).is_file()) for j in jobs)
    assert len({j.rel for j in jobs}) == len(jobs)  # outputs never overwrite each other
    assert all(j.rel and not j.rel.startswith("/") and ".." not in j.rel.split("/") for j in jobs)


def test_batch_mutation_base_is_valid():
    from faceedit.batch import read_source

    p = _BATCH / "base.csv"
    p.write_text(BATCH_BASE)
    jobs = read_source(p)
    assert [(j.rel, j.landmarks and Path(j.landmarks).name) for j in jobs] == [
        ("a.png", "a.pts"), ("sub/b.jpg", "a.pts"), ("c.png", "a.pts")]


@budget(250)
@given(csv_bytes(BATCH_BASE))
def test_batch_manifest_bytes(data):
    from faceedit.batch import read_source

    p = _BATCH / "list.csv"
    p.write_bytes(data)
    _check_batch_jobs(outcome(lambda: read_source(p), "list.csv"))


@pytest.fixture(scope="module", autouse=True)
def _cleanup():
    yield
    import shutil

    shutil.rmtree(_WORK, ignore_errors=True)
