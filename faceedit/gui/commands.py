"""Undoable edits of the :class:`~faceedit.session.Session` (QUndoCommand).

Each command changes the session through its methods and tells the controller that the fit
inputs changed (``controller.inputs_changed()``), which reuses a cached fit when the inputs
were fitted before (so undo restores the earlier fit exactly) or starts a refit.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtGui import QUndoCommand

WEIGHT_COMMAND_ID = 1001
EXPRESSION_COMMAND_ID = 1002


class MoveLandmarksCommand(QUndoCommand):
    """Move landmarks ``indices`` (k,) from ``old`` (k,2) px to ``new`` (k,2) px."""

    def __init__(self, controller, indices, old, new, text: str | None = None) -> None:
        idx = [int(i) for i in np.atleast_1d(indices)]
        super().__init__(text or (f"Move landmark {idx[0]}" if len(idx) == 1 else f"Move {len(idx)} landmarks"))
        self.controller = controller
        self.indices = np.array(idx, np.int64)
        self.old = np.array(old, np.float64).reshape(-1, 2)
        self.new = np.array(new, np.float64).reshape(-1, 2)

    def _apply(self, values: np.ndarray) -> None:
        s = self.controller.session
        lm = s.landmarks.copy()
        lm[self.indices] = values
        s.set_landmarks(lm, tuple(self.indices.tolist()))
        self.controller.inputs_changed()

    def redo(self) -> None:
        self._apply(self.new)

    def undo(self) -> None:
        self._apply(self.old)


class SetLocksCommand(QUndoCommand):
    """Replace the lock flags (68,) bool."""

    def __init__(self, controller, old, new, text: str = "Lock landmarks") -> None:
        super().__init__(text)
        self.controller = controller
        self.old = np.array(old, bool)
        self.new = np.array(new, bool)

    def redo(self) -> None:
        self.controller.session.set_locked(self.new)

    def undo(self) -> None:
        self.controller.session.set_locked(self.old)


class SetWeightCommand(QUndoCommand):
    """Set one expression slider; consecutive changes of the same slider merge into one command
    until :meth:`close` (the slider was released)."""

    def __init__(self, controller, name: str, old: float | None, new: float | None) -> None:
        super().__init__(f"Set {name}")
        self.controller = controller
        self.name = name
        self.old = old
        self.new = new
        self.closed = False

    def id(self) -> int:
        return WEIGHT_COMMAND_ID

    def mergeWith(self, other) -> bool:
        if self.closed or not isinstance(other, SetWeightCommand) or other.name != self.name:
            return False
        self.new = other.new
        return True

    def close(self) -> None:
        self.closed = True

    def redo(self) -> None:
        self.controller.session.set_weight(self.name, self.new)

    def undo(self) -> None:
        self.controller.session.set_weight(self.name, self.old)


class SetExpressionCommand(QUndoCommand):
    """Replace the whole expression edit: the slider overrides {name: w} and where they came from
    (``Session.expression_source``: a preset and its intensity, a transfer, a neutralization).
    ``merge``: a key (e.g. "intensity"); consecutive commands with the same key merge into one
    undo step until :meth:`close` (the intensity slider was released)."""

    def __init__(self, controller, old: tuple, new: tuple, text: str, merge: str | None = None) -> None:
        super().__init__(text)
        self.controller = controller
        self.old = (dict(old[0]), old[1])
        self.new = (dict(new[0]), new[1])
        self.merge = merge
        self.closed = False

    def id(self) -> int:
        return EXPRESSION_COMMAND_ID if self.merge else -1

    def mergeWith(self, other) -> bool:
        if self.closed or not isinstance(other, SetExpressionCommand) or other.merge != self.merge:
            return False
        self.new = other.new
        return True

    def close(self) -> None:
        self.closed = True

    def redo(self) -> None:
        self.controller.session.set_expression_state(*self.new)

    def undo(self) -> None:
        self.controller.session.set_expression_state(*self.old)


class SetMethodCommand(QUndoCommand):
    """Switch the fit method (adaptive / fixed / candidates)."""

    def __init__(self, controller, old: str, new: str) -> None:
        super().__init__(f"Fit method {new}")
        self.controller = controller
        self.old = old
        self.new = new

    def redo(self) -> None:
        self.controller.session.set_method(self.new)
        self.controller.inputs_changed()

    def undo(self) -> None:
        self.controller.session.set_method(self.old)
        self.controller.inputs_changed()


class ChooseFaceCommand(QUndoCommand):
    """Edit another detected face: its landmarks (the predictor's, in that face's box) replace the
    current ones, locks are cleared; undo gives back the previous face with its edits."""

    def __init__(self, controller, new_index: int, text: str | None = None) -> None:
        super().__init__(text or f"Fit face {int(new_index) + 1}")
        s = controller.session
        self.controller = controller
        self.old = (s.face_index, s.detected.copy(), s.landmarks.copy(), s.locked.copy())
        det = s.faces[int(new_index)].landmarks
        self.new = (int(new_index), det.copy(), det.copy(), np.zeros_like(s.locked))

    def _apply(self, state) -> None:
        self.controller.session.set_face_state(*state)
        self.controller.inputs_changed()

    def redo(self) -> None:
        self._apply(self.new)

    def undo(self) -> None:
        self._apply(self.old)
