"""A/B in one process, interleaved: frontalize 512 px (background photo) with keep_pitch False / True on 8 lfw-dev photos.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/ab_keep_pitch.py   # from the repository root
"""
import csv
import os
import time

import numpy as np

from faceedit.model import load_model
from faceedit.io.images import load_image
from faceedit.evaluation.identity import detect_box
from faceedit.fit import fit_face
from faceedit.render.frontalize import frontalize
m = load_model(os.environ["FACEEDIT_MODEL"])
rows = [r for r in csv.DictReader(open("../shared/data/lfw-dev/manifest.csv")) if r["role"] == "probe"][::150][:8]
items = []
for r in rows:
    p = load_image("../shared/data/lfw-dev/" + r["path"]).rgb
    items.append((p, fit_face(m, detect_box(p, None)[2])))
for p, f in items[:2]:
    frontalize(p, m, f, size=512, background="photo")
res = {False: ([], []), True: ([], [])}
for rep in range(3):
    for p, f in items:
        for kp in (False, True):
            c0, t0 = time.process_time(), time.perf_counter()
            frontalize(p, m, f, size=512, background="photo", keep_pitch=kp)
            res[kp][0].append(1000 * (time.perf_counter() - t0)); res[kp][1].append(1000 * (time.process_time() - c0))
for kp, (w, c) in res.items():
    print(f"keep_pitch={kp}: median {np.median(w):.1f} ms wall, {np.median(c):.1f} ms CPU (n={len(w)})")
