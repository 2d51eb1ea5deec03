"""A registry of dockable panels, so later features (frontalization, expression presets, wrinkle
browser, ...) add themselves to the main window without editing it.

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
