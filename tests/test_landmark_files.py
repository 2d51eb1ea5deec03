"""Landmark files (faceedit.io.landmark_files): 300-W .pts and FaceEdit .json."""

from __future__ import annotations

import json

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.errors import LandmarkFileError
from faceedit.io.landmark_files import (
    JSON_FORMAT, JSON_VERSION, format_pts, parse_pts, read_landmarks, write_landmarks,
)

FIXTURES = ("breakingbad", "einstein", "takeo", "lfpw_image_0010")


def pts_path(name: str = "takeo"):
    return shared_path("data", "fixtures", f"{name}.pts")


def by_hand(path) -> np.ndarray:
    """The 68 'x y' lines between '{' and '}' of a 300-W file, parsed independently."""
    lines = path.read_text().splitlines()
    start = lines.index("{") + 1
    return np.array([[float(v) for v in line.split()] for line in lines[start:start + 68]])


@pytest.mark.parametrize("name", FIXTURES)
def test_read_300w_fixture(name):
    pts = read_landmarks(pts_path(name))
    assert pts.shape == (68, 2) and pts.dtype == np.float64
    np.testing.assert_array_equal(pts, by_hand(pts_path(name)))


def test_read_helen_files():
    folder = shared_path("data", "helen-test")
    for path in sorted(folder.glob("*.pts"))[::40]:
        np.testing.assert_array_equal(read_landmarks(path), by_hand(path))


@pytest.mark.parametrize("header", [True, False])
def test_pts_round_trip(tmp_path, header):
    pts = read_landmarks(pts_path())
    out = write_landmarks(tmp_path / "x.pts", pts, header=header)
    text = out.read_text()
    assert text.startswith("version: 1\nn_points: 68\n{\n") == header
    assert text.rstrip().endswith("}") == header
    back = read_landmarks(out)
    np.testing.assert_allclose(back, pts, atol=5e-4)  # 3 decimals, as 300-W files


def test_pts_writes_three_decimals_like_300w():
    assert format_pts(np.array([[1.23456, 2.0]]), header=False) == "1.235 2.000\n"


def test_json_round_trip_is_exact_and_follows_the_schema(tmp_path):
    rng = np.random.default_rng(1)
    pts = read_landmarks(pts_path()) + rng.normal(0, 1e-6, (68, 2))
    out = write_landmarks(tmp_path / "x.json", pts, image_path="photo.jpg", image_size=(150, 225),
                          source="test")
    doc = json.loads(out.read_text())
    assert doc["format"] == JSON_FORMAT and doc["version"] == JSON_VERSION
    assert doc["convention"] == "ibug-68" and doc["units"] == "px"
    assert doc["image"] == {"path": "photo.jpg", "width": 150, "height": 225}
    assert doc["source"] == "test" and len(doc["points"]) == 68
    np.testing.assert_array_equal(read_landmarks(out), pts)


def test_uppercase_extension(tmp_path):
    out = write_landmarks(tmp_path / "X.PTS", read_landmarks(pts_path()))
    assert read_landmarks(out).shape == (68, 2)


def test_headerless_file_with_blank_lines(tmp_path):
    p = tmp_path / "loose.pts"
    p.write_text("\n".join(f"{i} {2 * i}.5" for i in range(68)) + "\n\n\n")
    pts = read_landmarks(p)
    assert pts[10].tolist() == [10.0, 20.5]


def test_windows_line_endings_and_bom(tmp_path):
    p = tmp_path / "win.pts"
    p.write_bytes(b"\xef\xbb\xbf" + pts_path().read_text().replace("\n", "\r\n").encode())
    np.testing.assert_array_equal(read_landmarks(p), by_hand(pts_path()))


# --------------------------------------------------------------------------- errors


def test_wrong_number_of_points_says_found_and_expected(tmp_path):
    p = write_landmarks(tmp_path / "short.pts", read_landmarks(pts_path())[:67], header=False)
    with pytest.raises(LandmarkFileError) as err:
        read_landmarks(p)
    assert "67 points" in str(err.value) and "expected 68" in str(err.value)
    assert read_landmarks(p, n_points=None).shape == (67, 2)


def test_wrong_number_of_points_in_json(tmp_path):
    p = write_landmarks(tmp_path / "long.json", np.zeros((70, 2)))
    with pytest.raises(LandmarkFileError, match="70 points; expected 68"):
        read_landmarks(p)


def test_header_count_disagrees_with_the_points(tmp_path):
    lines = pts_path().read_text().splitlines()
    del lines[10]  # a point line
    p = tmp_path / "bad.pts"
    p.write_text("\n".join(lines))
    with pytest.raises(LandmarkFileError, match="n_points: 68 but 67 points"):
        read_landmarks(p)


def test_unclosed_point_list(tmp_path):
    p = tmp_path / "cut.pts"
    p.write_text("\n".join(pts_path().read_text().splitlines()[:40]))
    with pytest.raises(LandmarkFileError, match="never closed"):
        read_landmarks(p)


@pytest.mark.parametrize(
    "line, message",
    [("12.5 abc", "cannot read"), ("1 2 3", "two numbers"), ("7", "two numbers"),
     ("nan 3.0", "not finite"), ("inf 3.0", "not finite")],
)
def test_bad_point_line_names_the_line(tmp_path, line, message):
    lines = pts_path().read_text().splitlines()
    lines[3 + 5] = line  # point 5 is on line 9
    p = tmp_path / "bad.pts"
    p.write_text("\n".join(lines))
    with pytest.raises(LandmarkFileError, match=message) as err:
        read_landmarks(p)
    assert "line 9" in str(err.value)


@pytest.mark.parametrize("content", ["", "   \n\n  \n"])
def test_empty_file(tmp_path, content):
    for suffix in (".pts", ".json"):
        p = tmp_path / f"empty{suffix}"
        p.write_text(content)
        with pytest.raises(LandmarkFileError, match="empty"):
            read_landmarks(p)


def test_unknown_extension(tmp_path):
    p = tmp_path / "points.txt"
    p.write_text(pts_path().read_text())
    with pytest.raises(LandmarkFileError, match=r"\.txt.*\.pts.*\.json"):
        read_landmarks(p)
    with pytest.raises(LandmarkFileError, match=r"\.csv"):
        write_landmarks(tmp_path / "out.csv", np.zeros((68, 2)))


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(LandmarkFileError, match="no such file"):
        read_landmarks(tmp_path / "none.pts")
    folder = tmp_path / "dir.pts"
    folder.mkdir()
    with pytest.raises(LandmarkFileError, match="folder"):
        read_landmarks(folder)


def test_binary_file(tmp_path):
    p = tmp_path / "photo.pts"
    p.write_bytes(shared_path("data", "fixtures", "takeo.jpg").read_bytes())
    with pytest.raises(LandmarkFileError, match="not a text file"):
        read_landmarks(p)


@pytest.mark.parametrize(
    "doc, message",
    [
        ("{not json", "not valid JSON"),
        ('[[1, 2]]', "not a FaceEdit landmark file"),
        ('{"format": "other", "version": 1, "points": []}', "not a FaceEdit landmark file"),
        ('{"format": "faceedit-landmarks", "version": 2, "points": [[1, 2]]}', "version 2"),
        ('{"format": "faceedit-landmarks", "points": [[1, 2]]}', "version None"),
        ('{"format": "faceedit-landmarks", "version": 1, "points": "many"}', "non-empty list"),
        ('{"format": "faceedit-landmarks", "version": 1, "points": [[1, 2, 3]]}', "point 0"),
        ('{"format": "faceedit-landmarks", "version": 1, "points": [[1, "2"]]}', "point 0"),
        ('{"format": "faceedit-landmarks", "version": 1, "points": [[true, 2]]}', "point 0"),
        ('{"format": "faceedit-landmarks", "version": 1, "points": [[1, 2], [NaN, 2]]}', "point 1 is not finite"),
    ],
)
def test_bad_json(tmp_path, doc, message):
    p = tmp_path / "bad.json"
    p.write_text(doc)
    with pytest.raises(LandmarkFileError, match=message):
        read_landmarks(p, n_points=None)


@pytest.mark.parametrize("points", [np.zeros((68, 3)), np.zeros((0, 2)), np.full((68, 2), np.nan),
                                    [["a", "b"]]])
def test_write_refuses_bad_points(tmp_path, points):
    for suffix in (".pts", ".json"):
        with pytest.raises(LandmarkFileError):
            write_landmarks(tmp_path / f"x{suffix}", points)
    assert list(tmp_path.iterdir()) == []


def test_write_is_atomic(tmp_path, monkeypatch):
    target = write_landmarks(tmp_path / "x.pts", read_landmarks(pts_path()))
    before = target.read_bytes()
    import faceedit.io.landmark_files as lf

    def failing_replace(src, dst):
        raise OSError("no space left on device")

    monkeypatch.setattr(lf.os, "replace", failing_replace)
    with pytest.raises(LandmarkFileError, match="no space left"):
        write_landmarks(target, np.zeros((68, 2)))
    assert target.read_bytes() == before
    assert [f.name for f in tmp_path.iterdir()] == ["x.pts"]


def test_parse_pts_text_directly():
    text = "version: 1\nn_points: 3\n{\n1 2\n3 4\n5 6\n}\n"
    np.testing.assert_array_equal(parse_pts(text), [[1, 2], [3, 4], [5, 6]])
    with pytest.raises(LandmarkFileError, match="whole number"):
        parse_pts("n_points: many\n{\n1 2\n}\n")
