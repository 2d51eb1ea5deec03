"""The editor's 3D-view redraw policy, A/B in one process (modes interleaved per repeat, so a
machine whose load drifts affects every mode alike; headless under Xvfb; reports numbers,
asserts nothing).

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz xvfb-run -a -s "-screen 0 1600x1000x24" \\
        .venv/bin/python benchmarks/bench_latency_ab.py slider [--repeats 8]
    ... benchmarks/bench_latency_ab.py drop [--repeats 6]

slider: a held FACS slider move on breakingbad (1024 px, annotated landmarks) -> the Result dock's
preview shown, with the 3D view's redraw
  - ``deferred``: as the editor does it (``MeshView.update_later`` waits for the result docks);
  - ``sync``: drawn in the UI thread right after the move, before the synthesis starts (the editor
    before this change);
  - ``end-of-pass``: coalesced to the end of the event-loop pass but not deferred (it then runs
    beside the worker).
drop: a landmark drop on lfpw_image_0010 with the Frontal result in front -> the frontal image shown,
``deferred`` (3D redraw and texture projection wait for the frontal dock) vs ``end-of-pass`` (neither
waits: both run beside the frontal worker).
Per mode, medians: shown (ms from the call), the dock's phases (wait: request -> worker start,
work: worker wall, work_cpu: its thread CPU, deliver: worker end -> shown) and, for the drop, the UI
thread's CPU until shown.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))


def _window():
    from faceedit.gui.app import make_app
    from faceedit.gui.main_window import MainWindow
    from faceedit.model import load_model

    make_app()
    win = MainWindow(model=load_model())
    win.dialogs.responder = lambda *a: True
    win.resize(1500, 900)
    win.show()
    return win


def _pump(cond, timeout: float = 60.0) -> None:
    from PySide6.QtCore import QCoreApplication

    t = time.perf_counter()
    while not cond() and time.perf_counter() - t < timeout:
        QCoreApplication.processEvents()
        time.sleep(0.0005)


def _report(res: dict) -> None:
    print(f"load average {os.getloadavg()[0]:.1f}")
    for mode, rows in res.items():
        print(f"{mode:12s} " + ", ".join(f"{k} {statistics.median(v):.0f}" for k, v in rows.items() if v))


def slider(repeats: int) -> None:
    import numpy as np

    from faceedit.io.landmark_files import read_landmarks

    win = _window()
    ctrl, view, mesh = win.controller, win.synthesis_view, win.mesh_view
    win.docks["synthesis"].raise_()
    photo = SHARED / "data" / "fixtures" / "breakingbad.jpg"
    ctrl.open_image(photo, landmarks=read_landmarks(photo.with_suffix(".pts")))
    ctrl.wait_settled(120)
    shown: list = []
    view.resultChanged.connect(lambda r: shown.append((time.perf_counter(), view.shown_quality)))

    def idle():
        _pump(lambda: not (view.busy or view._full_timer.isActive() or mesh.redraw_pending))

    defer = mesh.defer_while
    modes = ("deferred", "sync", "end-of-pass")
    res = {m: {k: [] for k in ("shown", "wait", "work", "work_cpu", "deliver")} for m in modes}
    rng = np.random.default_rng(0)
    ctrl.set_weight("jawOpen", 0.3)
    ctrl.end_weight_drag()
    idle()
    for _ in range(repeats):
        for m in modes:
            mesh.defer_while = None if m == "end-of-pass" else defer
            idle()
            shown.clear()
            t0 = time.perf_counter()
            ctrl.set_weight("jawOpen", float(rng.uniform(0.2, 0.9)))
            if m == "sync":
                mesh.render()
            _pump(lambda: any(q == "preview" for _, q in shown))
            if shown:
                res[m]["shown"].append((shown[0][0] - t0) * 1000)
                for k in ("wait", "work", "work_cpu", "deliver"):
                    res[m][k].append(view.last_phases[k])
            _pump(lambda: not view.busy)
            ctrl.end_weight_drag()
            idle()
    mesh.defer_while = defer
    _report(res)
    win.close()


def drop(repeats: int) -> None:
    import numpy as np

    win = _window()
    win.open_path(SHARED / "data" / "fixtures" / "lfpw_image_0010.jpg")
    ctrl, view, mesh = win.controller, win.result_view, win.mesh_view
    win.docks["frontal"].raise_()
    ctrl.wait_settled(120)
    shown: list = []
    view.resultChanged.connect(lambda r: shown.append((time.perf_counter(), time.thread_time())))
    defer = mesh.defer_while
    modes = ("deferred", "end-of-pass")
    res = {m: {k: [] for k in ("shown", "ui_cpu", "wait", "work", "work_cpu", "deliver", "settled")} for m in modes}
    rng = np.random.default_rng(0)
    s = ctrl.session
    for k in range(repeats):
        for m in modes:
            mesh.defer_while = ctrl.defer_texture = defer if m == "deferred" else None
            _pump(lambda: ctrl.settled and not view.busy and not mesh.redraw_pending)
            _pump(lambda: False, 0.1)
            shown.clear()
            i = (8, 4, 12, 33, 48)[k % 5]
            t0, u0 = time.perf_counter(), time.thread_time()
            ctrl.begin_drag(i)
            ctrl.end_drag(i, s.landmarks[i] + rng.uniform(-4, 4, 2))
            _pump(lambda: bool(shown) and ctrl.settled and not view.busy and not mesh.redraw_pending)
            res[m]["settled"].append((time.perf_counter() - t0) * 1000)
            res[m]["shown"].append((shown[-1][0] - t0) * 1000)
            res[m]["ui_cpu"].append((shown[-1][1] - u0) * 1000)
            for key in ("wait", "work", "work_cpu", "deliver"):
                res[m][key].append(view.last_phases[key])
    mesh.defer_while = ctrl.defer_texture = defer
    _report(res)
    win.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("slider", "drop"))
    ap.add_argument("--repeats", type=int, default=8)
    args = ap.parse_args(argv)
    (slider if args.what == "slider" else drop)(args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
