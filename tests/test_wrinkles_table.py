"""The wrinkle table: rows, patches, features, curator edits with undo values, delete/restore,
transactions, and clear errors for damaged or foreign files.  Patches are real photo crops."""

from __future__ import annotations

import shutil
import sqlite3

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.wrinkles.table import SCHEMA_VERSION, SourcePhoto, TableError, WrinkleTable, now_iso


@pytest.fixture(scope="module")
def photos():
    from faceedit.io.images import load_image

    a = load_image(shared_path("data", "london-set", "001_neutral.jpg")).rgb
    b = load_image(shared_path("data", "london-set", "001_smiling.jpg")).rgb
    return a, b


def _patches(rgb, y, x, h=48, w=64):
    return np.ascontiguousarray(rgb[y:y + h, x:x + w])


def _add(table, photos, person="001", expression="smiling", sha="a" * 64, regions=("glabella", "nasolabial_left")):
    neutral, smiling = photos
    src = SourcePhoto(sha256=sha, path=f"/data/{person}_{expression}.jpg", person=person, expression=expression,
                      fit="{}", added_at=now_iso())
    rng = np.random.default_rng(int(sha[:4], 16))
    data = {r: (_patches(smiling, 500 + 40 * i, 600), _patches(neutral, 500 + 40 * i, 600),
                rng.normal(size=16).astype(np.float32)) for i, r in enumerate(regions)}
    return table.add_photo(src, data, neutral_sha256="n" * 64), data


def test_create_add_read(tmp_path, photos):
    path = tmp_path / "t.sqlite"
    with WrinkleTable.open(path, create=True) as t:
        assert t.meta()["schema_version"] == str(SCHEMA_VERSION)
        ids, data = _add(t, photos)
        assert len(ids) == 2 and t.count() == 2
        assert t.has_source("a" * 64) and not t.has_source("b" * 64)
    with WrinkleTable.open(path) as t:  # persisted
        rows = t.rows(region="glabella")
        assert len(rows) == 1 and rows[0].person == "001" and rows[0].expression == "smiling" and rows[0].included
        assert rows[0].added_at.endswith("Z")
        np.testing.assert_array_equal(t.patch(rows[0].id), data["glabella"][0])   # PNG is lossless
        np.testing.assert_array_equal(t.neutral_patch(rows[0].id), data["glabella"][1])
        fids, F = t.features("glabella", "smiling")
        assert fids.tolist() == [rows[0].id] and F.dtype == np.float32
        np.testing.assert_allclose(F[0], data["glabella"][2])
        th = t.thumbnail(rows[0].id, 32)
        assert th.shape == (32, 32, 3) and th.dtype == np.uint8 and th[0].max() == 0 and th[16].max() > 0
        assert t.expressions() == ["smiling"] and t.persons() == ["001"]


def test_update_undo_delete_restore(tmp_path, photos):
    with WrinkleTable.open(tmp_path / "t.sqlite", create=True) as t:
        ids, data = _add(t, photos)
        old = t.update(ids[0], included=False, note="blurry", tag="glasses")
        assert old == {"included": True, "note": "", "tag": ""}
        assert not t.row(ids[0]).included and t.row(ids[0]).note == "blurry"
        fids, _ = t.features("glabella", "smiling")
        assert fids.size == 0                                   # excluded rows never match
        assert t.features("glabella", "smiling", included_only=False)[0].tolist() == [ids[0]]
        t.update(ids[0], **old)                                 # undo
        assert t.row(ids[0]).included and t.row(ids[0]).note == ""
        with pytest.raises(TableError, match="cannot change"):
            t.update(ids[0], person="x")
        snap = t.delete(ids[1])
        assert t.count() == 1
        with pytest.raises(TableError, match="no row"):
            t.row(ids[1])
        assert t.restore(snap) == ids[1]
        assert t.count() == 2 and t.row(ids[1]).region == "nasolabial_left"
        np.testing.assert_array_equal(t.patch(ids[1]), data["nasolabial_left"][0])
        np.testing.assert_allclose(t.feature(ids[1]), data["nasolabial_left"][2])


def test_adding_a_photo_twice_is_one_transaction(tmp_path, photos):
    with WrinkleTable.open(tmp_path / "t.sqlite", create=True) as t:
        _add(t, photos)
        with pytest.raises(TableError, match="already in the table"):
            _add(t, photos, regions=("glabella", "eye_corner_left", "eye_corner_right"))
        assert t.count() == 2                                   # nothing of the second add was written


def test_damaged_and_foreign_files(tmp_path, photos):
    missing = tmp_path / "none.sqlite"
    with pytest.raises(TableError, match="none.sqlite.*no such wrinkle table"):
        WrinkleTable.open(missing)
    jpg = tmp_path / "photo.sqlite"
    shutil.copy(shared_path("data", "london-set", "001_neutral.jpg"), jpg)
    with pytest.raises(TableError, match="photo.sqlite"):
        WrinkleTable.open(jpg)
    other = tmp_path / "other.sqlite"
    c = sqlite3.connect(other)
    c.execute("CREATE TABLE x (a)")
    c.commit()
    c.close()
    with pytest.raises(TableError, match="other.sqlite.*not a FaceEdit wrinkle table"):
        WrinkleTable.open(other)
    good = tmp_path / "good.sqlite"
    with WrinkleTable.open(good, create=True) as t:
        _add(t, photos)
    data = bytearray(good.read_bytes())
    cut = tmp_path / "cut.sqlite"
    cut.write_bytes(bytes(data[: len(data) // 2]))               # truncated
    with pytest.raises(TableError, match="cut.sqlite"):
        with WrinkleTable.open(cut) as t:
            t.rows()
            t.patch(t.rows()[-1].id)
    newer = tmp_path / "newer.sqlite"
    shutil.copy(good, newer)
    c = sqlite3.connect(newer)
    c.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION + 1),))
    c.commit()
    c.close()
    with pytest.raises(TableError, match="newer FaceEdit"):
        WrinkleTable.open(newer)
