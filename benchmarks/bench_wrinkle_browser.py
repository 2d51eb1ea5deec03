"""The wrinkle-patch browser at thousands of rows (headless under Xvfb; reports numbers, asserts nothing).

    xvfb-run -a -s "-screen 0 1600x1000x24" python benchmarks/bench_wrinkle_browser.py \\
        [--persons 001 002] [--copies 150] [--photo PATH] [--repeat 5] [--json OUT]

A table is built from London photos (``faceedit.wrinkles.build``, in-process) and its real rows
are copied through the table API (``replicate`` of tests/gui/test_wrinkle_browser.py) to
``copies`` x 20 rows (3000 by default).  The editor opens ``--photo`` (default the London
``003_neutral.jpg``, not in the table) and the browser dock, then measures:

- open: ``open_table`` (the rows query, the group tree, the list model) and the time until every
  visible thumbnail is shown; how many thumbnails were read for it;
- scroll: scroll to the end -> every visible thumbnail shown;
- edit: exclude one row (written, command pushed, list and groups updated) and its undo;
- match: the current face's features + Eq. 5/6 over every expression (first), then the match
  alone (features reused, as after an edit);
- preview: one row's patch on the current face (first, then with the synthesis cache reused).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "tests" / "gui")]


def pump_until(app, cond, timeout=60.0) -> None:
    end = time.perf_counter() + timeout
    while not cond():
        app.processEvents()
        if time.perf_counter() > end:
            raise TimeoutError("timed out")


def all_visible_shown(view, model) -> bool:
    vis = view.visible_positions()
    return bool(vis) and model.pending == 0 and all(model.cached(model.row_at(p).id) for p in vis)


def view_alone(app, table_path, repeat: int) -> dict:
    """The thumbnail list by itself (640x320 px): rows query + model -> every visible thumbnail shown."""
    import numpy as np

    from faceedit.gui.wrinkle_browser import ThumbnailView
    from faceedit.gui.wrinkle_model import PatchListModel
    from faceedit.wrinkles.table import WrinkleTable

    model = PatchListModel()
    view = ThumbnailView(model)
    view.resize(640, 320)
    view.show()
    times, query, loaded = [], [], []
    with WrinkleTable.open(table_path) as t:
        for _ in range(repeat):
            model.set_table(t)
            t0 = time.perf_counter()
            rows = t.rows()
            t1 = time.perf_counter()
            model.set_rows(rows)
            pump_until(app, lambda: all_visible_shown(view, model))
            times.append(1000 * (time.perf_counter() - t0))
            query.append(1000 * (t1 - t0))
            loaded.append(model.loaded)
        model.set_table(None)
    view.close()
    return {"rows_query_ms": round(float(np.median(query)), 1), "to_thumbnails_ms": round(float(np.median(times)), 1),
            "thumbnails_read": int(np.median(loaded))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--persons", nargs="+", default=["001", "002"])
    ap.add_argument("--copies", type=int, default=150)
    ap.add_argument("--photo", type=Path, default=ROOT.parent / "shared" / "data" / "london-set" / "003_neutral.jpg")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--table", type=Path, help="use this table instead of building one (faster re-runs)")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import numpy as np
    from PySide6.QtWidgets import QApplication

    from faceedit.gui.app import make_app
    from faceedit.gui.main_window import MainWindow
    from faceedit.model import load_model
    from faceedit.wrinkles.build import build_table
    from test_wrinkle_browser import london_entries, replicate

    out: dict = {}
    if args.table is not None:
        table = args.table
    else:
        tmp = Path(tempfile.mkdtemp(prefix="bench-wrinkle-browser-"))
        t0 = time.perf_counter()
        s = build_table(None, tmp / "built.sqlite", workers=1, entries=london_entries(tuple(args.persons)))
        out["build"] = {"photos": s.added, "s": round(time.perf_counter() - t0, 2)}
        t0 = time.perf_counter()
        table = replicate(tmp / "built.sqlite", tmp / "big.sqlite", args.copies)
        out["replicate_s"] = round(time.perf_counter() - t0, 2)
        print(f"table: {table}", file=sys.stderr)

    app = make_app()
    out["view_alone"] = view_alone(app, table, args.repeat)
    win = MainWindow(model=load_model())
    win.dialogs.responder = lambda *a: True
    win.resize(1500, 950)
    win.show()
    assert win.open_path(args.photo)
    assert win.controller.wait_settled(120)
    win.docks["wrinkles"].setVisible(True)
    b = win.wrinkle_browser
    b.view.resize(640, 320)

    def shown():
        return all_visible_shown(b.view, b.model)

    opens, shown_ms, loaded = [], [], []
    for _ in range(args.repeat):
        b.close_table()
        app.processEvents()
        t0 = time.perf_counter()
        b.open_table(table)
        t1 = time.perf_counter()
        pump_until(app, shown)
        t2 = time.perf_counter()
        opens.append(1000 * (t1 - t0))
        shown_ms.append(1000 * (t2 - t0))
        loaded.append(b.model.loaded)
    out["rows"] = b.model.rowCount()
    out["open_ms"] = round(float(np.median(opens)), 1)
    out["open_to_thumbnails_ms"] = round(float(np.median(shown_ms)), 1)
    out["thumbnails_read"] = int(np.median(loaded))
    out["visible"] = len(b.view.visible_positions())

    t0 = time.perf_counter()
    pump_until(app, lambda: (b.view.scrollToBottom(), b.view.row_visible(b.model.rowCount() - 1))[1])
    pump_until(app, shown)
    out["scroll_to_end_ms"] = round(1000 * (time.perf_counter() - t0), 1)
    out["thumbnails_read_after_scroll"] = b.model.loaded

    rid = b.model.ids()[len(b.model.ids()) // 2]
    edits, undos = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        b.set_included([rid], False)
        t1 = time.perf_counter()
        b.undo_stack.undo()
        t2 = time.perf_counter()
        edits.append(1000 * (t1 - t0))
        undos.append(1000 * (t2 - t1))
        app.processEvents()
    out["edit_ms"] = round(float(np.median(edits)), 1)
    out["undo_ms"] = round(float(np.median(undos)), 1)

    from faceedit.gui.wrinkle_match import face_wrinkles, match_face

    s_ = win.controller.session
    t0 = time.perf_counter()
    face = face_wrinkles(s_.image, win.model, s_.fit)
    t1 = time.perf_counter()
    ms = []
    for _ in range(args.repeat):
        t2 = time.perf_counter()
        match_face(table, face)
        ms.append(1000 * (time.perf_counter() - t2))
    out["face_features_ms"] = round(1000 * (t1 - t0), 1)
    out["match_all_expressions_ms"] = round(float(np.median(ms)), 1)

    from faceedit.gui.wrinkle_preview import preview_patch

    row = b.table.rows(region="nasolabial_left", expression="smiling")[0]
    patch = b.table.patch(row.id)
    t0 = time.perf_counter()
    p = preview_patch(s_.image, win.model, s_.fit, row.id, row.region, patch)
    t1 = time.perf_counter()
    pv = []
    for _ in range(args.repeat):
        t2 = time.perf_counter()
        preview_patch(s_.image, win.model, s_.fit, row.id, row.region, patch, cache=p.cache)
        pv.append(1000 * (time.perf_counter() - t2))
    out["preview_first_ms"] = round(1000 * (t1 - t0), 1)
    out["preview_ms"] = round(float(np.median(pv)), 1)
    out["photo"] = f"{args.photo.name} {s_.image.shape[1]}x{s_.image.shape[0]}"
    out["load_average"] = [round(x, 1) for x in os.getloadavg()]
    win.dialogs.responder = lambda *a: True
    win.controller.undo_stack.setClean()
    win.close()
    QApplication.processEvents()
    text = json.dumps(out, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
