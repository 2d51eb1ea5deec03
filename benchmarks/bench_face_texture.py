"""The 3D view's texture after a fit: ``faceedit.fit.export.face_texture`` CPU and wall time per call.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_face_texture.py \\
        [--compare OLD_TREE] [--processes 3] [--calls 5] [--save OUT.npz]

Photos: London 001_neutral and 002_smiling (1350 px, dlib's 68 points) and the breakingbad and takeo
fixtures (their .pts).  Each process fits them once, calls ``face_texture`` once to warm up, then
``--calls`` times per photo, each with a fresh fitted mesh (``FitResult.cached_mesh_vertices``'
cache cleared: a new fit per landmark drop), and prints CPU (``time.process_time``: all threads)
and wall medians.  ``--compare DIR``: processes of the faceedit package in DIR (``git archive`` of
main, with its compiled .so files) first on PYTHONPATH alternate with this tree's, so both see the
same load.  ``--save``: the textures and interior colours of this tree (to compare bytes).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "data"
PHOTOS = ("london-set/001_neutral.jpg", "london-set/002_smiling.jpg", "fixtures/breakingbad.jpg", "fixtures/takeo.jpg")


def child(calls: int, save: str | None) -> None:
    import numpy as np

    from faceedit.fit import fit_face
    from faceedit.fit.export import face_texture
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.landmarks import detect_landmarks
    from faceedit.model import load_model
    from faceedit.precompute import texture_atlas

    try:
        import faceedit.fit.result as fit_result
    except ImportError:  # pragma: no cover
        fit_result = None
    model = load_model()
    texture_atlas(model)
    out, arrays = {}, {}
    for name in PHOTOS:
        path = DATA / name
        rgb = load_image(path).rgb
        pts = path.with_suffix(".pts")
        fit = fit_face(model, read_landmarks(pts) if pts.exists() else detect_landmarks(rgb).landmarks)
        face_texture(model, fit, rgb)
        cpu, wall = [], []
        for _ in range(calls):
            cache = getattr(fit_result, "_MESH_CACHE", None)
            if cache is not None:
                cache.clear()
            t, w = time.process_time(), time.perf_counter()
            tex, colors = face_texture(model, fit, rgb)
            cpu.append((time.process_time() - t) * 1000)
            wall.append((time.perf_counter() - w) * 1000)
        out[name] = {"cpu_ms": round(statistics.median(cpu), 1), "wall_ms": round(statistics.median(wall), 1)}
        key = name.replace("/", "_")
        arrays[key], arrays[key + "_colors"] = tex.image, colors
    if save:
        np.savez_compressed(save, **arrays)
    print(json.dumps(out))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", type=Path, metavar="DIR")
    ap.add_argument("--processes", type=int, default=3)
    ap.add_argument("--calls", type=int, default=5)
    ap.add_argument("--save", help="save this tree's textures and interior colours (.npz)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        child(args.calls, args.save)
        return 0
    versions = {"this": None} if args.compare is None else {"before": args.compare.resolve(), "this": None}
    rows: dict = {v: [] for v in versions}
    for i in range(args.processes):
        for version, folder in versions.items():
            env = dict(os.environ)
            if folder is not None:
                env["PYTHONPATH"] = str(folder) + os.pathsep + env.get("PYTHONPATH", "")
            cmd = [sys.executable, __file__, "--child", "--calls", str(args.calls)]
            if args.save and folder is None and i == 0:
                cmd += ["--save", args.save]
            load = os.getloadavg()[0]
            p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
            if p.returncode != 0:
                print(p.stderr[-3000:], file=sys.stderr)
                return 1
            rows[version].append(json.loads(p.stdout.strip().splitlines()[-1]))
            print(version, f"load {load:.1f}", p.stdout.strip().splitlines()[-1], flush=True)
    print("medians over the processes:")
    for version in versions:
        for name in PHOTOS:
            cpu = statistics.median(r[name]["cpu_ms"] for r in rows[version])
            wall = statistics.median(r[name]["wall_ms"] for r in rows[version])
            print(f"  {version:6s} {name:30s} cpu {cpu:6.1f} ms  wall {wall:6.1f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
