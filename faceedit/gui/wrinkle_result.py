"""Wrinkles in the editor's Result dock (``gui/synthesis_view.py``): while "Wrinkles in the result"
is on and a table is open, the Result view synthesizes through a
:class:`faceedit.wrinkles.apply.WrinkleHook` (its ``texture_hook``), so the photo shows its
wrinkles neutralized and the target expression's synthesized as the user switches expression,
and a line under the Result image says which table rows were used (``WrinkleHook.last``: the
Eq. 6 person, rows and distance of each step, ``WrinkleUse.describe``).

The hook reads the table through its own connection (opened here; a WrinkleTable may be used
from the synthesis worker thread) and is made anew after every table edit, so an excluded row
is never used.  The view's own code is untouched: the hook goes in through its ``texture_hook``
attribute and the line is one label added under its image.
"""

from __future__ import annotations

from PySide6.QtCore import QObject
from PySide6.QtWidgets import QLabel


class WrinkleResult(QObject):
    """Connects the browser's table to the Result view.  ``enabled``; ``hook`` (None when off);
    ``used`` the last WrinkleUse shown (None when off or before the first result)."""

    def __init__(self, browser, view) -> None:
        super().__init__(browser)
        self.browser = browser
        self.view = view
        self.enabled = False
        self.hook = None
        self.used = None
        self._table = None  # the hook's own connection
        self._retired: list = []  # connections of replaced hooks, closed once no synthesis may use them
        self.label = QLabel("")
        self.label.setObjectName("synthesis-wrinkles")
        self.label.setWordWrap(True)
        self.label.setVisible(False)
        self.label.setToolTip("The wrinkle-table rows the Result used (Wrinkle patches dock: Wrinkles in the result)")
        view.layout().addWidget(self.label)
        view.resultChanged.connect(self._on_result)
        browser.tableChanged.connect(lambda _t: self._rebuild())
        browser.rowsChanged.connect(self._rebuild)

    def set_enabled(self, on: bool) -> None:
        self.enabled = bool(on)
        self._rebuild()

    def _rebuild(self) -> None:
        """A new hook for the current table and rows (or none), and a new Result image."""
        from faceedit.errors import FaceEditError

        old = self.hook
        self.hook = None
        if self._table is not None and (self.browser.table is None or self._table.path != self.browser.table.path
                                        or not self.enabled):
            self._close()
        if self.enabled and self.browser.table is not None:
            from faceedit.wrinkles.apply import WrinkleHook
            from faceedit.wrinkles.table import WrinkleTable

            try:
                if self._table is None:
                    self._table = WrinkleTable.open(self.browser.table.path)
                self.hook = WrinkleHook(self._table)
            except FaceEditError as exc:
                self.label.setText(f"Wrinkles off: {exc}")
                self.label.setVisible(True)
        self.view.texture_hook = self.hook
        self.used = None
        if self.hook is None and not (self.enabled and self.browser.table is not None):
            self.label.setVisible(False)
        elif self.hook is not None:
            self.label.setText("Wrinkles: computing…")
            self.label.setVisible(True)
        if old is not None or self.hook is not None:
            self.view.request("full", supersede=True)

    def _on_result(self, result) -> None:
        self._close_retired()
        if self.hook is None or result is None or self.view.texture_hook is not self.hook:
            return
        self.used = self.hook.last
        self.label.setText("Wrinkles: " + self.used.describe())
        self.label.setVisible(True)

    def _close(self) -> None:
        """Retire the hook's connection: a synthesis running now may still read through it, so it
        is closed after the next result (or at teardown)."""
        self.view.texture_hook = None
        if self._table is not None:
            self._retired.append(self._table)
            self._table = None

    def _close_retired(self) -> None:
        if not self.view.busy:
            for t in self._retired:
                t.close()
            self._retired.clear()

    def teardown(self) -> None:
        """The window is going (its workers were waited for)."""
        self.enabled = False
        self.view.texture_hook = None
        self.hook = None
        try:
            self.view.resultChanged.disconnect(self._on_result)
        except (RuntimeError, TypeError):
            pass
        self.label.setParent(None)
        self.label.deleteLater()
        self._close()
        for t in self._retired:
            t.close()
        self._retired.clear()
