"""Eq. 5 and Eq. 6 on a hand-built table (real photo crops as patches, feature vectors chosen by
hand so the right answers are known)."""

from __future__ import annotations

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.wrinkles.match import FeatureIndex, match_person, match_regions, match_table, normalise_weights, parse_weights
from faceedit.wrinkles.regions import REGIONS
from faceedit.wrinkles.table import SourcePhoto, WrinkleTable, now_iso

D = 4


@pytest.fixture()
def table(tmp_path):
    from faceedit.io.images import load_image

    rgb = load_image(shared_path("data", "london-set", "005_smiling.jpg")).rgb
    crop = np.ascontiguousarray(rgb[600:648, 600:656])
    # person -> per region offset of its (constant) feature vector from the query (zeros)
    offsets = {"A": [0.1, 0.1, 0.1, 3.0, 3.0],    # nearest in eye corners and glabella, far in the folds
               "B": [1.0, 1.0, 1.0, 0.5, 0.5],    # nearest overall with the default (fold-heavy) weights
               "C": [2.0, 2.0, 2.0, 2.0, 0.2]}    # nearest in the right fold only
    t = WrinkleTable.open(tmp_path / "hand.sqlite", create=True)
    for k, (person, offs) in enumerate(offsets.items()):
        regions = {r: (crop, crop, np.full(D, o, np.float32)) for r, o in zip(REGIONS, offs)}
        t.add_photo(SourcePhoto(f"{k:064x}", f"/x/{person}_smiling.jpg", person, "smiling", "{}", now_iso()), regions)
    yield t
    t.close()


def test_eq5_nearest_row_per_region(table):
    idx = FeatureIndex(table, "smiling")
    q = {r: np.zeros(D, np.float32) for r in REGIONS}
    m = match_regions(idx, q)
    assert [m[r].person for r in REGIONS] == ["A", "A", "A", "B", "C"]
    assert m["nasolabial_right"].distance == pytest.approx(0.2, abs=1e-6)     # RMS over D
    assert table.row(m["glabella"].row).person == "A" and table.row(m["glabella"].row).region == "glabella"


def test_eq6_weighted_sum_over_regions(table):
    idx = FeatureIndex(table, "smiling")
    q = {r: np.zeros(D, np.float32) for r in REGIONS}
    m = match_person(idx, q)                                   # default lambda: folds weigh most
    w = normalise_weights(None)
    assert abs(sum(w.values()) - 1) < 1e-12
    assert m.person == "B"
    assert m.distance == pytest.approx(sum(w[r] * o for r, o in zip(REGIONS, [1.0, 1.0, 1.0, 0.5, 0.5])))
    assert set(m.rows) == set(REGIONS) and all(table.row(i).person == "B" for i in m.rows.values())
    eyes = match_person(idx, q, {"eye_corner_left": 1, "eye_corner_right": 1, "glabella": 1})
    assert eyes.person == "A" and set(eyes.rows) == {"eye_corner_left", "eye_corner_right", "glabella"}
    assert match_person(idx, q, exclude_person="B").person in ("A", "C")


def test_excluded_rows_never_match(table):
    q = {r: np.zeros(D, np.float32) for r in REGIONS}
    for row in table.rows(person="B", region="nasolabial_left"):
        table.update(row.id, included=False)
    idx = FeatureIndex(table, "smiling")
    assert match_regions(idx, q)["nasolabial_left"].person == "C"
    assert match_person(idx, q).person != "B"                  # B lacks an included row in one region
    res = match_table(table, q)
    assert set(res) == {"smiling"} and res["smiling"][1].person == match_person(idx, q).person
    assert match_table(table, q, exclude_person="A")["smiling"][0]["glabella"].person == "B"


def test_weights_parse_and_check():
    w = parse_weights("glabella=1,nasolabial_left=3")
    assert w["glabella"] == pytest.approx(0.25) and w["nasolabial_left"] == pytest.approx(0.75) and w["eye_corner_left"] == 0
    with pytest.raises(ValueError, match="unknown wrinkle regions"):
        normalise_weights({"forehead": 1})
    with pytest.raises(ValueError, match="not all 0"):
        normalise_weights({"glabella": 0})
    with pytest.raises(ValueError, match="REGION=WEIGHT"):
        parse_weights("glabella")
