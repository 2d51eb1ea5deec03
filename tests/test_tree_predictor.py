"""dlib's 68-point predictor in numpy (faceedit.landmarks.tree_predictor): the same points as dlib's
own on real photos, the cache checked for staleness and damage, detection using it."""

from __future__ import annotations

import json
import os

import dlib
import numpy as np
import pytest

from datapaths import shared_path
from faceedit.io import load_image
from faceedit.landmarks import detect, tree_predictor
from faceedit.landmarks.detect import model_file

DAT = "shape_predictor_68_face_landmarks.dat"


@pytest.fixture(scope="module")
def dat():
    path = model_file(DAT)
    assert path is not None, "face-recognition-models is not installed"
    return path


@pytest.fixture(scope="module")
def fast(dat, tmp_path_factory):
    """The converted predictor: from the cache `faceedit model install` builds, else converted here
    into a temporary cache (~10 s)."""
    p = tree_predictor.load(dat)
    if p is not None:
        return p
    old = os.environ.get("XDG_CACHE_HOME")
    os.environ["XDG_CACHE_HOME"] = str(tmp_path_factory.mktemp("cache"))
    try:
        tree_predictor.convert(dat)
        p = tree_predictor.load(dat)
    finally:
        if old is None:
            os.environ.pop("XDG_CACHE_HOME")
        else:
            os.environ["XDG_CACHE_HOME"] = old
    assert p is not None
    return p


@pytest.fixture(scope="module")
def slow(dat):
    return dlib.shape_predictor(dat)


def dlib_points(predictor, img, rect):
    shape = predictor(img, dlib.rectangle(*rect))
    return np.array([(shape.part(i).x, shape.part(i).y) for i in range(shape.num_parts)])


def photos():
    helen = sorted(shared_path("data", "helen-test").glob("*.jpg"))[::33]
    return sorted(shared_path("data", "fixtures").glob("*.jpg")) + helen


def test_the_cascade_has_the_shape_dlib_trained(fast):
    # 15 levels of 500 trees of depth 4 (15 splits, 16 leaves of 136 values), 500 feature pixels
    assert fast.split_idx.shape == (15, 500, 15, 2) and fast.depth == 4
    assert fast.leaves.shape == (15 * 500 * 16, 136)
    assert fast.anchor_idx.shape == (15, 500) and fast.deltas.shape == (15, 500, 2)
    assert fast.num_parts == 68


def test_same_points_as_dlib_on_real_photos(fast, slow):
    """Every point equal, on colour, mirrored and grey photos, in detected boxes and in boxes that
    reach outside the photo (feature pixels outside read as 0)."""
    hog = dlib.get_frontal_face_detector()
    n = 0
    for path in photos():
        rgb = np.ascontiguousarray(load_image(path).rgb)
        h, w = rgb.shape[:2]
        rects = [(r.left(), r.top(), r.right(), r.bottom()) for r in hog(rgb, 0)]
        assert rects, path
        l, t, r, b = rects[0]
        s = (r - l) // 2
        rects += [(l - s, t - s, r - s, b - s), (l + s, t, r + s, b + s // 2), (w - s, h - s, w + s, h + s)]
        for img in (rgb, np.ascontiguousarray(rgb[:, ::-1]), np.ascontiguousarray(rgb[..., 1])):
            for rect in rects:
                ours = fast(img, rect)
                assert ours.shape == (68, 2) and ours.dtype == np.int64
                np.testing.assert_array_equal(ours, dlib_points(slow, img, rect), err_msg=f"{path.name} {rect}")
                n += 1
    assert n >= 60


def test_detection_uses_it_and_finds_the_same_landmarks(fast, slow, monkeypatch):
    rgb = load_image(shared_path("data", "fixtures", "takeo.jpg")).rgb
    box = detect.detect_faces(rgb, variants=1)[0].box
    ours = detect._predict(fast, rgb, box)
    theirs = detect._predict(slow, rgb, box)
    np.testing.assert_array_equal(ours, theirs)
    assert ours.dtype == np.float64


def test_a_stale_or_damaged_cache_is_not_used(dat, fast, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    small, big = tree_predictor.cache_paths(dat)
    assert tmp_path in small.parents
    assert tree_predictor.load(dat) is None  # never converted here
    # a cache written from the arrays we have (what convert() stores)
    small.parent.mkdir(parents=True)
    c, t, leaves, n = 15, 500, 16, 136
    np.save(big, np.asarray(fast.leaves).reshape(c, t, leaves, n))
    arrays = {"initial_shape": fast.initial_shape, "split_idx": fast.split_idx.astype(np.int32),
              "split_thresh": fast.split_thresh, "anchor_idx": fast.anchor_idx.astype(np.int32),
              "deltas": fast.deltas}

    def write_meta(**changes):
        meta = dict(tree_predictor._stamp(tree_predictor.Path(dat)), leaves_shape=[c, t, leaves, n])
        meta.update(changes)
        np.savez(small, meta=np.array(json.dumps(meta)), **arrays)

    write_meta()
    good = tree_predictor.load(dat)
    assert good is not None
    rgb = load_image(shared_path("data", "fixtures", "einstein.jpg")).rgb
    np.testing.assert_array_equal(good(rgb, (100, 100, 300, 300)), fast(rgb, (100, 100, 300, 300)))
    write_meta(size=123)  # the .dat changed since
    assert tree_predictor.load(dat) is None
    write_meta(format=tree_predictor.FORMAT_VERSION + 1)  # an older FaceEdit's arrays
    assert tree_predictor.load(dat) is None
    write_meta()
    big.write_bytes(big.read_bytes()[:1000])  # a cut leaves file
    assert tree_predictor.load(dat) is None
    small.write_bytes(b"not an npz")
    assert tree_predictor.load(dat) is None
    monkeypatch.setenv("FACEEDIT_NO_PREDICTOR_CACHE", "1")
    assert tree_predictor.load(dat) is None


def test_a_file_that_is_not_a_predictor_is_refused(dat, tmp_path):
    head = open(dat, "rb").read(200_000)
    cut = tmp_path / "cut.dat"
    cut.write_bytes(head)
    with pytest.raises(tree_predictor.PredictorFileError):
        tree_predictor.read_dat(cut)
    other = tmp_path / "other.dat"
    other.write_bytes(b"\x01\x05" + head[2:1000])  # version 5
    with pytest.raises(tree_predictor.PredictorFileError, match="version"):
        tree_predictor.read_dat(other)
    cnn = model_file("mmod_human_face_detector.dat")  # a dlib file, but another model
    with pytest.raises(tree_predictor.PredictorFileError):
        tree_predictor.read_dat(cnn)


def test_two_installs_keep_their_own_caches(dat, tmp_path, monkeypatch):
    """Two copies of the .dat (two virtual environments) convert to two caches: with one cache
    for both, each start of one found the other's stale and paid dlib's loader."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    other = tmp_path / "venv2" / "shape_predictor_68_face_landmarks.dat"
    other.parent.mkdir()
    other.symlink_to(dat)  # resolves to the same file: the same cache
    assert tree_predictor.cache_paths(other) == tree_predictor.cache_paths(dat)
    other.unlink()
    other.write_bytes(b"x")  # another install's own copy
    mine, theirs = tree_predictor.cache_paths(dat), tree_predictor.cache_paths(other)
    assert mine[0] != theirs[0] and mine[1] != theirs[1]
    assert mine[0].parent == theirs[0].parent == tmp_path / "cache" / "faceedit" / "landmark-models"
    assert mine[0].name.startswith("shape_predictor_68_face_landmarks-") and mine[1].name.endswith(".leaves.npy")


def test_old_caches_are_pruned_and_another_installs_kept(dat, tmp_path, monkeypatch):
    """After a conversion the caches nobody uses are removed (66 MB each): the unhashed one older versions
    wrote and those of a deleted install; another existing install's cache and one being converted stay."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    mine, _ = tree_predictor.cache_paths(dat)
    folder = mine.parent
    folder.mkdir(parents=True)

    def fake(name, source):
        np.savez(folder / f"{name}.npz", meta=np.array(json.dumps({"source": str(source)})))
        (folder / f"{name}.leaves.npy").write_bytes(b"0" * 100)
        return folder / f"{name}.npz"

    other = tmp_path / "venv2" / "shape_predictor_68_face_landmarks.dat"
    other.parent.mkdir()
    other.write_bytes(b"x")
    gone = tmp_path / "deleted-venv" / "shape_predictor_68_face_landmarks.dat"
    legacy = fake("shape_predictor_68_face_landmarks", dat)
    kept = fake(tree_predictor.cache_paths(other)[0].stem, other)
    dead = fake(tree_predictor.cache_paths(gone)[0].stem, gone)
    busy = fake("shape_predictor_68_face_landmarks-0123456789", gone)
    busy.with_suffix(".converting").touch()
    broken = folder / "shape_predictor_68_face_landmarks-badbadbad0.npz"
    broken.write_bytes(b"not a zip")
    small = tree_predictor.convert(dat)  # the real conversion, then the pruning
    assert small == mine and tree_predictor.load(dat) is not None
    left = {p.name for p in folder.iterdir()}
    for p in (legacy, dead, broken):
        assert p.name not in left and p.name.replace(".npz", ".leaves.npy") not in left
    for p in (kept, busy, mine):
        assert p.name in left and p.name.replace(".npz", ".leaves.npy") in left


def test_a_second_background_conversion_is_not_started(dat, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    small, _ = tree_predictor.cache_paths(dat)
    small.parent.mkdir(parents=True)
    lock = small.with_suffix(".converting")
    lock.touch()  # one is running
    assert not tree_predictor.convert_in_background(dat)
    assert lock.exists() and not small.exists()


def test_the_saved_frontal_detector_finds_the_same_faces(tmp_path, monkeypatch):
    """dlib's HOG detector saved to the cache folder (built once per dlib version) and read back:
    the same boxes and scores as the one dlib builds; a damaged file is replaced."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    built = detect.frontal_detector()  # builds it and saves it
    saved = list((tmp_path / "faceedit" / "landmark-models").glob("frontal_face_detector-dlib-*.svm"))
    assert len(saved) == 1 and saved[0].stat().st_size > 100_000
    loaded = detect.frontal_detector()
    reference = dlib.get_frontal_face_detector()
    for path in photos()[:6]:
        rgb = load_image(path).rgb
        ref = reference.run(rgb, 1, -0.3)
        for d in (built, loaded):
            got = d.run(rgb, 1, -0.3)
            assert [(r.left(), r.top(), r.right(), r.bottom()) for r in got[0]] == \
                   [(r.left(), r.top(), r.right(), r.bottom()) for r in ref[0]]
            assert got[1] == ref[1]
    saved[0].write_bytes(b"damaged")
    again = detect.frontal_detector()
    assert len(again.run(load_image(photos()[0]).rgb, 0, 0.0)[0]) >= 1
    assert saved[0].stat().st_size > 100_000  # written again
