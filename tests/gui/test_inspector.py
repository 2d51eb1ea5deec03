"""The failure inspector (issue 11) on a real report made by ``faceedit eval`` on the fixtures:
it opens from the editor, sorts, filters, steps through the worst faces and draws a face's
ground truth, detection, fits and contour rounds (checked in the pixels), and exports the view."""

from __future__ import annotations

import math

import numpy as np
import pytest

from faceedit.cli import main
from faceedit.evaluation import inspect as ins

from gui_helpers import shared_file


@pytest.fixture(scope="module")
def report_dir(shared, model_path, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    import os

    old = os.environ.get("FACEEDIT_MODEL")
    os.environ["FACEEDIT_MODEL"] = str(model_path)
    try:
        assert main(["eval", str(shared_file(shared, "data", "fixtures")), "--out", str(out), "--variants", "1",
                     "--methods", "adaptive", "fixed", "--no-progress"]) == 0
    finally:
        if old is None:
            os.environ.pop("FACEEDIT_MODEL", None)
        else:
            os.environ["FACEEDIT_MODEL"] = old
    return out


def _count(img, color, tol=30):
    return int(np.sum(np.all(np.abs(img.astype(int) - np.array(color)) <= tol, axis=2)))


def test_report_engine_orders_worst_first(report_dir):
    rep = ins.load_report(report_dir)
    assert [r.name for r in rep.rows] == ["breakingbad", "einstein", "lfpw_image_0010", "takeo"]
    assert rep.metric == "contour" and rep.methods == ("adaptive", "fixed") and "detector" in rep.columns
    errs = [rep.rows[i].errors["adaptive"] for i in ins.worst_first(rep, "adaptive")]
    assert errs == sorted(errs, reverse=True) and all(math.isfinite(e) for e in errs)
    assert all(r.image.exists() for r in rep.rows)


def test_bad_report_is_refused_in_the_users_terms(tmp_path):
    with pytest.raises(ins.ReportError, match="no evaluation report there"):
        ins.load_report(tmp_path)
    (tmp_path / "report.json").write_text("{not json")
    with pytest.raises(ins.ReportError, match="report.json: not a JSON file"):
        ins.load_report(tmp_path)
    (tmp_path / "report.json").write_text('{"a": 1}')
    with pytest.raises(ins.ReportError, match="not a report written by `faceedit eval`"):
        ins.load_report(tmp_path)


def test_inspector_opens_sorts_and_draws_a_face(make_window, report_dir, qtbot, tmp_path):
    from faceedit.gui.inspector import open_report

    win = make_window()
    assert "open_report" in win.actions_by_name  # File > Open Evaluation Report… is there
    insp = open_report(win, report_dir)
    assert insp is not None and not win.dialogs.history
    qtbot.waitExposed(insp)
    rep = insp.report
    assert insp.proxy.rowCount() == 4

    insp.sort_by("adaptive", descending=True)
    order = insp.visible_order()
    errs = [rep.rows[i].errors["adaptive"] for i in order]
    assert errs == sorted(errs, reverse=True)
    insp.sort_by("Face", descending=False)
    assert [rep.rows[i].name for i in insp.visible_order()] == sorted(r.name for r in rep.rows)

    insp.filter_edit.setText("takeo")
    assert [rep.rows[i].name for i in insp.visible_order()] == ["takeo"]
    insp.filter_edit.setText("")

    # N: the worst face by the adaptive fit, loaded in the background with its overlays
    with qtbot.waitSignal(insp.rowLoaded, timeout=90000) as sig:
        insp.actions_by_name["next_worst"].trigger()
    worst = rep.rows[ins.worst_first(rep, "adaptive")[0]].name
    assert sig.args == [worst] and insp.current.row.name == worst
    assert set(insp.current.fits) == {"adaptive", "fixed"}
    view = insp.view_image()
    assert view.shape[0] > 50 and view.shape[1] > 50
    green = _count(view, ins.GROUND_TRUTH_COLOR)
    red = _count(view, ins.METHOD_COLORS["adaptive"])
    cyan = _count(view, ins.HULL_COLOR)
    assert green > 50 and red > 20 and cyan > 20  # ground truth, the adaptive fit, its contour hull
    assert np.array_equal(insp.image_label.pixmap().isNull(), False)

    insp.layer_boxes["ground truth"].setChecked(False)
    insp.layer_boxes["rounds"].setChecked(False)
    off = insp.view_image()
    assert _count(off, ins.GROUND_TRUTH_COLOR) < green / 4 and _count(off, ins.HULL_COLOR) < cyan / 4
    assert _count(off, ins.METHOD_COLORS["adaptive"]) > 20  # the fits stay
    insp.layer_boxes["ground truth"].setChecked(True)
    insp.layer_boxes["rounds"].setChecked(True)
    assert insp.round_combo.count() >= 3  # all rounds, round 0, contour rounds

    # P from the second worst goes back to the worst
    with qtbot.waitSignal(insp.rowLoaded, timeout=90000):
        insp.next_worst()
    second = insp.current.row.name
    assert second == rep.rows[ins.worst_first(rep, "adaptive")[1]].name
    with qtbot.waitSignal(insp.rowLoaded, timeout=90000):
        insp.previous_worst()
    assert insp.current.row.name == worst

    out = insp.export_view(tmp_path / "view.png")
    from PIL import Image

    with Image.open(out) as im:
        assert np.array_equal(np.asarray(im.convert("RGB")), insp.view_image())
    insp.close()


def test_open_report_error_goes_to_the_dialogs(make_window, tmp_path):
    from faceedit.gui.inspector import open_report

    win = make_window()
    assert open_report(win, tmp_path) is None
    kind, title, text = win.dialogs.history[-1]
    assert kind == "error" and "no evaluation report there" in text


def test_report_folder_is_recognised_for_faceedit_report_dir(report_dir, tmp_path):
    from faceedit.gui.inspector import is_report

    assert is_report(report_dir) and is_report(report_dir / "report.json")
    assert not is_report(tmp_path) and not is_report(report_dir / "report.md")
