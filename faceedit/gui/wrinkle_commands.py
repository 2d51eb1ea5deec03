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


def update_all(table, ids, fields: dict) -> dict[int, dict]:
    """Write ``fields`` to every row of ``ids`` -> {id: old values}.  When a write is refused the
    rows already written are put back and the TableError is raised: all or nothing."""
    old: dict[int, dict] = {}
    try:
        for i in ids:
            old[int(i)] = table.update(int(i), **fields)
    except FaceEditError:
        for i, values in reversed(list(old.items())):
            try:
                table.update(i, **values)
            except FaceEditError:
                break
        raise
    return old


def delete_all(table, ids) -> list:
    """Delete every row of ``ids`` -> their RowSnapshots; all or nothing as :func:`update_all`."""
    snapshots = []
    try:
        for i in ids:
            snapshots.append(table.delete(int(i)))
    except FaceEditError:
        for snap in reversed(snapshots):
            try:
                table.restore(snap)
            except FaceEditError:
                break
        raise
    return snapshots


class _TableCommand(QUndoCommand):
    """An edit of rows ``ids`` of ``browser.table`` whose first write the browser made (``done``):
    the first redo (QUndoStack.push calls it) writes nothing."""

    def __init__(self, browser, ids, text: str, done: bool) -> None:
        super().__init__(text)
        self.browser = browser
        self.table = browser.table
        self.ids = [int(i) for i in ids]
        self._skip = done

    def redo(self) -> None:
        if self._skip:
            self._skip = False
            return
        self.write()

    def write(self) -> None:
        raise NotImplementedError

    def failed(self, exc: FaceEditError, action: str) -> None:
        """A write of undo/redo was refused: report it; the stack drops the command."""
        self.setObsolete(True)
        self.browser.report_error(exc, action)


class UpdateRowsCommand(_TableCommand):
    """Set curator ``fields`` (included, flag, tag, note, expression) on rows ``ids``; ``old``
    {id: old values} as ``WrinkleTable.update`` returned them (``done``: already written)."""

    def __init__(self, browser, ids, fields: dict, old: dict[int, dict], done: bool = True) -> None:
        ids = [int(i) for i in ids]
        super().__init__(browser, ids, f"{_describe(fields)} ({_rows_text(ids)})", done)
        self.fields = dict(fields)
        self.old = {int(k): dict(v) for k, v in old.items()}

    def write(self) -> None:
        try:
            self.old = update_all(self.table, self.ids, self.fields)
        except FaceEditError as exc:
            self.failed(exc, "redo the table edit")
        self.browser.rows_changed(self.ids)

    def undo(self) -> None:
        try:
            for i in reversed(self.ids):
                if self.old.get(i):
                    self.table.update(i, **self.old[i])
        except FaceEditError as exc:
            self.failed(exc, "undo the table edit")
        self.browser.rows_changed(self.ids)


class DeleteRowsCommand(_TableCommand):
    """Delete rows; ``snapshots`` the ``RowSnapshot`` of each (``done``: already deleted).  Undo
    restores them with their ids, patches and features."""

    def __init__(self, browser, ids, snapshots: list, done: bool = True) -> None:
        ids = [int(i) for i in ids]
        super().__init__(browser, ids, f"Delete {_rows_text(ids)}", done)
        self.snapshots = list(snapshots)

    def write(self) -> None:
        try:
            self.snapshots = delete_all(self.table, self.ids)
        except FaceEditError as exc:
            self.failed(exc, "redo the delete")
        self.browser.rows_removed_or_restored()

    def undo(self) -> None:
        try:
            for snap in reversed(self.snapshots):
                self.table.restore(snap)
        except FaceEditError as exc:
            self.failed(exc, "undo the delete")
        self.browser.rows_removed_or_restored()
