"""faceedit.evaluation: the paper's metric, dataset reading, eos runner and the eval command,
on hand-made cases and on real data from ../shared (helen-test, aflw2000-subset, eos-sfm)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.evaluation import metrics
from faceedit.evaluation.dataset import DatasetError, load_dataset
from faceedit.landmarks.refine import DEFAULT_VARIANTS

HELEN = ("data", "helen-test")
AFLW = ("data", "aflw2000-subset")
EOS_SFM = ("anchors", "eos-sfm")


def synthetic_face() -> np.ndarray:
    """68 distinct points with the outer eye corners (36, 45) exactly 100 px apart."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 200, size=(68, 2))
    pts[36] = (50.0, 80.0)
    pts[45] = (150.0, 80.0)
    return pts


def write_pts(path: Path, pts: np.ndarray) -> None:
    body = "\n".join(f"{x:.3f} {y:.3f}" for x, y in pts)
    path.write_text(f"version: 1\nn_points: {len(pts)}\n{{\n{body}\n}}\n")


# --------------------------------------------------------------------------- metric


def test_identical_points_have_zero_error():
    ann = synthetic_face()
    assert metrics.contour_error(ann, ann) == 0.0
    assert metrics.all_points_error(ann.copy(), ann) == 0.0


def test_known_shift_gives_known_error():
    ann = synthetic_face()
    # a (3,4) px shift is 5 px everywhere: 5 / 100 px outer-eye distance
    assert metrics.contour_error(ann + [3.0, 4.0], ann) == pytest.approx(0.05)
    assert metrics.all_points_error(ann + [3.0, 4.0], ann) == pytest.approx(0.05)
    # only the 17 contour points moved by 10 px: contour 0.1, all 68 -> 0.1 * 17 / 68
    pred = ann.copy()
    pred[:17, 0] += 10.0
    assert metrics.contour_error(pred, ann) == pytest.approx(0.1)
    assert metrics.all_points_error(pred, ann) == pytest.approx(0.1 * 17 / 68)
    # the normaliser is the annotation's eye distance, not the prediction's
    pred = ann.copy()
    pred[45] += (100.0, 0.0)
    assert metrics.all_points_error(pred, ann) == pytest.approx(100.0 / 68 / 100.0)


def test_undefined_points_are_left_out_and_bad_input_is_refused():
    ann = synthetic_face()
    pred = ann + [0.0, 2.0]
    pred[60] = np.nan
    pred[5] = np.nan
    assert metrics.all_points_error(pred, ann) == pytest.approx(0.02)
    assert np.isnan(metrics.normalised_error(np.full((68, 2), np.nan), ann))
    flat = ann.copy()
    flat[45] = flat[36]
    with pytest.raises(ValueError, match="eye corners"):
        metrics.contour_error(ann, flat)
    with pytest.raises(ValueError, match="same shape"):
        metrics.contour_error(ann[:60], ann)


def test_yaw_bins_and_angle_difference():
    assert [metrics.yaw_bin(y) for y in (0, -14.99, 15, -29.9, 30, 44.9, -45, 89, 120)] == [0, 0, 1, 1, 2, 2, 3, 3, 3]
    with pytest.raises(ValueError):
        metrics.yaw_bin(float("nan"))
    assert metrics.angle_difference(10, -20) == pytest.approx(30)
    assert metrics.angle_difference(170, -170) == pytest.approx(-20)


# --------------------------------------------------------------------------- dataset


def test_dataset_reads_the_real_folders():
    helen = load_dataset(shared_path(*HELEN))
    assert len(helen.samples) == helen.n_total == 330
    assert helen.convention == "300w" and helen.convention_source == "default" and not helen.has_poses
    assert all(s.image_path.exists() and s.landmarks_path.exists() for s in helen.samples)
    aflw = load_dataset(shared_path(*AFLW), convention="3D", limit=5)
    assert aflw.convention == "3d" and aflw.convention_source == "option"
    assert len(aflw.samples) == 5 and aflw.n_total == 8 and aflw.has_poses
    by_name = {s.name: s for s in load_dataset(shared_path(*AFLW)).samples}
    assert by_name["image00251"].pose.yaw_deg == pytest.approx(-54.7)


def _folder(tmp_path: Path, names=("a", "b"), pts=True) -> Path:
    src = shared_path(*HELEN)
    first = sorted(src.glob("*.jpg"))[0]
    for n in names:
        shutil.copyfile(first, tmp_path / f"{n}.jpg")
        if pts:
            shutil.copyfile(first.with_suffix(".pts"), tmp_path / f"{n}.pts")
    return tmp_path


def test_dataset_errors(tmp_path):
    with pytest.raises(DatasetError, match="does not exist"):
        load_dataset(tmp_path / "nope")
    with pytest.raises(DatasetError, match="no images"):
        load_dataset(tmp_path)
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(DatasetError, match="not a folder"):
        load_dataset(tmp_path / "file.txt")
    (tmp_path / "d").mkdir()
    d = _folder(tmp_path / "d")
    (d / "c.png").write_bytes((d / "a.jpg").read_bytes())
    with pytest.raises(DatasetError, match=r"1 image\(s\).*no \.pts.*c"):
        load_dataset(d)
    (d / "c.png").unlink()
    (d / "a.png").write_bytes((d / "a.jpg").read_bytes())
    with pytest.raises(DatasetError, match="two images named 'a'"):
        load_dataset(d)
    (d / "a.png").unlink()
    with pytest.raises(DatasetError, match="at least 1"):
        load_dataset(d, limit=0)
    with pytest.raises(DatasetError, match="one of 300w, 3d"):
        load_dataset(d, convention="2d")


def test_dataset_json_and_pose_json(tmp_path):
    d = _folder(tmp_path)
    write_pts(d / "orphan.pts", synthetic_face())
    (d / "dataset.json").write_text(json.dumps({"contour_convention": "3d"}))
    ds = load_dataset(d)
    assert ds.convention == "3d" and ds.convention_source == "dataset.json"
    assert ds.unpaired_annotations == ("orphan",)
    assert load_dataset(d, convention="300w").convention == "300w"  # the option overrides the file
    (d / "dataset.json").write_text(json.dumps({"contour_convention": "sideways"}))
    with pytest.raises(DatasetError, match="contour_convention"):
        load_dataset(d)
    (d / "dataset.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not a readable JSON"):
        load_dataset(d)
    (d / "dataset.json").unlink()
    (d / "pose.json").write_text(json.dumps([{"name": "a", "yaw_deg": 10, "pitch_deg": 1, "roll_deg": 2}]))
    ds = load_dataset(d)
    assert ds.samples[0].pose.yaw_deg == 10 and ds.samples[1].pose is None
    (d / "pose.json").write_text(json.dumps([{"name": "a", "yaw_deg": "left"}]))
    with pytest.raises(DatasetError, match="entry 0"):
        load_dataset(d)
    (d / "pose.json").write_text(json.dumps([{"name": "zz", "yaw_deg": 1, "pitch_deg": 1, "roll_deg": 1}]))
    with pytest.raises(DatasetError, match="does not have: zz"):
        load_dataset(d)


# --------------------------------------------------------------------------- eos runner


@pytest.fixture(scope="module")
def eos_fitter():
    from faceedit.evaluation.eos_runner import EosFitter

    return EosFitter(shared_path(*EOS_SFM))


def test_eos_yaw_sign_matches_aflw(eos_fitter):
    """eos's yaw, times EOS_YAW_SIGN, has the sign of AFLW2000-3D's pose.json (fitted on the annotation)."""
    from faceedit.evaluation.runner import EOS_YAW_SIGN
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    ds = load_dataset(shared_path(*AFLW))
    turned = [s for s in ds.samples if abs(s.pose.yaw_deg) > 15]
    assert len(turned) >= 3
    for s in turned:
        img = load_image(s.image_path)
        fit = eos_fitter.fit(read_landmarks(s.landmarks_path), img.width, img.height)
        assert np.sign(EOS_YAW_SIGN * fit.yaw_deg) == np.sign(s.pose.yaw_deg), (s.name, fit.yaw_deg, s.pose.yaw_deg)


def test_eos_contour_follows_the_annotated_contour(eos_fitter):
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    for s in load_dataset(shared_path(*HELEN), limit=3).samples:
        ann = read_landmarks(s.landmarks_path)
        img = load_image(s.image_path)
        fit = eos_fitter.fit(ann, img.width, img.height)
        assert fit.contour_2d.shape == (17, 2) and fit.fit_ms > 0
        assert np.isnan(fit.semantic_2d[[0, 7, 9, 16, 60, 64]]).all()
        assert np.isfinite(fit.dynamic_2d[:17]).all()
        assert fit.contour_vertices[8] == 33  # the chin's fixed SFM vertex
        assert metrics.contour_error(fit.dynamic_2d, ann) < 0.08
        # a wrong contour (the eos mesh's chin everywhere) is much worse
        assert metrics.contour_error(np.repeat(fit.contour_2d[8:9], 68, axis=0), ann) > 0.15


def test_eos_missing_files_are_reported(tmp_path):
    from faceedit.evaluation.eos_runner import EosFitter, EosUnavailableError

    (tmp_path / "sfm_shape_3448.bin").write_bytes(b"")
    with pytest.raises(EosUnavailableError, match="ibug_to_sfm.txt"):
        EosFitter(tmp_path)


# --------------------------------------------------------------------------- real runs


def test_detector_row_on_helen_is_accurate():
    from faceedit.evaluation.runner import prepare_sample, score_detector

    errs = [score_detector(prepare_sample(s))["contour"] for s in load_dataset(shared_path(*HELEN), limit=5).samples]
    assert np.all(np.isfinite(errs)) and np.mean(errs) < 0.08, errs


def _finite_numbers(obj):
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _finite_numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _finite_numbers(v)
    elif isinstance(obj, float):
        yield obj


def test_eval_on_helen_subset_writes_the_report(tmp_path, model):
    from faceedit.evaluation import run_evaluation

    out = tmp_path / "helen"
    res = run_evaluation(shared_path(*HELEN), out, eos_model_dir=shared_path(*EOS_SFM), limit=3, model=model,
                         progress=False)
    for key in ("json", "markdown", "figure"):
        assert res.paths[key].is_file() and res.paths[key].stat().st_size > 0
    assert res.paths["figure"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads(res.paths["json"].read_text())
    s = data["summary"]
    assert s["rows_order"] == ["detector", "detector refined", "adaptive", "adaptive refined", "fixed",
                               "fixed refined", "candidates", "candidates refined", "eos", "eos refined"]
    assert s["variants"] == DEFAULT_VARIANTS > 1
    assert s["n_evaluated"] == 3 and sum(s["bin_counts"].values()) == 3
    assert set(s["yaw_sources"]) == {"adaptive fit"}
    for name in s["rows_order"]:
        row = s["rows"][name]
        assert row["n_failed"] == 0
        for metric in ("contour", "all68", "fixed68"):
            assert row[metric]["overall"]["n"] == 3
            assert 0 < row[metric]["overall"]["mean"] < 0.3
        assert row["median_time_ms"] > 0
    assert len(data["images"]) == 3
    for img in data["images"]:
        assert set(img["rows"]) == set(s["rows_order"])
        assert img["rows"]["adaptive"]["landmarks_2d_max_diff_px"] < 0.5
    assert all(np.isfinite(list(_finite_numbers(data))))
    md = res.paths["markdown"].read_text()
    for label in ("detector (dlib)", "| adaptive", "| fixed", "| candidates", "| eos", "overall (n=3)",
                  f"detector refined (dlib, mean of {DEFAULT_VARIANTS})", "| adaptive refined", "| eos refined"):
        assert label in md
    for img in data["images"]:
        # the refined rows fit other landmarks than the plain rows, and their detection takes longer
        assert img["rows"]["detector refined"]["contour"] != img["rows"]["detector"]["contour"]
        assert img["rows"]["adaptive refined"]["contour"] != img["rows"]["adaptive"]["contour"]
        assert img["rows"]["detector refined"]["time_ms"] > img["rows"]["detector"]["time_ms"]
    _rewrite_interrupted_keeps_the_old_report(res.paths, s, data["images"])


def _rewrite_interrupted_keeps_the_old_report(paths, summary, images):
    """A report rewrite that dies while writing (here: inside savefig, after part of the PNG is
    out) leaves the previous figure whole and no temporary files behind."""
    from matplotlib.figure import Figure

    from faceedit.evaluation import report

    old_png = paths["figure"].read_bytes()

    def dying_savefig(self, fname, **kwargs):
        fname.write(b"\x89PNG partial")
        raise OSError("disk full")

    mp = pytest.MonkeyPatch()
    mp.setattr(Figure, "savefig", dying_savefig)
    try:
        with pytest.raises(OSError, match="disk full"):
            report.write_report(paths["json"].parent, summary, images)
    finally:
        mp.undo()
    assert paths["figure"].read_bytes() == old_png
    assert json.loads(paths["json"].read_text())["summary"]["n_evaluated"] == summary["n_evaluated"]
    leftovers = [p.name for p in paths["json"].parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_eval_with_a_single_prediction_has_no_refined_rows(tmp_path):
    from faceedit.evaluation import run_evaluation

    res = run_evaluation(shared_path(*HELEN), tmp_path / "h", methods=(), limit=2, progress=False, variants=1)
    assert res.summary["rows_order"] == ["detector"] and res.summary["variants"] == 1
    with pytest.raises(ValueError, match="variants"):
        run_evaluation(shared_path(*HELEN), tmp_path / "h", methods=(), limit=2, progress=False, variants=9)


def test_eval_command_on_aflw_with_3d_convention(tmp_path, model_path, capsys, monkeypatch):
    from faceedit.cli import main

    monkeypatch.setenv("FACEEDIT_MODEL", str(model_path))
    out = tmp_path / "aflw"
    rc = main(["eval", str(shared_path(*AFLW)), "--convention", "3d", "--limit", "3", "--methods", "adaptive",
               "fixed", "--out", str(out), "--no-progress", "--variants", "2"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "fixed semantic landmark" in printed and "median \\|yaw err\\|" in printed
    data = json.loads((out / "report.json").read_text())
    s = data["summary"]
    assert s["convention"] == "3d" and s["primary_metric"] == "fixed68"
    assert s["rows_order"] == ["detector", "detector refined", "adaptive", "adaptive refined", "fixed",
                               "fixed refined"]
    assert s["variants"] == 2 and "mean of 2" in printed
    assert set(s["yaw_sources"]) == {"pose.json"}
    for name in ("adaptive", "fixed"):
        assert np.isfinite(s["rows"][name]["fixed68"]["overall"]["mean"])
        assert 0 <= s["rows"][name]["median_abs_yaw_error_deg"] < 45
    for img in data["images"]:
        yaw_err = img["rows"]["adaptive"]["yaw_error_deg"]
        assert yaw_err == pytest.approx(img["rows"]["adaptive"]["yaw_deg"] - img["pose_gt"]["yaw_deg"])
    assert (out / "figure.png").is_file() and (out / "report.md").is_file()


def test_eval_command_reports_dataset_errors(tmp_path, capsys):
    from faceedit.cli import main

    assert main(["eval", str(tmp_path), "--methods", "--no-progress"]) == 1
    assert "no images" in capsys.readouterr().err
