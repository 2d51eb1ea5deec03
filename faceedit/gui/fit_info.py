"""The Fit dock: a summary of the current fit (method, energy, residuals, pose, scale, rounds,
time), updated when the session's fit changes."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QFormLayout, QLabel, QWidget

from faceedit.gui.panels import PanelSpec, register_panel
from faceedit.session import FIT


class FitInfoPanel(QWidget):
    """A summary of the current fit (method, energy, residuals, pose, timing)."""

    def __init__(self, window) -> None:
        super().__init__()
        self.setObjectName("fit-info")
        form = QFormLayout(self)
        self.fields = {}
        for key, text in (("method", "Method"), ("energy", "Energy"), ("residual", "Mean residual"),
                          ("pose", "Yaw / pitch / roll"), ("scale", "Scale"), ("rounds", "Rounds"),
                          ("time", "Fit time")):
            lab = QLabel("–")
            lab.setTextInteractionFlags(Qt.TextSelectableByMouse)
            form.addRow(text, lab)
            self.fields[key] = lab
        self.session = window.controller.session
        self.session.changed.connect(self._on_session)
        window.teardown_hooks.append(lambda: self.session.changed.disconnect(self._on_session))

    def _on_session(self, kind, detail) -> None:
        if kind == FIT:
            self.show_fit(self.session.fit)

    def show_fit(self, fit) -> None:
        if fit is None:
            for lab in self.fields.values():
                lab.setText("–")
            return
        p = fit.pose
        self.fields["method"].setText(fit.method)
        self.fields["energy"].setText(f"{fit.energy:.4g}")
        self.fields["residual"].setText(f"{float(np.mean(fit.residuals)):.2f} px (max {float(np.max(fit.residuals)):.1f})")
        self.fields["pose"].setText(f"{p.yaw:.1f}° / {p.pitch:.1f}° / {p.roll:.1f}°")
        self.fields["scale"].setText(f"{p.scale:.2f} px/cm")
        self.fields["rounds"].setText(str(max(0, len(fit.rounds) - 1)))
        self.fields["time"].setText(f"{fit.fit_ms:.0f} ms")


register_panel(PanelSpec("fit", "Fit", FitInfoPanel, Qt.RightDockWidgetArea, True, 20))
