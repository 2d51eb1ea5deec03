"""The start-up log: how long each start-up step took, for the About dialog and ``--verbose``
logging (``logging.getLogger("faceedit.startup")``), so a first fit's panel shows the fit alone.

``STARTUP.step(name, seconds)`` records a step; ``STARTUP.lines()`` -> ``"name: 123 ms (at 1.45 s)"``
lines, "at" counted from the process start (``STARTUP.t0``, when this module was first imported).
Thread-safe (the warm-up runs in a background thread).
"""

from __future__ import annotations

import logging
import threading
import time

_log = logging.getLogger("faceedit.startup")


class StartupLog:
    """Steps ``(name, duration s, end time s since t0)`` in the order they ended."""

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self._steps: list[tuple[str, float, float]] = []
        self._lock = threading.Lock()

    def step(self, name: str, seconds: float) -> None:
        at = time.perf_counter() - self.t0
        with self._lock:
            self._steps.append((name, float(seconds), at))
        _log.info("%s: %.0f ms (at %.2f s)", name, seconds * 1000, at)

    def mark(self, name: str) -> None:
        """A moment rather than a step (e.g. "window shown")."""
        self.step(name, 0.0)

    @property
    def steps(self) -> list[tuple[str, float, float]]:
        with self._lock:
            return list(self._steps)

    def lines(self) -> list[str]:
        return [f"{name}: {d * 1000:.0f} ms (at {at:.2f} s)" if d > 0 else f"{name} at {at:.2f} s"
                for name, d, at in self.steps]


STARTUP = StartupLog()
