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
def london_entries(persons=("001", "002")):
    from faceedit.wrinkles.build import PhotoEntry

    return [PhotoEntry(p, e, str(shared_path(*LONDON, f"{p}_{e}.jpg"))) for p in persons for e in ("neutral", "smiling")]


@pytest.fixture(scope="module")
def built_table(tmp_path_factory):
    """A table built by faceedit.wrinkles.build from London photos 001 and 002 (20 rows)."""
    from faceedit.wrinkles.build import build_table

    path = tmp_path_factory.mktemp("wrinkles") / "built.sqlite"
    summary = build_table(None, path, workers=1, entries=london_entries())
    assert summary.added == 4 and not summary.failures, summary.failures
    return path


@pytest.fixture
def small_table(built_table, tmp_path):
    """A fresh copy of the built table (tests edit it)."""
    path = tmp_path / "small.sqlite"
    shutil.copy(built_table, path)
    return path


def replicate(source, path, copies: int):
    """A table of ``copies`` x the photos of ``source``: their real patches, neutral patches and
    features added again through the table API under new person names and hashes."""
    from faceedit.wrinkles.table import SourcePhoto, WrinkleTable, now_iso

    with WrinkleTable.open(source) as src:
        photos = {}
        for r in src.rows():
            photos.setdefault((r.person, r.expression, r.source_path), {})[r.region] = (
                src.patch(r.id), src.neutral_patch(r.id), src.feature(r.id))
    with WrinkleTable.open(path, create=True) as t:
        for i in range(copies):
            for k, ((person, expression, spath), regions) in enumerate(sorted(photos.items())):
                sha = f"{i:08x}{k:056x}"
                t.add_photo(SourcePhoto(sha, spath, f"{person}-{i:03d}", expression, "{}", now_iso()), regions)
    return path


@pytest.fixture(scope="module")
def big_table(built_table, tmp_path_factory):
    return replicate(built_table, tmp_path_factory.mktemp("wrinkles") / "big.sqlite", 150)  # 3000 rows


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
    assert root.text(1) == "20"
    with WrinkleTable.open(small_table) as t:
        for i in range(root.childCount()):
            reg = root.child(i)
            region, _ = reg.data(0, GROUP_ROLE)
            assert int(reg.text(1)) == t.count(region=region) == 4
            for j in range(reg.childCount()):
                g = reg.child(j).data(0, GROUP_ROLE)
                assert int(reg.child(j).text(1)) == t.count(region=g[0], expression=g[1]) == 2
    browser.select_group("glabella", "smiling")
    shown = browser.shown_rows()
    assert len(shown) == 2 and {r.region for r in shown} == {"glabella"} and {r.expression for r in shown} == {"smiling"}
    browser.filter.setText("002")
    assert [r.person for r in browser.shown_rows()] == ["002"]
    browser.filter.setText("")


def test_edits_persist_and_undo(browser, small_table):
    path = small_table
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
    assert row is not None and row.person == "001" and browser.table.count() == n
    with WrinkleTable.open(path) as t:
        np.testing.assert_array_equal(t.patch(a), before[0])
        np.testing.assert_array_equal(t.feature(a), before[1])
    # the photo's own undo stack is untouched by table edits (the project stays clean)
    assert browser.controller.undo_stack.isClean() and browser.controller.undo_stack.count() == 0
    # Edit > Undo / Redo Wrinkle Table Edit (Ctrl+Alt+Z) work on the table's stack
    acts = browser.window_.actions_by_name
    assert {"open_wrinkle_table", "new_wrinkle_table", "add_wrinkle_photos"} <= set(acts)
    assert acts["undo_wrinkle_edit"].shortcut().toString() == "Ctrl+Alt+Z"
    acts["redo_wrinkle_edit"].trigger()
    assert _on_disk(path, a) is None
    acts["undo_wrinkle_edit"].trigger()
    assert _on_disk(path, a) is not None


def test_refused_write_is_reported_and_not_pushed(browser, small_table):
    """Another program (the CLI, a second editor) deleted a row meanwhile: an edit of it and a row
    before it is refused as a whole, said so, and not pushed."""
    from faceedit.wrinkles.table import WrinkleTable

    path = small_table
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
    # an undo the table refuses (its row went meanwhile) is said so and the command dropped
    assert browser.set_tag([ids[2]], "side light") and browser.undo_stack.count() == 1
    with WrinkleTable.open(path) as other:
        other.delete(ids[2])
    browser.undo_stack.undo()
    errors = [d for d in browser.dialogs.history if d[0] == "error"]
    assert errors[-1][1] == "Could not undo the table edit" and f"no row {ids[2]}" in errors[-1][2]
    assert browser.undo_stack.count() == 0 and browser.model.position(ids[2]) is None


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
        other.dispose()
        other.deleteLater()
    # the remembered table damaged since: said in the dock's status line, no dialog at start
    browser.close_table()
    small_table.write_bytes(b"\0" * 4096)
    fitted_window.dialogs.history.clear()
    third = WrinkleBrowser(fitted_window)
    try:
        assert not third.restore_last_table() and third.table is None
        assert str(small_table) in third.status.text() and "damaged" in third.status.text()
        assert fitted_window.dialogs.history == []
    finally:
        third.dispose()
        third.deleteLater()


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


def _wait_matches(browser, qtbot, fit):
    qtbot.waitUntil(lambda: browser.matches is not None and browser.matches.face.fit is fit
                    and browser.match_task is None and not browser._match_timer.isActive(), timeout=60000)
    return browser.matches


def test_matches_of_the_current_face(browser, small_table, qtbot, model):
    """Eq. 5 per region and Eq. 6 over the table's smiling rows for the session's fit, as the engine
    computes them; excluding the matched row moves the match to the other person, undo puts it back."""
    from faceedit.gui.wrinkle_match import face_wrinkles
    from faceedit.wrinkles.match import match_table
    from faceedit.wrinkles.regions import REGIONS
    from faceedit.wrinkles.table import WrinkleTable

    s = browser.session
    assert browser.open_table(small_table)
    m = _wait_matches(browser, qtbot, s.fit)
    face = face_wrinkles(s.image, model, s.fit)
    with WrinkleTable.open(small_table) as t:
        expected = match_table(t, face.features, ["smiling"])["smiling"]
        smiling = {r.id: r for r in t.rows(expression="smiling")}
    regions, person = m.by_expression["smiling"]
    assert browser.matches_pane.expression == "smiling"
    for r in REGIONS:
        assert regions[r].row == expected[0][r].row and smiling[regions[r].row].region == r
        assert regions[r].distance == pytest.approx(expected[0][r].distance, rel=1e-5)
        assert regions[r].distance > 0
    assert person.person == expected[1].person in ("001", "002")
    shown = {key: (rid, d) for key, rid, _, d in browser.matches_pane.rows()}
    assert set(shown) == set(REGIONS) | {"all"}
    for r in REGIONS:
        assert shown[r][0] == regions[r].row and shown[r][1] == pytest.approx(regions[r].distance)
    assert shown["all"][1] == pytest.approx(person.distance)
    assert m.used_rows("smiling") == person.rows

    # exclude the nasolabial match: the other person's row matches now (the features are reused)
    region = "nasolabial_left"
    first = regions[region].row
    assert browser.set_included([first], False)
    m2 = _wait_matches(browser, qtbot, s.fit)
    qtbot.waitUntil(lambda: browser.matches is not m, timeout=30000)
    m2 = browser.matches
    assert m2.face is m.face
    new = m2.by_expression["smiling"][0][region]
    assert new.row != first and smiling[new.row].person != smiling[first].person
    browser.undo_stack.undo()
    qtbot.waitUntil(lambda: browser.matches is not m2, timeout=30000)
    assert browser.matches.by_expression["smiling"][0][region].row == first
    # double-clicking a match shows that row
    line = next(i for i, (key, *_rest) in enumerate(browser.matches_pane.rows()) if key == "glabella")
    browser.matches_pane.grid.cellDoubleClicked.emit(line, 0)
    assert browser.selected_ids() == [regions["glabella"].row]


def test_add_photos_in_the_background(browser, tmp_path, qtbot):
    """File > Add Photos: the build runs off the UI thread with progress; a bad photo is reported
    with its reason; adding again skips what is in the table; Stop keeps whole photos only."""
    from faceedit.wrinkles.build import PhotoEntry
    from faceedit.wrinkles.table import WrinkleTable

    path = tmp_path / "new.sqlite"
    assert browser.open_table(path, create=True) and browser.table.count() == 0
    bad = tmp_path / "zz_neutral.jpg"
    bad.write_bytes(b"not a photo" * 100)
    manifest = tmp_path / "photos.csv"
    manifest.write_text("person,expression,image\n"
                        f"003,neutral,{shared_path(*LONDON, '003_neutral.jpg')}\n"
                        f"003,smiling,{shared_path(*LONDON, '003_smiling.jpg')}\n"
                        f"zz,neutral,{bad}\n", encoding="utf-8")
    browser.dialogs.history.clear()
    seen = []
    with qtbot.waitSignal(browser.buildFinished, timeout=120000) as blocker:
        task = browser.add_photos(manifest, workers=1)
        assert task is not None and browser.build_task is task and browser.progress.isVisible()
        task.signals.progress.connect(lambda text, f: seen.append((text, f)))
        assert browser.add_photos(manifest) is None  # one build at a time
    summary = blocker.args[0]
    assert summary.added == 2 and len(summary.failures) == 1
    assert any("Adding photos: 1 of 3" in t for t, _ in seen)
    with WrinkleTable.open(path) as t:
        assert t.count() == 10 and t.persons() == ["003"]
    assert browser.model.rowCount() == 10 and not browser.progress.isVisible()
    warn = [d for d in browser.dialogs.history if d[0] == "warning"]
    assert warn and "zz_neutral.jpg" in warn[-1][2]
    with qtbot.waitSignal(browser.buildFinished, timeout=120000) as blocker:
        browser.add_photos(manifest, workers=1)
    assert blocker.args[0].added == 0 and blocker.args[0].skipped == 2

    # Stop: the photo being fitted is finished and written whole, nothing after it
    entries = [PhotoEntry(p, e, str(shared_path(*LONDON, f"{p}_{e}.jpg"))) for p in ("004", "005")
               for e in ("neutral", "smiling")]
    with qtbot.waitSignal(browser.buildFinished, timeout=120000) as blocker:
        task = browser.add_photos(entries=entries, workers=1)
        browser.cancel_build()
    assert blocker.args[0] is None and "Stopped" in browser.status.text()
    with WrinkleTable.open(path) as t:
        n = t.count()
        assert n % 5 == 0 and 10 <= n < 30


def test_preview_a_row_on_the_current_face(browser, small_table, qtbot):
    """The selected row's wrinkles on the fitted face: the photo changes around that region only."""
    from faceedit.wrinkles.table import WrinkleTable

    s = browser.session
    assert browser.open_table(small_table)
    browser.select_group("nasolabial_left", "smiling")
    rid = browser.model.ids()[0]
    browser.select_ids([rid])
    browser.tabs.setCurrentWidget(browser.preview_pane)  # the Preview tab previews the selection
    qtbot.waitUntil(lambda: browser.preview_pane.preview is not None and browser.preview_task is None, timeout=60000)
    p = browser.preview_pane.preview
    assert p.row == rid and p.region == "nasolabial_left" and p.fit is s.fit
    diff = np.abs(p.image.astype(np.int16) - s.image.astype(np.int16)).max(axis=2)
    ys, xs = np.nonzero(diff > 2)
    assert len(xs) > 200, "the row's wrinkles changed nothing"
    x0, y0, x1, y1 = p.crop
    assert x0 <= xs.min() and xs.max() < x1 and y0 <= ys.min() and ys.max() < y1
    # on the subject's left of the face: right of the nose in the photo, at the height of the mouth
    lm = s.landmarks
    assert np.median(xs) > lm[33, 0] and lm[33, 1] - 5 < np.median(ys) < lm[8, 1]
    assert not np.array_equal(p.before, p.after) and p.before.shape == p.after.shape
    # another row of another region: its own window, the cache of this fit reused
    with WrinkleTable.open(small_table) as t:
        other = t.rows(region="glabella", expression="smiling")[0].id
    browser.show_row(other)
    qtbot.waitUntil(lambda: browser.preview_pane.preview.row == other and browser.preview_task is None, timeout=60000)
    q = browser.preview_pane.preview
    assert q.cache is p.cache and q.region == "glabella" and q.crop != p.crop


def test_wrinkles_in_the_result_view_and_the_rows_used(browser, small_table, qtbot):
    """Wrinkles on: the Result dock synthesizes through the table's WrinkleHook and says which
    rows it used; an excluded row is not used any more; off: the plain synthesis again."""
    from faceedit.wrinkles.table import WrinkleTable

    win = browser.window_
    view = win.synthesis_view
    win.docks["synthesis"].setVisible(True)
    win.docks["synthesis"].raise_()

    def settled():
        qtbot.waitUntil(lambda: not view.busy and view.result is not None and view.shown_quality == "full"
                        and not view._full_timer.isActive(), timeout=90000)
        return view.result

    assert browser.open_table(small_table)
    wr = browser.wrinkle_result
    # the hook reads the photo's expression from its wrinkles: smiling, or neutral, is the
    # target that changes something on this photo (synthesis, or neutralization)
    for preset in ("smiling", "neutral"):
        win.expression_dock.apply_preset(preset, intensity=1.0)
        plain = settled().image.copy()
        assert view.texture_hook is None and not wr.label.isVisible()
        browser.result_box.setChecked(True)
        qtbot.waitUntil(lambda: wr.used is not None, timeout=90000)
        with_wrinkles = settled().image
        use = wr.used
        step = "synthesize" if use.synthesize else "neutralize"
        if getattr(use, step):
            break
        browser.result_box.setChecked(False)
    assert getattr(use, step), use.describe()
    assert view.texture_hook is wr.hook and use.target == preset
    done = getattr(use, step)
    rows = done["rows"]
    expression = use.target if step == "synthesize" else use.source
    assert done["person"] in ("001", "002") and len(rows) == 5
    with WrinkleTable.open(small_table) as t:
        for region, rid in rows.items():
            r = t.row(rid)
            assert r.region == region and r.expression == expression and r.person == done["person"]
    text = wr.label.text()
    assert wr.label.isVisible() and f"target {preset}" in text and ("synthesized" if step == "synthesize" else "neutralized") in text
    assert f"nasolabial_left={rows['nasolabial_left']}" in text and f"person {done['person']}" in text
    assert not np.array_equal(plain, with_wrinkles)
    # those rows excluded: a new result, which uses none of them
    assert browser.set_included(list(rows.values()), False)
    qtbot.waitUntil(lambda: wr.used is not None and wr.used is not use, timeout=90000)
    now = [set(d.get("rows", {}).values()) for d in (wr.used.neutralize, wr.used.synthesize)]
    assert not (now[0] | now[1]) & set(rows.values()), wr.used.describe()
    browser.undo_stack.undo()
    browser.result_box.setChecked(False)
    assert view.texture_hook is None and not wr.label.isVisible()
    np.testing.assert_array_equal(settled().image, plain)
