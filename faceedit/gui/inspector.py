"""The failure inspector (issue 11): walk through the faces of a ``faceedit eval`` report.

File > Open Evaluation Report… (or ``faceedit REPORT_DIR``) opens an :class:`InspectorWindow`:
a table of every face (name, yaw, bin, each row's error in the report's primary metric),
sortable by any column and filtered by the text box; selecting a face rebuilds it in the
background (:func:`faceedit.evaluation.inspect.inspect_row`: detection and every method's fit)
and shows the photo around the face with the ground truth (green), the detection (white box and
rings), each method's fitted points in its own colour and the contour rounds (hull cyan, contact
points yellow; one round or all).  N / P: next / previous worst face (by the "worst by" column);
Ctrl+E: export the current view as PNG.  The engine part is ``faceedit.evaluation.inspect``;
this module only shows it, and registers itself through ``gui/panels.register_action``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PySide6.QtCore import QSortFilterProxyModel, Qt, Signal
from PySide6.QtGui import QAction, QImage, QKeySequence, QPixmap, QStandardItem, QStandardItemModel
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QComboBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QMainWindow,
    QScrollArea,
    QSplitter,
    QTableView,
    QVBoxLayout,
    QWidget,
)

from faceedit.evaluation import inspect as ins
from faceedit.gui.dialogs import Dialogs
from faceedit.gui.panels import ActionSpec, register_action
from faceedit.gui.workers import Task, TaskRunner

#: numeric sort key of a table cell
SORT_ROLE = Qt.UserRole + 1
#: the report's row index stored on the name cell
INDEX_ROLE = Qt.UserRole + 2


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(rgb)


class InspectorWindow(QMainWindow):
    """The inspector for one loaded :class:`~faceedit.evaluation.inspect.Report`.

    ``rowLoaded(name)`` fires when a face has been rebuilt and drawn; ``current`` is its
    :class:`~faceedit.evaluation.inspect.Inspection` (None before)."""

    rowLoaded = Signal(str)

    def __init__(self, model, report: ins.Report, dialogs: Dialogs | None = None, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("failure-inspector")
        self.model = model
        self.report = report
        self.dialogs = dialogs or Dialogs(self)
        self.runner = TaskRunner()
        self.current: ins.Inspection | None = None
        self._task: Task | None = None
        self._loading: int | None = None
        self._image = np.zeros((1, 1, 3), np.uint8)
        self.setWindowTitle(f"Failure inspector — {report.summary.get('dataset_name', report.path.parent.name)} "
                            f"({len(report.rows)} faces, {report.metric} error)")
        self._build()
        self._fill_table()
        self.resize(1300, 800)

    # -- building ---------------------------------------------------------------------------
    def _build(self) -> None:
        left = QWidget()
        lv = QVBoxLayout(left)
        top = QHBoxLayout()
        self.filter_edit = QLineEdit()
        self.filter_edit.setPlaceholderText("Filter (name, bin, failure)…")
        self.filter_edit.setObjectName("inspector-filter")
        top.addWidget(self.filter_edit, 1)
        top.addWidget(QLabel("Worst by"))
        self.worst_combo = QComboBox()
        self.worst_combo.setObjectName("inspector-worst-by")
        cols = list(self.report.columns)
        self.worst_combo.addItems(cols)
        if self.report.methods and self.report.methods[0] in cols:
            self.worst_combo.setCurrentText(self.report.methods[0])
        top.addWidget(self.worst_combo)
        lv.addLayout(top)
        self.table_model = QStandardItemModel(self)
        self.proxy = QSortFilterProxyModel(self)
        self.proxy.setSourceModel(self.table_model)
        self.proxy.setSortRole(SORT_ROLE)
        self.proxy.setFilterKeyColumn(-1)
        self.proxy.setFilterCaseSensitivity(Qt.CaseInsensitive)
        self.filter_edit.textChanged.connect(self.proxy.setFilterFixedString)
        self.table = QTableView()
        self.table.setObjectName("inspector-table")
        self.table.setModel(self.proxy)
        self.table.setSortingEnabled(True)
        self.table.setSelectionBehavior(QAbstractItemView.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SingleSelection)
        self.table.setEditTriggers(QAbstractItemView.NoEditTriggers)
        self.table.verticalHeader().setVisible(False)
        self.table.selectionModel().currentRowChanged.connect(self._on_current_row)
        lv.addWidget(self.table, 1)

        right = QWidget()
        rv = QVBoxLayout(right)
        layers = QHBoxLayout()
        self.layer_boxes: dict[str, QCheckBox] = {}
        for name in ins.LAYERS:
            box = QCheckBox(name.capitalize())
            box.setChecked(True)
            box.toggled.connect(self._redraw)
            layers.addWidget(box)
            self.layer_boxes[name] = box
        layers.addWidget(QLabel("Round"))
        self.round_combo = QComboBox()
        self.round_combo.setObjectName("inspector-round")
        self.round_combo.currentIndexChanged.connect(self._redraw)
        layers.addWidget(self.round_combo)
        layers.addStretch(1)
        rv.addLayout(layers)
        legend = [("ground truth", ins.GROUND_TRUTH_COLOR), ("detection", ins.DETECTION_COLOR)] + \
            [(m, ins.METHOD_COLORS.get(m, (255, 0, 0))) for m in self.report.methods] + \
            [("hull", ins.HULL_COLOR), ("contacts", ins.CONTACT_COLOR)]
        self.legend = QLabel("  ".join(f"<span style='color:{_hex(c)}'>&#9679;</span> {n}" for n, c in legend))
        self.legend.setStyleSheet("background: #2a2c30; color: #e8e8e8; padding: 3px")  # white shows too
        rv.addWidget(self.legend)
        self.image_label = QLabel("Select a face in the table")
        self.image_label.setObjectName("inspector-image")
        self.image_label.setAlignment(Qt.AlignCenter)
        scroll = QScrollArea()
        scroll.setWidget(self.image_label)
        scroll.setWidgetResizable(True)
        rv.addWidget(scroll, 1)
        self.info = QLabel("")
        self.info.setObjectName("inspector-info")
        self.info.setWordWrap(True)
        self.info.setTextInteractionFlags(Qt.TextSelectableByMouse)
        rv.addWidget(self.info)

        split = QSplitter()
        split.addWidget(left)
        split.addWidget(right)
        split.setSizes([520, 780])
        self.setCentralWidget(split)

        self.actions_by_name: dict[str, QAction] = {}
        menu = self.menuBar().addMenu("&Inspector")
        for key, text, slot, shortcut in (
            ("next_worst", "&Next Worst Face", self.next_worst, "N"),
            ("previous_worst", "&Previous Worst Face", self.previous_worst, "P"),
            ("export_view", "&Export View as PNG…", self.export_view_dialog, "Ctrl+E"),
            ("cancel", "&Cancel Loading", self.cancel, "Esc"),
            ("close", "&Close Inspector", self.close, QKeySequence.Close),
        ):
            act = QAction(text, self)
            act.setObjectName(key)
            act.setShortcut(QKeySequence(shortcut))
            act.triggered.connect(slot)
            menu.addAction(act)
            self.addAction(act)
            self.actions_by_name[key] = act
        self.statusBar().showMessage(f"{self.report.path}")

    def _fill_table(self) -> None:
        cols = list(self.report.columns)
        self.table_model.setHorizontalHeaderLabels(["Face", "Yaw °", "Bin"] + cols + ["Note"])
        for i, row in enumerate(self.report.rows):
            name = QStandardItem(row.name)
            name.setData(row.name.lower(), SORT_ROLE)
            name.setData(i, INDEX_ROLE)
            yaw = QStandardItem("–" if row.yaw_deg is None else f"{row.yaw_deg:.1f}")
            yaw.setData(math.inf if row.yaw_deg is None else row.yaw_deg, SORT_ROLE)
            b = QStandardItem(row.yaw_bin or "–")
            b.setData(row.yaw_bin or "~", SORT_ROLE)
            cells = [name, yaw, b]
            for c in cols:
                e = row.errors.get(c, math.nan)
                it = QStandardItem("failed" if not math.isfinite(e) else f"{e:.4f}")
                it.setData(math.inf if not math.isfinite(e) else e, SORT_ROLE)  # failures sort as the worst
                cells.append(it)
            note = QStandardItem(row.failure or "")
            note.setData(row.failure or "", SORT_ROLE)
            cells.append(note)
            for it in cells:
                it.setEditable(False)
            self.table_model.appendRow(cells)
        self.table.resizeColumnsToContents()

    # -- rows -------------------------------------------------------------------------------
    def visible_order(self) -> list[int]:
        """Report indices in the table's current (sorted, filtered) order."""
        return [int(self.proxy.index(r, 0).data(INDEX_ROLE)) for r in range(self.proxy.rowCount())]

    def sort_by(self, column: str, descending: bool = True) -> None:
        """Sort the table by ``column`` ("Face", "Yaw °", "Bin" or a report row name)."""
        labels = [self.table_model.horizontalHeaderItem(k).text() for k in range(self.table_model.columnCount())]
        self.table.sortByColumn(labels.index(column), Qt.DescendingOrder if descending else Qt.AscendingOrder)

    def select_index(self, index: int) -> None:
        """Select the face at report index ``index`` (loads it)."""
        for r in range(self.proxy.rowCount()):
            if int(self.proxy.index(r, 0).data(INDEX_ROLE)) == index:
                self.table.selectRow(r)
                self.table.setCurrentIndex(self.proxy.index(r, 0))
                return

    def _worst(self) -> list[int]:
        visible = set(self.visible_order())
        return [i for i in ins.worst_first(self.report, self.worst_combo.currentText() or None) if i in visible]

    def _step_worst(self, step: int) -> None:
        order = self._worst()
        if not order:
            return
        cur = self._selected_index()
        k = order.index(cur) + step if cur in order else (0 if step > 0 else len(order) - 1)
        self.select_index(order[max(0, min(len(order) - 1, k))])

    def next_worst(self) -> None:
        """Go to the next face in worst-first order (the worst when none is selected)."""
        self._step_worst(+1)

    def previous_worst(self) -> None:
        self._step_worst(-1)

    def _selected_index(self) -> int | None:
        idx = self.table.currentIndex()
        return int(self.proxy.index(idx.row(), 0).data(INDEX_ROLE)) if idx.isValid() else None

    def _on_current_row(self, current, _previous) -> None:
        if current.isValid():
            self.load(int(self.proxy.index(current.row(), 0).data(INDEX_ROLE)))

    # -- loading a face (background) --------------------------------------------------------
    def load(self, index: int) -> None:
        """Rebuild face ``index`` of the report off the UI thread, then draw it."""
        self.cancel()
        row = self.report.rows[index]
        report, model = self.report, self.model
        self._loading = index

        def work(progress, should_cancel):
            progress(f"Rebuilding {row.name}: detection and fits…", -1.0)
            return ins.inspect_row(report, row, model, should_cancel=should_cancel)

        def done(result, index=index):
            if self._loading != index:
                return
            self._task = self._loading = None
            self._show(result)

        def failed(exc, index=index):
            if self._loading == index:
                self._task = self._loading = None
                self.statusBar().showMessage("")
                self.dialogs.exception(exc, f"show the face {row.name}")

        self._task = self.runner.start(Task(work, "inspect"), done, failed,
                                       lambda text, _f: self.statusBar().showMessage(text))

    def cancel(self) -> None:
        if self._task is not None:
            self._task.cancel()
        self._task = self._loading = None

    def _show(self, insp: ins.Inspection) -> None:
        self.current = insp
        n = max((len(f.rounds) for f in insp.fits.values()), default=0)
        self.round_combo.blockSignals(True)
        self.round_combo.clear()
        self.round_combo.addItem("All rounds")
        for k in range(n):
            self.round_combo.addItem("Initial fit (round 0)" if k == 0 else f"Round {k}")
        self.round_combo.blockSignals(False)
        self._redraw()
        row = insp.row
        errs = ", ".join(f"{c} {e:.4f}" for c, e in row.errors.items() if math.isfinite(e))
        fits = "; ".join(f"{m}: yaw {f.pose.yaw:.1f}°, {len(f.rounds)} rounds, mean residual "
                         f"{float(np.mean(f.residuals)):.1f} px" for m, f in insp.fits.items())
        failures = "; ".join(f"{k}: {v}" for k, v in insp.failures.items())
        self.info.setText(f"<b>{row.name}</b> — detection: {insp.detect_source}; {self.report.metric} error: "
                          f"{errs or 'none'}<br>{fits}" + (f"<br><i>{failures}</i>" if failures else ""))
        self.statusBar().showMessage(str(row.image))
        self.rowLoaded.emit(row.name)

    def _redraw(self, *_) -> None:
        if self.current is None:
            return
        layers = [n for n, b in self.layer_boxes.items() if b.isChecked()]
        k = self.round_combo.currentIndex()
        drawn = ins.inspection_overlay(self.current, layers, round_index=None if k <= 0 else k - 1)
        x0, y0, x1, y1 = ins.face_region(self.current)
        self._image = np.ascontiguousarray(drawn[y0:y1, x0:x1])
        h, w = self._image.shape[:2]
        qimg = QImage(self._image.data, w, h, 3 * w, QImage.Format_RGB888).copy()
        pix = QPixmap.fromImage(qimg)
        side = 720
        if max(w, h) < side:  # small faces are shown larger
            pix = pix.scaled(side, side, Qt.KeepAspectRatio, Qt.SmoothTransformation)
        self.image_label.setPixmap(pix)

    # -- export -----------------------------------------------------------------------------
    def view_image(self) -> np.ndarray:
        """The current view (the face region with the chosen layers) -> (H, W, 3) uint8, photo px."""
        return self._image.copy()

    def export_view(self, path: str | Path) -> Path:
        """Save :meth:`view_image` as PNG (atomically)."""
        from faceedit.io.images import save_image

        if self.current is None:
            from faceedit.errors import FaceEditError

            raise FaceEditError("no face is shown yet: select one in the table first")
        return save_image(Path(path), self.view_image())

    def export_view_dialog(self) -> None:
        if self.current is None:
            return
        start = str(self.report.path.parent / f"{self.current.row.name}-inspector.png")
        path, _ = QFileDialog.getSaveFileName(self, "Export the view as PNG", start, "PNG image (*.png)")
        if path:
            try:
                self.export_view(path)
            except Exception as exc:  # noqa: BLE001 - reported to the user
                self.dialogs.exception(exc, "export the view")

    def closeEvent(self, event) -> None:
        self.cancel()
        self.runner.wait(10000)
        super().closeEvent(event)


def is_report(path: str | Path) -> bool:
    """Whether ``path`` is an evaluation report folder (holding report.json) or a report.json file."""
    p = Path(path)
    return (p.is_dir() and (p / "report.json").is_file()) or (p.is_file() and p.name == "report.json")


def open_report(window, path: str | Path) -> InspectorWindow | None:
    """Open the inspector on the report at ``path`` for the editor ``window`` (its model and
    dialogs); errors go to the window's dialogs and return None."""
    try:
        report = ins.load_report(path)
    except Exception as exc:  # noqa: BLE001 - reported to the user
        window.dialogs.exception(exc, "open the evaluation report")
        return None
    if window.model is None:
        window.dialogs.error("No face model installed", "The inspector refits the faces: import a face model first.")
        return None
    insp = InspectorWindow(window.model, report, window.dialogs)
    keep = window.__dict__.setdefault("_inspectors", [])  # alive while the editor is
    keep.append(insp)
    if hasattr(window, "teardown_hooks"):
        window.teardown_hooks.append(insp.close)
    insp.show()
    return insp


def open_report_dialog(window) -> None:
    """File > Open Evaluation Report…: choose a report folder (or its report.json)."""
    path = QFileDialog.getExistingDirectory(window, "Open an evaluation report folder (faceedit eval --out)")
    if path:
        open_report(window, path)


register_action(ActionSpec("open_report", "File", "Open &Evaluation Report…", open_report_dialog))
