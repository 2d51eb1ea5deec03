"""Undoable edits of a wrinkle table (QUndoCommand), for the wrinkle-patch browser.

Each edit is written to the table at once (``WrinkleTable.update`` / ``delete`` / ``restore``,
one SQLite transaction each), so a crash loses nothing.  The browser makes the first write
itself, before pushing the command (``done=True``), so a refused write (a read-only or damaged
file) is reported and never lands on the stack; undo and redo write again, and a write that
fails then is reported through ``browser.report_error`` and makes the command obsolete (the
stack drops it, the table keeps what it had).

The commands live on the browser's own QUndoStack, not the controller's: the table is its own
document, saved at every edit, while the controller's stack belongs to the photo (it is
cleared when another photo opens and its clean state decides the "unsaved project" question,
which a table edit must not touch).
"""

from __future__ import annotations

from PySide6.QtGui import QUndoCommand

from faceedit.errors import FaceEditError


def _describe(fields: dict) -> str:
    if set(fields) == {"included"}:
        return "Include" if fields["included"] else "Exclude"
    if set(fields) == {"flag"}:
        return f"Flag {fields['flag']!r}" if fields["flag"] else "Clear flag"
    if set(fields) == {"tag"}:
        return f"Tag {fields['tag']!r}" if fields["tag"] else "Clear tag"
    if set(fields) == {"note"}:
        return "Note"
    if set(fields) == {"expression"}:
        return f"Re-tag as {fields['expression']}"
    return "Edit " + ", ".join(sorted(fields))


def _rows_text(ids) -> str:
    return f"row {ids[0]}" if len(ids) == 1 else f"{len(ids)} rows"


class UpdateRowsCommand(QUndoCommand):
    """Set curator ``fields`` (included, flag, tag, note, expression) on rows ``ids``; ``old``
    {id: old values} as ``WrinkleTable.update`` returned them (``done``: already written)."""

    def __init__(self, browser, ids, fields: dict, old: dict[int, dict], done: bool = True) -> None:
        ids = [int(i) for i in ids]
        super().__init__(f"{_describe(fields)} ({_rows_text(ids)})")
        self.browser = browser
        self.table = browser.table
        self.ids = ids
        self.fields = dict(fields)
        self.old = {int(k): dict(v) for k, v in old.items()}
        self._skip = done

    def redo(self) -> None:
        if self._skip:
            self._skip = False
            return
        try:
            for i in self.ids:
                self.old[i] = self.table.update(i, **self.fields)
        except FaceEditError as exc:
            self.setObsolete(True)
            self.browser.report_error(exc, "redo the table edit")
        self.browser.rows_changed(self.ids)

    def undo(self) -> None:
        try:
            for i in reversed(self.ids):
                if self.old.get(i):
                    self.table.update(i, **self.old[i])
        except FaceEditError as exc:
            self.setObsolete(True)
            self.browser.report_error(exc, "undo the table edit")
        self.browser.rows_changed(self.ids)


class DeleteRowsCommand(QUndoCommand):
    """Delete rows; ``snapshots`` the ``RowSnapshot`` of each (``done``: already deleted).  Undo
    restores them with their ids, patches and features."""

    def __init__(self, browser, ids, snapshots: list, done: bool = True) -> None:
        ids = [int(i) for i in ids]
        super().__init__(f"Delete {_rows_text(ids)}")
        self.browser = browser
        self.table = browser.table
        self.ids = ids
        self.snapshots = list(snapshots)
        self._skip = done

    def redo(self) -> None:
        if self._skip:
            self._skip = False
            return
        snapshots = []
        try:
            for i in self.ids:
                snapshots.append(self.table.delete(i))
        except FaceEditError as exc:  # put back what this pass deleted: the table stays as it was
            for snap in reversed(snapshots):
                try:
                    self.table.restore(snap)
                except FaceEditError:
                    break
            self.setObsolete(True)
            self.browser.report_error(exc, "redo the delete")
        else:
            self.snapshots = snapshots
        self.browser.rows_removed_or_restored()

    def undo(self) -> None:
        try:
            for snap in reversed(self.snapshots):
                self.table.restore(snap)
        except FaceEditError as exc:
            self.setObsolete(True)
            self.browser.report_error(exc, "undo the delete")
        self.browser.rows_removed_or_restored()
