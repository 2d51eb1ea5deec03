"""The expression dock: the presets (built-in and the user's), their intensity and the mix of two,
"Save Current as Preset…", "Delete", "Transfer from…" (another photo or project) and "Neutralize".

Every change of the face is one undoable step through ``EditorController.set_expression`` (the
slider overrides and ``Session.expression_source`` together; an intensity or mix drag is one step
until the slider is released).  Presets on disk (``faceedit.expression.presets``) are files, not
document edits: saving and deleting one is not undone (deleting asks first, through the window's
dialogs object).  A transfer reads and fits the other photo or project off the UI thread
(``gui/workers.py``) with progress and a Cancel button, then applies its weights as one step.
The dock observes the session (undo, a loaded project) and never changes it itself.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QFont
from PySide6.QtWidgets import (
    QComboBox,
    QFileDialog,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QProgressBar,
    QPushButton,
    QSlider,
    QVBoxLayout,
    QWidget,
)

from faceedit.errors import Cancelled
from faceedit.gui.panels import PanelSpec, register_panel
from faceedit.gui.workers import Task
from faceedit.session import EXPRESSION, FIT, IMAGE, PROJECT_SUFFIX

INTENSITY_MAX = 1.5   # the intensity slider's top (weights are clipped to [0, 1] after scaling)
SLIDER_STEPS = 100    # slider positions per 1.0 of intensity / mix amount


def preset_overrides(base: dict[str, float], intensity: float, names) -> dict[str, float]:
    """The slider overrides of a preset: ``scale(base, intensity)`` over every one of the model's
    ``names`` (shapes the preset does not name are 0, so the fitted expression does not show
    through).  ExpressionError when ``base`` names a shape the model lacks."""
    from faceedit.expression.presets import scale, weights_dict, weights_vector

    return weights_dict(weights_vector(scale(base, intensity), names), names)


def preset_base(a, b=None, amount: float = 0.0) -> dict[str, float]:
    """The unscaled weights of preset ``a`` mixed with preset ``b`` by ``amount`` in [0, 1] (no ``b``: a's)."""
    from faceedit.expression.presets import mix

    return dict(a.weights) if b is None or amount <= 0.0 else mix(a.weights, b.weights, amount)


def fit_for_transfer(path: Path, model, report, should_cancel):
    """The fit whose expression a transfer takes (off the UI thread): a project's saved fit (or a fit
    of its landmarks), or a photo detected and fitted -> (FitResult, "photo" | "project").  Raises
    FaceEditError subclasses naming the file (no face, not a project, ...), Cancelled."""
    from faceedit.fit import fit_face

    path = Path(path)
    if path.suffix.lower() == PROJECT_SUFFIX:
        from faceedit.session import load_project

        report(f"Reading the project {path.name}…", -1.0)
        other, _info = load_project(path, model.expression_names)
        if other.fit is not None:
            return other.fit, "project"
        if other.landmarks is None:
            from faceedit.errors import ProjectFileError

            raise ProjectFileError(f"The project {path} has no landmarks and no fit: open it, let it fit, save it, "
                                   "and transfer from it again (or transfer from its photo).")
        landmarks, method = other.landmarks, other.method
        kind = "project"
    else:
        from faceedit.landmarks.photo import read_photo_landmarks

        report(f"Finding the face in {path.name}…", -1.0)
        landmarks, method, kind = read_photo_landmarks(path, None, None).landmarks, "adaptive", "photo"
    if should_cancel():
        raise Cancelled("transfer cancelled")
    report(f"Fitting {path.name}…", -1.0)
    return fit_face(model, landmarks, method, should_cancel=should_cancel), kind


class ExpressionDock(QWidget):
    """The dock (see the module docstring).  ``user_dir``: the user preset folder (None: the data
    folder's, ``presets.user_preset_dir()``).  ``transferred(source path)`` fires when a transfer's
    weights were applied; ``presetsChanged()`` after a preset was saved or deleted."""

    transferred = Signal(object)
    presetsChanged = Signal()

    def __init__(self, window, user_dir: Path | None = None) -> None:
        super().__init__()
        self.setObjectName("expression-dock")
        self.window_ = window
        self.controller = window.controller
        self.session = self.controller.session
        self.names = tuple(window.model.expression_names)
        self.user_dir = user_dir
        self.presets: dict[str, object] = {}
        self._task: Task | None = None
        lay = QVBoxLayout(self)
        lay.setContentsMargins(4, 4, 4, 4)
        self.list = QListWidget()
        self.list.setObjectName("preset-list")
        self.list.setToolTip("Double-click a preset to apply it (one undo step)")
        self.list.itemDoubleClicked.connect(lambda _item: self.apply_selected())
        self.list.currentItemChanged.connect(lambda *_: self._update_buttons())
        lay.addWidget(self.list, 1)
        row = QHBoxLayout()
        self.apply_button = self._button("preset-apply", "Apply", self.apply_selected, "Apply the selected preset")
        self.save_button = self._button("preset-save", "Save Current…", self.save_current_dialog,
                                        "Save the expression shown now as one of your presets")
        self.delete_button = self._button("preset-delete", "Delete", self.delete_selected,
                                          "Delete the selected preset of yours (built-in presets stay)")
        for b in (self.apply_button, self.save_button, self.delete_button):
            row.addWidget(b)
        lay.addLayout(row)
        grid = QGridLayout()
        self.intensity = self._slider("preset-intensity", int(INTENSITY_MAX * SLIDER_STEPS), SLIDER_STEPS)
        self.intensity_value = QLabel("100%")
        grid.addWidget(QLabel("Intensity"), 0, 0)
        grid.addWidget(self.intensity, 0, 1)
        grid.addWidget(self.intensity_value, 0, 2)
        self.mix_box = QComboBox()
        self.mix_box.setObjectName("preset-mix")
        self.mix_box.setToolTip("Mix a second preset into the applied one")
        self.mix_amount = self._slider("preset-mix-amount", SLIDER_STEPS, 0)
        self.mix_value = QLabel("0%")
        grid.addWidget(QLabel("Mix with"), 1, 0)
        grid.addWidget(self.mix_box, 1, 1, 1, 2)
        grid.addWidget(self.mix_amount, 2, 1)
        grid.addWidget(self.mix_value, 2, 2)
        lay.addLayout(grid)
        row = QHBoxLayout()
        self.transfer_button = self._button("expression-transfer", "Transfer from…", self.transfer_dialog,
                                            "Take the expression of another photo or project (it is fitted first)")
        self.neutral_button = self._button("expression-neutralize", "Neutralize", self.neutralize,
                                           "All expression weights to zero (the person's own neutral face)")
        row.addWidget(self.transfer_button)
        row.addWidget(self.neutral_button)
        lay.addLayout(row)
        row = QHBoxLayout()
        self.progress = QProgressBar()
        self.progress.setObjectName("transfer-progress")
        self.progress.setRange(0, 0)
        self.cancel_button = self._button("transfer-cancel", "Cancel", self.cancel_transfer, "Stop the transfer")
        row.addWidget(self.progress, 1)
        row.addWidget(self.cancel_button)
        lay.addLayout(row)
        self.status = QLabel("")
        self.status.setObjectName("expression-status")
        self.status.setWordWrap(True)
        lay.addWidget(self.status)
        self._set_busy(False)
        self.intensity.valueChanged.connect(lambda v: self._slid())
        self.mix_amount.valueChanged.connect(lambda v: self._slid())
        self.mix_box.currentIndexChanged.connect(lambda _i: self._slid(closed=True))
        for s in (self.intensity, self.mix_amount):
            s.sliderReleased.connect(self.controller.end_weight_drag)
        self.session.changed.connect(self._on_session)
        window.teardown_hooks.append(self._teardown)
        self.refresh_presets()
        self._show_source()

    def _button(self, name, text, slot, tip) -> QPushButton:
        b = QPushButton(text)
        b.setObjectName(name)
        b.setToolTip(tip)
        b.clicked.connect(lambda *_: slot())
        return b

    def _slider(self, name, top, value) -> QSlider:
        s = QSlider(Qt.Horizontal)
        s.setObjectName(name)
        s.setRange(0, top)
        s.setValue(value)
        s.setPageStep(10)
        return s

    def _teardown(self) -> None:
        self.session.changed.disconnect(self._on_session)
        if self._task is not None:
            self._task.cancel()

    # -- the preset list ---------------------------------------------------------------------
    def refresh_presets(self) -> None:
        """Read the presets again (built-in, then the user's; damaged user files are said in the status)."""
        from faceedit.expression.presets import list_presets, user_preset_problems

        current = self.selected_name()
        presets = list_presets(self.user_dir)
        self.presets = {p.name: p for p in presets}
        self.list.blockSignals(True)
        self.mix_box.blockSignals(True)
        self.list.clear()
        self.mix_box.clear()
        self.mix_box.addItem("(none)", None)
        for p in presets:
            item = QListWidgetItem(p.name if p.builtin else f"{p.name}  (yours)")
            item.setData(Qt.UserRole, p.name)
            item.setToolTip(p.description or p.name)
            if not p.builtin:
                f = QFont(item.font())
                f.setItalic(True)
                item.setFont(f)
            self.list.addItem(item)
            self.mix_box.addItem(p.name, p.name)
        self.list.blockSignals(False)
        self.mix_box.blockSignals(False)
        if current is not None:
            self.select(current)
        problems = user_preset_problems(self.user_dir)
        if problems:
            self.status.setText("Some presets could not be read: " + "; ".join(problems))
        self._show_source()

    def selected_name(self) -> str | None:
        item = self.list.currentItem()
        return None if item is None else item.data(Qt.UserRole)

    def select(self, name: str | None) -> None:
        for i in range(self.list.count()):
            if self.list.item(i).data(Qt.UserRole) == name:
                self.list.setCurrentRow(i)
                return
        self.list.setCurrentRow(-1)

    def _update_buttons(self) -> None:
        has_fit = self.session.fit is not None
        name = self.selected_name()
        preset = self.presets.get(name)
        idle = self._task is None
        self.apply_button.setEnabled(has_fit and preset is not None and idle)
        self.delete_button.setEnabled(preset is not None and not preset.builtin)
        self.save_button.setEnabled(has_fit)
        self.neutral_button.setEnabled(has_fit and idle)
        self.transfer_button.setEnabled(has_fit and idle)
        for w in (self.intensity, self.mix_box, self.mix_amount):
            w.setEnabled(has_fit and idle)

    # -- edits (each one undo step) ------------------------------------------------------------
    @property
    def intensity_value_f(self) -> float:
        return self.intensity.value() / SLIDER_STEPS

    def apply_preset(self, name: str, intensity: float | None = None, mix: str | None = None,
                     amount: float | None = None, merge: str | None = None) -> bool:
        """Apply preset ``name`` (at ``intensity``, default the slider's; mixed with preset ``mix`` by
        ``amount``) as one undo step.  Errors (unknown preset, a shape the model lacks) go to the
        window's dialogs; False then."""
        from faceedit.expression.presets import load_preset

        if self.session.fit is None:
            return False
        intensity = self.intensity_value_f if intensity is None else float(intensity)
        amount = self.mix_amount.value() / SLIDER_STEPS if amount is None else float(amount)
        try:
            a = self.presets.get(name) or load_preset(name, self.user_dir)
            b = None if mix is None else (self.presets.get(mix) or load_preset(mix, self.user_dir))
            base = preset_base(a, b, amount)
            overrides = preset_overrides(base, intensity, self.names)
        except Exception as exc:  # noqa: BLE001 - reported to the user
            self.window_.dialogs.exception(exc, f"apply the preset {name}")
            return False
        source = {"kind": "preset", "preset": a.name, "intensity": intensity, "mix": None if b is None else b.name,
                  "mix_amount": amount, "base": base}
        text = f"Preset {a.name}" + (f" + {b.name}" if b is not None and amount > 0 else "")
        self.controller.set_expression(overrides, source, text, merge)
        return True

    def apply_selected(self) -> bool:
        name = self.selected_name()
        return name is not None and self.apply_preset(name, mix=self.mix_box.currentData())

    def _slid(self, closed: bool = False) -> None:
        """The intensity or mix changed in the dock: re-apply the preset shown (one merged step per drag)."""
        self.intensity_value.setText(f"{self.intensity.value()}%")
        self.mix_value.setText(f"{self.mix_amount.value()}%")
        src = self.session.expression_source
        name = src["preset"] if src is not None and src.get("kind") == "preset" else self.selected_name()
        if name is None:
            return
        self.apply_preset(name, mix=self.mix_box.currentData(), merge=None if closed else "preset-sliders")

    def neutralize(self) -> None:
        """Every expression weight to zero (one undo step)."""
        from faceedit.expression.operations import neutral_weights
        from faceedit.expression.presets import weights_dict

        if self.session.fit is None:
            return
        self.controller.set_expression(weights_dict(neutral_weights(self.names), self.names), {"kind": "neutral"},
                                       "Neutralize expression")

    # -- presets on disk -----------------------------------------------------------------------
    def save_current_dialog(self) -> Path | None:
        """Ask for a name (through the dialogs object) and save the weights shown now as a user preset."""
        src = self.session.expression_source
        default = "my " + src["preset"] if src is not None and src.get("kind") == "preset" else "my expression"
        name = self.window_.dialogs.ask_text("Save expression preset", "Name of the new preset:", default)
        return None if not name else self.save_current(name.strip())

    def save_current(self, name: str) -> Path | None:
        """Save the expression shown (all K weights) as the user preset ``name`` -> its file, or None
        (the error, e.g. a built-in name, goes to the dialogs).  Asks before replacing one of yours."""
        from faceedit.expression.presets import save_user_preset, weights_dict

        existing = self.presets.get(name)
        if existing is not None and not existing.builtin and not self.window_.dialogs.question(
                "Replace preset", f"You already have a preset called {name!r}. Replace it?"):
            return None
        try:
            path = save_user_preset(name, weights_dict(self.session.expression(), self.names), self.user_dir,
                                    description="saved in the FaceEdit editor")
        except Exception as exc:  # noqa: BLE001 - reported
            self.window_.dialogs.exception(exc, f"save the preset {name!r}")
            return None
        self.refresh_presets()
        self.select(name)
        self.status.setText(f"Saved the preset {name!r} to {path}")
        self.presetsChanged.emit()
        return path

    def delete_selected(self) -> bool:
        """Delete the selected user preset after the dialogs object confirms (built-in ones stay)."""
        from faceedit.expression.presets import delete_user_preset

        name = self.selected_name()
        preset = self.presets.get(name)
        if preset is None or preset.builtin:
            return False
        if not self.window_.dialogs.question("Delete preset", f"Delete your preset {name!r} ({preset.path})? "
                                             "This cannot be undone."):
            return False
        try:
            delete_user_preset(name, self.user_dir)
        except Exception as exc:  # noqa: BLE001 - reported
            self.window_.dialogs.exception(exc, f"delete the preset {name!r}")
            return False
        self.refresh_presets()
        self.status.setText(f"Deleted the preset {name!r}")
        self.presetsChanged.emit()
        return True

    # -- transfer ---------------------------------------------------------------------------------
    def transfer_dialog(self) -> None:
        s = self.session
        start = Path(s.image_path).parent if s.image_path else Path.home()
        path, _ = QFileDialog.getOpenFileName(
            self, "Transfer the expression from", str(start),
            "Photos and projects (*.jpg *.jpeg *.png *.bmp *.tif *.tiff *.webp *.faceedit);;All files (*)")
        if path:
            self.transfer_from(path)

    def transfer_from(self, path: str | Path) -> Task | None:
        """Fit the photo or project ``path`` off the UI thread (progress and Cancel in the dock),
        then apply its expression weights as one undo step (``transferred(path)``).  Errors go to
        the dialogs object.  Returns the Task (None when there is no fit to apply it to)."""
        from faceedit.expression.operations import transfer_weights
        from faceedit.expression.presets import weights_dict

        path = Path(path)
        s = self.session
        if s.fit is None or self._task is not None:
            return None
        photo, model = s.image, self.window_.model

        def work(report, should_cancel):
            fit, kind = fit_for_transfer(path, model, report, should_cancel)
            return weights_dict(transfer_weights(fit, self.names), self.names), kind

        def done(out):
            self._task = None
            self._set_busy(False)
            weights, kind = out
            if self.session.image is not photo or self.session.fit is None:
                return
            self.controller.set_expression(weights, {"kind": "transfer", "source": str(path.resolve()), "from": kind},
                                           f"Transfer expression from {path.name}")
            self.transferred.emit(path)

        def failed(exc):
            self._task = None
            self._set_busy(False)
            if isinstance(exc, Cancelled):
                self.status.setText("Transfer cancelled.")
            else:
                self.window_.dialogs.exception(exc, f"transfer the expression from {path.name}")
                self._show_source()

        self._task = self.controller.runner.start(Task(work, "transfer expression"), done, failed,
                                                  lambda text, _f: self.status.setText(text))
        self._set_busy(True)
        return self._task

    def cancel_transfer(self) -> None:
        if self._task is not None:
            self._task.cancel()

    @property
    def busy(self) -> bool:
        return self._task is not None

    def _set_busy(self, busy: bool) -> None:
        self.progress.setVisible(busy)
        self.cancel_button.setVisible(busy)
        self._update_buttons()

    # -- observing the session ---------------------------------------------------------------
    def _on_session(self, kind, detail) -> None:
        if kind == IMAGE and self._task is not None:
            self._task.cancel()
        if kind in (EXPRESSION, IMAGE, FIT):
            self._show_source()

    def _show_source(self) -> None:
        """Put the list, sliders and status where the session's expression source says (no edits)."""
        src = self.session.expression_source
        preset = src if src is not None and src["kind"] == "preset" else {"intensity": 1.0, "mix_amount": 0.0, "mix": None}
        for w, v in ((self.intensity, round(preset["intensity"] * SLIDER_STEPS)),
                     (self.mix_amount, round(preset["mix_amount"] * SLIDER_STEPS))):
            w.blockSignals(True)
            w.setValue(int(v))
            w.blockSignals(False)
        self.intensity_value.setText(f"{self.intensity.value()}%")
        self.mix_value.setText(f"{self.mix_amount.value()}%")
        self.mix_box.blockSignals(True)
        self.mix_box.setCurrentIndex(max(0, self.mix_box.findData(preset["mix"])) if preset["mix"] else 0)
        self.mix_box.blockSignals(False)
        if src is not None and src["kind"] == "preset":
            self.list.blockSignals(True)
            self.select(src["preset"])
            self.list.blockSignals(False)
        self._update_buttons()
        if src is None:
            self.status.setText("Expression: the fitted one" + (" with your slider edits" if self.session.overrides else ""))
            return
        if src["kind"] == "preset":
            mixed = f" mixed with {src['mix']} {100 * src['mix_amount']:.0f}%" if src["mix"] else ""
            missing = "" if src["preset"] in self.presets else " (no longer in your presets)"
            self.status.setText(f"Expression: preset {src['preset']}{missing} at {100 * src['intensity']:.0f}%{mixed}")
        elif src["kind"] == "transfer":
            self.status.setText(f"Expression: transferred from the {src['from']} {Path(src['source']).name}")
        else:
            self.status.setText("Expression: neutralized (all weights 0)")


def _make_expression_dock(window) -> ExpressionDock:
    dock = ExpressionDock(window)
    window.expression_dock = dock
    return dock


register_panel(PanelSpec("expression", "Expression presets", _make_expression_dock, Qt.RightDockWidgetArea, True, 15))

__all__ = ["ExpressionDock", "fit_for_transfer", "preset_base", "preset_overrides"]
