"""The wrinkle-patch browser (issue 10): a dock, registered through ``gui/panels.py``, over one
wrinkle table (``faceedit.wrinkles.table.WrinkleTable``, an SQLite file).

- File > Open Wrinkle Table… / New Wrinkle Table… (the last table is remembered in the config
  folder, ``recent-wrinkle-tables.json``, and opened again the first time the dock is shown);
- the rows grouped by region and expression (a tree of groups with counts; the thumbnails of the
  chosen group in a virtualized QListView over :class:`~faceedit.gui.wrinkle_model.PatchListModel`,
  which reads a thumbnail only when its row is painted);
- include/exclude, flag, re-tag (tag, expression), note, delete: each a QUndoCommand
  (``gui/wrinkle_commands.py``) on the browser's own undo stack, written to the table at once;
- the current face's matches per region (Eq. 5) and over all five regions (Eq. 6), and a preview
  of a row's patch on the current face, computed off the UI thread (``gui/wrinkle_match.py``);
- File > Add Photos to Wrinkle Table… (``faceedit.wrinkles.build`` in the background, with
  progress and cancel).

The browser observes the session and never changes the face; its "Wrinkles in the result" toggle
is saved in the project (``Session.view_options["wrinkles"] = {"in_result": bool}``).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from PySide6.QtCore import QItemSelectionModel, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QUndoStack
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QComboBox,
    QFileDialog,
    QFormLayout,
    QHBoxLayout,
    QInputDialog,
    QLabel,
    QLineEdit,
    QListView,
    QMenu,
    QPlainTextEdit,
    QProgressBar,
    QPushButton,
    QSplitter,
    QTabWidget,
    QToolBar,
    QToolButton,
    QTreeWidget,
    QTreeWidgetItem,
    QVBoxLayout,
    QWidget,
)

from faceedit.errors import Cancelled, FaceEditError
from faceedit.gui.panels import ActionSpec, PanelSpec, register_action, register_panel
from faceedit.gui.recent import RecentFiles
from faceedit.gui.workers import Task, TaskRunner
from faceedit.gui.wrinkle_commands import DeleteRowsCommand, UpdateRowsCommand, delete_all, update_all
from faceedit.gui.wrinkle_match import MatchesPane, face_wrinkles, match_face
from faceedit.gui.wrinkle_model import ID_ROLE, PatchListModel, region_label, rgb_pixmap
from faceedit.gui.wrinkle_preview import PreviewPane, preview_patch
from faceedit.session import FIT, IMAGE, VIEW

OPTIONS_KEY = "wrinkles"  # this dock's entry in Session.view_options (saved in the project): {"in_result": bool}
TABLE_FILTER = "Wrinkle tables (*.sqlite *.db);;All files (*)"
#: suggestions in the flag box (any text is a flag; empty = not flagged)
FLAGS = ("", "check", "blurry", "occluded", "misaligned", "not this expression")
GROUP_ROLE = Qt.UserRole + 10


def recent_tables() -> RecentFiles:
    """The remembered wrinkle tables, most recent first (config folder)."""
    from faceedit.paths import config_dir

    return RecentFiles(config_dir() / "recent-wrinkle-tables.json", limit=8)


def sort_key(row, regions, expressions):
    """Display order: region (the model's order), expression (the vocabulary's order), person, id."""
    r = regions.index(row.region) if row.region in regions else len(regions)
    e = expressions.index(row.expression) if row.expression in expressions else len(expressions)
    return (r, row.region, e, row.expression, row.person, row.id)


class ThumbnailView(QListView):
    """The thumbnails: icon mode, uniform item sizes (so the view lays out thousands of rows without
    asking for their content), batched layout; Delete deletes the selected rows."""

    deleteRequested = Signal()

    def __init__(self, model: PatchListModel) -> None:
        super().__init__()
        self.setObjectName("wrinkle-thumbnails")
        self.setViewMode(QListView.IconMode)
        self.setResizeMode(QListView.Adjust)
        self.setMovement(QListView.Static)
        self.setUniformItemSizes(True)
        self.setLayoutMode(QListView.Batched)
        self.setBatchSize(200)
        self.setIconSize(QSize(model.THUMB, model.THUMB))
        self.setGridSize(QSize(model.THUMB + 28, model.THUMB + 34))
        self.setSpacing(2)
        self.setWordWrap(True)
        self.setSelectionMode(QAbstractItemView.ExtendedSelection)
        self.setModel(model)
        model.is_visible = self.row_visible

    def row_visible(self, position: int) -> bool:
        """Whether row ``position`` is (partly) inside the viewport."""
        ix = self.model().index(position)
        return ix.isValid() and self.visualRect(ix).intersects(self.viewport().rect())

    def visible_positions(self) -> list[int]:
        """Row positions (partly) inside the viewport, in order (found through the grid cells the
        viewport shows, so the cost follows what is on screen, not the row count)."""
        from PySide6.QtCore import QPoint

        grid, rect = self.gridSize(), self.viewport().rect()
        found = set()
        for y in range(rect.top(), rect.bottom() + grid.height(), max(1, grid.height() // 2)):
            for x in range(rect.left(), rect.right() + grid.width(), max(1, grid.width() // 2)):
                ix = self.indexAt(QPoint(min(x, rect.right()), min(y, rect.bottom())))
                if ix.isValid():
                    found.add(ix.row())
        return sorted(p for p in found if self.row_visible(p))

    def keyPressEvent(self, event) -> None:  # noqa: N802 - Qt API
        if event.key() in (Qt.Key_Delete, Qt.Key_Backspace) and self.selectionModel().hasSelection():
            self.deleteRequested.emit()
            return
        super().keyPressEvent(event)


class WrinkleBrowser(QWidget):
    """The dock's widget.  ``table`` the open WrinkleTable (None before one is opened);
    ``undo_stack`` its edits; ``message`` what the status line says (e.g. why a table did not open).
    Signals: ``tableChanged(table or None)``, ``rowsChanged()`` after any edit, undo or redo,
    ``matchesChanged(FaceMatches or None)`` when the current face's matches are new,
    ``buildFinished(BuildSummary or None)`` when adding photos ended (None: stopped or failed)."""

    tableChanged = Signal(object)
    rowsChanged = Signal()
    matchesChanged = Signal(object)
    buildFinished = Signal(object)

    MATCH_DELAY_MS = 250  # fits in a row (a landmark drag) collapse into one match

    def __init__(self, window) -> None:
        super().__init__()
        self.setObjectName("wrinkle-browser")
        self.window_ = window
        self.controller = window.controller
        self.session = self.controller.session
        self.dialogs = window.dialogs
        self.table = None
        self.message = ""
        self.recent = recent_tables()
        self.undo_stack = QUndoStack(self)
        self.model = PatchListModel(self)
        self._all_rows: list = []
        self._group: tuple[str | None, str | None] = (None, None)
        self._restored = False
        self._torn_down = False
        self.runner = TaskRunner()
        self.matches = None          # FaceMatches of the current fit (None before)
        self._face = None            # FaceWrinkles of the last fit matched (reused while the fit stays)
        self.match_task: Task | None = None
        self._match_pending = False
        self.preview_task: Task | None = None
        self._preview_pending: int | None = None
        self._preview_cache = None   # (fit, SynthesisCache) reused between previewed rows
        self.build_task: Task | None = None
        self.last_build = None       # BuildSummary of the last add
        self._match_timer = QTimer(self)
        self._match_timer.setSingleShot(True)
        self._match_timer.setInterval(self.MATCH_DELAY_MS)
        self._match_timer.timeout.connect(self._start_match)
        self._build()
        self.wrinkle_result = None   # WrinkleResult: the table's wrinkles in the Result dock
        view = getattr(window, "synthesis_view", None)
        if view is not None:
            from faceedit.gui.wrinkle_result import WrinkleResult

            self.wrinkle_result = WrinkleResult(self, view)
            self.result_box.toggled.connect(self.wrinkle_result.set_enabled)
            self.result_box.toggled.connect(self._save_in_result)
            self._show_in_result()
        else:
            self.result_box.setVisible(False)
        self.session.changed.connect(self._on_session)
        self.rowsChanged.connect(self.request_matches)
        window.teardown_hooks.append(self._teardown)

    # -- building ---------------------------------------------------------------------------
    def _build(self) -> None:
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        bar = QToolBar()
        bar.setObjectName("wrinkle-toolbar")
        self.toolbar_actions: dict[str, QAction] = {}
        for key, text, slot, tip in (
            ("open", "Open…", self.open_dialog, "Open a wrinkle table (.sqlite)"),
            ("new", "New…", self.new_dialog, "Create an empty wrinkle table"),
            ("reload", "Reload", self.reload, "Read the table again (after `faceedit wrinkles build` or another editor changed it)"),
        ):
            act = bar.addAction(text, slot)
            act.setObjectName(f"wrinkle-{key}")
            act.setToolTip(tip)
            self.toolbar_actions[key] = act
        add_menu = QMenu(self)
        for key, text, slot in (("add_folder", "Add Photo Folder…", self.add_photos_dialog),
                                ("add_manifest", "Add Photos from a CSV Manifest…", self.add_manifest_dialog),
                                ("add_current", "Add the Current Photo…", self.add_current_dialog)):
            act = add_menu.addAction(text, slot)
            act.setObjectName(f"wrinkle-{key}")
            self.toolbar_actions[key] = act
        self.add_button = QToolButton()
        self.add_button.setObjectName("wrinkle-add")
        self.add_button.setText("Add Photos")
        self.add_button.setToolTip("Fit photos and add their wrinkle patches to the table (in the background). "
                                   "Folders of PERSON_EXPRESSION.jpg, PERSON.EXPRESSION.png or PERSON/EXPRESSION.jpg; "
                                   "each expression is paired with the person's neutral photo")
        self.add_button.setPopupMode(QToolButton.InstantPopup)
        self.add_button.setMenu(add_menu)
        bar.addWidget(self.add_button)
        bar.addSeparator()
        undo = self.undo_stack.createUndoAction(self, "Undo")
        undo.setObjectName("wrinkle-undo")
        redo = self.undo_stack.createRedoAction(self, "Redo")
        redo.setObjectName("wrinkle-redo")
        undo.setToolTip("Undo the last table edit (table edits have their own history: the table is saved at every edit)")
        for act in (undo, redo):
            bar.addAction(act)
        self.toolbar_actions["undo"], self.toolbar_actions["redo"] = undo, redo
        bar.addSeparator()
        self.result_box = QCheckBox("Wrinkles in the result")
        self.result_box.setObjectName("wrinkle-in-result")
        self.result_box.setToolTip("The Result dock neutralizes the photo's wrinkles and synthesizes the target "
                                   "expression's from this table, and says which rows it used")
        bar.addWidget(self.result_box)
        lay.addWidget(bar)
        self.path_label = QLabel("No wrinkle table open: File > Open Wrinkle Table… or New…")
        self.path_label.setObjectName("wrinkle-path")
        self.path_label.setWordWrap(True)
        self.path_label.setTextInteractionFlags(Qt.TextSelectableByMouse)
        lay.addWidget(self.path_label)
        busy = QHBoxLayout()
        self.progress = QProgressBar()
        self.progress.setObjectName("wrinkle-progress")
        self.cancel_button = QPushButton("Stop")
        self.cancel_button.setObjectName("wrinkle-cancel")
        self.cancel_button.setToolTip("Stop adding photos (the photos added so far stay in the table)")
        self.cancel_button.clicked.connect(self.cancel_build)
        busy.addWidget(self.progress, 1)
        busy.addWidget(self.cancel_button)
        for w in (self.progress, self.cancel_button):
            w.setVisible(False)
        lay.addLayout(busy)

        split = QSplitter(Qt.Horizontal)
        # groups
        left = QWidget()
        lv = QVBoxLayout(left)
        lv.setContentsMargins(0, 0, 0, 0)
        self.groups = QTreeWidget()
        self.groups.setObjectName("wrinkle-groups")
        self.groups.setHeaderLabels(["Group", "Rows"])
        self.groups.setColumnWidth(0, 170)
        self.groups.currentItemChanged.connect(self._on_group)
        lv.addWidget(self.groups, 1)
        self.filter = QLineEdit()
        self.filter.setObjectName("wrinkle-filter")
        self.filter.setPlaceholderText("Filter: person, tag, flag, note")
        self.filter.setClearButtonEnabled(True)
        self.filter.textChanged.connect(lambda _t: self._show_group())
        lv.addWidget(self.filter)
        split.addWidget(left)
        # thumbnails
        self.view = ThumbnailView(self.model)
        self.view.selectionModel().selectionChanged.connect(lambda *_: self._show_selection())
        self.view.deleteRequested.connect(self.delete_selected)
        split.addWidget(self.view)
        # details of the selection, the current face's matches
        self.tabs = QTabWidget()
        self.tabs.setObjectName("wrinkle-tabs")
        self.tabs.addTab(self._build_details(), "Row")
        self.matches_pane = MatchesPane(self.model.thumbnail_now)
        self.matches_pane.rowActivated.connect(self.show_row)
        self.tabs.addTab(self.matches_pane, "Matches")
        self.preview_pane = PreviewPane()
        self.preview_pane.previewRequested.connect(self.request_preview)
        self.tabs.addTab(self.preview_pane, "Preview")
        self.tabs.currentChanged.connect(lambda _i: self._auto_preview())
        split.addWidget(self.tabs)
        split.setStretchFactor(0, 0)
        split.setStretchFactor(1, 1)
        split.setStretchFactor(2, 0)
        split.setSizes([200, 520, 300])
        lay.addWidget(split, 1)
        self.status = QLabel("")
        self.status.setObjectName("wrinkle-status")
        self.status.setWordWrap(True)
        lay.addWidget(self.status)
        self._set_enabled()

    def _build_details(self) -> QWidget:
        box = QWidget()
        v = QVBoxLayout(box)
        v.setContentsMargins(0, 0, 0, 0)
        pics = QHBoxLayout()
        self.patch_label = QLabel()
        self.patch_label.setObjectName("wrinkle-patch")
        self.neutral_label = QLabel()
        self.neutral_label.setObjectName("wrinkle-neutral")
        for lab, tip in ((self.patch_label, "The row's patch"), (self.neutral_label, "The same person's neutral patch")):
            lab.setMinimumSize(96, 96)
            lab.setAlignment(Qt.AlignCenter)
            lab.setToolTip(tip)
            pics.addWidget(lab)
        v.addLayout(pics)
        self.row_info = QLabel("")
        self.row_info.setObjectName("wrinkle-row-info")
        self.row_info.setWordWrap(True)
        self.row_info.setTextInteractionFlags(Qt.TextSelectableByMouse)
        v.addWidget(self.row_info)
        form = QFormLayout()
        self.included_box = QCheckBox("Included (excluded rows never match)")
        self.included_box.setObjectName("wrinkle-included")
        self.included_box.clicked.connect(lambda on: self.set_included(self.selected_ids(), on))
        form.addRow(self.included_box)
        self.flag_box = QComboBox()
        self.flag_box.setObjectName("wrinkle-flag")
        self.flag_box.setEditable(True)
        self.flag_box.addItems(FLAGS)
        self.flag_box.activated.connect(lambda _i: self._commit_text("flag", self.flag_box.currentText()))
        self.flag_box.lineEdit().editingFinished.connect(lambda: self._commit_text("flag", self.flag_box.currentText()))
        form.addRow("Flag", self.flag_box)
        self.tag_edit = QLineEdit()
        self.tag_edit.setObjectName("wrinkle-tag")
        self.tag_edit.editingFinished.connect(lambda: self._commit_text("tag", self.tag_edit.text()))
        form.addRow("Tag", self.tag_edit)
        self.expression_box = QComboBox()
        self.expression_box.setObjectName("wrinkle-expression")
        self.expression_box.setEditable(True)
        self.expression_box.setToolTip("Re-tag the row's expression (the paper's eight names, or your own)")
        self.expression_box.activated.connect(
            lambda _i: self._commit_text("expression", self.expression_box.currentText()))
        self.expression_box.lineEdit().editingFinished.connect(
            lambda: self._commit_text("expression", self.expression_box.currentText()))
        form.addRow("Expression", self.expression_box)
        self.note_edit = QPlainTextEdit()
        self.note_edit.setObjectName("wrinkle-note")
        self.note_edit.setMaximumHeight(70)
        form.addRow("Note", self.note_edit)
        v.addLayout(form)
        buttons = QHBoxLayout()
        self.note_button = QPushButton("Save Note")
        self.note_button.setObjectName("wrinkle-save-note")
        self.note_button.clicked.connect(lambda: self._commit_text("note", self.note_edit.toPlainText()))
        self.delete_button = QPushButton("Delete")
        self.delete_button.setObjectName("wrinkle-delete")
        self.delete_button.setToolTip("Delete the selected rows (undoable)")
        self.delete_button.clicked.connect(self.delete_selected)
        buttons.addWidget(self.note_button)
        buttons.addWidget(self.delete_button)
        v.addLayout(buttons)
        v.addStretch(1)
        self.detail_widgets = (self.included_box, self.flag_box, self.tag_edit, self.expression_box,
                               self.note_edit, self.note_button, self.delete_button)
        return box

    def dispose(self) -> None:
        """Stop background work and detach from the window (a browser that goes before its window)."""
        self._teardown()
        try:
            self.window_.teardown_hooks.remove(self._teardown)
        except ValueError:
            pass

    def _teardown(self) -> None:
        if self._torn_down:
            return
        self._torn_down = True
        self.session.changed.disconnect(self._on_session)
        self._match_timer.stop()
        self.runner.cancel_all()
        self.runner.wait(60000)
        if self.wrinkle_result is not None:
            self.wrinkle_result.teardown()
        self.close_table()

    def showEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().showEvent(event)
        if not self._restored:
            self._restored = True
            self.restore_last_table()
        if self.matches is None or self.matches.face.fit is not self.session.fit:
            self.request_matches()

    # -- tables -----------------------------------------------------------------------------
    def restore_last_table(self) -> bool:
        """Open the last table used (if there is one and nothing is open); a table that no longer
        opens is reported in the status line, not in a dialog."""
        if self.table is not None:
            return True
        paths = self.recent.paths()
        if not paths:
            return False
        return self.open_table(paths[0], quiet=True)

    def open_dialog(self) -> None:
        start = self.recent.paths()[0].parent if self.recent.paths() else Path.home()
        path, _ = QFileDialog.getOpenFileName(self, "Open a wrinkle table", str(start), TABLE_FILTER)
        if path:
            self.open_table(path)

    def new_dialog(self) -> None:
        start = self.recent.paths()[0].parent if self.recent.paths() else Path.home()
        path, _ = QFileDialog.getSaveFileName(self, "New wrinkle table", str(start / "wrinkles.sqlite"), TABLE_FILTER)
        if path:
            if not Path(path).suffix:
                path += ".sqlite"
            self.open_table(path, create=True)

    def open_table(self, path, create: bool = False, quiet: bool = False) -> bool:
        """Open (``create``: or make) the table at ``path`` and show it.  A file that is not a
        wrinkle table or is damaged: the message names it and says what is wrong, in a dialog
        (``quiet``: only in the status line) and the table shown before stays open."""
        from faceedit.wrinkles.table import WrinkleTable

        path = Path(path)
        if create and path.exists() and path.stat().st_size > 0:
            ok = self.dialogs.question("Replace the wrinkle table?",
                                       f"{path} already exists. Open it instead of making a new one?")
            if not ok:
                return False
        try:
            table = WrinkleTable.open(path, create=create)
            rows = table.rows()
        except (FaceEditError, OSError) as exc:
            if "table" in locals():
                table.close()
            text = str(exc) if isinstance(exc, FaceEditError) else f"{path}: {exc.strerror or exc}"
            self.status.setText(f"Could not open the wrinkle table: {text}")
            self.message = self.status.text()
            if not quiet:
                self.dialogs.exception(exc, "open the wrinkle table")
            return False
        self.close_table()
        self.table = table
        self.model.set_table(table)
        self._all_rows = rows
        self._group = (None, None)
        self.recent.add(path)
        self.path_label.setText(f"{path}")
        self.path_label.setToolTip(str(path))
        self._fill_groups()
        self._set_enabled()
        self.status.setText(f"{len(rows)} rows, {len(table.persons())} people, "
                            f"{len(table.expressions())} expressions")
        self.message = self.status.text()
        self.matches = None
        self.matches_pane.set_expressions(table.expressions())
        self.tableChanged.emit(table)
        self.request_matches()
        return True

    def reload(self) -> None:
        """Read the rows again (the file may have been changed by another program)."""
        if self.table is not None:
            self.rows_removed_or_restored()

    def close_table(self) -> None:
        if self.table is None:
            return
        self.undo_stack.clear()  # the edits belong to that file
        self.model.set_table(None)
        self.table.close()
        self.table = None
        self._all_rows = []
        self.groups.clear()
        self._set_enabled()
        self.matches = None
        self.matches_pane.set_expressions([])
        self.matches_pane.set_matches(None)
        self.tableChanged.emit(None)

    def _set_enabled(self) -> None:
        have = self.table is not None
        self.add_button.setEnabled(have and self.build_task is None)
        self.filter.setEnabled(have)
        if not have:
            for w in self.detail_widgets:
                w.setEnabled(False)

    # -- groups and the list ----------------------------------------------------------------
    def _vocab(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        from faceedit.wrinkles.regions import REGIONS
        from faceedit.wrinkles.table import EXPRESSIONS

        return REGIONS, EXPRESSIONS

    def _fill_groups(self) -> None:
        """The group tree: All rows, then each region with its expressions, with row counts."""
        regions, expressions = self._vocab()
        keep = self._group
        self.groups.blockSignals(True)
        self.groups.clear()
        by_region = Counter(r.region for r in self._all_rows)
        by_pair = Counter((r.region, r.expression) for r in self._all_rows)
        root = QTreeWidgetItem(["All rows", str(len(self._all_rows))])
        root.setData(0, GROUP_ROLE, (None, None))
        self.groups.addTopLevelItem(root)
        current = root
        region_order = [r for r in regions if r in by_region] + sorted(set(by_region) - set(regions))
        for reg in region_order:
            it = QTreeWidgetItem([region_label(reg), str(by_region[reg])])
            it.setData(0, GROUP_ROLE, (reg, None))
            root.addChild(it)
            if keep == (reg, None):
                current = it
            exprs = sorted({e for (rr, e) in by_pair if rr == reg},
                           key=lambda e: (expressions.index(e) if e in expressions else len(expressions), e))
            for e in exprs:
                child = QTreeWidgetItem([e, str(by_pair[(reg, e)])])
                child.setData(0, GROUP_ROLE, (reg, e))
                it.addChild(child)
                if keep == (reg, e):
                    current = child
        self.groups.expandToDepth(0)
        self.groups.setCurrentItem(current)
        self.groups.blockSignals(False)
        self._group = current.data(0, GROUP_ROLE)
        self._show_group()
        vocab = list(expressions) + sorted({r.expression for r in self._all_rows} - set(expressions))
        self.expression_box.blockSignals(True)
        self.expression_box.clear()
        self.expression_box.addItems(vocab)
        self.expression_box.blockSignals(False)

    def _on_group(self, item, _previous=None) -> None:
        if item is not None:
            self._group = item.data(0, GROUP_ROLE)
            self._show_group()

    def select_group(self, region: str | None, expression: str | None = None) -> None:
        """Show one group (None, None = all rows)."""
        for item in self._iter_groups():
            if item.data(0, GROUP_ROLE) == (region, expression):
                self.groups.setCurrentItem(item)
                return
        raise KeyError(f"no group {(region, expression)} in the table")

    def _iter_groups(self):
        stack = [self.groups.topLevelItem(i) for i in range(self.groups.topLevelItemCount())]
        while stack:
            it = stack.pop()
            yield it
            stack.extend(it.child(i) for i in range(it.childCount()))

    def shown_rows(self) -> list:
        """The rows of the current group that pass the filter, in display order."""
        region, expression = self._group
        needle = self.filter.text().strip().lower()
        regions, expressions = self._vocab()
        rows = [r for r in self._all_rows
                if (region is None or r.region == region) and (expression is None or r.expression == expression)
                and (not needle or any(needle in str(v).lower() for v in (r.person, r.tag, r.flag, r.note)))]
        rows.sort(key=lambda r: sort_key(r, regions, expressions))
        return rows

    def _show_group(self) -> None:
        keep = set(self.selected_ids())
        self.model.set_rows(self.shown_rows())
        if keep:
            self.select_ids(keep)
        self._show_selection()

    # -- selection --------------------------------------------------------------------------
    def selected_ids(self) -> list[int]:
        sel = self.view.selectionModel()
        return sorted(int(ix.data(ID_ROLE)) for ix in sel.selectedIndexes()) if sel is not None else []

    def select_ids(self, ids, scroll: bool = False) -> None:
        """Select the listed rows ``ids`` (those not in the shown group are ignored)."""
        sel = self.view.selectionModel()
        sel.clearSelection()
        first = None
        for i in ids:
            pos = self.model.position(i)
            if pos is not None:
                ix = self.model.index(pos)
                sel.select(ix, QItemSelectionModel.Select)
                first = ix if first is None else first
        if first is not None:
            sel.setCurrentIndex(first, QItemSelectionModel.NoUpdate)
            if scroll:
                self.view.scrollTo(first)

    def show_row(self, row_id: int) -> None:
        """Show and select one row (switching to its group when it is not listed)."""
        if self.model.position(row_id) is None:
            self.filter.clear()
            row = self.table.row(row_id)
            self.select_group(row.region, row.expression)
        self.select_ids([row_id], scroll=True)

    def _show_selection(self) -> None:
        self._auto_preview()
        ids = self.selected_ids()
        for w in self.detail_widgets:
            w.setEnabled(bool(ids))
        if not ids:
            self.patch_label.clear()
            self.neutral_label.clear()
            self.row_info.setText("")
            return
        rows = [self._row(i) for i in ids]
        first = rows[0]
        for w in (self.included_box, self.flag_box, self.tag_edit, self.expression_box):
            w.blockSignals(True)
        self.included_box.setChecked(all(r.included for r in rows))
        self.flag_box.setCurrentText(first.flag if len({r.flag for r in rows}) == 1 else "")
        self.tag_edit.setText(first.tag if len({r.tag for r in rows}) == 1 else "")
        self.expression_box.setCurrentText(first.expression if len({r.expression for r in rows}) == 1 else "")
        self.note_edit.setPlainText(first.note if len({r.note for r in rows}) == 1 else "")
        for w in (self.included_box, self.flag_box, self.tag_edit, self.expression_box):
            w.blockSignals(False)
        if len(rows) == 1:
            self._show_patches(first.id)
            self.row_info.setText(
                f"Row {first.id}: person {first.person}, {first.expression}, {region_label(first.region)}\n"
                f"from {first.source_path}\nadded {first.added_at}")
        else:
            self.patch_label.clear()
            self.neutral_label.clear()
            self.row_info.setText(f"{len(rows)} rows selected: edits apply to all of them")

    def _show_patches(self, row_id: int) -> None:
        try:
            patch, neutral = self.table.patch(row_id), self.table.neutral_patch(row_id)
        except FaceEditError as exc:
            self.patch_label.setText(str(exc))
            return
        for lab, img in ((self.patch_label, patch), (self.neutral_label, neutral)):
            pm = rgb_pixmap(img)
            lab.setPixmap(pm.scaled(2 * pm.width(), 2 * pm.height(), Qt.KeepAspectRatio, Qt.SmoothTransformation))

    def _row(self, row_id: int):
        pos = self.model.position(row_id)
        return self.model.row_at(pos) if pos is not None else self.table.row(row_id)

    # -- edits ------------------------------------------------------------------------------
    def _commit_text(self, field: str, text: str) -> None:
        ids = self.selected_ids()
        text = text.strip() if field != "note" else text
        if not ids or all(getattr(self._row(i), field) == text for i in ids):
            return
        if field == "expression" and not text:
            return
        self.update_rows(ids, **{field: text})

    def set_included(self, ids, included: bool) -> bool:
        return self.update_rows(ids, included=bool(included))

    def set_flag(self, ids, flag: str) -> bool:
        return self.update_rows(ids, flag=flag)

    def set_tag(self, ids, tag: str) -> bool:
        return self.update_rows(ids, tag=tag)

    def set_note(self, ids, note: str) -> bool:
        return self.update_rows(ids, note=note)

    def set_expression(self, ids, expression: str) -> bool:
        return self.update_rows(ids, expression=expression)

    def update_rows(self, ids, **fields) -> bool:
        """Write ``fields`` to rows ``ids`` now and push the undoable command.  A refused write
        is reported and undone for the rows already written; False then."""
        ids = [int(i) for i in ids]
        if self.table is None or not ids:
            return False
        try:
            old = update_all(self.table, ids, fields)
        except FaceEditError as exc:
            self.report_error(exc, "change the wrinkle table")
            self.rows_changed(ids)
            return False
        self.undo_stack.push(UpdateRowsCommand(self, ids, fields, old, done=True))
        self.rows_changed(ids)
        return True

    def delete_selected(self) -> bool:
        return self.delete_rows(self.selected_ids())

    def delete_rows(self, ids) -> bool:
        """Delete rows ``ids`` now (undoable: their snapshots are kept on the command)."""
        ids = [int(i) for i in ids]
        if self.table is None or not ids:
            return False
        try:
            snaps = delete_all(self.table, ids)
        except FaceEditError as exc:
            self.report_error(exc, "delete the rows")
            self.rows_removed_or_restored()
            return False
        self.undo_stack.push(DeleteRowsCommand(self, ids, snaps, done=True))
        self.rows_removed_or_restored()
        return True

    def report_error(self, exc: BaseException, action: str) -> None:
        self.status.setText(f"Could not {action}: {exc}")
        self.dialogs.exception(exc, action)

    # -- after edits (called by the commands) ----------------------------------------------
    def rows_changed(self, ids) -> None:
        """Rows' fields changed in the table: re-read them and update the list and groups."""
        if self.table is None:
            return
        fresh = {}
        for i in ids:
            try:
                fresh[int(i)] = self.table.row(int(i))
            except FaceEditError:  # gone (another program changed the file): read the rows again
                self.rows_removed_or_restored()
                return
        regrouped = False
        for k, r in enumerate(self._all_rows):
            new = fresh.get(r.id)
            if new is not None:
                regrouped |= (new.expression != r.expression or new.region != r.region)
                self._all_rows[k] = new
                self.model.update_row(new)
        if regrouped:
            self._fill_groups()
        elif self.filter.text().strip():
            self._show_group()
        else:
            self._show_selection()
        self.rowsChanged.emit()

    def rows_removed_or_restored(self) -> None:
        if self.table is None:
            return
        self._all_rows = self.table.rows()
        self._fill_groups()
        self.matches_pane.set_expressions(self.table.expressions())
        self.status.setText(f"{len(self._all_rows)} rows")
        self.rowsChanged.emit()

    # -- "Wrinkles in the result": saved in the project (Session.view_options[OPTIONS_KEY]) ------
    def _save_in_result(self, on: bool) -> None:
        opts = self.session.view_options
        saved = opts.get(OPTIONS_KEY) if isinstance(opts.get(OPTIONS_KEY), dict) else {}
        if saved.get("in_result") is not bool(on):
            self.session.set_view_options({**opts, OPTIONS_KEY: {**saved, "in_result": bool(on)}})

    def _show_in_result(self) -> None:
        """The checkbox as the session's options say (a project opened; absent or ill-typed: off)."""
        saved = self.session.view_options.get(OPTIONS_KEY)
        on = isinstance(saved, dict) and saved.get("in_result") is True
        if self.wrinkle_result is not None and self.result_box.isChecked() != on:
            self.result_box.setChecked(on)  # toggled: the Result dock's hook follows

    # -- the current face's matches ---------------------------------------------------------
    def _on_session(self, kind, detail) -> None:
        if kind == VIEW:
            self._show_in_result()
        if kind == IMAGE:
            self._preview_cache = None
            self.preview_pane.set_preview(None)
            self._match_timer.stop()
            if self.match_task is not None:
                self.match_task.cancel()
            self._match_pending = False
            self._face = None
            self.matches = None
            self.matches_pane.set_matches(None)
            self.matchesChanged.emit(None)
        elif kind == FIT:
            self.request_matches()

    def request_matches(self) -> None:
        """Match the current fit against the table, soon (requests in a row collapse), off the
        UI thread; while the dock is hidden nothing runs (it matches when shown)."""
        if self.table is None or self.session.fit is None or self.session.image is None or not self.isVisible():
            return
        self._match_timer.start()

    def _start_match(self) -> None:
        if self.table is None or self.session.fit is None:
            return
        if self.match_task is not None:  # one at a time: the newest inputs run when it ends
            self._match_pending = True
            return
        s = self.session
        fit, photo, model, path = s.fit, s.image, self.controller.model, self.table.path
        face = self._face if self._face is not None and self._face.fit is fit else None

        def work(report, should_cancel):
            f = face if face is not None else face_wrinkles(photo, model, fit)
            if should_cancel():
                raise Cancelled("wrinkle matching cancelled")
            return match_face(path, f)

        def finish():
            self.match_task = None
            if self._match_pending:
                self._match_pending = False
                self._start_match()

        def done(result):
            if self.session.fit is result.face.fit and self.table is not None and str(self.table.path) == result.table:
                self._face = result.face
                self.matches = result
                self.matches_pane.set_matches(result)
                self.matchesChanged.emit(result)
            else:
                self._match_pending = True  # the inputs moved on while it ran
            finish()

        def failed(exc):
            if not isinstance(exc, Cancelled) and not self._match_pending:
                text = str(exc) if isinstance(exc, FaceEditError) else f"{type(exc).__name__}: {exc}"
                self.matches = None
                self.matches_pane.set_matches(None, f"Could not match this face: {text}")
                self.matchesChanged.emit(None)
            finish()

        self.matches_pane.info.setText("Matching…")
        self.match_task = self.runner.start(Task(work, "wrinkle match"), done, failed)

    # -- preview of a row on the current face ---------------------------------------------
    def _auto_preview(self) -> None:
        """With the Preview tab in front, a newly selected single row is previewed at once."""
        if self.tabs.currentWidget() is self.preview_pane and len(self.selected_ids()) == 1:
            p = self.preview_pane.preview
            if p is None or p.row != self.selected_ids()[0] or p.fit is not self.session.fit:
                self.request_preview()

    def request_preview(self, row_id: int | None = None) -> Task | None:
        """Preview row ``row_id`` (default: the selected row) on the current face, off the UI
        thread (one at a time; the newest request runs when the running one ends)."""
        s = self.session
        if row_id is None:
            ids = self.selected_ids()
            if len(ids) != 1:
                self.preview_pane.set_preview(None, "Select one row to preview it on the face.")
                return None
            row_id = ids[0]
        if self.table is None or s.fit is None or s.image is None:
            self.preview_pane.set_preview(None, "Open a photo first: the row is previewed on its fitted face.")
            return None
        if self.preview_task is not None:
            self._preview_pending = row_id
            return self.preview_task
        try:
            row = self._row(row_id)
            patch = self.table.patch(row_id)
        except FaceEditError as exc:
            self.preview_pane.set_preview(None, f"Could not preview row {row_id}: {exc}")
            return None
        fit, photo, model = s.fit, s.image, self.controller.model
        cache = self._preview_cache[1] if self._preview_cache is not None and self._preview_cache[0] is fit else None

        def work(report, should_cancel):
            return preview_patch(photo, model, fit, row.id, row.region, patch, cache=cache, cancel=should_cancel)

        def finish():
            self.preview_task = None
            nxt, self._preview_pending = self._preview_pending, None
            if nxt is not None:
                self.request_preview(nxt)

        def done(p):
            if self.session.fit is p.fit:
                self._preview_cache = (p.fit, p.cache)
                self.preview_pane.set_preview(p)
            finish()

        def failed(exc):
            if not isinstance(exc, Cancelled):
                text = str(exc) if isinstance(exc, FaceEditError) else f"{type(exc).__name__}: {exc}"
                self.preview_pane.set_preview(None, f"Could not preview row {row.id} on this face: {text}")
            finish()

        self.preview_pane.info.setText(f"Previewing row {row.id}…")
        self.preview_task = self.runner.start(Task(work, "wrinkle preview"), done, failed)
        return self.preview_task

    # -- adding photos ----------------------------------------------------------------------
    def _start_dir(self) -> Path:
        img = self.session.image_path
        return Path(img).parent if img else Path.home()

    def add_photos_dialog(self) -> None:
        if self.table is None:
            self.dialogs.warning("No wrinkle table open", "Open a wrinkle table or make a new one first "
                                 "(File > Open Wrinkle Table… or New Wrinkle Table…): the photos are added to it.")
            return
        path = QFileDialog.getExistingDirectory(
            self, "Add a folder of photos (PERSON_EXPRESSION.jpg, PERSON.EXPRESSION.png or PERSON/EXPRESSION.jpg)",
            str(self._start_dir()))
        if path:
            self.add_photos(path)

    def add_manifest_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Add the photos of a manifest (person, expression, image)",
                                              str(self._start_dir()), "CSV manifests (*.csv);;All files (*)")
        if path:
            self.add_photos(path)

    def add_current_dialog(self) -> None:
        """Add the photo open in the editor: ask whose it is and its expression."""
        from faceedit.wrinkles.table import EXPRESSIONS

        img = self.session.image_path
        if img is None or self.table is None:
            self.dialogs.warning("No photo", "Open a photo (and a wrinkle table) first.")
            return
        person, ok = QInputDialog.getText(self, "Add the current photo", "Person (the same name for all their photos):",
                                          text=Path(img).stem.split("_")[0])
        if not ok or not person.strip():
            return
        names = list(EXPRESSIONS) + [e for e in self.table.expressions() if e not in EXPRESSIONS]
        expr, ok = QInputDialog.getItem(self, "Add the current photo", "Expression in this photo:", names, 0, True)
        if ok and expr.strip():
            self.add_current(person.strip(), expr.strip())

    def add_current(self, person: str, expression: str, workers: int | None = None) -> Task | None:
        from faceedit.wrinkles.build import PhotoEntry, expression_name

        img = self.session.image_path
        if img is None:
            return None
        return self.add_photos(entries=[PhotoEntry(person, expression_name(expression), str(Path(img).resolve()))],
                               workers=workers)

    def add_photos(self, source=None, entries=None, workers: int | None = None) -> Task | None:
        """Add the photos of ``source`` (a folder or CSV manifest; or ``entries``, PhotoEntry list)
        to the open table with ``faceedit.wrinkles.build.build_table``, in the background (fitted
        in ``workers`` processes, default the cores) with progress; :meth:`cancel_build` stops it
        after the photos being fitted (each photo is written whole).  -> the Task."""
        from faceedit.wrinkles.build import build_table, read_build_source

        if self.table is None or self.build_task is not None:
            return None
        if entries is None:
            try:
                entries, ignored = read_build_source(source)
            except FaceEditError as exc:
                self.report_error(exc, "add the photos")
                return None
        else:
            ignored = []
        path = self.table.path

        def work(report, should_cancel):
            def progress(p):
                report(f"Adding photos: {p.done} of {p.total} ({p.skipped} already in the table, {p.failed} failed)"
                       + (f", {p.rate:.2f} photos/s" if p.rate > 0 else ""), p.done / p.total if p.total else -1.0)

            summary = build_table(None, path, workers=workers, entries=entries, progress=progress,
                                  should_stop=should_cancel)
            summary.ignored = list(ignored) + list(summary.ignored)
            return summary

        def done(summary):
            self._build_ended()
            self.last_build = summary
            self._show_build(summary)
            self.buildFinished.emit(summary)

        def failed(exc):
            self._build_ended()
            if isinstance(exc, Cancelled):
                self.status.setText("Stopped adding photos: the photos added so far are in the table.")
            else:
                self.report_error(exc, "add the photos")
            self.buildFinished.emit(None)

        self.build_task = Task(work, "add photos to the wrinkle table")
        for w in (self.progress, self.cancel_button):
            w.setVisible(True)
        self.cancel_button.setEnabled(True)
        self.progress.setRange(0, 0)
        self.status.setText(f"Adding {len(entries)} photos…")
        self._set_enabled()
        return self.runner.start(self.build_task, done, failed, self._on_build_progress)

    def _on_build_progress(self, text: str, fraction: float) -> None:
        self.status.setText(text)
        if fraction < 0:
            self.progress.setRange(0, 0)
        else:
            self.progress.setRange(0, 1000)
            self.progress.setValue(int(1000 * fraction))

    def cancel_build(self) -> None:
        if self.build_task is not None:
            self.build_task.cancel()
            self.cancel_button.setEnabled(False)
            self.status.setText("Stopping after the photos being fitted…")

    def _build_ended(self) -> None:
        self.build_task = None
        for w in (self.progress, self.cancel_button):
            w.setVisible(False)
        self._set_enabled()
        if self.table is not None:
            self.rows_removed_or_restored()

    def _show_build(self, summary) -> None:
        text = (f"Added {summary.added} photos ({summary.skipped} already in the table, "
                f"{len(summary.failures)} failed, {len(summary.ignored)} ignored) in {summary.elapsed:.1f} s")
        self.status.setText(text)
        problems = [f"{Path(f.path).name}: {f.reason}" for f in summary.failures + summary.ignored]
        if problems:
            more = f"\n… and {len(problems) - 12} more" if len(problems) > 12 else ""
            self.dialogs.warning("Some photos were not added", text + ".\n\n" + "\n".join(problems[:12]) + more)


# -- registration ---------------------------------------------------------------------------------
def _make_browser(window) -> WrinkleBrowser:
    browser = WrinkleBrowser(window)
    window.wrinkle_browser = browser
    return browser


def _browser_of(window) -> WrinkleBrowser | None:
    """The window's browser, its dock shown and raised (None without a model)."""
    browser = getattr(window, "wrinkle_browser", None)
    if browser is None:
        window.dialogs.error("No face model installed", "Import the face model first (File > Import Face Model).")
        return None
    dock = window.docks.get("wrinkles")
    if dock is not None:
        dock.setVisible(True)
        dock.raise_()
    return browser


register_panel(PanelSpec("wrinkles", "Wrinkle patches", _make_browser, Qt.BottomDockWidgetArea, False, 60))
register_action(ActionSpec("open_wrinkle_table", "File", "Open &Wrinkle Table…",
                           lambda w: (b := _browser_of(w)) and b.open_dialog(), order=60))
register_action(ActionSpec("new_wrinkle_table", "File", "New Wrinkle Table…",
                           lambda w: (b := _browser_of(w)) and b.new_dialog(), order=61))
register_action(ActionSpec("add_wrinkle_photos", "File", "Add Photos to Wrinkle Table…",
                           lambda w: (b := _browser_of(w)) and b.add_photos_dialog(), order=62))
# the table's own history (see gui/wrinkle_commands.py for why it is not Edit > Undo's)
register_action(ActionSpec("undo_wrinkle_edit", "Edit", "Undo Wrinkle Table Edit",
                           lambda w: (b := _browser_of(w)) and b.undo_stack.undo(), "Ctrl+Alt+Z", order=60))
register_action(ActionSpec("redo_wrinkle_edit", "Edit", "Redo Wrinkle Table Edit",
                           lambda w: (b := _browser_of(w)) and b.undo_stack.redo(), "Ctrl+Alt+Shift+Z", order=61))

__all__ = ["FLAGS", "ThumbnailView", "WrinkleBrowser", "recent_tables"]
