"""Benchmark: which face is the main subject, and do landmarks belong to the photo (issue 7, items 9, 10).

    .venv/bin/python benchmarks/bench_faces.py --split even   # the half AGREE_IOU was chosen on
    .venv/bin/python benchmarks/bench_faces.py --split odd    # the half the results are reported on

On the 330 HELEN test faces (sorted by name, even or odd positions), for each photo:

1. The face chosen without a box, by the old rule (highest detector score) and the new one
   (``landmarks.detect.main_face``: the largest box), with the detector's automatic ladder and
   with levels 0 and 1 always merged, against the annotation ("wrong face": normalized error
   > 0.5).  HELEN annotates one face per file even in group photos (NAME_1, NAME_2, ... are the
   faces of one photo), so this counts how often the annotated face is not the one chosen; it
   is not a measure of which face is the "main subject".
2. ``landmarks.validate``: the photo's own annotation and the next photo's annotation, checked
   against the faces the detector finds (``detector_agreement`` IoU, warnings at thresholds).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from faceedit.io import load_image, read_landmarks
from faceedit.landmarks import normalized_error
from faceedit.landmarks.detect import box_iou, detect_faces, main_face
from faceedit.landmarks.validate import AGREE_IOU, detector_agreement, points_inside

ROOT = Path(__file__).resolve().parents[1]
WRONG_FACE = 0.5


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", choices=("even", "odd"), required=True)
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    args = ap.parse_args()
    root = args.shared / "data" / "helen-test"
    names = sorted(p.stem for p in root.glob("*.pts"))
    names = names[0::2] if args.split == "even" else names[1::2]
    rows, photos, t_ladder, t_both = [], [], [], []
    for n in names:
        image = load_image(root / f"{n}.jpg")
        truth = read_landmarks(root / f"{n}.pts")
        t = time.perf_counter()
        ladder = detect_faces(image.rgb)
        t_ladder.append(time.perf_counter() - t)
        t = time.perf_counter()
        f0, f1 = detect_faces(image.rgb, upsample=0), detect_faces(image.rgb, upsample=1)
        t_both.append(time.perf_counter() - t)
        merged = list(f0) + [f for f in f1 if all(box_iou(f.box, g.box) < 0.3 for g in f0)] or ladder

        def err(faces, pick):
            return normalized_error(faces[pick(faces)].landmarks, truth) if faces else np.nan

        by_score = lambda faces: int(np.argmax([f.score for f in faces]))  # noqa: E731
        rows.append((len(ladder), err(ladder, by_score), err(ladder, main_face), err(merged, main_face)))
        photos.append((image.size, truth, [f.box for f in ladder]))
    a = np.array(rows, float)
    print(f"HELEN {args.split} half: {len(rows)} photos, {int(np.sum(a[:, 0] > 1))} with more than one face "
          f"found, {int(np.sum(a[:, 0] == 0))} with none")
    print("\n| rule | annotated face not chosen | median normalized error |\n|---|---:|---:|")
    for i, name in ((1, "ladder, highest score (old)"), (2, "ladder, largest (main_face)"),
                    (3, "levels 0+1 merged, largest")):
        e = a[:, i]
        print(f"| {name} | {int(np.sum(e > WRONG_FACE))} | {np.nanmedian(e):.4f} |")
    print(f"\ndetection: ladder {np.mean(t_ladder):.3f} s, levels 0+1 {np.mean(t_both):.3f} s per photo (mean)")

    own, other, outside = [], [], []
    for i, (size, truth, boxes) in enumerate(photos):
        outside.append(int((~points_inside(truth, size)).sum()))
        if not boxes:
            continue
        own.append(detector_agreement(truth, boxes))
        _, next_truth, _ = photos[(i + 1) % len(photos)]  # another photo's annotation on this photo
        other.append(detector_agreement(next_truth, boxes) if points_inside(next_truth, size).any() else -1.0)
    own, other = np.array(own), np.array(other)
    print(f"\nlandmark checks on {len(own)} photos with a detected face; own annotation IoU min "
          f"{own.min():.3f}, 1% {np.quantile(own, 0.01):.3f}, median {np.median(own):.3f}; "
          f"own annotations with points outside the photo: {sum(o > 0 for o in outside)}/{len(outside)}")
    print("\n| IoU threshold | own annotation warned | another photo's annotation warned or refused |\n|---|---:|---:|")
    for t in sorted({0.3, AGREE_IOU, 0.6}):
        mark = " (AGREE_IOU)" if t == AGREE_IOU else ""
        print(f"| {t}{mark} | {int(np.sum(own < t))}/{len(own)} | {int(np.sum(other < t))}/{len(other)} "
              f"(refused {int(np.sum(other < 0))}) |")


if __name__ == "__main__":
    main()
