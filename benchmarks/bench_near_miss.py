"""How often detection confirms a larger near miss with the CNN detector, and what it costs.

The HOG detector reports faces down to ``NEAR_MISS_SCORE``; a near miss much larger than every
confident face (``larger_near_misses``) is confirmed by the CNN detector on a crop
(``confirm_face``).  This counts, per data set, the photos where that happens and times the
confirmations.  Nothing here is tuned: the thresholds were set on the breakingbad fixture.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_near_miss.py \
        ../shared/data/helen-test ../shared/data/london-set ../shared/data/aflw2000-subset \
        ../shared/data/fixtures ../shared/data/lfw-dev --every 4
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from faceedit.io.images import load_image
from faceedit.landmarks.detect import (
    NEAR_MISS_SCORE, _detection_copy, confirm_face, larger_near_misses, load_models,
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--every", type=int, default=1, help="every k-th photo of each folder (sorted)")
    args = ap.parse_args()
    detector, _ = load_models()
    for folder in args.folders:
        photos = sorted(p for p in folder.rglob("*") if p.suffix.lower() in (".jpg", ".png"))[::args.every]
        hits, ms = [], []
        for p in photos:
            rgb = load_image(p).rgb
            small, sx, sy = _detection_copy(rgb)
            rects, scores, _ = detector.run(small, 0, NEAR_MISS_SCORE)
            boxes = [((r.left() / sx, r.top() / sy, (r.right() + 1) / sx, (r.bottom() + 1) / sy), float(s))
                     for r, s in zip(rects, scores)]
            for box, score in larger_near_misses(boxes):
                t = time.perf_counter()
                ok = confirm_face(rgb, box)
                ms.append((time.perf_counter() - t) * 1000)
                hits.append((p.name, round(score, 2), ok))
        print(f"{folder}: {len(photos)} photos, {len(hits)} larger near misses "
              f"({sum(ok for *_, ok in hits)} confirmed)"
              + (f", confirmation median {np.median(ms):.0f} ms" if ms else "") + (f": {hits}" if hits else ""))


if __name__ == "__main__":
    main()
