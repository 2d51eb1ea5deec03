"""The editor's Result dock (issue 9): how long after a FACS slider move the synthesized photo is
on screen (headless under Xvfb; reports numbers, asserts nothing).

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz xvfb-run -a -s "-screen 0 1600x1000x24" \\
        .venv/bin/python benchmarks/bench_result_view.py [--repeats 8] [--photos N] [--json OUT]

Photos: the three 1024 px fixtures (breakingbad, einstein, lfpw_image_0010) and the first HELEN test
photos whose longest side is 1024 px, opened with their annotated landmarks (no detection), fitted.
For each, after a warm-up move (the SynthesisCache of the fit is built once), per repeat:

- preview: a slider moves while held (``controller.weight_dragging``) -> the preview image shown;
- release: the slider is let go (``end_weight_drag``) -> the full-quality image shown;
- move+release: a click on the slider (move and release at once) -> the full-quality image shown.

Beside each wall time, the process's CPU time (every thread: the UI, the worker, the synthesis's
second thread) over the same interval, the measure that load does not inflate as much.

Times are wall ms from the call in the UI thread to the view's ``resultChanged`` (the pixmap is set
by then), so they include the 3D view's redraw of the same move, which runs in the UI thread
first (``--no-3d`` leaves that redraw out, to see the dock's own latency); the synthesis's own
time (``sum(result.timings)``, worker thread, and its thread CPU) is given beside them.
Targets (issue 9, this machine): full re-synthesis of a 1024 px photo after a move <= 80 ms median,
preview during a drag <= 40 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
FIXTURES = ("breakingbad", "einstein", "lfpw_image_0010")
SHAPES = ("jawOpen", "mouthSmile_L", "mouthSmile_R", "browInnerUp_L", "eyeBlink_R")


def photos(n: int) -> list[Path]:
    from PIL import Image

    out = [SHARED / "data" / "fixtures" / f"{name}.jpg" for name in FIXTURES]
    for p in sorted((SHARED / "data" / "helen-test").glob("*.jpg")):
        if len(out) >= n:
            break
        with Image.open(p) as im:
            if max(im.size) == 1024:
                out.append(p)
    return out[:n]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=8)
    ap.add_argument("--photos", type=int, default=6)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--no-3d", action="store_true",
                    help="diagnosis: the 3D view does not redraw (to see the Result dock's own latency)")
    args = ap.parse_args(argv)

    import numpy as np
    from PySide6.QtCore import QCoreApplication

    from faceedit.gui.app import make_app
    from faceedit.gui.main_window import MainWindow
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.model import load_model

    make_app()
    win = MainWindow(model=load_model())
    win.dialogs.responder = lambda kind, title, text: True
    win.resize(1500, 900)
    win.show()
    ctrl, view = win.controller, win.synthesis_view
    win.docks["synthesis"].raise_()
    if args.no_3d:
        win.mesh_view.render = lambda *a, **k: None
    shown: list[tuple[float, str, object]] = []
    view.resultChanged.connect(lambda r: shown.append((time.perf_counter(), view.shown_quality, r, time.process_time())))
    drawn: list[float] = []  # the 3D view drew (meshUpdated)
    win.meshUpdated.connect(lambda: drawn.append(time.perf_counter()))

    cpu_used = {"preview": [], "release": [], "move+release": []}  # process CPU (every thread) from the call to shown

    def wait(quality: str, t0: float, timeout: float = 60.0, row: str | None = None, c0: float | None = None):
        """ms from t0 to the first image of ``quality`` shown after t0 (NaN on timeout), its result."""
        while time.perf_counter() - t0 < timeout:
            QCoreApplication.processEvents()
            hit = next(((t, r, c) for t, q, r, c in shown if t > t0 and q == quality), None)
            if hit is not None:
                if row is not None and c0 is not None:
                    cpu_used[row].append((hit[2] - c0) * 1000.0)
                return (hit[0] - t0) * 1000.0, hit[1]
            time.sleep(0.0005)
        return float("nan"), None

    def idle():  # nothing computes and the 3D view shows the last move
        while view.busy or view._full_timer.isActive() or getattr(win.mesh_view, "redraw_pending", False):
            QCoreApplication.processEvents()
            time.sleep(0.001)

    rng = np.random.default_rng(0)
    rows = {"preview": [], "release": [], "move+release": []}
    mesh_after = []  # move+release -> the 3D view drawn with it
    engine = {"preview": [], "full": []}
    phases = {"preview": [], "full": []}
    before_request: list[float] = []  # ms from the slider move to the view's request (the UI thread's other work)
    used = []
    for path in photos(args.photos):
        ctrl.undo_stack.setClean()
        if not ctrl.open_image(path, landmarks=read_landmarks(path.with_suffix(".pts"))):
            continue
        if not ctrl.wait_settled(120):
            print(f"{path.name}: did not fit", file=sys.stderr)
            continue
        idle()
        ctrl.set_weight("jawOpen", 0.3)  # warm-up: the SynthesisCache of this fit
        ctrl.end_weight_drag()
        wait("full", time.perf_counter() - 1e-3)
        idle()
        h, w = ctrl.session.image.shape[:2]
        used.append(f"{path.name} {w}x{h}")
        for k in range(args.repeats):
            name = SHAPES[k % len(SHAPES)]
            shown.clear()
            t0, c0 = time.perf_counter(), time.process_time()
            ctrl.set_weight(name, float(rng.uniform(0.2, 0.9)))  # held: weight_dragging
            before_request.append((view._requested_at - t0) * 1000)
            ms, r = wait("preview", t0, row="preview", c0=c0)
            rows["preview"].append(ms)
            if r is not None:
                engine["preview"].append(sum(r.timings.values()))
                phases["preview"].append(dict(view.last_phases))
            while view.busy:  # (not idle(): its timer would redo the preview at full quality first)
                QCoreApplication.processEvents()
            shown.clear()
            t0, c0 = time.perf_counter(), time.process_time()
            ctrl.end_weight_drag()
            ms, r = wait("full", t0, row="release", c0=c0)
            rows["release"].append(ms)
            idle()
            shown.clear()
            drawn.clear()
            t0, c0 = time.perf_counter(), time.process_time()
            ctrl.set_weight(name, float(rng.uniform(0.0, 0.2)))
            ctrl.end_weight_drag()
            ms, r = wait("full", t0, row="move+release", c0=c0)
            rows["move+release"].append(ms)
            if r is not None:
                engine["full"].append(sum(r.timings.values()))
                phases["full"].append(dict(view.last_phases))
            idle()
            if drawn:
                mesh_after.append((drawn[-1] - t0) * 1000)
    load = os.getloadavg()[0]
    print(f"photos: {', '.join(used)}; {args.repeats} repeats each; load average {load:.1f}"
          + ("; 3D view redraw off" if args.no_3d else ""))

    def stats(v):
        v = [x for x in v if x == x]
        if not v:
            return "n/a"
        return f"median {statistics.median(v):.0f} ms, p90 {np.percentile(v, 90):.0f} ms (n={len(v)})"

    for key, v in rows.items():
        print(f"{key:13s} -> shown: {stats(v)}")
    for key, v in cpu_used.items():
        print(f"{key:13s} -> shown, process CPU (all threads): {stats(v)}")
    for key, v in engine.items():
        print(f"synthesize({key}) own time: {stats(v)}")
    for key, v in phases.items():
        if v:
            print(f"{key} phases (median ms): " + ", ".join(
                f"{p} {statistics.median(d[p] for d in v):.0f}" for p in ("wait", "work", "work_cpu", "deliver")))
    print(f"move+release -> the 3D view drawn with it: {stats(mesh_after)}")
    print(f"slider move -> the view's request (UI thread: 3D view update and redraw, FACS panel): "
          f"{stats(before_request)}")
    full, prev = statistics.median(rows["move+release"]), statistics.median(rows["preview"])
    print(f"targets: full <= 80 ms {'met' if full <= 80 else 'MISSED'} ({full:.0f}); "
          f"preview <= 40 ms {'met' if prev <= 40 else 'MISSED'} ({prev:.0f})")
    if args.json:
        args.json.write_text(json.dumps({"photos": used, "load": load, "rows": rows, "engine": engine, "phases": phases}, indent=1))
    win.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
