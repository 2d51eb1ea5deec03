"""faceedit.evaluation.identity (``faceedit eval-identity``): metrics on hand-checkable cases, the
manifest reader's errors, the CLI's errors, and a small real manifest of lfw-dev people."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.cli import main
from faceedit.evaluation import identity as ident
from faceedit.evaluation.identity import IdentitySettings, ManifestError, read_manifest

LFW = ("data", "lfw-dev")


# --------------------------------------------------------------------------- metrics by hand


def test_identify_nearest_and_same_identity_distance():
    # gallery: A at (0,0) and B at (10,0) (2-d "descriptors")
    gallery = np.array([[0.0, 0.0], [10.0, 0.0]])
    probes = np.array([[1.0, 0.0],    # A, nearest A at 1
                       [6.0, 0.0],    # A, nearest B at 4: a rank-1 miss, own distance 6
                       [10.0, 3.0],   # B, nearest B at 3
                       [5.0, 0.0]])   # C: no gallery photo, nearest A (tie goes to the first)
    res = ident.identify(probes, ["A", "A", "B", "C"], gallery, ["A", "B"])
    assert list(res["rank1"]) == [True, False, True, False]
    assert list(res["nearest"]) == ["A", "B", "B", "A"]
    np.testing.assert_allclose(res["nearest_distance"], [1.0, 4.0, 3.0, 5.0])
    np.testing.assert_allclose(res["same_distance"][:3], [1.0, 6.0, 3.0])
    assert np.isnan(res["same_distance"][3])


def test_identify_takes_the_nearest_of_several_gallery_photos():
    res = ident.identify([[0.0, 2.0]], ["A"], [[0.0, 10.0], [0.0, 0.0], [0.0, 4.5]], ["A", "A", "B"])
    assert res["rank1"][0] and res["same_distance"][0] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="differ in length"):
        ident.identify([[0.0, 1.0, 2.0]], ["A"], [[0.0, 0.0]], ["A"])


def test_yaw_bins():
    assert [ident.yaw_bin_label(y) for y in (0, -24.9, 25, -39.9, 40, -80, None, float("nan"))] == \
        ["0-25", "0-25", "25-40", "25-40", "40+", "40+", "unknown", "unknown"]


def _rec(identity, role, desc, yaw=None, fit_yaw=None, **others):
    conds = {"original": {"descriptor": list(desc)} if desc is not None else {"error": "none", "kind": "no_face"}}
    for c, v in others.items():
        conds[c] = {"descriptor": list(v)} if not isinstance(v, str) else {"error": v, "kind": v}
    return {"identity": identity, "path": f"{identity}.jpg", "role": role, "manifest_yaw": yaw, "fit_yaw": fit_yaw,
            "conditions": conds}


def test_summary_per_bin_on_the_common_probes():
    conds = ("original", "frontal")
    records = [
        _rec("A", "gallery", (0, 0)), _rec("B", "gallery", (10, 0)),
        # 0-25: A probe, original 6 from A (miss, B is at 4), frontal 1 from A (hit, closer)
        _rec("A", "probe", (6, 0), yaw=10, frontal=(1, 0)),
        # 25-40 (the fit's yaw, the manifest has none): B probe, original 2 (hit), frontal 3 (hit, farther)
        _rec("B", "probe", (10, 2), fit_yaw=-30, frontal=(10, 3)),
        # 40+: frontal found no face -> not common; counted as no_face
        _rec("A", "probe", (1, 0), yaw=-50, frontal="no_face"),
    ]
    rows = ident.score_records(records, conds)
    assert [r["bin"] for r in rows] == ["0-25", "25-40", "40+"]
    assert rows[1]["yaw_source"] == "fit" and rows[0]["yaw_source"] == "manifest"
    s = ident.summarise(rows, conds)
    assert s["n_common"] == 2 and s["bin_counts"] == {"0-25": 1, "25-40": 1, "40+": 1}
    o, f = s["rows"]["original"], s["rows"]["frontal"]
    assert o["overall"]["rank1"] == pytest.approx(0.5) and f["overall"]["rank1"] == pytest.approx(1.0)
    assert o["overall"]["mean_same_distance"] == pytest.approx((6 + 2) / 2)
    assert f["overall"]["mean_same_distance"] == pytest.approx((1 + 3) / 2)
    assert f["bins"]["0-25"]["closer_than_original"] == 1.0 and f["bins"]["25-40"]["closer_than_original"] == 0.0
    assert f["bins"]["40+"]["n_common"] == 0 and f["bins"]["40+"]["n_no_face"] == 1
    # the 40+ probe counts for the original on every probe it embedded (distance 1: a hit)
    assert o["bins"]["40+"]["rank1_embedded"] == 1.0 and o["overall"]["n_embedded"] == 3
    assert f["overall"]["n_embedded"] == 2 and f["overall"]["n_no_face"] == 1
    from faceedit.evaluation.identity_report import summary_table

    table = summary_table(s).splitlines()
    assert table[0] == "| condition | 0-25° (n=1) | 25-40° (n=1) | 40+° (n=0) | overall (n=2) |"
    assert table[2] == "| probe as it is | 0.0 / 6.0000 | 100.0 / 2.0000 | - / - | 50.0 / 4.0000 |"
    assert table[3] == "| frontalized | 100.0 / 1.0000 | 100.0 / 3.0000 | - / - | 100.0 / 2.0000 |"


def test_a_probe_whose_gallery_photo_has_no_face_is_not_scored():
    records = [_rec("A", "gallery", None), _rec("B", "gallery", (0, 0)), _rec("A", "probe", (0, 1), yaw=0)]
    rows = ident.score_records(records, ("original",))
    s = ident.summarise(rows, ("original",))
    assert s["n_probes_without_gallery"] == 1 and s["n_common"] == 0
    assert rows[0]["conditions"]["original"] == {"error": "the gallery photo of A has no original embedding",
                                                 "kind": "failed"}


def test_frontal_gallery_matches_frontal_probes_with_frontalized_gallery_photos():
    conds = ("original", "frontal")
    records = [_rec("A", "gallery", (0, 0), frontal=(5, 5)), _rec("B", "gallery", (10, 0), frontal="no_face"),
               _rec("A", "probe", (1, 0), yaw=0, frontal=(5, 6)), _rec("B", "probe", (9, 0), yaw=0, frontal=(9, 9))]
    as_is = ident.score_records(records, conds)
    assert as_is[0]["conditions"]["frontal"]["same_distance"] == pytest.approx(np.hypot(5, 6))
    matched = ident.score_records(records, conds, frontal_gallery=True)
    assert matched[0]["conditions"]["frontal"]["same_distance"] == pytest.approx(1.0)
    assert matched[0]["conditions"]["original"]["same_distance"] == pytest.approx(1.0)
    assert matched[1]["conditions"]["frontal"]["kind"] == "failed"  # B's gallery photo has no frontal embedding
    s = ident.summarise(matched, conds)
    assert s["n_common"] == 1 and s["rows"]["frontal"]["overall"]["n_failed"] == 1


# --------------------------------------------------------------------------- manifest


def _lfw_rows(names: list[str], probes_per_person: int) -> list[dict]:
    """Rows of lfw-dev/manifest.csv for ``names``: the gallery photo and the probes of largest |yaw|,
    with absolute paths (the data is read in place)."""
    root = shared_path(*LFW)
    with open(root / "manifest.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["identity"] in names]
    out = []
    for n in names:
        mine = [r for r in rows if r["identity"] == n]
        out += [r for r in mine if r["role"] == "gallery"]
        out += sorted((r for r in mine if r["role"] == "probe"), key=lambda r: -abs(float(r["yaw"])))[:probes_per_person]
    for r in out:
        r["path"] = str(root / r["path"])
    return out


def _write_manifest(path: Path, rows: list[dict], columns=None) -> Path:
    columns = columns or list(rows[0])
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def test_manifest_reads_lfw_dev_in_place():
    entries = read_manifest(shared_path(*LFW, "manifest.csv"))
    assert len(entries) == 1623 and len({e.identity for e in entries}) == 258
    assert sum(e.role == "gallery" for e in entries) == 258
    e = entries[0]
    assert e.path.is_file() and e.yaw is not None and e.box is not None and e.box[2] > e.box[0]
    few = read_manifest(shared_path(*LFW, "manifest.csv"), limit=3)
    assert len({e.identity for e in few}) == 3


@pytest.mark.parametrize("content, message", [
    ("identity,path\nA,a.jpg\n", "lacks the column(s) role"),
    ("", "lacks the column(s) identity, path, role"),
    ("identity,path,role\n", "no rows"),
    ("identity,path,role\nA,a.jpg,reference\n", "line 2: role 'reference' is not one of gallery, probe"),
    ("identity,path,role,yaw\nA,a.jpg,probe,left\n", "line 2: yaw 'left' is not a number"),
    ("identity,path,role\nA,missing.jpg,gallery\nA,a.jpg,probe\n", "do not exist, first"),
    ("identity,path,role\nA,a.jpg,gallery\nB,a.jpg,probe\n", "have probes but no gallery photo: B"),
    ("identity,path,role\nA,a.jpg,gallery\n", "no probe rows"),
    ("identity,path,role\n,a.jpg,gallery\n", "line 2: the identity and path must not be empty"),
])
def test_manifest_errors_name_the_file(tmp_path, content, message):
    (tmp_path / "a.jpg").write_bytes(b"only the manifest is read here")
    m = tmp_path / "m.csv"
    m.write_text(content)
    with pytest.raises(ManifestError) as err:
        read_manifest(m)
    assert message in str(err.value) and str(m) in str(err.value)


def test_manifest_missing_and_bad_limit(tmp_path):
    with pytest.raises(ManifestError, match="does not exist"):
        read_manifest(tmp_path / "nope.csv")
    with pytest.raises(ManifestError, match="is not a file"):
        read_manifest(tmp_path)
    with pytest.raises(ManifestError, match="at least 1"):
        read_manifest(shared_path(*LFW, "manifest.csv"), limit=0)


def test_settings_are_checked():
    with pytest.raises(ident.FaceEditError, match="background"):
        IdentitySettings(background="blue")
    with pytest.raises(ident.FaceEditError, match="must include 'original'"):
        IdentitySettings(conditions=("frontal",))
    with pytest.raises(ident.FaceEditError, match="frontal size"):
        IdentitySettings(size=10)


# --------------------------------------------------------------------------- CLI errors


def test_cli_errors(tmp_path, capsys):
    assert main(["eval-identity", str(tmp_path / "none.csv"), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "faceedit: error: manifest" in err and "none.csv" in err and "does not exist" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("name,file\nA,a.jpg\n")
    assert main(["eval-identity", str(bad), "--out", str(tmp_path / "o")]) == 1
    assert "lacks the column(s) identity, path, role" in capsys.readouterr().err
    good = _write_manifest(tmp_path / "good.csv", _lfw_rows(["Al_Gore"], 1))
    assert main(["eval-identity", str(good), "--out", str(tmp_path / "o"), "--workers", "0"]) == 1
    assert "--workers must be at least 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["eval-identity", str(good)])  # --out is required
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- real photos


def test_an_unreadable_probe_is_counted_as_failed_and_named(tmp_path):
    rows = _lfw_rows(["Al_Gore"], 1)
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"not a jpeg")
    rows.append({**rows[1], "path": str(broken)})
    m = _write_manifest(tmp_path / "m.csv", rows)
    res = ident.run_identity_evaluation(m, tmp_path / "out", settings=IdentitySettings(conditions=("original",)),
                                        cache_dir=None, progress=False)
    cell = res.rows[1]["conditions"]["original"]
    assert cell["kind"] == "failed" and str(broken) in cell["error"]
    assert res.summary["rows"]["original"]["overall"]["n_failed"] == 1
    assert res.summary["rows"]["original"]["overall"]["n_embedded"] == 1
    assert str(broken) in (tmp_path / "out" / "report.md").read_text()


def test_original_condition_two_workers_match_one(tmp_path):
    """The multiprocessing path (spawned workers, one model load each) gives the same numbers."""
    m = _write_manifest(tmp_path / "m.csv", _lfw_rows(["Al_Gore", "Hugh_Grant"], 2))
    settings = IdentitySettings(conditions=("original",))
    one = ident.run_identity_evaluation(m, None, settings=settings, workers=1, cache_dir=None, progress=False)
    two = ident.run_identity_evaluation(m, None, settings=settings, workers=2, cache_dir=None, progress=False)
    assert one.summary["n_common"] == 4 and two.summary["workers"] == 2
    for a, b in zip(one.rows, two.rows):
        assert a["path"] == b["path"]
        assert a["conditions"]["original"]["same_distance"] == pytest.approx(b["conditions"]["original"]["same_distance"],
                                                                              abs=1e-9)


def test_small_lfw_manifest_all_conditions(tmp_path, model):
    """3 lfw-dev people, their gallery photo and their most turned probe (|yaw| 34-48 degrees)."""
    people = ["Alastair_Campbell", "Hugh_Grant", "Ana_Palacio"]
    m = _write_manifest(tmp_path / "m.csv", _lfw_rows(people, 1))
    out = tmp_path / "report"
    res = ident.run_identity_evaluation(m, out, workers=1, model=model, progress=False)
    s = res.summary
    assert s["n_identities"] == 3 and s["n_probes"] == 3 and not s["gallery_failures"]
    assert set(s["bins"]) == {"0-25", "25-40", "40+"} and s["bin_counts"] == {"0-25": 0, "25-40": 2, "40+": 1}
    for c in ident.CONDITIONS:
        o = s["rows"][c]["overall"]
        assert o["n_embedded"] + o["n_no_face"] + o["n_failed"] == 3
        assert o["n_embedded"] >= 2, (c, o)
        # the same people: descriptors of one person are closer than dlib's 0.6 threshold on average
        assert 0.1 < o["mean_same_distance_embedded"] < 0.6, (c, o)
    assert s["rows"]["original"]["overall"]["rank1_embedded"] >= 2 / 3
    # the frontal probes are real different images: their descriptors differ from the originals
    fr = [r for r in res.records if r["role"] == "probe" and "descriptor" in r["conditions"]["frontal"]]
    d = [np.linalg.norm(np.subtract(r["conditions"]["frontal"]["descriptor"], r["conditions"]["original"]["descriptor"]))
         for r in fr]
    assert min(d) > 0.02
    assert all(r["fit_yaw"] is not None for r in res.records if r["role"] == "probe")
    report = json.loads((out / "report.json").read_text())
    assert report["summary"]["n_probes"] == 3 and len(report["probes"]) == 3
    assert "descriptor" not in json.dumps(report)
    md = (out / "report.md").read_text()
    assert "Rank-1 identification" in md and "frontalized + neutral geometry" in md
    assert (out / "identity.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a re-run reads every embedding from the cache and scores the same
    again = ident.run_identity_evaluation(m, out, workers=1, model=model, progress=False)
    n_embeddings = sum(len(r["conditions"]) for r in res.records)
    assert again.summary["n_cached"] == n_embeddings
    assert [r["conditions"] for r in again.rows] == [r["conditions"] for r in res.rows]
