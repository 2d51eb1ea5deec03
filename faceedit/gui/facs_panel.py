"""The FACS panel: one slider per expression shape of the model, grouped by face region and
labelled with its FACS action unit (``faceedit.model.facs``), a filter box, a reset button and
the fit-method switch.  The rows form one grid (label, AU, slider, value columns, the same
column widths in every region), and each slider's tooltip says what its action unit does.

Sliders report through signals; :meth:`FacsPanel.show_weights` moves them without reporting
(so undo/redo and new fits update the panel without creating edits).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QGridLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QScrollArea,
    QSlider,
    QVBoxLayout,
    QWidget,
)

from faceedit.gui.panels import PanelSpec, register_panel
from faceedit.session import METHODS

STEPS = 1000  # slider resolution: weight = value / STEPS

_PREFIX_REGIONS = (("brow", "Brows"), ("eye", "Eyes"), ("cheek", "Cheeks"), ("nose", "Nose"),
                   ("mouth", "Mouth"), ("jaw", "Jaw"))


@dataclass(frozen=True)
class SliderSpec:
    """One slider: model shape ``name``, display ``label``, ``au`` e.g. "AU12 Lip corner puller"
    (None when the table names none), ``region`` label, ``description`` e.g. "AU12 lip corner
    puller: smile" (what moving it does)."""

    name: str
    label: str
    au: str | None
    region: str
    description: str = ""

    @property
    def au_code(self) -> str:
        """e.g. "AU12" ("" without an AU)."""
        return self.au.split()[0] if self.au else ""

    @property
    def tooltip(self) -> str:
        what = self.description or f"{self.label} (no FACS action unit is listed for this ICT shape)"
        return f"{what}\nShape {self.name}: 0 = neutral, 1 = full."


def slider_specs(expression_names: tuple[str, ...]) -> list[SliderSpec]:
    """Sliders for every shape of the model, in region order (FACS table; names the table does not
    know go to an "Other" group, and without a table the shapes are grouped by name prefix)."""
    names = list(expression_names)
    specs: list[SliderSpec] = []
    try:
        from faceedit.model.facs import load_facs

        table = load_facs()
        for region in table.regions:
            for shape in region.shapes:
                if shape.name in names:
                    desc = shape.au.description if shape.au else ""
                    if desc and shape.side:
                        desc += f" ({shape.side} side of the face)"
                    specs.append(SliderSpec(shape.name, shape.label, shape.au_label, region.label, desc))
    except Exception:  # noqa: BLE001 - no (valid) table: group by name prefix below
        specs = []
    known = {s.name for s in specs}
    for name in names:
        if name in known:
            continue
        region = next((label for p, label in _PREFIX_REGIONS if name.lower().startswith(p)), "Other")
        specs.append(SliderSpec(name, name, None, region))
    if not known:  # prefix grouping: keep regions together in the prefix order
        order = {label: k for k, (_, label) in enumerate(_PREFIX_REGIONS)}
        specs.sort(key=lambda s: (order.get(s.region, 99), names.index(s.name)))
    return specs


class WeightSlider:
    """The widgets of one shape's row in its region's grid: ``label``, ``au`` (code), ``slider``,
    ``value`` and ``mark`` ("•" when the user set it)."""

    def __init__(self, spec: SliderSpec, grid: QGridLayout, row: int) -> None:
        self.spec = spec
        self.label = QLabel(spec.label)
        self.label.setObjectName(f"slider-label-{spec.name}")
        self.au = QLabel(spec.au_code)
        self.au.setObjectName(f"slider-au-{spec.name}")
        self.slider = QSlider(Qt.Horizontal)
        self.slider.setObjectName(f"slider-{spec.name}")
        self.slider.setRange(0, STEPS)
        self.slider.setSingleStep(10)
        self.slider.setPageStep(100)
        self.slider.setMinimumWidth(60)
        self.value = QLabel("0.00")
        self.value.setAlignment(Qt.AlignRight | Qt.AlignVCenter)
        self.mark = QLabel("")
        self.mark.setToolTip("set by you (Reset gives it back to the fit)")
        for w in (self.label, self.au, self.slider, self.value):
            w.setToolTip(spec.tooltip)
        self.widgets = (self.label, self.au, self.slider, self.value, self.mark)
        for col, w in enumerate(self.widgets):
            grid.addWidget(w, row, col, Qt.AlignVCenter)

    def matches(self, text: str) -> bool:
        t = text.strip().lower()
        return not t or any(t in s.lower() for s in (self.spec.name, self.spec.label, self.spec.au or "",
                                                     self.spec.region, self.spec.description))

    def setVisible(self, on: bool) -> None:  # noqa: N802 - the QWidget spelling, for the callers
        for w in self.widgets:
            w.setVisible(on)

    def isHidden(self) -> bool:  # noqa: N802
        return self.slider.isHidden()

    def show_value(self, w: float, overridden: bool) -> None:
        self.slider.blockSignals(True)
        self.slider.setValue(int(round(float(np.clip(w, 0, 1)) * STEPS)))
        self.slider.blockSignals(False)
        self.value.setText(f"{w:.2f}")
        self.mark.setText("•" if overridden else "")


class FacsPanel(QWidget):
    """Signals: ``weightChanged(name, value)`` while a slider moves, ``weightReleased(name)`` when
    it is let go, ``resetRequested()``, ``methodChanged(method)``."""

    weightChanged = Signal(str, float)
    weightReleased = Signal(str)
    resetRequested = Signal()
    methodChanged = Signal(str)

    def __init__(self, expression_names: tuple[str, ...], parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setObjectName("facs-panel")
        outer = QVBoxLayout(self)
        outer.setContentsMargins(4, 4, 4, 4)
        form = QFormLayout()
        self.method_box = QComboBox()
        self.method_box.setObjectName("method-box")
        for m in METHODS:
            self.method_box.addItem(m)
        self.method_box.setToolTip("adaptive: contour landmarks follow the silhouette (Hong et al. 2020); "
                                   "fixed: fixed landmark vertices; candidates: nearest jawline candidate")
        self.method_box.currentTextChanged.connect(self._method_chosen)
        form.addRow("Fit method", self.method_box)
        self.method_box.setMinimumWidth(120)
        outer.addLayout(form)
        top = QHBoxLayout()
        self.filter = QLineEdit()
        self.filter.setObjectName("facs-filter")
        self.filter.setPlaceholderText("Filter (name, AU, region)…")
        self.filter.setClearButtonEnabled(True)
        self.filter.textChanged.connect(self.apply_filter)
        self.reset_button = QPushButton("Reset")
        self.reset_button.setObjectName("facs-reset")
        self.reset_button.setToolTip("Give every slider back to the fitted expression")
        self.reset_button.clicked.connect(self.resetRequested)
        top.addWidget(self.filter, 1)
        top.addWidget(self.reset_button)
        outer.addLayout(top)
        self.scroll = QScrollArea()
        self.scroll.setWidgetResizable(True)
        self.scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        body = QWidget()
        self.body_layout = QVBoxLayout(body)
        self.body_layout.setContentsMargins(0, 0, 0, 0)
        self.scroll.setWidget(body)
        outer.addWidget(self.scroll, 1)
        self.sliders: dict[str, WeightSlider] = {}
        self.groups: dict[str, QGroupBox] = {}
        self._rows: dict[str, list[WeightSlider]] = {}
        specs = slider_specs(tuple(expression_names))
        fm = body.fontMetrics()
        # one set of column widths for every region, so all sliders line up
        widths = (max((fm.horizontalAdvance(sp.label) for sp in specs), default=40) + 4,
                  max((fm.horizontalAdvance(sp.au_code) for sp in specs), default=0) + 4,
                  0, fm.horizontalAdvance("0.00") + 6, fm.horizontalAdvance("•") + 4)
        for spec in specs:
            box = self.groups.get(spec.region)
            if box is None:
                box = QGroupBox(spec.region)
                box.setObjectName(f"region-{spec.region}")
                grid = QGridLayout(box)
                grid.setContentsMargins(4, 2, 4, 2)
                grid.setHorizontalSpacing(6)
                grid.setVerticalSpacing(2)
                for col, w in enumerate(widths):
                    grid.setColumnMinimumWidth(col, w)
                    grid.setColumnStretch(col, 1 if col == 2 else 0)
                self.groups[spec.region] = box
                self._rows[spec.region] = []
                self.body_layout.addWidget(box)
            rows = self._rows[spec.region]
            row = WeightSlider(spec, box.layout(), len(rows))
            rows.append(row)
            self.sliders[spec.name] = row
            row.slider.valueChanged.connect(lambda v, n=spec.name: self._moved(n, v))
            row.slider.sliderReleased.connect(lambda n=spec.name: self.weightReleased.emit(n))
        self.body_layout.addStretch(1)
        self.set_enabled(False)

    def _moved(self, name: str, value: int) -> None:
        w = value / STEPS
        self.sliders[name].value.setText(f"{w:.2f}")
        self.weightChanged.emit(name, w)

    def _method_chosen(self, method: str) -> None:
        if method:
            self.methodChanged.emit(method)

    def apply_filter(self, text: str) -> None:
        """Show only sliders whose name, label, AU or region contains ``text``."""
        for box in self.groups.values():
            any_shown = False
            for row in self._rows[box.title()]:
                ok = row.matches(text)
                row.setVisible(ok)
                any_shown |= ok
            box.setVisible(any_shown)

    def show_weights(self, names: tuple[str, ...], weights: np.ndarray, overrides: dict) -> None:
        """Move the sliders ``names`` to ``weights`` without emitting anything."""
        for n, w in zip(names, np.asarray(weights, np.float64)):
            row = self.sliders.get(n)
            if row is not None:
                row.show_value(float(w), n in overrides)

    def show_method(self, method: str) -> None:
        self.method_box.blockSignals(True)
        self.method_box.setCurrentText(method)
        self.method_box.blockSignals(False)

    def set_enabled(self, on: bool) -> None:
        self.scroll.setEnabled(on)
        self.reset_button.setEnabled(on)


def _make_facs_panel(window) -> FacsPanel:
    """The window's FACS dock, wired to its controller (``window.facs_panel``)."""
    panel = FacsPanel(window.model.expression_names)
    ctrl = window.controller
    panel.weightChanged.connect(ctrl.set_weight)
    panel.weightReleased.connect(lambda name: ctrl.end_weight_drag())
    panel.resetRequested.connect(ctrl.reset_weights)
    panel.methodChanged.connect(ctrl.set_method)
    window.facs_panel = panel
    return panel


register_panel(PanelSpec("facs", "Expression (FACS)", _make_facs_panel, Qt.RightDockWidgetArea, True, 10))
