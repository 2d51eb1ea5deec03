"""dlib's 68-point predictor vs its numpy form (faceedit.landmarks.tree_predictor), issue 13.

    .venv/bin/python benchmarks/bench_predictor.py [--photos 40] [--repeats 5]

Loads (each in a fresh process, median of ``--repeats``, wall and CPU ms): dlib's
``shape_predictor(.dat)``, ``get_frontal_face_detector()``, the numpy predictor from the cache, the
saved detector.  Then on the fixtures and the first ``--photos`` HELEN test photos (HOG boxes;
colour, mirrored and grey): how many points agree and ms per prediction of each.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"

LOADS = {
    "dlib shape_predictor(.dat)": "import dlib; from faceedit.landmarks.detect import model_file; "
                                  "dlib.shape_predictor(model_file('shape_predictor_68_face_landmarks.dat'))",
    "dlib get_frontal_face_detector()": "import dlib; dlib.get_frontal_face_detector()",
    "numpy predictor from the cache": "from faceedit.landmarks import tree_predictor; "
                                      "from faceedit.landmarks.detect import model_file; "
                                      "assert tree_predictor.load(model_file('shape_predictor_68_face_landmarks.dat'))",
    "saved detector (frontal_detector())": "import dlib; from faceedit.landmarks.detect import frontal_detector; "
                                           "frontal_detector()",
}


def time_load(code: str, repeats: int) -> dict:
    prog = ("import time; import faceedit.landmarks.detect; t = time.perf_counter(); c = time.process_time(); "
            f"{code}; print((time.perf_counter() - t) * 1000, (time.process_time() - c) * 1000)")
    walls, cpus = [], []
    for _ in range(repeats):
        out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True, check=True)
        w, c = map(float, out.stdout.split())
        walls.append(w)
        cpus.append(c)
    return {"wall_ms": round(statistics.median(walls), 1), "cpu_ms": round(statistics.median(cpus), 1)}


def compare(n_photos: int) -> dict:
    import dlib
    import numpy as np

    from faceedit.io.images import load_image
    from faceedit.landmarks import tree_predictor
    from faceedit.landmarks.detect import model_file

    dat = model_file("shape_predictor_68_face_landmarks.dat")
    fast = tree_predictor.load(dat)
    if fast is None:
        raise SystemExit("no converted predictor in the cache: run `faceedit model install` first")
    slow = dlib.shape_predictor(dat)
    hog = dlib.get_frontal_face_detector()
    photos = sorted((SHARED / "data" / "fixtures").glob("*.jpg")) + \
        sorted((SHARED / "data" / "helen-test").glob("*.jpg"))[:n_photos]
    same = total = calls = 0
    t_dlib = t_np = 0.0
    for path in photos:
        rgb = np.ascontiguousarray(load_image(path).rgb)
        for r in hog(rgb, 0)[:2]:
            rect = (r.left(), r.top(), r.right(), r.bottom())
            for img in (rgb, np.ascontiguousarray(rgb[:, ::-1]), np.ascontiguousarray(rgb[..., 1])):
                t = time.perf_counter()
                s = slow(img, r)
                a = np.array([(s.part(i).x, s.part(i).y) for i in range(68)])
                t_dlib += time.perf_counter() - t
                t = time.perf_counter()
                b = fast(img, rect)
                t_np += time.perf_counter() - t
                same += int((a == b).all(1).sum())
                total += 68
                calls += 1
    return {"photos": len(photos), "predictions": calls, "points": total, "identical_points": same,
            "dlib_ms_per_prediction": round(t_dlib * 1000 / calls, 2),
            "numpy_ms_per_prediction": round(t_np * 1000 / calls, 2)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photos", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    import os

    out = {"load_average": round(os.getloadavg()[0], 1),
           "loads": {name: time_load(code, args.repeats) for name, code in LOADS.items()}}
    out["predictions"] = compare(args.photos)
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
