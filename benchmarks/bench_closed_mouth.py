"""Slits of mouth interior after neutralizing a closed mouth (issue 9: "closing an open mouth covers the old
teeth with lip and skin"; a closed one must stay closed).  Reports numbers, asserts nothing.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_closed_mouth.py --half odd
    ... bench_closed_mouth.py --photos build/heldout/photos        # held-out photos, their own size
    ... benchmarks/run_with_source.py /tmp/base /tmp/base/benchmarks/bench_closed_mouth.py --half odd   # A/B

Per photo (London neutral and smiling photos of the half at --side px, default their full 1350 px; or every
image in --photos), dlib HOG landmarks, fitted: the photo neutralized (all weights 0) is drawn twice, the
second time with the mouth interior's texels (teeth, gums, socket) magenta, so the pixels where the interior
shows are found exactly.  Printed per group (neutral / smiling / other photos with a closed mouth: an inner-lip
gap below ``CLOSED_SHARE`` of the mouth width, measured here so that two trees compared have the same groups;
photos with an open mouth): how many photos show any interior pixel, the mean and largest count, and how many
show a *lit* slit (interior pixels brighter than 80 grey levels: teeth, not a dark lip line).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_synthesize as bench  # noqa: E402

LUMA = np.array([0.299, 0.587, 0.114], np.float32)
LIT = 80.0  # an interior pixel brighter than this shows teeth, not a dark lip line


def interior_pixels(photo, model, fit) -> tuple[int, int]:
    """(interior pixels, lit interior pixels) of ``photo`` neutralized.  The marking is this script's own, not
    the tree's ``synthesize.mouth_interior_shown`` (the same steps): an A/B measures both trees with one
    instrument, also trees from before that function."""
    import faceedit.expression.synthesize as syn

    zero = np.zeros(model.n_expression)
    cache = syn.build_cache(photo, model, fit)
    image = syn.synthesize(photo, model, fit, zero, cache=cache).image
    marked = syn.synthesize(photo, model, fit, zero, cache=cache, texture_hook=_mark).image
    mask = _magenta(marked) & ~_magenta(image)
    lum = image[mask].astype(np.float32) @ LUMA
    return int(mask.sum()), int((lum > LIT).sum())


def _mark(base, ctx):
    """A texture hook: the atlas's mouth interior texels magenta."""
    atlas = ctx["atlas"]
    sl, t = atlas.part_slice("mouth"), atlas.texel_triangle
    img = base.image.copy()
    img.reshape(-1, 3)[atlas.texel_index[(t >= sl.start) & (t < sl.stop)]] = (255, 0, 255)
    return dataclasses.replace(base, image=img)


def _magenta(img: np.ndarray) -> np.ndarray:
    r, g, b = (img[..., i].astype(np.int32) for i in range(3))
    return (r > 20) & (b > 20) & (g < 0.3 * np.minimum(r, b))


#: a photo whose inner-lip gap is below this share of its mouth width counts as closed here (the tree's own
#: rule, ``synthesize.CLOSED_MOUTH_GAP``, may differ: the groups are the same for any two trees compared)
CLOSED_SHARE = 0.02


def gap_share(landmarks) -> float:
    """The inner-lip gap (mean |vertical distance| of iBUG 61-67, 62-66, 63-65) over the mouth width (48-54)."""
    p = np.asarray(landmarks, np.float64)
    gap = np.mean([abs(p[a, 1] - p[b, 1]) for a, b in ((61, 67), (62, 66), (63, 65))])
    return float(gap / max(np.linalg.norm(p[54] - p[48]), 1e-6))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--half", choices=("even", "odd"), default="odd", help="London half (even: the one looked at)")
    ap.add_argument("--limit", type=int, help="first N people of the half")
    ap.add_argument("--side", type=int, default=1350, help="London photos downscaled to this longest side (px)")
    ap.add_argument("--photos", help="a folder of other photos instead (each at its own size)")
    ap.add_argument("--json", help="write the rows and summary here")
    args = ap.parse_args(argv)
    from faceedit.errors import FaceEditError
    from faceedit.fit import fit_face, prepare
    from faceedit.io.images import load_image
    from faceedit.landmarks.detect import detect_landmarks
    from faceedit.model import load_model

    model = load_model()
    prepare(model)
    if args.photos:
        paths = sorted(p for p in Path(args.photos).iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png"))
        items = [(p.stem, "photo", lambda p=p: load_image(p).rgb) for p in paths]
    else:
        items = [(f"{pid}_{kind}", kind, lambda pid=pid, kind=kind: bench._load(bench.LONDON / f"{pid}_{kind}.jpg", args.side))
                 for pid in bench._people(args.half, args.limit) for kind in ("neutral", "smiling")]
    rows = []
    for name, kind, load in items:
        rgb = load()
        try:
            fit = fit_face(model, detect_landmarks(rgb, variants=1, detector="hog").landmarks)
        except FaceEditError as exc:
            print(f"{name}: {exc}", file=sys.stderr)
            continue
        shown, lit = interior_pixels(rgb, model, fit)
        share = gap_share(fit.target_landmarks)
        group = "open" if share >= CLOSED_SHARE else f"closed_{kind}"
        rows.append({"photo": name, "group": group, "gap_share": round(share, 4), "interior_px": shown, "lit_px": lit})
        print(json.dumps(rows[-1]), flush=True)
    summary = {}
    for group in sorted({r["group"] for r in rows}):
        px = np.array([r["interior_px"] for r in rows if r["group"] == group])
        lit = np.array([r["lit_px"] for r in rows if r["group"] == group])
        summary[group] = {"photos": int(px.size), "with_interior": int((px > 0).sum()), "mean_px": round(float(px.mean()), 1),
                          "max_px": int(px.max()), "with_lit_slit": int((lit > 0).sum()), "mean_lit_px": round(float(lit.mean()), 1)}
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
