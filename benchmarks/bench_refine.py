"""Benchmark: refined landmarks (mean of 1, 2, 4, 8 predictor variants) -- error against time.

    .venv/bin/python benchmarks/bench_refine.py [--dataset ../shared/data/helen-test] [--limit N]
        [--json /tmp/bench-refine.json]

Protocol (the box rule of ``faceedit eval``): for each image of the dataset, sorted by name,
dlib's detector is run on the box of the annotated points with a single prediction
(``detect_landmarks(rgb, box=face_box_from_landmarks(annotation), variants=1)``); then, in the box
of the face found, ``predict_landmarks(rgb, box, variants=n)`` for n = 1, 2 (photo + mirror),
4 and 8 (:mod:`faceedit.landmarks.refine`), each timed on its own.

Errors, each divided by the annotation's outer-eye-corner distance (iBUG 36-45): ``contour``
(iBUG 0-16, ``faceedit.evaluation.metrics.contour_error``, the detector row of ``faceedit eval``)
and ``nme68`` (all 68 points).  Reported on two halves: ``even`` (indices 0, 2, 4, ...), where
the default is chosen, and ``odd`` (1, 3, 5, ...), where it is checked.  Choice rule: the smallest
n whose even-half contour error is within 1 % of the best n's.  The alternatives for the four
variants (photo + mirror + y-shifted boxes, + scaled boxes, + x-shifted boxes) are printed for
the even half only; the best of them came first in ``refine.VARIANTS``.

Time per face: median over the images of the landmark stage for n variants (ms), and that plus
the median single-prediction detection time (the whole ``detect_landmarks`` call).  Run it with
nothing else heavy on the machine; the load average is printed.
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
sys.path.insert(0, str(ROOT))
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
COUNTS = (1, 2, 4, 8)
# variant subsets of size 4 compared on the even half (indices into refine.VARIANTS)
FOUR = {"mirror + y shifts (the order of refine.VARIANTS)": (0, 1, 2, 3), "mirror + scales": (0, 1, 4, 5),
        "mirror + x shifts": (0, 1, 6, 7)}
TIE = 0.01  # relative: a larger n must beat the smaller one by more than this


def measure(dataset_dir: Path, limit: int | None) -> list[dict]:
    from tqdm import tqdm

    from faceedit.evaluation.dataset import load_dataset
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.landmarks.detect import _predict, detect_landmarks, face_box_from_landmarks, load_models
    from faceedit.landmarks.detect import predict_landmarks as predict
    from faceedit.landmarks.refine import predict_variants

    _, predictor = load_models()
    ds = load_dataset(dataset_dir, limit=limit)
    rows = []
    for sample in tqdm(ds.samples, desc="refine", unit="img", leave=False):
        rgb = load_image(sample.image_path).rgb
        ann = np.asarray(read_landmarks(sample.landmarks_path), np.float64)
        t0 = time.perf_counter()
        det = detect_landmarks(rgb, box=face_box_from_landmarks(ann), variants=1)
        detect_ms = (time.perf_counter() - t0) * 1000
        rec = {"name": sample.name, "source": det.source, "detect_ms": detect_ms, "ms": {}, "points": {}}
        for n in COUNTS:
            t0 = time.perf_counter()
            rec["points"][n] = predict(rgb, det.box, n)
            rec["ms"][n] = (time.perf_counter() - t0) * 1000
        rec["all"] = predict_variants(lambda im, b: _predict(predictor, im, b), rgb, det.box, 8)
        rec["annotation"] = ann
        rows.append(rec)
    return rows


def errors(points: np.ndarray, ann: np.ndarray) -> tuple[float, float]:
    from faceedit.evaluation.metrics import all_points_error, contour_error

    return contour_error(points, ann), all_points_error(points, ann)


def table(rows: list[dict]) -> tuple[list[str], dict]:
    detect = float(np.median([r["detect_ms"] for r in rows]))
    single = float(np.median([r["ms"][1] for r in rows]))
    lines = ["| variants | contour | NME68 | landmark stage ms (median) | detection + variants ms |",
             "|---:|---:|---:|---:|---:|"]
    res = {}
    for n in COUNTS:
        e = np.array([errors(r["points"][n], r["annotation"]) for r in rows])
        ms = float(np.median([r["ms"][n] for r in rows]))
        res[n] = {"contour": float(e[:, 0].mean()), "nme68": float(e[:, 1].mean()), "stage_ms": ms,
                  "total_ms": detect - single + ms}
        lines.append(f"| {n} | {res[n]['contour']:.4f} | {res[n]['nme68']:.4f} | {ms:.1f} | "
                     f"{res[n]['total_ms']:.1f} |")
    return lines, res


def choose(res: dict) -> int:
    best = min(res[n]["contour"] for n in COUNTS)
    return min(n for n in COUNTS if res[n]["contour"] <= best * (1 + TIE))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, default=SHARED / "data" / "helen-test")
    ap.add_argument("--limit", type=int)
    ap.add_argument("--json", type=Path, help="write the per-half results as JSON")
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    t0 = time.perf_counter()
    rows = measure(args.dataset, args.limit)
    # the predictions are deterministic: the timed n-variant call and the stacked variants agree
    for r in rows:
        for n in COUNTS:
            assert np.allclose(r["points"][n], r["all"][:n].mean(0)), r["name"]
    halves = {"even": rows[0::2], "odd": rows[1::2]}
    out = {}
    for name, part in halves.items():
        lines, res = table(part)
        out[name] = res
        role = "choose the default" if name == "even" else "check"
        print(f"\n### {name} half ({len(part)} faces, {role})\n")
        print("\n".join(lines))
    chosen = choose(out["even"])
    print(f"\nchosen on the even half (smallest n within {TIE:.0%} of the best contour error): {chosen}")
    print("\nfour variants, even half (contour / NME68):")
    for label, idx in FOUR.items():
        e = np.array([errors(r["all"][list(idx)].mean(0), r["annotation"]) for r in halves["even"]])
        print(f"  {label}: {e[:, 0].mean():.4f} / {e[:, 1].mean():.4f}")
    srcs = {}
    for r in rows:
        srcs[r["source"]] = srcs.get(r["source"], 0) + 1
    print(f"\nfaces by detection source: {srcs}; {time.perf_counter() - t0:.0f} s; "
          f"load average after: {os.getloadavg()[0]:.2f}")
    from faceedit.landmarks.refine import DEFAULT_VARIANTS

    if chosen != DEFAULT_VARIANTS:
        print(f"NOTE: refine.DEFAULT_VARIANTS is {DEFAULT_VARIANTS}, the measurement chose {chosen}")
    if args.json:
        args.json.write_text(json.dumps({"chosen": chosen, "halves": out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
