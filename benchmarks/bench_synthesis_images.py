"""Expression synthesis images of two source trees compared (A/B of a speed change: the full result
must not change, the preview should stay near it).  Reports numbers, asserts nothing.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_synthesis_images.py dump build/syn_branch.npz
    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/run_with_source.py /tmp/base \\
        benchmarks/bench_synthesis_images.py dump build/syn_base.npz
    .venv/bin/python benchmarks/bench_synthesis_images.py compare build/syn_base.npz build/syn_branch.npz

dump: three London people of the even (tuning) half at 1024 px, fitted on detected landmarks; four slider
moves each (jawOpen, mouthSmile_L, eyeBlink_R, browInnerUp_L set on the fitted weights), full and
preview, one cache per photo.  compare: per case the largest and mean difference of the two trees' images
over the changed pixels (full and preview), and per tree the preview's mean |difference| from its full result.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

MOVES = (("jawOpen", 0.4), ("mouthSmile_L", 0.7), ("eyeBlink_R", 0.9), ("browInnerUp_L", 0.6))


def dump(out: Path) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_synthesize import LONDON, _load, _people

    from faceedit.expression.synthesize import synthesize
    from faceedit.fit import fit_face, prepare
    from faceedit.landmarks.detect import detect_landmarks
    from faceedit.model import load_model

    model = load_model()
    prepare(model)
    names = list(model.expression_names)
    arrays = {}
    for pid in _people("even", 3):
        rgb = _load(LONDON / f"{pid}_neutral.jpg", 1024)
        fit = fit_face(model, detect_landmarks(rgb, variants=1).landmarks)
        cache = None
        for j, (shape, w) in enumerate(MOVES):
            e = np.asarray(fit.expression, np.float64).copy()
            e[names.index(shape)] = w
            for q in ("full", "preview"):
                r = synthesize(rgb, model, fit, e, cache=cache, quality=q)
                cache = r.cache
                arrays[f"{pid}_{j}_{q}"], arrays[f"{pid}_{j}_{q}_changed"] = r.image, r.changed
    np.savez_compressed(out, **arrays)
    print(f"wrote {out} ({len(arrays) // 2} images)")


def compare(base: Path, branch: Path) -> None:
    a, b = np.load(base), np.load(branch)
    keys = sorted(k for k in a.files if k.endswith(("_full", "_preview")))
    for k in keys:
        d = np.abs(a[k].astype(int) - b[k].astype(int)).max(2)
        ch = a[k + "_changed"] | b[k + "_changed"]
        print(f"{k:22s} max {d.max():3d}  mean over changed {d[ch].mean():.3f}  changed mask equal "
              f"{np.array_equal(a[k + '_changed'], b[k + '_changed'])}")
    for name, z in (("base", a), ("branch", b)):
        ms = []
        for k in keys:
            if k.endswith("_full"):
                p = k[:-4] + "preview"
                ch = z[k + "_changed"] | z[p + "_changed"]
                ms.append(float(np.abs(z[k].astype(int) - z[p].astype(int)).max(2)[ch].mean()))
        print(f"{name}: preview vs its full result, mean |difference| over the changed pixels: median "
              f"{np.median(ms):.2f} (per case {', '.join(f'{m:.2f}' for m in ms)})")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "dump":
        dump(Path(sys.argv[2]))
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        compare(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        sys.exit(__doc__)
