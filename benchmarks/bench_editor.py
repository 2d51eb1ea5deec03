"""Editor latency benchmark (headless under Xvfb; reports numbers, asserts nothing).

    xvfb-run -a -s "-screen 0 1600x1000x24" python benchmarks/bench_editor.py \\
        [--photo PATH] [--moves 60] [--drops 12] [--json OUT] [--screenshot docs/screenshot.png]

Measures, on the full ICT mesh (26719 vertices updated per move; drawn: the skin, 22288 triangles,
and the eyes and mouth interior, the mouth part decimated to 40%; also without the interior):

- slider: a FACS slider move -> the updated mesh drawn (setValue -> undo command -> session
  event -> in-place points/normals update -> synchronous VTK render); target <= 33 ms;
- drop: a landmark drop -> refitted overlays (the undo command, the settling fit in the worker
  thread, its result applied to the photo overlays and the mesh); target <= 150 ms;
- live: the throttled fit during a drag (``EditorController.LIVE_OPTIONS``);
- startup: a fresh process to an interactive window with the demo photo detected, fitted and
  textured (measured in a child process).

With ``--screenshot`` it also saves a picture of the window (photo, overlays, textured mesh).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
T0 = time.perf_counter()


def stats(ms: list[float]) -> dict:
    import numpy as np

    a = np.asarray(ms, float)
    return {"n": int(a.size), "median_ms": round(float(np.median(a)), 2), "p95_ms": round(float(np.percentile(a, 95)), 2),
            "max_ms": round(float(a.max()), 2), "min_ms": round(float(a.min()), 2)}


def startup_child(photo: str | None, second: str | None = None) -> None:
    """Run in a fresh process: time to a settled window, printed as JSON on stdout; with
    ``second``, also the time from opening that photo in the running editor to settled."""
    t_import = time.perf_counter()
    import numpy as np

    from faceedit.gui.app import create_window, demo_path, make_app

    app = make_app()
    t_app = time.perf_counter()
    try:
        from faceedit.startup_log import STARTUP
    except ImportError:  # before issue 13
        STARTUP = None
    win = create_window()
    win.show()
    app.processEvents()
    t_shown = time.perf_counter()
    cpu_shown = time.process_time()
    if STARTUP is not None:
        STARTUP.mark("window shown")  # as run_editor does
    win.dialogs.responder = lambda kind, title, text: print(f"dialog: {title}: {text}", file=sys.stderr) or True
    # responsiveness: the longest gap between two turns of the event loop (a 5 ms timer) from the
    # window shown to the textured mesh drawn
    from PySide6.QtCore import QTimer

    ticks = [time.perf_counter()]
    ticker = QTimer()
    ticker.setInterval(5)
    ticker.timeout.connect(lambda: ticks.append(time.perf_counter()))
    ticker.start()
    target = Path(photo) if photo else demo_path()
    win.open_path(target)
    ok = win.controller.wait_settled(120)
    t_settled = time.perf_counter()
    # the 3D view is built after the first paint (issue 13): the mesh is drawn textured only then
    while not getattr(win.mesh_view, "built", True) and time.perf_counter() - t_settled < 60:
        app.processEvents()
        time.sleep(0.002)
    t_fitted = time.perf_counter()
    cpu_fitted = time.process_time()
    ticker.stop()
    gaps = np.diff(ticks) if len(ticks) > 1 else np.zeros(1)
    fit = win.controller.session.fit
    second_ms = second_cpu_ms = None
    if second:
        t = time.perf_counter()
        if not Path(second).is_file() or not win.open_path(Path(second)):
            raise SystemExit(f"cannot open the second photo {second}")
        ok = win.controller.wait_settled(120) and ok and win.controller.session.image_path == Path(second)
        second_ms = round((time.perf_counter() - t) * 1000, 1)
        second_cpu_ms = round((time.process_time() - cpu_fitted) * 1000, 1)
    print(json.dumps({
        "photo": str(target), "settled": ok,
        "imports_ms": round((t_app - t_import) * 1000, 1),
        "window_shown_ms": round((t_shown - T0) * 1000, 1),
        "fitted_ms": round((t_fitted - T0) * 1000, 1),
        "settled_ms": round((t_settled - T0) * 1000, 1),
        # CPU time of this process (all threads) to those moments: on a quiet machine the wall
        # times come near these (most of the start-up holds the GIL)
        "cpu_shown_ms": round(cpu_shown * 1000, 1),
        "cpu_fitted_ms": round(cpu_fitted * 1000, 1),
        "max_ui_stall_ms": round(float(gaps.max()) * 1000, 1),
        "first_fit_ms": round(fit.fit_ms, 1) if fit else None,
        "second_photo_ms": second_ms,
        "second_photo_cpu_ms": second_cpu_ms,
        "startup_log": STARTUP.lines() if STARTUP is not None else [],
    }))
    win.dialogs.responder = lambda *a: True
    win.close()


def measure_startup(photo: str | None) -> dict:
    cmd = [sys.executable, __file__, "--startup-child"] + (["--photo", photo] if photo else [])
    t = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    wall = (time.perf_counter() - t) * 1000
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if out.returncode != 0 or not lines:
        return {"error": out.stderr[-2000:]}
    result = json.loads(lines[-1])
    result["process_wall_ms"] = round(wall, 1)  # includes interpreter start and shutdown
    return result


def bench_sliders(win, moves: int) -> dict:
    from PySide6.QtCore import QCoreApplication

    panel = win.facs_panel
    mesh = win.mesh_view
    names = ["jawOpen", "mouthSmile_L", "browInnerUp_R", "eyeBlink_L"]
    times, renders = [], 0
    for k in range(moves):
        row = panel.sliders[names[(k // 10) % len(names)]]
        value = int(200 + 600 * ((k % 10) / 9.0))
        before = mesh.renders
        t = time.perf_counter()
        row.slider.setValue(value if value != row.slider.value() else value + 1)
        while getattr(mesh, "redraw_pending", False):  # the redraw waits for the end of the pass
            QCoreApplication.processEvents()
        times.append((time.perf_counter() - t) * 1000)
        renders += mesh.renders - before
        if k % 10 == 9:
            row.slider.sliderReleased.emit()
    # breakdown of one update
    live = win.live_mesh
    e = win.controller.session.expression()
    e[win.model.expression_index("jawOpen")] = 0.37
    t = time.perf_counter()
    live.set_expression(e)
    t_mesh = time.perf_counter()
    mesh.set_vertices(live.vertices, render=False)
    t_arrays = time.perf_counter()
    mesh.render()
    t_render = time.perf_counter()
    out = stats(times)
    out.update({"renders_per_move": renders / moves,
                "breakdown_ms": {"live_mesh": round((t_mesh - t) * 1000, 2),
                                 "points_normals": round((t_arrays - t_mesh) * 1000, 2),
                                 "vtk_render": round((t_render - t_arrays) * 1000, 2)},
                "window_px": [win.mesh_view.width(), win.mesh_view.height()],
                "vertices": int(win.model.n_vertices)})
    win.controller.reset_weights()
    return out


def bench_drops(win, drops: int) -> dict:
    """Drop a landmark (the undo command) and wait for the refitted overlays on screen, then
    for the 3D view; a fresh position each time, so no fit comes from the cache."""
    import numpy as np
    from PySide6.QtCore import QCoreApplication

    ctrl = win.controller
    s = ctrl.session
    overlay_ms, mesh_ms, fit_ms = [], [], []
    seen: dict = {}

    def overlays():
        seen.setdefault("overlays", (time.perf_counter(), s.fit))

    def mesh():
        if "overlays" in seen:
            seen.setdefault("mesh", time.perf_counter())

    win.overlaysUpdated.connect(overlays)
    win.meshUpdated.connect(mesh)
    rng = np.random.default_rng(0)
    for k in range(drops):
        ctrl.wait_settled(60)
        i = int([8, 4, 12, 33, 48, 54, 19, 24][k % 8])
        xy = s.landmarks[i] + rng.uniform(-4, 4, 2)
        seen.clear()
        t = time.perf_counter()
        ctrl.begin_drag(i)
        ctrl.end_drag(i, xy)
        while "mesh" not in seen and time.perf_counter() - t < 30:
            QCoreApplication.processEvents()
            time.sleep(0.0002)
        t_over, fit = seen["overlays"]
        assert np.allclose(fit.target_landmarks[i], xy)
        overlay_ms.append((t_over - t) * 1000)
        mesh_ms.append((seen["mesh"] - t) * 1000)
        fit_ms.append(fit.fit_ms)
    win.overlaysUpdated.disconnect(overlays)
    win.meshUpdated.disconnect(mesh)
    ctrl.wait_settled(60)
    out = stats(overlay_ms)
    out["fit_ms_median"] = round(float(np.median(fit_ms)), 1)
    out["to_mesh_drawn"] = stats(mesh_ms)
    return out


def bench_live_fits(win, n: int = 8) -> dict:

    from faceedit.fit import FitOptions, fit_face

    ctrl = win.controller
    s = ctrl.session
    opts = FitOptions(**ctrl.LIVE_OPTIONS)
    times = []
    for k in range(n):
        lm = s.landmarks.copy()
        lm[8] += (0, k + 1.0)
        t = time.perf_counter()
        fit_face(ctrl.model, lm, s.method, options=opts, init=s.fit)
        times.append((time.perf_counter() - t) * 1000)
    return stats(times)


def screenshot(win, path: Path) -> Path:
    """Show the contour overlays, a little smile, the photo's pose, and save the window."""
    from PySide6.QtWidgets import QApplication

    pv = win.photo_view
    for name in ("landmarks", "fitted", "residuals", "hull", "normals", "contacts", "chosen"):
        pv.set_overlay_visible(name, True)
    s = win.controller.session
    pv.zoom_to_face(s.landmarks, margin=0.25)
    for name in ("mouthSmile_L", "mouthSmile_R"):
        win.controller.set_weight(name, 0.55)
        win.controller.end_weight_drag()
    win.mesh_view.reset_camera_to_pose(s.fit.pose.rotation)
    for _ in range(30):
        QApplication.processEvents()
        time.sleep(0.01)
    return win.save_window_image(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photo", help="photo to open (default: the demo photo)")
    ap.add_argument("--moves", type=int, default=60)
    ap.add_argument("--drops", type=int, default=12)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--screenshot", type=Path)
    ap.add_argument("--no-startup", action="store_true")
    ap.add_argument("--startup-child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--second", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.startup_child:
        startup_child(args.photo, args.second)
        return 0
    if not os.environ.get("DISPLAY"):
        print("bench_editor needs an X display: run it under xvfb-run (see the docstring)", file=sys.stderr)
        return 2
    results: dict = {"load_average": os.getloadavg(), "cpus": os.cpu_count()}
    if not args.no_startup:
        results["startup"] = measure_startup(args.photo)
        print("startup", json.dumps(results["startup"]), flush=True)
    from faceedit.gui.app import create_window, demo_path, make_app

    app = make_app()
    win = create_window()
    win.resize(1500, 900)
    win.show()
    win.dialogs.responder = lambda kind, title, text: print(f"dialog: {title}: {text}", file=sys.stderr) or True
    for _ in range(20):
        app.processEvents()
    target = Path(args.photo) if args.photo else demo_path()
    win.open_path(target)
    if not win.controller.wait_settled(120):
        print("the photo did not fit", file=sys.stderr)
        return 1
    results["photo"] = str(target)
    results["slider_move_to_drawn"] = bench_sliders(win, args.moves)
    print("slider", json.dumps(results["slider_move_to_drawn"]), flush=True)
    # the same without the eyes and mouth interior (skin only: 22288 of the 45284 triangles drawn)
    win.actions_by_name["interior3d"].setChecked(False)
    results["slider_move_to_drawn_skin_only"] = bench_sliders(win, args.moves)
    win.actions_by_name["interior3d"].setChecked(True)
    print("slider (skin only)", json.dumps(results["slider_move_to_drawn_skin_only"]), flush=True)
    results["landmark_drop_to_refitted_overlays"] = bench_drops(win, args.drops)
    print("drop", json.dumps(results["landmark_drop_to_refitted_overlays"]), flush=True)
    results["live_drag_fit"] = bench_live_fits(win)
    print("live", json.dumps(results["live_drag_fit"]), flush=True)
    if args.screenshot:
        win.controller.undo_stack.setIndex(0)
        win.controller.wait_settled(60)
        results["screenshot"] = str(screenshot(win, args.screenshot))
        print("screenshot", results["screenshot"])
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    win.dialogs.responder = lambda *a: True
    win.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
