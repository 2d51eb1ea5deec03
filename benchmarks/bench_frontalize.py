"""Frontalization benchmarks (../shared/data read in place).

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_frontalize.py speed [--limit N]
    ... bench_frontalize.py raster      # painter's loop vs vectorized rasterizer vs VTK off-screen
    ... bench_frontalize.py poisson     # poisson_blend (exact and coarse) vs cv2.seamlessClone
    ... bench_frontalize.py fill        # symmetric_fill alone: the Poisson solvers (LU, cascade), wall and CPU
    ... bench_frontalize.py psnr        # synthetic round trip at yaw 30 and 45, with and without fill
    xvfb-run -a -s "-screen 0 1600x1000x24" ... bench_frontalize.py editor   # the result view's latency

speed: fit each photo (fixtures + the first HELEN test faces, annotated landmarks), then time
frontalize() at 512 px (background none) after the fit: median wall and CPU ms per step and in
total (target <= 60 ms median on this 2-core machine), and the editor's slider path (texture
reused: render only).  Wall times on a shared machine vary with the load: CPU times are given too.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
FIXTURES = ("breakingbad", "einstein", "lfpw_image_0010", "takeo")


def _photos(limit: int):
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks

    paths = [SHARED / "data" / "fixtures" / f"{n}.jpg" for n in FIXTURES]
    helen = sorted((SHARED / "data" / "helen-test").glob("*.jpg"))
    paths += helen[: max(0, limit - len(paths))]
    for p in paths[:limit]:
        yield p, load_image(p).rgb, read_landmarks(p.with_suffix(".pts"))


def _timed(fn, repeats: int):
    wall, cpu, out = [], [], None
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        cpu.append(1000 * (time.process_time() - c))
        wall.append(1000 * (time.perf_counter() - w))
    return out, wall, cpu


def cmd_speed(args) -> int:
    from faceedit.fit import fit_face, prepare
    from faceedit.model import load_model
    from faceedit.render.frontalize import canonical_face_px, frontal_parts, frontalize, skin_tile_for

    model = load_model()
    prepare(model)
    t = time.perf_counter()
    tile = skin_tile_for(canonical_face_px(512))
    frontal_parts(model, tile)
    print(f"frontal_parts(model, {tile}) (atlas + mirror map, once per model and tile): "
          f"{1000 * (time.perf_counter() - t):.0f} ms")
    totals, cpus, renders, rcpus, steps = [], [], [], [], {}
    opts = {} if getattr(args, "sample_photo", "default") == "default" else {"sample_photo": args.sample_photo == "on"}
    for path, rgb, lm in _photos(args.limit):
        fit = fit_face(model, lm)
        frontalize(rgb, model, fit, **opts)  # warm
        r, wall, cpu = _timed(lambda: frontalize(rgb, model, fit, **opts), args.repeats)
        totals += wall
        cpus += cpu
        for k, v in r.timings.items():
            if k != "atlas":
                steps.setdefault(k, []).append(v)
        expr = fit.expression.copy()
        expr[0] = min(1.0, expr[0] + 0.3)
        _, rwall, rcpu = _timed(lambda: frontalize(rgb, model, fit, expression=expr, texture=r.texture, **opts),
                                args.repeats)
        renders += rwall
        rcpus += rcpu
        print(f"{path.name:28s} {rgb.shape[1]}x{rgb.shape[0]} yaw {fit.pose.yaw:+6.1f}  frontalize "
              f"{statistics.median(wall):6.1f} ms wall / {statistics.median(cpu):6.1f} ms cpu; slider re-render "
              f"{statistics.median(rwall):6.1f} ms; filled {100 * r.filled_fraction:.0f}%")
    print(f"\n{len(totals) // args.repeats} photos x {args.repeats}: frontalize 512 px median {statistics.median(totals):.1f} ms "
          f"wall (p90 {np.percentile(totals, 90):.1f}), {statistics.median(cpus):.1f} ms cpu; "
          f"slider re-render median {statistics.median(renders):.1f} ms wall, {statistics.median(rcpus):.1f} ms cpu")
    print(f"load average (1 min) at the end: {os.getloadavg()[0]:.1f}")
    print("median per step (ms): " + ", ".join(f"{k} {statistics.median(v):.1f}" for k, v in steps.items()))
    print(f"target <= 60 ms median: {'met' if statistics.median(totals) <= 60 else 'MISSED'}")
    return 0


def cmd_raster(args) -> int:
    from faceedit.fit import fit_face
    from faceedit.model import load_model
    from faceedit.render.frontalize import canonical_face_px, frontal_parts, frontal_pose, skin_tile_for
    from faceedit.render.raster import rasterize_fast
    from faceedit.render.texture import camera_points, face_normals, rasterize

    model = load_model()
    parts = frontal_parts(model, skin_tile_for(canonical_face_px(512)))
    atlas = parts.atlas
    path, rgb, lm = next(_photos(1))
    fit = fit_face(model, lm)
    v = model.vertices(fit.identity, fit.expression)
    cases = []
    xy, z = camera_points(v, fit.pose)
    front = (face_normals(v, atlas.triangles) @ fit.pose.rotation[2]) > 0
    cases.append((f"photo z-buffer {rgb.shape[1]}x{rgb.shape[0]}, {int(front.sum())} front triangles",
                  xy, z, atlas.triangles[front], rgb.shape[:2]))
    fpose = frontal_pose(model, v, fit, 512, True)
    fxy, fz = camera_points(v, fpose)
    draw = parts.draw & (face_normals(v, atlas.triangles)[:, 2] > 0)
    cases.append((f"frontal render 512x512, {int(draw.sum())} triangles", fxy, fz, atlas.triangles[draw], (512, 512)))
    for name, pxy, pz, tris, shape in cases:
        _, pw, pc = _timed(lambda: rasterize(pxy, tris, shape, pz), 3)
        _, fw, fc = _timed(lambda: rasterize_fast(pxy, tris, shape, pz), args.repeats)
        print(f"{name}: OpenCV painter's loop {min(pw):.1f} ms wall ({min(pc):.1f} cpu); vectorized "
              f"{statistics.median(fw):.1f} ms wall ({statistics.median(fc):.1f} cpu)")
    # VTK off-screen (pyvista/EGL): textured render of the same frontal mesh, colour + depth read back
    try:
        import pyvista as pv

        from faceedit.render.texture import unweld_uv

        tris = atlas.triangles[draw]
        vid, _, new_tris = unweld_uv(tris, np.arange(tris.size).reshape(-1, 3))
        pts = np.c_[fxy[vid], fz[vid]]
        faces = np.c_[np.full(len(new_tris), 3), new_tris].ravel()
        mesh = pv.PolyData(pts, faces)
        pl = pv.Plotter(off_screen=True, window_size=(512, 512))
        pl.add_mesh(mesh, color="white", lighting=False)
        pl.enable_parallel_projection()
        pl.camera_position = "xy"
        pl.render()

        def vtk_frame():
            mesh.points = pts + 0.01
            pl.render()
            img = pl.screenshot(return_img=True)
            depth = pl.get_image_depth()
            return img, depth

        _, vw, vc = _timed(vtk_frame, args.repeats)
        print(f"VTK off-screen ({pv.Report().__class__.__name__ and 'pyvista'} {pv.__version__}): render + colour + depth "
              f"read-back {statistics.median(vw):.1f} ms wall ({statistics.median(vc):.1f} cpu); triangle ids and "
              "barycentrics would need another pass; and its GL context is tied to one thread")
        pl.close()
    except Exception as exc:  # noqa: BLE001 - report, do not fail the other rows
        print(f"VTK off-screen: not measured ({exc})")
    return 0


def cmd_poisson(args) -> int:
    import cv2

    from faceedit.render.poisson import poisson_blend

    rng = np.random.default_rng(0)
    for side in (512, 1024):
        target = cv2.GaussianBlur(rng.integers(0, 255, (side, side, 3)).astype(np.uint8), (0, 0), 6)
        source = cv2.GaussianBlur(rng.integers(0, 255, (side, side, 3)).astype(np.uint8), (0, 0), 3)
        mask = np.zeros((side, side), np.uint8)
        cv2.ellipse(mask, (side // 2, side // 2), (int(side * 0.22), int(side * 0.3)), 0, 0, 360, 255, -1)
        centre = (side // 2, side // 2)
        _, cw, _ = _timed(lambda: cv2.seamlessClone(source, target, mask, centre, cv2.NORMAL_CLONE), 3)
        reg = mask > 0
        t32, s32 = target.astype(np.float32), source.astype(np.float32)
        _, ew, _ = _timed(lambda: poisson_blend(t32, s32, reg, factor=1), 3)
        f = max(1, side // 128)
        _, qw, _ = _timed(lambda: poisson_blend(t32, s32, reg, factor=f), args.repeats)
        exact = poisson_blend(t32, s32, reg, factor=1)
        coarse = poisson_blend(t32, s32, reg, factor=f)
        print(f"{side}x{side}, region {100 * reg.mean():.0f}% of the image: cv2.seamlessClone {min(cw):.0f} ms; "
              f"poisson_blend exact (sparse LU over the region) {min(ew):.0f} ms; coarse x{f} "
              f"{statistics.median(qw):.1f} ms (mean |coarse - exact| {np.abs(coarse - exact)[reg].mean():.2f} grey levels)")
    return 0


def cmd_fill(args) -> int:
    """symmetric_fill alone (the frontal atlas of a 512 px output) on the fixtures after a fit: wall and
    CPU ms per solver of the Poisson correction, and the cascade's distance to the exact LU (grey levels
    of the filled bytes).  On a tree without the ``solver`` keyword: its one solver."""
    import inspect

    from faceedit.fit import fit_face, prepare
    from faceedit.model import load_model
    from faceedit.render.fill import symmetric_fill
    from faceedit.render.frontalize import FILL_KEEP, canonical_face_px, frontal_parts, skin_tile_for
    from faceedit.render.texture import texture_with_confidence

    model = load_model()
    prepare(model)
    parts = frontal_parts(model, skin_tile_for(canonical_face_px(512)))
    atlas = parts.atlas
    solvers = ("direct", "cascade") if "solver" in inspect.signature(symmetric_fill).parameters else (None,)
    walls: dict = {k: [] for k in solvers}
    cpus: dict = {k: [] for k in solvers}
    for path, rgb, lm in _photos(args.limit):
        fit = fit_face(model, lm)
        tex = texture_with_confidence(rgb, model.vertices(fit.identity, fit.expression), fit.pose, atlas,
                                      occluders=parts.occluders)
        out, cells = {}, []
        for solver in solvers:
            opts = {} if solver is None else {"solver": solver}
            symmetric_fill(tex, atlas.mirror, keep=FILL_KEEP, **opts)  # warm
            out[solver], wall, cpu = _timed(lambda: symmetric_fill(tex, atlas.mirror, keep=FILL_KEEP, **opts), args.repeats)
            walls[solver] += wall
            cpus[solver] += cpu
            cells.append(f"{solver or 'fill'} {statistics.median(wall):5.1f} ms wall / {statistics.median(cpu):5.1f} cpu")
        if len(solvers) == 2:
            d = np.abs(out["cascade"].image.astype(int) - out["direct"].image.astype(int))
            cells.append(f"|cascade - direct| max {d.max()} mean {d.mean():.4f} grey levels")
        print(f"{path.name:28s} yaw {fit.pose.yaw:+6.1f}  " + "; ".join(cells))
    print("median: " + "; ".join(f"{k or 'fill'} {statistics.median(walls[k]):.1f} ms wall, {statistics.median(cpus[k]):.1f} ms cpu"
                                 for k in solvers) + f"; load average {os.getloadavg()[0]:.1f}")
    return 0


def cmd_psnr(args) -> int:
    from faceedit.evaluation.frontal_synthetic import METHODS, known_texture, round_trip, symmetrized
    from faceedit.fit import fit_face
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.model import load_model

    model = load_model()
    img = SHARED / "data" / "fixtures" / "takeo.jpg"
    fit = fit_face(model, read_landmarks(img.with_suffix(".pts")))
    size = args.size
    base = known_texture(model, load_image(img).rgb, fit, size=size)
    textures = (("takeo texture as photographed", base), ("symmetrized", symmetrized(model, base, size=size)),
                ("symmetrized, sides lit +-25%", symmetrized(model, base, lighting=0.25, size=size)))
    print("PSNR dB (face region / hidden half / pixels the photo did not see); methods: " + ", ".join(METHODS))
    print("| texture | yaw | unseen | " + " | ".join(METHODS) + " |")
    print("|---|---|---|" + "---|" * len(METHODS))
    for label, tex in textures:
        for yaw in (30.0, 45.0):
            r = round_trip(model, tex, yaw, identity=fit.identity, size=args.size)
            cells = [f"{r.face[m]:.1f} / {r.hidden_half[m]:.1f} / {r.unseen[m]:.1f}" for m in METHODS]
            print(f"| {label} | {yaw:.0f} | {100 * r.unseen_fraction:.0f}% | " + " | ".join(cells) + " |")
    return 0


def cmd_editor(args) -> int:
    """The editor's frontal result view: a landmark drop -> refit -> the new frontal image shown;
    a slider move -> the re-rendered frontal image shown (under Xvfb)."""
    os.environ.setdefault("QT_QPA_PLATFORM", "xcb")
    from PySide6.QtCore import QCoreApplication

    from faceedit.gui.app import make_app
    from faceedit.gui.main_window import MainWindow
    from faceedit.model import load_model

    make_app()
    win = MainWindow(model=load_model())
    win.dialogs.responder = lambda kind, title, text: True
    win.resize(1500, 900)
    win.show()
    photo = SHARED / "data" / "fixtures" / "lfpw_image_0010.jpg"
    win.open_path(photo)
    ctrl, view = win.controller, win.result_view
    win.docks["frontal"].raise_()  # a tab behind the Result dock computes only when in front
    ctrl.wait_settled(120)
    shown: list = []
    ui_cpu: list = []  # the UI thread's own CPU time from the call to each image shown
    view.resultChanged.connect(lambda r: (shown.append(time.perf_counter()), ui_cpu.append(time.thread_time())))

    def wait_shown(t, timeout=30.0):
        while not shown and time.perf_counter() - t < timeout:
            QCoreApplication.processEvents()
            time.sleep(0.0005)
        while view.busy and time.perf_counter() - t < timeout:  # a newer request may follow
            QCoreApplication.processEvents()
        return (shown[-1] - t) * 1000 if shown else float("nan")

    rng = np.random.default_rng(0)
    drop_ms, slider_ms, drop_cpu, slider_cpu = [], [], [], []
    drop_ui, drop_phases, fit_ms = [], [], []
    s = ctrl.session
    for k in range(args.repeats):
        ctrl.wait_settled(60)
        while view.busy:
            QCoreApplication.processEvents()
        i = [8, 4, 12, 33, 48][k % 5]
        shown.clear()
        ui_cpu.clear()
        t, c, u = time.perf_counter(), time.process_time(), time.thread_time()
        ctrl.begin_drag(i)
        ctrl.end_drag(i, s.landmarks[i] + rng.uniform(-4, 4, 2))
        ctrl.wait_settled(60)
        drop_ms.append(wait_shown(t))
        drop_cpu.append(1000 * (time.process_time() - c))
        if ui_cpu:
            drop_ui.append(1000 * (ui_cpu[-1] - u))
            drop_phases.append(dict(getattr(view, "last_phases", {}) or {"wait": 0, "work": 0, "work_cpu": 0, "deliver": 0}))
            fit_ms.append(s.fit.fit_ms)
        while getattr(win.mesh_view, "redraw_pending", False):  # the 3D view's deferred redraw (not in the times above)
            QCoreApplication.processEvents()
        shown.clear()
        t, c = time.perf_counter(), time.process_time()
        ctrl.set_weight("jawOpen", float(rng.uniform(0.1, 0.6)))
        ctrl.end_weight_drag()
        slider_ms.append(wait_shown(t))
        slider_cpu.append(1000 * (time.process_time() - c))
    print(f"landmark drop -> frontal image shown: median {statistics.median(drop_ms):.0f} ms "
          f"(n={len(drop_ms)}, max {max(drop_ms):.0f}); slider move -> shown: median {statistics.median(slider_ms):.0f} ms")
    print(f"process CPU until shown (all threads: fit, 3D view texture and redraw, frontal): drop median "
          f"{statistics.median(drop_cpu):.0f} ms, slider median {statistics.median(slider_cpu):.0f} ms; "
          f"load average {os.getloadavg()[0]:.1f}")
    if drop_phases:
        print(f"drop: settling fit median {statistics.median(fit_ms):.0f} ms; UI thread CPU until shown median "
              f"{statistics.median(drop_ui):.0f} ms; frontal phases (median ms): " + ", ".join(
                  f"{p} {statistics.median(d[p] for d in drop_phases):.0f}" for p in ("wait", "work", "work_cpu", "deliver")))
    print(f"target <= 150 ms after a fit: {'met' if statistics.median(drop_ms) <= 150 else 'MISSED'}")
    win.close()
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--limit", type=int, default=24)
    s.add_argument("--repeats", type=int, default=5)
    s.add_argument("--sample-photo", choices=("default", "on", "off"), default="default",
                   help="frontalize(sample_photo=): seen pixels straight from the photo (default: the product's)")
    for name in ("raster", "poisson", "editor"):
        p = sub.add_parser(name)
        p.add_argument("--repeats", type=int, default=5)
    f = sub.add_parser("fill")
    f.add_argument("--limit", type=int, default=4)
    f.add_argument("--repeats", type=int, default=5)
    p = sub.add_parser("psnr")
    p.add_argument("--size", type=int, default=256)
    args = ap.parse_args(argv)
    return {"speed": cmd_speed, "raster": cmd_raster, "poisson": cmd_poisson, "psnr": cmd_psnr, "fill": cmd_fill,
            "editor": cmd_editor}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
