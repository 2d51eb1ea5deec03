"""Map dlib's CNN (MMOD) face boxes to the HOG detector's box convention (``detect.CNN_BOX_*``).

    .venv/bin/python benchmarks/bench_detectors.py --dataset helen-test --every 4   # writes the raw boxes
    .venv/bin/python benchmarks/calibrate_cnn_box.py build/detectors-helen-test.json

On the annotated HELEN faces both detectors found (IoU >= 0.3), the median ratio of the box sides and the
median offset of the centres (in CNN box sides), and a small grid of maps scored by the
predictor's NME68 in the mapped box, on the even half; the check on the odd half: the IoU of the
mapped CNN box with the HOG box and the predictor's NME68 in each.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from faceedit.evaluation.metrics import all_points_error
from faceedit.io import load_image, read_landmarks
from faceedit.landmarks.detect import box_iou, predict_landmarks

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


def pairs(raw: dict):
    out = []
    for name, v in sorted(raw.items()):
        if not name.startswith("helen-test/"):
            continue
        for h in v["hog0"] or v["hog1"]:
            best = max(v["cnn"], key=lambda c: box_iou(c[:4], h[:4]), default=None)
            # the annotated face (HELEN annotates one face of a group photo per file)
            if best is not None and box_iou(best[:4], h[:4]) >= 0.3 and box_iou(h[:4], v["gt"]) >= 0.3:
                out.append((name, np.array(best[:4]), np.array(h[:4])))
    return out


def params(ps):
    r = []
    for _, c, h in ps:
        cs = np.sqrt((c[2] - c[0]) * (c[3] - c[1]))
        r.append(((h[2] - h[0]) / cs, ((h[0] + h[2]) - (c[0] + c[2])) / 2 / cs, ((h[1] + h[3]) - (c[1] + c[3])) / 2 / cs))
    return np.median(np.array(r), axis=0)


def mapped(c, p):
    cs = np.sqrt((c[2] - c[0]) * (c[3] - c[1]))
    cx, cy = (c[0] + c[2]) / 2 + p[1] * cs, (c[1] + c[3]) / 2 + p[2] * cs
    half = p[0] * cs / 2
    return (cx - half, cy - half, cx + half, cy + half)


def nme(ps, q):
    return float(np.mean([all_points_error(predict_landmarks(_rgb(n), mapped(c, q), variants=1), _truth(n))
                          for n, c, _ in ps]))


def main() -> None:
    raw = json.load(open(sys.argv[1]))
    ps = pairs(raw)
    even, odd = ps[0::2], ps[1::2]
    p = params(even)
    print(f"{len(ps)} HELEN faces found by both; even half ({len(even)}): median HOG/CNN scale {p[0]:.3f}, "
          f"dx {p[1]:.3f}, dy {p[2]:.3f}")
    grid = [(s, 0.0, dy) for s in (0.95, 1.0, 1.05) for dy in (0.0, 0.05, 0.1)] + [tuple(p)]
    scores = {q: nme(even, q) for q in grid}
    best = min(scores, key=scores.get)
    for q in grid:
        print(f"  even: scale {q[0]:.3f} dx {q[1]:.3f} dy {q[2]:.3f}: NME68 {scores[q]:.4f}")
    print(f"  chosen on the even half: scale {best[0]:.3f} dx {best[1]:.3f} dy {best[2]:.3f}")
    for label, q in (("raw CNN box", (1.0, 0.0, 0.0)), ("median HOG/CNN map", p), ("chosen", best)):
        ious = [box_iou(mapped(c, q), tuple(h)) for _, c, h in odd]
        errs = [all_points_error(predict_landmarks(_rgb(name), mapped(c, q), variants=1), _truth(name))
               for name, c, _ in odd]
        print(f"  odd half ({len(odd)}), {label}: median IoU with the HOG box {np.median(ious):.3f}, "
              f"min {np.min(ious):.3f}; predictor NME68 mean {np.mean(errs):.4f}, median {np.median(errs):.4f}")
    errs = [all_points_error(predict_landmarks(_rgb(name), tuple(h), variants=1), _truth(name)) for name, _, h in odd]
    print(f"  odd half, the HOG box itself: NME68 mean {np.mean(errs):.4f}, median {np.median(errs):.4f}")


def _rgb(name):
    ds, stem = name.split("/")
    return load_image(SHARED / ds / f"{stem}.jpg").rgb


def _truth(name):
    ds, stem = name.split("/")
    return read_landmarks(SHARED / ds / f"{stem}.pts")


if __name__ == "__main__":
    main()
