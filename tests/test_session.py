"""The editor document (faceedit.session): edits, observers, fit cache and project files."""

from __future__ import annotations

import json
import shutil
import zipfile

import numpy as np
import pytest
from datapaths import shared_path
from PIL import Image

from faceedit import session as S
from faceedit.session import ProjectFileError, Session, load_project, save_project


@pytest.fixture(scope="module")
def photo():
    path = shared_path("data", "fixtures", "einstein.jpg")
    return path, np.asarray(Image.open(path).convert("RGB")).copy()


@pytest.fixture(scope="module")
def landmarks():
    from faceedit.io.landmark_files import read_landmarks

    return read_landmarks(shared_path("data", "fixtures", "einstein.pts"))


@pytest.fixture(scope="module")
def fit(model, landmarks):
    from faceedit.fit import fit_face

    return fit_face(model, landmarks, "adaptive")


def new_session(model, photo, landmarks, fit=None):
    s = Session(model.expression_names)
    s.set_image(photo[1], photo[0])
    s.set_detected(landmarks)
    if fit is not None:
        s.set_fit(fit)
    return s


def test_event_calls_each_observer_once_and_disconnects():
    ev = S.Event()
    got = []

    def a(*x):
        got.append(("a", x))

    ev.connect(a)
    ev.connect(a)
    ev.connect(lambda *x: got.append(("b", x)))
    ev.emit(1, 2)
    assert got == [("a", (1, 2)), ("b", (1, 2))]
    ev.disconnect(a)
    ev.disconnect(a)  # twice is harmless
    ev.emit(3)
    assert got[-1] == ("b", (3,)) and len(got) == 3


def test_edits_emit_their_kind_and_keep_shapes(model, photo, landmarks):
    s = Session(model.expression_names)
    events = []
    s.changed.connect(lambda kind, detail: events.append((kind, detail)))
    s.set_image(photo[1], photo[0])
    assert events[-1] == (S.IMAGE, None) and s.landmarks is None
    rev = s.input_revision
    s.set_detected(landmarks)
    assert s.landmarks.shape == (68, 2) and s.landmarks is not s.detected
    assert s.input_revision > rev
    s.move_landmark(8, (10.0, 20.0))
    assert events[-1] == (S.LANDMARKS, (8,))
    np.testing.assert_array_equal(s.landmarks[8], [10.0, 20.0])
    np.testing.assert_allclose(s.detected, landmarks)  # the detection is the reset target
    # a new detection moves only the unlocked landmarks
    locked = np.zeros(68, bool)
    locked[8] = True
    s.set_locked(locked)
    assert events[-1] == (S.LOCKS, None)
    s.set_detected(landmarks + 1.0)
    np.testing.assert_array_equal(s.landmarks[8], [10.0, 20.0])
    np.testing.assert_allclose(s.landmarks[9], landmarks[9] + 1.0)
    with pytest.raises(ValueError, match="68, 2"):
        s.set_landmarks(np.zeros((67, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        s.set_landmarks(np.full((68, 2), np.nan))
    with pytest.raises(ValueError, match="unknown fit method"):
        s.set_method("magic")
    with pytest.raises(KeyError):
        s.set_weight("notAShape", 0.5)
    with pytest.raises(ValueError, match="uint8"):
        s.set_image(np.zeros((4, 4), np.uint8))


def test_a_new_detection_never_moves_locked_or_user_moved_landmarks(model, photo, landmarks):
    """A refined (or repeated) detection moves only the landmarks still at the previous detection."""
    from faceedit.landmarks import refine_face
    from faceedit.landmarks.detect import detect_landmarks

    rgb = photo[1]
    plain = detect_landmarks(rgb, variants=1)
    refined = refine_face(rgb, plain.face, 8).landmarks
    s = Session(model.expression_names)
    s.set_image(rgb, photo[0])
    s.set_detected(plain.landmarks)
    assert not s.user_moved().any()
    s.move_landmark(8, plain.landmarks[8] + (4.0, -3.0))     # dragged
    locked = np.zeros(68, bool)
    locked[36] = True                                          # locked, never moved
    s.set_locked(locked)
    np.testing.assert_array_equal(np.flatnonzero(s.user_moved()), [8])
    s.set_detected(refined)
    np.testing.assert_array_equal(s.landmarks[8], plain.landmarks[8] + (4.0, -3.0))
    np.testing.assert_array_equal(s.landmarks[36], plain.landmarks[36])
    others = np.setdiff1d(np.arange(68), [8, 36])
    np.testing.assert_array_equal(s.landmarks[others], refined[others])
    np.testing.assert_array_equal(s.detected, refined)
    assert np.abs(refined[others] - plain.landmarks[others]).max() > 0.5  # the refinement did move them
    # the dragged point stays the user's; the locked one, unmoved, now counts as moved off the new
    # detection and stays too until it is reset
    assert s.user_moved()[8] and s.user_moved()[36]


def test_expression_is_the_fit_with_the_user_overrides(model, photo, landmarks, fit):
    s = new_session(model, photo, landmarks, fit)
    np.testing.assert_allclose(s.expression(), fit.expression)
    k = s.expression_names.index("jawOpen")
    s.set_weight("jawOpen", 1.7)  # clipped to [0, 1]
    assert s.overrides == {"jawOpen": 1.0}
    e = s.expression()
    assert e[k] == 1.0
    np.testing.assert_allclose(np.delete(e, k), np.delete(fit.expression, k))
    assert s.weight("jawOpen") == 1.0
    s.set_weight("jawOpen", None)  # back to the fit
    assert s.weight("jawOpen") == pytest.approx(fit.expression[k])
    s.set_overrides({"mouthSmile_L": 0.25, "eyeBlink_R": -1})
    assert s.overrides == {"mouthSmile_L": 0.25, "eyeBlink_R": 0.0}


def test_fit_cache_remembers_fits_per_input(model, photo, landmarks, fit):
    s = new_session(model, photo, landmarks, fit)
    assert s.cached_fit() is fit
    s.move_landmark(3, s.landmarks[3] + 5)
    assert s.cached_fit() is None
    s.move_landmark(3, landmarks[3])
    assert s.cached_fit() is fit  # same inputs again
    s.set_method("fixed")
    assert s.cached_fit() is None
    s.set_image(photo[1], photo[0])
    assert s.cached_fit(landmarks, "adaptive") is None  # a new photo forgets


def test_project_round_trip_with_embedded_photo(model, photo, landmarks, fit, tmp_path):
    s = new_session(model, photo, landmarks, fit)
    s.move_landmark(40, s.landmarks[40] + (1.5, -2.0))
    s.set_locked(np.isin(np.arange(68), [0, 8, 16]))
    s.set_weight("browInnerUp_L", 0.3)
    path = save_project(s, tmp_path / "one")  # the suffix is added
    assert path.name == "one.faceedit"
    with zipfile.ZipFile(path) as z:
        manifest = json.loads(z.read("project.json"))
        assert set(z.namelist()) == {"project.json", "photo.png"}
    assert manifest["format"] == "faceedit-project" and manifest["version"] == S.PROJECT_VERSION
    assert manifest["locked"] == [0, 8, 16]
    assert manifest["image"]["sha256"] and manifest["image"]["embedded"] == "photo.png"
    # the embedded copy is enough: the project opens after the photo is gone
    moved = tmp_path / "elsewhere" / "one.faceedit"
    moved.parent.mkdir()
    shutil.move(path, moved)
    s2, info = load_project(moved, model.expression_names, image_loader=lambda p: pytest.fail("read the photo file"))
    assert info.image_embedded and info.warnings == []
    np.testing.assert_array_equal(s2.image, s.image)
    np.testing.assert_allclose(s2.landmarks, s.landmarks)
    np.testing.assert_allclose(s2.detected, s.detected)
    np.testing.assert_array_equal(s2.locked, s.locked)
    assert s2.overrides == s.overrides and s2.method == s.method
    np.testing.assert_allclose(s2.fit.identity, fit.identity)
    np.testing.assert_allclose(s2.fit.pose.rotation, fit.pose.rotation)
    assert len(s2.fit.rounds) == len(fit.rounds)
    np.testing.assert_allclose(s2.expression(), s.expression())


def test_project_referring_to_the_photo(model, photo, landmarks, tmp_path):
    folder = tmp_path / "work"
    folder.mkdir()
    img = folder / "face.jpg"
    shutil.copy(photo[0], img)
    s = Session(model.expression_names)
    s.set_image(photo[1], img)
    s.set_detected(landmarks)
    path = save_project(s, folder / "face.faceedit", embed_image=False)
    with zipfile.ZipFile(path) as z:
        assert z.namelist() == ["project.json"]
    # moving the folder keeps the relative reference working
    shutil.move(folder, tmp_path / "moved")
    s2, info = load_project(tmp_path / "moved" / "face.faceedit", model.expression_names)
    np.testing.assert_array_equal(s2.image, photo[1])
    assert not info.image_embedded and s2.fit is None
    # a changed photo is a warning, a missing one a clear error
    Image.fromarray(photo[1][::-1].copy()).save(tmp_path / "moved" / "face.jpg", format="JPEG")
    _, info = load_project(tmp_path / "moved" / "face.faceedit", model.expression_names)
    assert any("changed since the project was saved" in w for w in info.warnings)
    (tmp_path / "moved" / "face.jpg").unlink()
    with pytest.raises(ProjectFileError, match="not embedded and was not found.*Put the photo back"):
        load_project(tmp_path / "moved" / "face.faceedit", model.expression_names)


def _write_manifest(path, manifest, extra=None):
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("project.json", json.dumps(manifest) if not isinstance(manifest, str) else manifest)
        for k, v in (extra or {}).items():
            z.writestr(k, v)


def test_damaged_foreign_and_future_files_give_messages_not_crashes(model, tmp_path, photo, landmarks):
    names = model.expression_names
    cases = {}
    cases["missing"] = tmp_path / "nope.faceedit"
    (tmp_path / "text.faceedit").write_text("hello")
    cases["text"] = tmp_path / "text.faceedit"
    _write_manifest(tmp_path / "future.faceedit", {"format": "faceedit-project", "version": 7})
    cases["future"] = tmp_path / "future.faceedit"
    _write_manifest(tmp_path / "other.faceedit", {"format": "something-else", "version": 1})
    cases["other"] = tmp_path / "other.faceedit"
    with zipfile.ZipFile(tmp_path / "nomanifest.faceedit", "w") as z:
        z.writestr("readme.txt", "x")
    cases["nomanifest"] = tmp_path / "nomanifest.faceedit"
    _write_manifest(tmp_path / "json.faceedit", "{not json")
    cases["json"] = tmp_path / "json.faceedit"
    _write_manifest(tmp_path / "shape.faceedit", {"format": "faceedit-project", "version": 1, "landmarks": [[0, 1]] * 5})
    cases["shape"] = tmp_path / "shape.faceedit"
    _write_manifest(tmp_path / "png.faceedit", {"format": "faceedit-project", "version": 1,
                                                 "image": {"embedded": "photo.png"}}, {"photo.png": b"garbage"})
    cases["png"] = tmp_path / "png.faceedit"
    # a valid project cut in half
    s = new_session(model, photo, landmarks)
    good = save_project(s, tmp_path / "good.faceedit")
    data = good.read_bytes()
    (tmp_path / "cut.faceedit").write_bytes(data[: len(data) // 2])
    cases["cut"] = tmp_path / "cut.faceedit"
    (tmp_path / "folder.faceedit").mkdir()
    cases["folder"] = tmp_path / "folder.faceedit"
    (tmp_path / "empty.faceedit").write_bytes(b"")
    cases["empty"] = tmp_path / "empty.faceedit"
    expect = {"missing": "does not exist", "text": "not a FaceEdit project", "future": "newer FaceEdit",
              "other": "not a FaceEdit project", "nomanifest": "no project.json", "json": "damaged",
              "shape": "damaged", "png": "cannot be decoded", "cut": "cut short",
              "folder": "is a folder, not a FaceEdit project file", "empty": "is empty (0 bytes)"}
    for key, path in cases.items():
        with pytest.raises(ProjectFileError) as info:
            load_project(path, names)
        assert expect[key] in str(info.value), (key, str(info.value))
        assert str(path) in str(info.value)
        # the user's terms, not the library's
        assert "Errno" not in str(info.value) and "File is not a zip file" not in str(info.value)


def test_older_versions_are_migrated_or_refused(model, photo, landmarks, tmp_path, monkeypatch):
    s = new_session(model, photo, landmarks)
    path = save_project(s, tmp_path / "old.faceedit")
    cur = S.PROJECT_VERSION
    monkeypatch.setattr(S, "PROJECT_VERSION", cur + 1)  # pretend FaceEdit moved on a version
    monkeypatch.setattr(S, "_MIGRATIONS", {})
    with pytest.raises(ProjectFileError, match=f"old project format version {cur}.*cannot read"):
        load_project(path, model.expression_names)

    def step(m):
        m = dict(m, version=cur + 1)
        m["method"] = "fixed"  # a visible effect of the migration
        return m

    monkeypatch.setattr(S, "_MIGRATIONS", {cur: step})
    s2, info = load_project(path, model.expression_names)
    assert info.version == cur + 1 and s2.method == "fixed"


def _saved_as_version(session, path, version, new_keys):
    """``session`` saved to ``path`` as an older FaceEdit wrote it: without the keys added since
    ``version``."""
    save_project(session, path)
    with zipfile.ZipFile(path) as z:
        manifest = json.loads(z.read("project.json"))
        png = z.read("photo.png")
    for key in new_keys:
        manifest.pop(key)
    _write_manifest(path, dict(manifest, version=version), {"photo.png": png})
    return path


def test_version_1_projects_still_open_without_faces(model, photo, landmarks, tmp_path):
    """Version 2 records the detected faces; a version-1 file (written as FaceEdit 0.x did,
    without them) opens with its landmarks and no faces, and saving it again writes version 2."""
    s = new_session(model, photo, landmarks)
    path = _saved_as_version(s, tmp_path / "v1.faceedit", 1, ("faces", "face", "expression_source", "result_view"))
    s2, info = load_project(path, model.expression_names)
    assert info.version == S.PROJECT_VERSION and s2.faces == () and s2.face_index is None
    np.testing.assert_allclose(s2.landmarks, landmarks)
    again = save_project(s2, tmp_path / "v2.faceedit")
    with zipfile.ZipFile(again) as z:
        m2 = json.loads(z.read("project.json"))
    assert m2["version"] == S.PROJECT_VERSION and m2["faces"] == [] and m2["face"] is None


def test_expression_source_and_view_options_round_trip(model, photo, landmarks, fit, tmp_path):
    """Version 3 keeps where the expression came from (a preset mixed with another, its intensity,
    the preset weights) and the result view options; they reopen identically."""
    s = new_session(model, photo, landmarks, fit)
    base = {"mouthSmile_L": 0.8, "mouthSmile_R": 0.8, "cheekSquint_L": 0.3}
    source = {"kind": "preset", "preset": "my smile", "intensity": 0.5, "mix": "surprised", "mix_amount": 0.25,
              "base": base}
    seen = []
    s.changed.connect(lambda kind, detail: seen.append(kind))
    s.set_expression_state({k: v * 0.5 for k, v in base.items()}, source)
    assert seen == [S.EXPRESSION] and s.expression_source["preset"] == "my smile"
    s.set_view_options({"mode": "frontal", "compare": "split", "split": 0.3})
    s.set_view_options({"mode": "frontal", "compare": "split", "split": 0.3})  # unchanged: no event
    assert seen == [S.EXPRESSION, S.VIEW]
    path = save_project(s, tmp_path / "expr.faceedit")
    s2, info = load_project(path, model.expression_names)
    assert info.version == S.PROJECT_VERSION == 3 and info.warnings == []
    assert s2.overrides == s.overrides and s2.expression_source == s.expression_source
    assert s2.view_options == {"mode": "frontal", "compare": "split", "split": 0.3}
    np.testing.assert_array_equal(s2.expression(), s.expression())
    b = Session(model.expression_names)
    b.assign(s2)
    assert b.expression_state() == s2.expression_state() and b.view_options == s2.view_options
    # a transfer and a neutralization round-trip too; a new photo forgets the source
    for src in ({"kind": "transfer", "source": "/x/other.faceedit", "from": "project"}, {"kind": "neutral"}):
        s.set_expression_state({"jawOpen": 0.0}, src)
        s3, _ = load_project(save_project(s, tmp_path / "t.faceedit"), model.expression_names)
        assert s3.expression_source == src
    s.set_image(photo[1], photo[0])
    assert s.expression_source is None and s.overrides == {}


def test_malformed_expression_source_is_a_damaged_file(model, photo, landmarks, tmp_path):
    s = new_session(model, photo, landmarks)
    with pytest.raises(ValueError, match="kind"):
        s.set_expression_state({}, {"kind": "magic"})
    path = save_project(s, tmp_path / "bad.faceedit")
    with zipfile.ZipFile(path) as z:
        manifest = json.loads(z.read("project.json"))
        png = z.read("photo.png")
    for bad, why in (({"kind": "preset", "preset": "smiling", "intensity": float("nan")}, "intensity"),
                     ({"kind": "preset", "preset": "smiling", "base": {"jawOpen": "x"}}, "jawOpen"),
                     ({"kind": "transfer", "source": 3, "from": "photo"}, "transfer"),
                     ("smiling", "kind")):
        _write_manifest(path, dict(manifest, expression_source=bad), {"photo.png": png})
        with pytest.raises(ProjectFileError, match=f"damaged.*{why}"):
            load_project(path, model.expression_names)
    _write_manifest(path, dict(manifest, result_view=[1]), {"photo.png": png})
    with pytest.raises(ProjectFileError, match="damaged.*result_view"):
        load_project(path, model.expression_names)


def test_version_2_projects_open_with_slider_edits_only(model, photo, landmarks, fit, tmp_path):
    """A version-2 file (FaceEdit before issue 9: no expression source, no result view options)
    opens with its slider overrides and upgrades to the current version when saved again."""
    s = new_session(model, photo, landmarks, fit)
    s.set_weight("jawOpen", 0.4)
    path = _saved_as_version(s, tmp_path / "v2.faceedit", 2, ("expression_source", "result_view"))
    s2, info = load_project(path, model.expression_names)
    assert info.version == 3 and s2.overrides == {"jawOpen": 0.4}
    assert s2.expression_source is None and s2.view_options == {}
    with zipfile.ZipFile(save_project(s2, tmp_path / "v3.faceedit")) as z:
        m3 = json.loads(z.read("project.json"))
    assert m3["version"] == 3 and m3["expression_source"] is None and m3["result_view"] == {}


def test_detected_faces_and_the_chosen_one_round_trip(model, photo, landmarks, tmp_path):
    s = new_session(model, photo, landmarks)
    other = landmarks + np.array([40.0, 5.0])
    from faceedit.landmarks.detect import Face

    faces = (Face((10, 20, 110, 120), 0.5, landmarks), Face((60, 30, 200, 170), float("nan"), other, None, "box"))
    s.set_faces(faces, 1)
    path = save_project(s, tmp_path / "faces.faceedit")
    s2, _ = load_project(path, model.expression_names)
    assert s2.face_index == 1 and len(s2.faces) == 2
    assert s2.faces[0].box == (10.0, 20.0, 110.0, 120.0) and s2.faces[0].score == 0.5
    assert np.isnan(s2.faces[1].score)
    np.testing.assert_allclose(s2.faces[1].landmarks, other)
    # a face index that points at no face is a damaged file, said so
    with zipfile.ZipFile(path) as z:
        manifest = json.loads(z.read("project.json"))
        png = z.read("photo.png")
    manifest["face"] = 5
    _write_manifest(path, manifest, {"photo.png": png})
    with pytest.raises(ProjectFileError, match="damaged.*face index 5"):
        load_project(path, model.expression_names)


def test_unreadable_fit_and_unknown_weights_are_warnings(model, photo, landmarks, fit, tmp_path):
    s = new_session(model, photo, landmarks, fit)
    path = save_project(s, tmp_path / "w.faceedit")
    with zipfile.ZipFile(path) as z:
        manifest = json.loads(z.read("project.json"))
        png = z.read("photo.png")
    manifest["fit"] = {"method": "adaptive"}  # a fit with most of it missing
    manifest["weights"] = {"jawOpen": 0.5, "wiggleEars": 1.0}
    _write_manifest(path, manifest, {"photo.png": png})
    s2, info = load_project(path, model.expression_names)
    assert s2.fit is None and s2.overrides == {"jawOpen": 0.5}
    assert any("fit could not be read" in w for w in info.warnings)
    assert any("wiggleEars" in w for w in info.warnings)


def test_save_is_atomic(model, photo, landmarks, tmp_path, monkeypatch):
    s = new_session(model, photo, landmarks)
    path = save_project(s, tmp_path / "a.faceedit")
    before = path.read_bytes()
    s.move_landmark(0, (1.0, 1.0))

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(S, "_encode_png", boom)
    with pytest.raises(OSError, match="disk full"):
        save_project(s, path)
    assert path.read_bytes() == before  # the old project is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.faceedit"]  # no temporary left


def test_assign_takes_over_another_session(model, photo, landmarks, fit):
    a = new_session(model, photo, landmarks, fit)
    a.set_weight("jawOpen", 0.2)
    b = Session(model.expression_names)
    kinds = []
    b.changed.connect(lambda k, d: kinds.append(k))
    b.assign(a)
    assert kinds[0] == S.IMAGE and set(kinds) == {S.IMAGE, S.FACES, S.LANDMARKS, S.LOCKS, S.METHOD, S.FIT, S.EXPRESSION,
                                                     S.VIEW}
    assert b.fit is fit and b.cached_fit() is fit and b.overrides == {"jawOpen": 0.2}
    b.move_landmark(0, (0.0, 0.0))
    assert a.landmarks[0, 0] != 0.0 or landmarks[0, 0] == 0.0  # copies, not shared arrays
