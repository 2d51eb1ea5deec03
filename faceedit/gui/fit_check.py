"""The "Landmark check" panel (issue 11): which detector found the face and whether the
landmarks are unreliable at the fitted pose (:func:`faceedit.fit.reliability.assess_landmarks`),
shown as "landmarks unreliable at this pose: check the jaw line" with its reasons, instead of a
confident wrong fit.  Registered through ``gui/panels.register_panel``; reads the session's chosen face
(``session.faces[session.face_index]``, its ``detector``) and fit, changes nothing."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from faceedit.fit.reliability import assess_landmarks
from faceedit.gui.panels import PanelSpec, register_panel
from faceedit.landmarks.detect import detection_summary
from faceedit.session import FIT, IMAGE


class FitCheckPanel(QWidget):
    """``source``: how the landmarks were found; ``warning``: the reliability message (empty when fine)."""

    def __init__(self, window) -> None:
        super().__init__()
        self.setObjectName("fit-check")
        self.controller = window.controller
        lay = QVBoxLayout(self)
        self.source = QLabel("–")
        self.source.setWordWrap(True)
        self.warning = QLabel("")
        self.warning.setObjectName("fit-check-warning")
        self.warning.setWordWrap(True)
        self.warning.setStyleSheet("color: #e05a00; font-weight: bold")
        for lab in (self.source, self.warning):
            lab.setTextInteractionFlags(Qt.TextSelectableByMouse)
            lay.addWidget(lab)
        lay.addStretch(1)
        self.check = None
        session = self.controller.session
        session.changed.connect(self._on_session)
        window.teardown_hooks.append(lambda: session.changed.disconnect(self._on_session))

    def _on_session(self, kind, detail) -> None:
        if kind == IMAGE:
            self.source.setText("–")
            self.warning.setText("")
            self.check = None
        elif kind == FIT:
            self.update_check()

    def update_check(self) -> None:
        s = self.controller.session
        if s.fit is None:
            return
        faces, k = getattr(s, "faces", ()), getattr(s, "face_index", None)
        det = faces[k] if k is not None and 0 <= k < len(faces) else None
        if det is not None and s.detected is not None and np.array_equal(det.landmarks, s.detected):
            text = detection_summary(det)
            self.source.setText(text[:1].upper() + text[1:])
            self.check = assess_landmarks(s.fit, det.detector)
        else:  # pins, a landmark file, a project: the predictor-specific check does not apply
            self.source.setText("Landmarks not from the detector (pins, a file or a project)")
            self.check = None
        self.warning.setText(self.check.message if self.check is not None and self.check.unreliable else "")


register_panel(PanelSpec("fit-check", "Landmark check", FitCheckPanel, Qt.RightDockWidgetArea, True, 25))
