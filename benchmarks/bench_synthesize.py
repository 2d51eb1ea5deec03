"""Expression synthesis benchmarks on the London set (../shared/data/london-set, read in place).

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_synthesize.py london --half odd
    ... bench_synthesize.py london --half even --intensities 0.7,1.0,1.3   # tuning half: the smiling preset's strength
    ... bench_synthesize.py speed [--people 5]

london: the 70 people were photographed neutral and smiling, frontal, same light.  Per person
(photos downscaled to --side px):
- neutralize the smiling photo (all weights 0); detect landmarks on the result and on the real
  neutral photo, similarity-align on the eye and nose points (iBUG 27-47), mouth error = mean
  distance of points 48-67 / outer-eye distance (36-45), against the smiling photo's error (the
  change to undo); dlib face-recognition distance (faceedit.evaluation.embedding) to the real
  neutral photo, against the smiling photo's;
- synthesize a smile on the neutral photo, with the person's own smile weights (the expression
  fitted on their smiling photo) and with the `smiling` preset: the same two measures against the
  real smiling photo, against the neutral photo's.
Tuning (the smiling preset's intensity) uses the even-numbered people; the report is on the odd.

speed: a 1024 px London photo, the cache built once, then a slider moved (jawOpen and a smile,
new weights every call): median wall and CPU ms of re-synthesis at full quality and of the preview.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
LONDON = SHARED / "data" / "london-set"
ALIGN = list(range(27, 48))   # nose and eyes: unchanged by a smile
MOUTH = list(range(48, 68))


def _people(half: str, limit: int | None):
    ids = sorted({p.name[:3] for p in LONDON.glob("*_neutral.jpg")})
    ids = [i for i in ids if (int(i) % 2 == 0) == (half == "even")]
    return ids[:limit] if limit else ids


def _load(path: Path, side: int):
    import cv2

    from faceedit.io.images import load_image

    rgb = load_image(path).rgb
    s = side / max(rgb.shape[:2])
    if s < 1:
        rgb = cv2.resize(rgb, (round(rgb.shape[1] * s), round(rgb.shape[0] * s)), interpolation=cv2.INTER_AREA)
    return rgb


def _similarity(src: np.ndarray, dst: np.ndarray):
    """Least-squares similarity (Umeyama) mapping src (K,2) onto dst -> function of points."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    u, sig, vt = np.linalg.svd(b.T @ a)
    d = np.sign(np.linalg.det(u @ vt))
    r = u @ np.diag([1, d]) @ vt
    scale = (sig * [1, d]).sum() / (a ** 2).sum()
    return lambda p: (p - mu_s) @ (scale * r).T + mu_d


def mouth_error(points: np.ndarray, reference: np.ndarray) -> float:
    """Mouth landmark error of ``points`` vs ``reference`` (68,2), aligned on the eyes and nose, / outer-eye distance."""
    f = _similarity(points[ALIGN], reference[ALIGN])
    p = f(points)
    return float(np.linalg.norm(p[MOUTH] - reference[MOUTH], axis=1).mean() / np.linalg.norm(reference[36] - reference[45]))


def _measure(rgb, variants):
    """(landmarks (68,2), descriptor (128,)) of the main face, or None when none is found."""
    from faceedit.errors import NoFaceError
    from faceedit.evaluation.embedding import face_descriptor
    from faceedit.landmarks.detect import detect_landmarks

    try:
        d = detect_landmarks(rgb, variants=variants, detector="hog")
    except NoFaceError:
        return None
    return d.landmarks, face_descriptor(rgb, d.box)


def cmd_london(args) -> int:
    from faceedit.expression.presets import load_preset, scale, weights_vector
    from faceedit.expression.synthesize import synthesize
    from faceedit.fit import fit_face, prepare
    from faceedit.model import load_model

    model = load_model()
    prepare(model)
    names = model.expression_names
    smile_preset = load_preset("smiling").weights
    intensities = [float(x) for x in args.intensities.split(",")]
    rows = []
    t_start = time.perf_counter()
    for pid in _people(args.half, args.limit):
        n_rgb = _load(LONDON / f"{pid}_neutral.jpg", args.side)
        s_rgb = _load(LONDON / f"{pid}_smiling.jpg", args.side)
        n_meas, s_meas = _measure(n_rgb, args.variants), _measure(s_rgb, args.variants)
        if n_meas is None or s_meas is None:
            print(f"{pid}: no face found in a real photo, skipped", file=sys.stderr)
            continue
        (n_lm, n_desc), (s_lm, s_desc) = n_meas, s_meas
        n_fit, s_fit = fit_face(model, n_lm), fit_face(model, s_lm)
        row = {"person": pid,
               "smiling_vs_neutral_mouth": mouth_error(s_lm, n_lm), "smiling_vs_neutral_id": float(np.linalg.norm(s_desc - n_desc)),
               "neutral_vs_smiling_mouth": mouth_error(n_lm, s_lm)}
        outputs = {"neutralized": (s_rgb, s_fit, np.zeros(model.n_expression), n_lm, n_desc),
                   "own_smile": (n_rgb, n_fit, np.asarray(s_fit.expression), s_lm, s_desc)}
        for k in intensities:
            outputs[f"preset_smile@{k:g}"] = (n_rgb, n_fit, weights_vector(scale(smile_preset, k), names), s_lm, s_desc)
        for name, (rgb, fit, e, ref_lm, ref_desc) in outputs.items():
            res = synthesize(rgb, model, fit, e)
            meas = _measure(res.image, args.variants)
            if meas is None:
                row[name + "_mouth"] = row[name + "_id"] = float("nan")
                continue
            row[name + "_mouth"] = mouth_error(meas[0], ref_lm)
            row[name + "_id"] = float(np.linalg.norm(meas[1] - ref_desc))
            if args.save:
                from faceedit.io.images import save_image

                Path(args.save).mkdir(parents=True, exist_ok=True)
                save_image(Path(args.save) / f"{pid}_{name}.jpg", res.image)
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    summary = {"half": args.half, "people": len(rows), "side": args.side, "variants": args.variants,
               "seconds": round(time.perf_counter() - t_start, 1)}
    keys = [k for k in rows[0] if k != "person"] if rows else []
    for k in keys:
        vals = np.array([r[k] for r in rows], float)
        summary[k] = {"median": round(float(np.nanmedian(vals)), 4), "mean": round(float(np.nanmean(vals)), 4),
                      "failed": int(np.isnan(vals).sum())}
    if rows:
        for name in ("neutralized", "own_smile", *[f"preset_smile@{k:g}" for k in intensities]):
            base = "smiling_vs_neutral" if name == "neutralized" else "neutral_vs_smiling"
            better = [r[name + "_mouth"] < r[base + "_mouth"] for r in rows if np.isfinite(r[name + "_mouth"])]
            summary[name + "_mouth_better_share"] = round(float(np.mean(better)), 3)
        # recognition distance to the real other photo: the neutral photo's distance to the smiling one is symmetric
        summary["baseline_id_distance"] = summary["smiling_vs_neutral_id"]
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    return 0


def cmd_speed(args) -> int:
    from faceedit.expression.synthesize import synthesize
    from faceedit.fit import fit_face, prepare
    from faceedit.landmarks.detect import detect_landmarks
    from faceedit.model import load_model

    model = load_model()
    prepare(model)
    names = list(model.expression_names)
    results = {"full": ([], []), "preview": ([], [])}
    builds = []
    for pid in _people("odd", args.people):
        rgb = _load(LONDON / f"{pid}_neutral.jpg", 1024)
        fit = fit_face(model, detect_landmarks(rgb, variants=1).landmarks)
        t = time.perf_counter()
        cache = synthesize(rgb, model, fit, np.asarray(fit.expression)).cache
        builds.append(1000 * (time.perf_counter() - t))
        for quality in ("full", "preview"):
            wall, cpu = results[quality]
            for k in range(args.moves):
                e = np.zeros(model.n_expression)
                e[names.index("jawOpen")] = 0.05 + 0.4 * k / args.moves
                e[names.index("mouthSmile_L")] = e[names.index("mouthSmile_R")] = 0.6 - 0.4 * k / args.moves
                w, c = time.perf_counter(), time.process_time()
                synthesize(rgb, model, fit, e, cache=cache, quality=quality)
                cpu.append(1000 * (time.process_time() - c))
                wall.append(1000 * (time.perf_counter() - w))
    out = {"photos": len(builds), "size": 1024, "moves_per_photo": args.moves,
           "cache_build_ms_median": round(statistics.median(builds)),
           "load_average": [round(x, 1) for x in os.getloadavg()]}
    for q, (wall, cpu) in results.items():
        out[q] = {"wall_ms_median": round(statistics.median(wall), 1), "cpu_ms_median": round(statistics.median(cpu), 1),
                  "wall_ms_p90": round(float(np.percentile(wall, 90)), 1)}
    print(json.dumps(out, indent=1))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("london")
    p.add_argument("--half", choices=("even", "odd"), default="odd", help="even: tuning half; odd: the report")
    p.add_argument("--limit", type=int, help="first N people of the half")
    p.add_argument("--side", type=int, default=1024, help="photos downscaled to this longest side (px)")
    p.add_argument("--variants", type=int, default=1, help="landmark predictions averaged (1: dlib's single one)")
    p.add_argument("--intensities", default="1.0", help="comma-separated intensities of the smiling preset")
    p.add_argument("--save", help="folder for the synthesized photos (for looking at them)")
    p.add_argument("--json", help="write the rows and summary here")
    p.set_defaults(func=cmd_london)
    p = sub.add_parser("speed")
    p.add_argument("--people", type=int, default=3)
    p.add_argument("--moves", type=int, default=12)
    p.set_defaults(func=cmd_speed)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
