"""A registry of dockable panels, so later features (frontalization, expression presets, wrinkle
browser, ...) add themselves to the main window without editing it; and of menu actions
(:func:`register_action`, e.g. File > Open Evaluation Report from ``gui/inspector.py``).

A panel is registered with :func:`register_panel`; each :class:`MainWindow` builds every
registered panel into a QDockWidget (``factory(window) -> QWidget``) and lists it in
View > Panels.  Registering after windows exist adds nothing to them (register at import time).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from PySide6.QtCore import Qt


@dataclass(frozen=True)
class PanelSpec:
    """``id`` unique key; ``title`` dock title; ``factory(window) -> QWidget``; ``area`` a
    Qt.DockWidgetArea; ``visible`` shown at start; ``order`` position among panels."""

    id: str
    title: str
    factory: Callable
    area: Qt.DockWidgetArea = Qt.RightDockWidgetArea
    visible: bool = True
    order: int = 100


_PANELS: dict[str, PanelSpec] = {}


def register_panel(spec: PanelSpec) -> PanelSpec:
    """Add (or replace) a panel type."""
    _PANELS[spec.id] = spec
    return spec


def unregister_panel(panel_id: str) -> None:
    _PANELS.pop(panel_id, None)


def registered_panels() -> list[PanelSpec]:
    """All panel types in display order."""
    return sorted(_PANELS.values(), key=lambda s: (s.order, s.id))


@dataclass(frozen=True)
class ActionSpec:
    """A menu action a feature module adds: ``id`` unique key (``window.actions_by_name[id]``),
    ``menu`` the top-level menu ("File", ...), ``text``, ``slot(window)`` called when triggered,
    ``shortcut`` (a QKeySequence string or None), ``order`` among the menu's registered actions."""

    id: str
    menu: str
    text: str
    slot: Callable
    shortcut: str | None = None
    order: int = 100


_ACTIONS: dict[str, ActionSpec] = {}


def register_action(spec: ActionSpec) -> ActionSpec:
    """Add (or replace) a menu action (register at import time, before windows are built)."""
    _ACTIONS[spec.id] = spec
    return spec


def registered_actions(menu: str) -> list[ActionSpec]:
    """The actions registered for ``menu``, in order."""
    return sorted((a for a in _ACTIONS.values() if a.menu == menu), key=lambda a: (a.order, a.id))


def panel_shown(widget) -> bool:
    """True when a panel is on screen: its dock is open and, when tabbed, its tab is in front (a
    tab behind another counts as visible to Qt but has no visible region)."""
    return widget.isVisible() and not widget.visibleRegion().isEmpty()


class ShownOnly:
    """Mixin (before QWidget) for a panel that computes only while on screen: its request calls
    :meth:`skip_hidden` first; when the dock comes on screen again (opened, its tab raised)
    :meth:`catch_up` (the panel's) runs if a request was skipped meanwhile."""

    _stale = False  # a request was skipped while hidden
    _force = False  # catching up: the region may be empty still while the dock is being shown

    def skip_hidden(self) -> bool:
        """True (and remember to catch up) when the panel is not on screen."""
        if not self._force and not panel_shown(self):
            self._stale = True
            return True
        self._stale = False
        return False

    def catch_up(self) -> None:  # the panel's: compute what it missed
        raise NotImplementedError

    def showEvent(self, event) -> None:  # noqa: N802 - Qt API
        super().showEvent(event)
        from PySide6.QtWidgets import QDockWidget

        dock = self.parentWidget()
        if isinstance(dock, QDockWidget) and not getattr(self, "_dock_watched", False):
            self._dock_watched = True
            dock.visibilityChanged.connect(lambda on: on and self._catch_up())

    def _catch_up(self) -> None:
        if self._stale:
            self._stale, self._force = False, True
            try:
                self.catch_up()
            finally:
                self._force = False
