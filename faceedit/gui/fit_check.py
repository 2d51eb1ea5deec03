"""The "Landmark check" panel (issue 11): which detector found the face and whether the
landmarks are unreliable at the fitted pose (:func:`faceedit.fit.reliability.assess_landmarks`),
shown as "landmarks unreliable at this pose: check the jaw line" with its reasons, instead of a
confident wrong fit.  Registered through ``gui/panels.register_panel``; reads the controller's
``last_detection`` (set when a detection lands) and the session's fit, changes nothing."""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

from faceedit.fit.reliability import assess_landmarks
from faceedit.gui.panels import PanelSpec, register_panel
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
        det = getattr(self.controller, "last_detection", None)
        if s.fit is None:
            return
        if det is not None and s.detected is not None and det.landmarks.shape == s.detected.shape \
                and (det.landmarks == s.detected).all():
            text = det.summary()
            self.source.setText(text[:1].upper() + text[1:])
            self.check = assess_landmarks(s.fit, det.detector)
        else:  # pins, a landmark file, a project: the predictor-specific check does not apply
            self.source.setText("Landmarks not from the detector (pins, a file or a project)")
            self.check = None
        self.warning.setText(self.check.message if self.check is not None and self.check.unreliable else "")


register_panel(PanelSpec("fit-check", "Landmark check", FitCheckPanel, Qt.RightDockWidgetArea, True, 25))
