"""The wrinkle-patch browser dock (issue 10): edits persist in the table file and undo, a damaged
table gives a clear message, the thumbnail view is lazy at thousands of rows, the last table is
remembered.  Tables are made through the table API from real patches (London set photos)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from datapaths import shared_path
from faceedit.gui.wrinkle_browser import GROUP_ROLE

LONDON = ("data", "london-set")


# -- tables made from real patches ------------------------------------------------------------------
def _real_patches(person: str, expression: str):
    """{region: (patch, neutral patch, features)} cut from the London photos of ``person``."""
    from faceedit.io.images import load_image
    from faceedit.wrinkles.regions import REGIONS

    expr = load_image(shared_path(*LONDON, f"{person}_{expression}.jpg")).rgb
    neutral = load_image(shared_path(*LONDON, f"{person}_neutral.jpg")).rgb
    boxes = {"eye_corner_left": (560, 880), "eye_corner_right": (560, 400), "glabella": (520, 640),
             "nasolabial_left": (800, 800), "nasolabial_right": (800, 480)}
    out = {}
    for k, region in enumerate(REGIONS):
        y, x = boxes[region]
        p = np.ascontiguousarray(expr[y:y + 96, x:x + 112])
        n = np.ascontiguousarray(neutral[y:y + 96, x:x + 112])
        f = p.reshape(-1, 3).mean(0).astype(np.float32) / 255.0
        out[region] = (p, n, np.concatenate([f, [k]]).astype(np.float32))
    return out


def make_table(path, n_people: int, persons=("001", "002", "003", "004")):
    """A table of ``n_people`` x 2 photos (smiling and neutral) x 5 regions, cycling through the
    real patches of ``persons`` (copies get their own person names and source hashes)."""
    from faceedit.wrinkles.table import SourcePhoto, WrinkleTable, now_iso

    real = {(p, e): _real_patches(p, e) for p in persons for e in ("smiling", "neutral")}
    with WrinkleTable.open(path, create=True) as t:
        for i in range(n_people):
            src = persons[i % len(persons)]
            name = f"{i:04d}"
            for e in ("smiling", "neutral"):
                photo = SourcePhoto(sha256=f"{i:032x}{e[:1] * 32}", path=f"/london/{src}_{e}.jpg", person=name,
                                    expression=e, fit="{}", added_at=now_iso())
                t.add_photo(photo, real[(src, e)], neutral_sha256=f"{i:032x}{'n' * 32}")
    return path


@pytest.fixture(scope="module")
def small_table(tmp_path_factory):
    return make_table(tmp_path_factory.mktemp("wrinkles") / "small.sqlite", 3)


@pytest.fixture(scope="module")
def big_table(tmp_path_factory):
    return make_table(tmp_path_factory.mktemp("wrinkles") / "big.sqlite", 300)  # 3000 rows


@pytest.fixture
def browser(fitted_window, qtbot):
    win = fitted_window
    dock = win.docks["wrinkles"]
    dock.setVisible(True)
    b = win.wrinkle_browser
    yield b
    b.close_table()
    dock.setVisible(False)


def _on_disk(path, row_id):
    from faceedit.wrinkles.table import WrinkleTable

    with WrinkleTable.open(path) as t:
        return t.row(row_id) if any(r.id == row_id for r in t.rows()) else None


def test_groups_by_region_and_expression(browser, small_table):
    from faceedit.wrinkles.table import WrinkleTable

    assert browser.open_table(small_table)
    root = browser.groups.topLevelItem(0)
    assert root.text(1) == "30"
    with WrinkleTable.open(small_table) as t:
        for i in range(root.childCount()):
            reg = root.child(i)
            region, _ = reg.data(0, GROUP_ROLE)
            assert int(reg.text(1)) == t.count(region=region) == 6
            for j in range(reg.childCount()):
                g = reg.child(j).data(0, GROUP_ROLE)
                assert int(reg.child(j).text(1)) == t.count(region=g[0], expression=g[1]) == 3
    browser.select_group("glabella", "smiling")
    shown = browser.shown_rows()
    assert len(shown) == 3 and {r.region for r in shown} == {"glabella"} and {r.expression for r in shown} == {"smiling"}
    browser.filter.setText("0001")
    assert [r.person for r in browser.shown_rows()] == ["0001"]
    browser.filter.setText("")


def test_edits_persist_and_undo(browser, small_table, tmp_path):
    path = tmp_path / "edit.sqlite"
    shutil.copy(small_table, path)
    assert browser.open_table(path)
    browser.select_group("nasolabial_left", "smiling")
    ids = browser.model.ids()
    a, b = ids[0], ids[1]
    stack = browser.undo_stack

    assert browser.set_included([a, b], False)
    assert not _on_disk(path, a).included and not _on_disk(path, b).included  # written at once
    assert stack.count() == 1 and stack.undoText().startswith("Exclude")
    stack.undo()
    assert _on_disk(path, a).included and _on_disk(path, b).included
    stack.redo()
    assert not _on_disk(path, a).included
    stack.undo()

    assert browser.set_flag([a], "blurry") and _on_disk(path, a).flag == "blurry"
    assert browser.set_tag([a], "glasses") and _on_disk(path, a).tag == "glasses"
    assert browser.set_note([a], "crow's feet faint") and _on_disk(path, a).note == "crow's feet faint"
    assert browser.set_expression([a], "happy") and _on_disk(path, a).expression == "happy"
    # re-tagging the expression moves the row to another group
    assert browser.model.position(a) is None
    assert any(g.data(0, GROUP_ROLE) == ("nasolabial_left", "happy") for g in browser._iter_groups())
    for _ in range(4):
        stack.undo()
    row = _on_disk(path, a)
    assert (row.flag, row.tag, row.note, row.expression) == ("", "", "", "smiling")

    # the detail pane's widgets make the same commands
    browser.select_group("nasolabial_left", "smiling")
    browser.select_ids([b])
    browser.tag_edit.setText("side light")
    browser.tag_edit.editingFinished.emit()
    assert _on_disk(path, b).tag == "side light"
    browser.included_box.click()
    assert not _on_disk(path, b).included
    stack.undo()
    stack.undo()
    assert _on_disk(path, b).tag == "" and _on_disk(path, b).included

    from faceedit.wrinkles.table import WrinkleTable

    with WrinkleTable.open(path) as t:
        before = t.patch(a), t.feature(a)
    n = browser.table.count()
    assert browser.delete_rows([a])
    assert _on_disk(path, a) is None and browser.model.position(a) is None
    stack.undo()
    row = _on_disk(path, a)
    assert row is not None and row.person == "0000" and browser.table.count() == n
    with WrinkleTable.open(path) as t:
        np.testing.assert_array_equal(t.patch(a), before[0])
        np.testing.assert_array_equal(t.feature(a), before[1])
    # the photo's own undo stack is untouched by table edits (the project stays clean)
    assert browser.controller.undo_stack.isClean() and browser.controller.undo_stack.count() == 0


def test_refused_write_is_reported_and_not_pushed(browser, small_table, tmp_path):
    """Another program (the CLI, a second editor) deleted a row meanwhile: an edit of it and a row
    before it is refused as a whole, said so, and not pushed."""
    from faceedit.wrinkles.table import WrinkleTable

    path = tmp_path / "shared.sqlite"
    shutil.copy(small_table, path)
    assert browser.open_table(path)
    ids = browser.model.ids()
    with WrinkleTable.open(path) as other:
        other.delete(ids[1])
    browser.dialogs.history.clear()
    assert not browser.set_note(ids[:2], "x")
    assert browser.undo_stack.count() == 0
    errors = [d for d in browser.dialogs.history if d[0] == "error"]
    assert errors and str(path) in errors[-1][2] and f"no row {ids[1]}" in errors[-1][2]
    assert _on_disk(path, ids[0]).note == ""   # the first row's write was put back


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign"])
def test_damaged_table_gives_a_clear_message(browser, small_table, tmp_path, damage):
    import sqlite3

    assert browser.open_table(small_table)
    bad = tmp_path / f"{damage}.sqlite"
    if damage == "garbage":
        bad.write_bytes(b"this is not a database\n" * 200)
    elif damage == "truncated":
        data = small_table.read_bytes()
        bad.write_bytes(data[: len(data) // 3])
    else:
        with sqlite3.connect(bad) as c:
            c.execute("CREATE TABLE photos (name TEXT)")
    browser.dialogs.history.clear()
    assert not browser.open_table(bad)
    kind, title, text = browser.dialogs.history[-1]
    assert kind == "error" and title == "Could not open the wrinkle table"
    assert str(bad) in text and ("damaged" in text or "not a FaceEdit wrinkle table" in text), text
    assert "Traceback" not in text
    assert browser.table is not None and browser.table.path == small_table  # the open table stays
    assert str(bad) in browser.status.text()


def test_last_table_is_remembered(browser, small_table, fitted_window):
    from faceedit.gui.wrinkle_browser import WrinkleBrowser, recent_tables

    assert browser.open_table(small_table)
    assert recent_tables().paths()[0] == small_table.resolve()
    other = WrinkleBrowser(fitted_window)
    try:
        assert other.restore_last_table() and other.table.path == small_table
    finally:
        other.close_table()
        other.deleteLater()


def test_thumbnails_are_lazy_at_3000_rows(browser, big_table, qtbot):
    assert browser.open_table(big_table)
    model, view = browser.model, browser.view
    assert model.rowCount() == 3000
    view.resize(600, 300)
    qtbot.waitUntil(lambda: view.visible_positions() and model.pending == 0
                    and all(model.cached(model.row_at(p).id) for p in view.visible_positions()), timeout=10000)
    visible = {model.row_at(p).id for p in view.visible_positions()}
    assert 0 < len(visible) < 200
    assert model.requested <= visible and model.loaded <= len(visible)
    # scrolling to the end asks for the rows shown there, not the ones in between
    qtbot.waitUntil(lambda: (view.scrollToBottom(), view.row_visible(2999))[1], timeout=10000)  # (batched layout)
    qtbot.waitUntil(lambda: model.pending == 0
                    and all(model.cached(model.row_at(p).id) for p in view.visible_positions()), timeout=10000)
    end = {model.row_at(p).id for p in view.visible_positions()}
    assert max(model.position(i) for i in end) == 2999
    assert model.loaded <= len(visible) + len(end) + 40
    assert model.loaded < 300
