"""Long work off the UI thread: a :class:`Task` runs ``fn(report, should_cancel)`` on the
global QThreadPool and reports back through Qt signals (queued to the UI thread)."""

from __future__ import annotations

import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QObject, QRunnable, QThreadPool, Signal

from faceedit.errors import Cancelled

Report = Callable[[str, float], None]  # (message, fraction 0..1 or -1 when unknown)


class TaskSignals(QObject):
    progress = Signal(str, float)
    finished = Signal(object)   # the result
    failed = Signal(object)     # the exception (Cancelled when cancelled)


class Task(QRunnable):
    """One background job.  ``fn(report, should_cancel) -> result``; ``cancel()`` makes
    ``should_cancel()`` return True (the engine then raises Cancelled).  Keep a reference to the
    Task until ``finished`` or ``failed`` fired (``pool`` holds one for you)."""

    def __init__(self, fn: Callable[[Report, Callable[[], bool]], Any], name: str = "task") -> None:
        super().__init__()
        self.setAutoDelete(False)
        self.fn = fn
        self.name = name
        self.signals = TaskSignals()
        self._cancel = threading.Event()
        self.done = threading.Event()

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def run(self) -> None:  # worker thread
        try:
            result = self.fn(self.signals.progress.emit, self._cancel.is_set)
            if self._cancel.is_set():
                raise Cancelled(f"{self.name} cancelled")
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the UI thread
            exc.__traceback_text__ = traceback.format_exc()
            self.done.set()
            self.signals.failed.emit(exc)
            return
        self.done.set()
        self.signals.finished.emit(result)


class TaskRunner:
    """Starts Tasks on a thread pool and keeps them alive until they end."""

    def __init__(self, pool: QThreadPool | None = None) -> None:
        self.pool = pool or QThreadPool.globalInstance()
        self._live: set[Task] = set()

    def start(self, task: Task, on_done: Callable[[Any], None], on_failed: Callable[[BaseException], None],
              on_progress: Callable[[str, float], None] | None = None) -> Task:
        self._live.add(task)

        def finished(result, task=task):
            self._live.discard(task)
            on_done(result)

        def failed(exc, task=task):
            self._live.discard(task)
            on_failed(exc)

        task.signals.finished.connect(finished)
        task.signals.failed.connect(failed)
        if on_progress is not None:
            task.signals.progress.connect(on_progress)
        self.pool.start(task)
        return task

    @property
    def busy(self) -> bool:
        return bool(self._live)

    def cancel_all(self) -> None:
        for t in list(self._live):
            t.cancel()

    def wait(self, timeout_ms: int = 30000) -> bool:
        """Block until every task ended (for shutdown and tests)."""
        return self.pool.waitForDone(timeout_ms)


class LatestTask:
    """One kind of view computation where only the newest inputs matter (a result image).

    ``request(start)`` calls ``start() -> Task`` (reading the newest inputs) when nothing runs.  While
    one runs, requests collapse into one pending start, made when the running one ends (its
    ``done``/``failed`` handlers call :meth:`ended`); a newer request cancels the running one when it
    began less than ``restart_s`` ago or when ``supersede`` (its inputs are gone), so the newest
    starts at once.  During a drag this keeps results coming instead of cancelling each."""

    def __init__(self, restart_s: float = 0.15) -> None:
        self.restart_s = restart_s
        self.task: Task | None = None
        self.pending = False
        self._start: Callable[[], Task] | None = None
        self._started = 0.0

    def request(self, start: Callable[[], Task], supersede: bool = False) -> None:
        import time

        self._start = start
        if self.task is not None:
            self.pending = True
            if supersede or time.perf_counter() - self._started < self.restart_s:
                self.task.cancel()
            return
        self._run()

    def _run(self) -> None:
        import time

        self._started = time.perf_counter()
        self.task = self._start()

    def ended(self) -> bool:
        """The running task ended (call first in its handlers): start the pending request, if any
        -> True when one started."""
        self.task = None
        if self.pending and self._start is not None:
            self.pending = False
            self._run()
            return True
        return False

    def cancel(self) -> None:
        """Drop the pending request and cancel the running one."""
        self.pending = False
        if self.task is not None:
            self.task.cancel()

    @property
    def busy(self) -> bool:
        return self.task is not None or self.pending


class Deferred:
    """``fn()`` run once at the end of the event-loop pass after :meth:`request` (every request made
    until then runs it once), and later while ``wait_while()`` is true, at most ``max_ms`` after the
    first request (polled every ``poll_ms``).  The editor defers the UI work that is not the
    result the user waits for (the 3D view's redraw, its texture projection) while a result
    dock computes: on the UI thread that work holds the interpreter lock and slows the worker
    down several times over (measured: a 40 ms-CPU frontalization took 60-70 ms wall beside an
    idle UI thread, 140-460 ms beside repaints)."""

    def __init__(self, fn: Callable[[], Any], wait_while: Callable[[], bool] | None = None,
                 max_ms: float = 300.0, poll_ms: int = 8, parent: QObject | None = None) -> None:
        from PySide6.QtCore import QTimer

        self.fn = fn
        self.wait_while = wait_while
        self.max_ms = max_ms
        self.poll_ms = poll_ms
        self._since = 0.0
        self.timer = QTimer(parent)
        self.timer.setSingleShot(True)
        self.timer.timeout.connect(self._due)

    def request(self) -> None:
        if self.timer.isActive():
            return
        self._since = time.perf_counter()
        self.timer.start(0)

    @property
    def pending(self) -> bool:
        return self.timer.isActive()

    def cancel(self) -> None:
        self.timer.stop()

    def _due(self) -> None:
        waited = (time.perf_counter() - self._since) * 1000.0
        if self.wait_while is not None and waited < self.max_ms and self.wait_while():
            self.timer.start(self.poll_ms)
            return
        self.fn()
