"""Benchmark: how many annotated faces dlib's HOG and CNN (MMOD) detectors find, and the CNN's cost (issue 11).

    .venv/bin/python benchmarks/bench_detectors.py --every 4            # collect (slow: ~3 s a photo)
    .venv/bin/python benchmarks/bench_detectors.py --summary build/detectors-raw.json   # counts only

For every photo of fixtures/, aflw2000-subset/ and every ``--every``-th of helen-test/ (by name):
the raw boxes of the HOG detector at upsample 0 and 1 (full image; these photos are <= 1024 px)
and of the CNN detector as ``faceedit.landmarks.detect`` runs it (a copy at most CNN_MAX_SIDE px
long, level 0; its time), and the annotation's detector-style box (``face_box_from_landmarks``).
A detector *finds* the annotated face when one of its boxes overlaps that box by IoU >= 0.3.
The raw JSON also feeds ``benchmarks/calibrate_cnn_box.py``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATASETS = ("fixtures", "aflw2000-subset", "helen-test")


def collect(shared: Path, every: int, out: Path) -> dict:
    import cv2

    from faceedit.io import load_image, read_landmarks
    from faceedit.landmarks.detect import CNN_MAX_SIDE, face_box_from_landmarks, load_cnn_detector, load_models

    cnn = load_cnn_detector()
    hog, _ = load_models()
    raw = {}
    for ds in DATASETS:
        names = sorted((shared / "data" / ds).glob("*.pts"))[:: every if ds == "helen-test" else 1]
        for pts in names:
            img = next(pts.with_suffix(s) for s in (".jpg", ".png") if pts.with_suffix(s).exists())
            rgb = load_image(img).rgb
            h, w = rgb.shape[:2]
            s = min(1.0, CNN_MAX_SIDE / max(h, w))
            small = np.ascontiguousarray(cv2.resize(rgb, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)) \
                if s < 1 else rgb
            sx, sy = small.shape[1] / w, small.shape[0] / h
            t = time.perf_counter()
            found = cnn(small, 0)
            cnn_ms = (time.perf_counter() - t) * 1000
            cb = [(d.rect.left() / sx, d.rect.top() / sy, (d.rect.right() + 1) / sx, (d.rect.bottom() + 1) / sy,
                   d.confidence) for d in found]
            hb = []
            for level in (0, 1):
                rects, scores, _ = hog.run(rgb, level, 0.0)
                hb.append([(r.left(), r.top(), r.right() + 1, r.bottom() + 1, sc) for r, sc in zip(rects, scores)])
            raw[f"{ds}/{pts.stem}"] = dict(size=(w, h), gt=face_box_from_landmarks(read_landmarks(pts)), cnn=cb,
                                           cnn_ms=cnn_ms, hog0=hb[0], hog1=hb[1])
            out.write_text(json.dumps(raw))  # kept as it grows: the run is long
    return raw


def summary(raw: dict) -> None:
    from faceedit.landmarks.detect import box_iou

    def finds(boxes, gt):
        return any(box_iou(b[:4], gt) >= 0.3 for b in boxes)

    for ds in DATASETS:
        rows = {k: v for k, v in raw.items() if k.startswith(ds + "/")}
        if not rows:
            continue
        h0 = [finds(v["hog0"], v["gt"]) for v in rows.values()]
        h01 = [finds(v["hog0"] or v["hog1"], v["gt"]) for v in rows.values()]  # the ladder: 1 only when 0 found nothing
        c = [finds(v["cnn"], v["gt"]) for v in rows.values()]
        auto = [a or (not rows[k]["hog0"] and not rows[k]["hog1"] and cc) for (k, a, cc) in zip(rows, h01, c)]
        ms = np.array([v["cnn_ms"] for v in rows.values()])
        sizes = [max(v["size"]) for v in rows.values()]
        print(f"{ds} ({len(rows)} photos, longest side {min(sizes)}-{max(sizes)} px): annotated face found by "
              f"HOG level 0 {sum(h0)}, HOG ladder 0-1 {sum(h01)}, CNN {sum(c)}, auto (HOG, CNN when HOG finds "
              f"nothing) {sum(auto)}; CNN time per photo median {np.median(ms):.0f} ms (min {ms.min():.0f}, "
              f"max {ms.max():.0f})")
        missed = [k.split("/")[1] for k, a in zip(rows, h01) if not a]
        if missed:
            print(f"  missed by HOG: {', '.join(missed)}; of these the CNN finds "
                  f"{', '.join(k for k in missed if finds(rows[ds + '/' + k]['cnn'], rows[ds + '/' + k]['gt'])) or 'none'}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--every", type=int, default=4, help="every N-th HELEN photo (default 4)")
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--summary", type=Path, help="only summarise this raw JSON")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "detectors-raw.json")
    args = ap.parse_args()
    if args.summary:
        raw = json.loads(args.summary.read_text())
    else:
        args.out.parent.mkdir(exist_ok=True)
        raw = collect(args.shared, args.every, args.out)
    summary(raw)


if __name__ == "__main__":
    main()
