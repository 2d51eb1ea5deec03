"""Benchmark of the fitting engine on real annotated photos (../shared/data, read in place).

    /tmp/venv-dev/bin/python benchmarks/bench_fit.py [--limit N] [--methods adaptive,fixed,candidates] [--eos DIR]

For each method over the HELEN test set (the annotated .pts as input): median / mean / p90 fit
time (all rounds), mean rounds, contour error (mean distance of iBUG 0-16 between annotation and
fitted projection / outer-eye-corner distance 36-45) overall and per |yaw| bin (yaw of the adaptive
fit), inner-landmark error; then warm refits after a landmark drag, 30 repeated fits of one input
(determinism), and the AFLW2000-3D subset's pose errors. The speed target (median adaptive fit
<= 25 ms on a 2-core machine; issue 11: <= 16 ms) lives here, not in the unit tests.
``--eos ../shared/anchors/eos-sfm``: eos-py fits the same landmarks in the same run, each face
right after its adaptive fit (so both see the same machine load), and the ratio is printed.
Times are wall ms of the fit alone (``FitResult.fit_ms``); CPU ms (``time.process_time``) too.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
BINS = ((0, 15), (15, 30), (30, 90))


def contour_error(pred: np.ndarray, ann: np.ndarray) -> float:
    return float(np.linalg.norm(pred[:17] - ann[:17], axis=1).mean() / np.linalg.norm(ann[36] - ann[45]))


def inner_error(pred: np.ndarray, ann: np.ndarray) -> float:
    return float(np.linalg.norm(pred[17:] - ann[17:], axis=1).mean() / np.linalg.norm(ann[36] - ann[45]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=0, help="use only the first N HELEN faces")
    ap.add_argument("--methods", default="adaptive,fixed,candidates")
    ap.add_argument("--eos", default=None, help="eos model folder (e.g. ../shared/anchors/eos-sfm): time eos-py too")
    args = ap.parse_args(argv)

    from faceedit.fit import fit_face, prepare
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.model import load_model

    model = load_model()
    t0 = time.perf_counter()
    prepare(model)
    print(f"prepare(model): {1000 * (time.perf_counter() - t0):.0f} ms (once per model)")
    files = sorted((SHARED / "data" / "helen-test").glob("*.pts"))
    if args.limit:
        files = files[: args.limit]
    faces = [read_landmarks(f) for f in files]
    methods = [m for m in args.methods.split(",") if m]
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    print(f"HELEN test: {len(faces)} faces, {os.cpu_count()} cores, load average {load:.2f}")
    fit_face(model, faces[0], "adaptive")  # warm the code paths

    eos = sizes = None
    if args.eos:
        from PIL import Image

        from faceedit.evaluation.eos_runner import EosFitter

        eos = EosFitter(args.eos)
        sizes = [Image.open(f.with_suffix(".jpg")).size for f in files]
        eos.fit(faces[0], *sizes[0])  # warm
    res, cpu, eos_ms, eos_cpu = {}, {}, [], []
    for m in methods:
        rows, cpus = [], []
        for i, L in enumerate(faces):
            c0 = time.process_time()
            r = fit_face(model, L, m)
            cpus.append(1000 * (time.process_time() - c0))
            rows.append((r.fit_ms, len(r.rounds), contour_error(r.landmarks_2d, L), inner_error(r.landmarks_2d, L), r.pose.yaw))
            if eos is not None and m == "adaptive":
                c0 = time.process_time()
                eos_ms.append(eos.fit(L, *sizes[i]).fit_ms)
                eos_cpu.append(1000 * (time.process_time() - c0))
        res[m] = np.array(rows)
        cpu[m] = np.array(cpus)
    yaw_ref = res["adaptive"][:, 4] if "adaptive" in res else res[methods[0]][:, 4]
    bins = [(a, b, (np.abs(yaw_ref) >= a) & (np.abs(yaw_ref) < b)) for a, b in BINS]

    head = f"{'method':<11}{'median ms':>10}{'mean ms':>9}{'p90 ms':>8}{'rounds':>8}{'contour':>9}{'inner':>8}"
    head += "".join(f"{f'|yaw| {a}-{b}':>15}" for a, b, _ in bins)
    print()
    print(head)
    print("-" * len(head))
    for m, v in res.items():
        line = (f"{m:<11}{np.median(v[:, 0]):>10.1f}{v[:, 0].mean():>9.1f}{np.percentile(v[:, 0], 90):>8.1f}"
                f"{v[:, 1].mean():>8.2f}{v[:, 2].mean():>9.4f}{v[:, 3].mean():>8.4f}")
        line += "".join(f"{v[sel, 2].mean():>9.4f} (n={sel.sum():>3})" if sel.any() else f"{'-':>15}" for _, _, sel in bins)
        print(line)
    print("CPU ms per fit (median): " + ", ".join(f"{m} {np.median(c):.1f}" for m, c in cpu.items()))
    if eos_ms:
        a = np.median(res["adaptive"][:, 0])
        print(f"eos-py (same landmarks, interleaved with the adaptive fits): median {np.median(eos_ms):.1f} ms wall "
              f"(CPU {np.median(eos_cpu):.1f} ms incl. the landmark conversion); adaptive {a:.1f} ms wall "
              f"(CPU {np.median(cpu['adaptive']):.1f}): eos / adaptive = {np.median(eos_ms) / a:.2f}x "
              f"(CPU {np.median(eos_cpu) / np.median(cpu['adaptive']):.2f}x)")

    # warm refits: the editor drags one landmark by 3 px and refits from the previous result
    warm_ms, cold_ms = [], []
    rng = np.random.default_rng(0)
    for L in faces[: min(60, len(faces))]:
        base = fit_face(model, L, "adaptive")
        moved = L.copy()
        moved[rng.integers(0, 68)] += rng.normal(size=2) * 3.0
        w = fit_face(model, moved, "adaptive", init=base)
        warm_ms.append(w.fit_ms)
        cold_ms.append(fit_face(model, moved, "adaptive").fit_ms)
    print(f"\nwarm refit after a 3 px drag (adaptive, {len(warm_ms)} faces): median {np.median(warm_ms):.1f} ms "
          f"(cold fit of the same input: {np.median(cold_ms):.1f} ms)")

    # determinism: 30 fits of one input
    ref = fit_face(model, faces[0], "adaptive")
    dev = 0.0
    for _ in range(30):
        r = fit_face(model, faces[0], "adaptive")
        dev = max(dev, float(np.abs(r.landmarks_2d - ref.landmarks_2d).max()), float(np.abs(r.identity - ref.identity).max()))
    print(f"30 repeated fits: max deviation {dev:.2e} ({'OK' if dev <= 1e-6 else 'NOT deterministic'})")

    # AFLW2000-3D subset: pose against pose.json (3D-convention contour -> the fixed method)
    root = SHARED / "data" / "aflw2000-subset"
    poses = json.loads((root / "pose.json").read_text())
    print("\nAFLW2000-3D subset (fitted - pose.json, degrees)")
    print(f"{'image':<12}{'yaw':>7}{'fixed':>8}{'adaptive':>9}{'pitch':>7}{'fixed':>8}{'roll':>7}{'fixed':>8}")
    errs = {"fixed": [], "adaptive": []}
    for p in poses:
        L = read_landmarks(root / f"{p['name']}.pts")
        rf = fit_face(model, L, "fixed")
        ra = fit_face(model, L, "adaptive")
        errs["fixed"].append(rf.pose.yaw - p["yaw_deg"])
        errs["adaptive"].append(ra.pose.yaw - p["yaw_deg"])
        print(f"{p['name']:<12}{p['yaw_deg']:>7.1f}{rf.pose.yaw - p['yaw_deg']:>+8.1f}{ra.pose.yaw - p['yaw_deg']:>+9.1f}"
              f"{p['pitch_deg']:>7.1f}{rf.pose.pitch - p['pitch_deg']:>+8.1f}{p['roll_deg']:>7.1f}{rf.pose.roll - p['roll_deg']:>+8.1f}")
    for m, e in errs.items():
        print(f"  mean |yaw error| {m}: {np.mean(np.abs(e)):.2f} deg, max {np.max(np.abs(e)):.2f}")
    for limit in (25.0, 16.0):
        ok = "adaptive" not in res or np.median(res["adaptive"][:, 0]) <= limit
        print(f"speed target (median adaptive fit <= {limit:.0f} ms): {'met' if ok else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
