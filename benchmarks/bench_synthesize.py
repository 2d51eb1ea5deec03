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
new weights every call): median wall and CPU ms (the process: both threads) of re-synthesis at full
quality and of the preview, and the median of each step (`SynthesisResult.timings`).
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

#: shapes whose neutral level is 0: the smile and the lips parting (Neutralize closes the mouth; jawOpen is kept,
#: its lip gap closed by mouthClose in synthesize.close_kept_lips)
LIP_PARTING = "mouthSmile_L,mouthSmile_R,mouthUpperUp_L,mouthUpperUp_R,mouthLowerDown_L,mouthLowerDown_R,mouthStretch_L,mouthStretch_R,mouthDimple_L,mouthDimple_R"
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

    import faceedit.expression.synthesize as syn

    if args.no_baseline:  # A/B: the synthesis without the neutral baseline (every fitted weight replaced)
        syn.NEUTRAL_BASELINE = {}
    if args.baseline_file:  # A/B: other neutral levels (e.g. an older resources/neutral-baseline.json)
        syn.NEUTRAL_BASELINE = json.loads(Path(args.baseline_file).read_text())["weights"]
    if args.no_lip_close:  # A/B: the kept weights' lip gap left open (synthesize.close_kept_lips off)
        syn.LIP_CLOSE_CM = None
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
    summary = {"half": args.half, "people": len(rows), "side": args.side, "variants": args.variants, "baseline": not args.no_baseline,
               "baseline_file": args.baseline_file, "lip_close": not args.no_lip_close,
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
    steps: dict = {"full": {}, "preview": {}}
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
                r = synthesize(rgb, model, fit, e, cache=cache, quality=quality)
                cpu.append(1000 * (time.process_time() - c))
                wall.append(1000 * (time.perf_counter() - w))
                for name, ms in r.timings.items():
                    steps[quality].setdefault(name, []).append(ms)
    out = {"photos": len(builds), "size": 1024, "moves_per_photo": args.moves,
           "cache_build_ms_median": round(statistics.median(builds)),
           "load_average": [round(x, 1) for x in os.getloadavg()]}
    for q, (wall, cpu) in results.items():
        out[q] = {"wall_ms_median": round(statistics.median(wall), 1), "cpu_ms_median": round(statistics.median(cpu), 1),
                  "wall_ms_p90": round(float(np.percentile(wall, 90)), 1),
                  "steps_ms_median": {k: round(statistics.median(v), 1) for k, v in steps[q].items()}}
    print(json.dumps(out, indent=1))
    return 0


EYE_WEIGHTS = ("eyeBlink", "eyeSquint", "eyeWide", "cheekSquint", "brow")


def _zone(shape, points, grow_px):
    """(H,W) float32 alpha: the convex hull of ``points`` grown by ``grow_px`` and feathered."""
    import cv2

    m = np.zeros(shape[:2], np.uint8)
    cv2.fillConvexPoly(m, cv2.convexHull(np.rint(points).astype(np.int32)), 1)
    r = max(1, int(round(grow_px)))
    m = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1)))
    return cv2.GaussianBlur(m.astype(np.float32), (0, 0), max(1.0, grow_px / 3))


def _paste(photo, other, alpha):
    return np.clip(photo * (1 - alpha[..., None]) + other * alpha[..., None] + 0.5, 0, 255).astype(np.uint8)


def cmd_ablate(args) -> int:
    """Which parts of the neutralized photo cost identity (the tuning half only): the dlib recognition
    distance to the real neutral photo of variants of the neutralized smiling photo."""
    import cv2

    import faceedit.expression.synthesize as syn
    from faceedit.fit import fit_face
    from faceedit.io.images import save_image

    model = _tuning_model(args, "ablate")
    if model is None:
        return 2
    names = list(model.expression_names)
    eye = np.array([any(n.startswith(p) for p in EYE_WEIGHTS) for n in names])
    out_dir = ROOT / "build" / "ablate"
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for pid in _people("even", args.limit):
        n_rgb = _load(LONDON / f"{pid}_neutral.jpg", args.side)
        s_rgb = _load(LONDON / f"{pid}_smiling.jpg", args.side)
        n_meas, s_meas = _measure(n_rgb, args.variants), _measure(s_rgb, args.variants)
        if n_meas is None or s_meas is None:
            continue
        (n_lm, n_desc), (s_lm, s_desc) = n_meas, s_meas
        s_fit = fit_face(model, s_lm)
        e_fit = np.asarray(s_fit.expression, np.float64)
        imgs = {"smiling": s_rgb}
        base = syn.synthesize(s_rgb, model, s_fit, np.zeros_like(e_fit))
        cache = base.cache
        imgs["neutralized"] = base.image
        imgs["rerender_own"] = syn.synthesize(s_rgb, model, s_fit, np.clip(e_fit + 0.02, 0, 1), cache=cache).image
        imgs["zero_mouth_only"] = syn.synthesize(s_rgb, model, s_fit, np.where(eye, e_fit, 0.0), cache=cache).image
        imgs["zero_eyes_only"] = syn.synthesize(s_rgb, model, s_fit, np.where(eye, 0.0, e_fit), cache=cache).image
        face = float(np.linalg.norm(s_lm[36] - s_lm[45]))
        cov = base.coverage.astype(np.float32)
        changed = base.changed.astype(np.float32)
        mouth = _zone(s_rgb.shape, s_lm[48:60], 0.12 * face) * changed
        eyes = np.maximum(_zone(s_rgb.shape, s_lm[[17, 18, 19, 20, 21, 36, 37, 38, 39, 40, 41]], 0.1 * face),
                          _zone(s_rgb.shape, s_lm[[22, 23, 24, 25, 26, 42, 43, 44, 45, 46, 47]], 0.1 * face)) * changed
        inner = cv2.GaussianBlur(cv2.erode(base.coverage.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(np.float32), (0, 0), 2.0)
        n = base.image
        imgs["only_mouth_zone"] = _paste(s_rgb, n, mouth)
        imgs["all_but_mouth_zone"] = _paste(s_rgb, n, np.clip(changed - mouth, 0, 1))
        imgs["only_eye_zones"] = _paste(s_rgb, n, eyes)
        imgs["only_face_render"] = _paste(s_rgb, n, inner * changed)
        imgs["only_surroundings"] = _paste(s_rgb, n, np.clip(changed - inner, 0, 1))
        # the blend: a hard paste of the changed region instead of the Poisson blend
        saved = syn.blend_into_photo
        syn.blend_into_photo = lambda photo, synth, region, face_px, quality: np.where(region[:, :, None], synth, photo)
        try:
            imgs["no_poisson"] = syn.synthesize(s_rgb, model, s_fit, np.zeros_like(e_fit), cache=cache).image
        finally:
            syn.blend_into_photo = saved
        # an oracle (it uses the real neutral photo's landmarks): the smiling photo warped in 2-D so its 68
        # landmarks land on the real neutral's (similarity-aligned on eyes and nose): right geometry, smile texture
        from faceedit.render.background import warp_background

        target = _similarity(n_lm[ALIGN], s_lm[ALIGN])(n_lm)
        imgs["oracle_warp"] = warp_background(s_rgb, s_lm, target, s_rgb.shape[:2], per_side=8, border="fixed")
        for flag in args.flags.split(",") if args.flags else []:
            old = getattr(syn, flag)
            setattr(syn, flag, not old)
            try:
                imgs[f"toggle_{flag}"] = syn.synthesize(s_rgb, model, s_fit, np.zeros_like(e_fit)).image
            finally:
                setattr(syn, flag, old)
        row = {"person": pid}
        for k, img in imgs.items():
            m = _measure(img, args.variants)
            row[k] = float("nan") if m is None else float(np.linalg.norm(m[1] - n_desc))
            row[k + "_vs_smiling"] = float("nan") if m is None else float(np.linalg.norm(m[1] - s_desc))
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
        if len(rows) <= args.pictures:  # side by side: smiling | neutralized | real neutral | |diff| x4, face crop
            x0, y0 = np.maximum(s_lm.min(0) - 0.6 * face, 0).astype(int)
            x1, y1 = (s_lm.max(0) + 0.6 * face).astype(int)
            crop = lambda im: im[y0:y1, x0:x1]
            diff = np.clip(np.abs(base.image.astype(np.int16) - s_rgb).astype(np.float32) * 4, 0, 255).astype(np.uint8)
            panel = [crop(s_rgb), crop(base.image), crop(n_rgb), crop(diff)]
            for flag in (args.flags.split(",") if args.flags else []):
                panel.append(crop(imgs[f"toggle_{flag}"]))
            save_image(out_dir / f"{pid}_side.png", np.hstack(panel))
    summary = {"people": len(rows)}
    for k in rows[0]:
        if k != "person":
            v = np.array([r[k] for r in rows], float)
            summary[k] = round(float(np.nanmean(v)), 4)
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    return 0


def _tuning_model(args, command: str):
    """The prepared model for a tuning command, or None (said on stderr) when asked for the report half."""
    from faceedit.fit import prepare
    from faceedit.model import load_model

    if args.half != "even":
        print(f"{command} runs on the tuning half only (--half even)", file=sys.stderr)
        return None
    model = load_model()
    prepare(model)
    return model


def _tuning_args(p) -> None:
    p.add_argument("--half", choices=("even", "odd"), default="even", help="the tuning half only")
    p.add_argument("--limit", type=int, help="first N people of the half")
    p.add_argument("--side", type=int, default=1024, help="photos downscaled to this longest side (px)")
    p.add_argument("--variants", type=int, default=1, help="landmark predictions averaged")


def _half_fits(model, half: str, limit, side: int, variants: int):
    """Per person of the half: (smiling rgb, smiling (landmarks, descriptor), neutral (landmarks,
    descriptor), smiling fit, neutral fit), the people whose two photos both show a face."""
    from faceedit.fit import fit_face

    out = {}
    for pid in _people(half, limit):
        s_rgb = _load(LONDON / f"{pid}_smiling.jpg", side)
        n_rgb = _load(LONDON / f"{pid}_neutral.jpg", side)
        sm, nm = _measure(s_rgb, variants), _measure(n_rgb, variants)
        if sm is None or nm is None:
            continue
        out[pid] = (s_rgb, sm, nm, fit_face(model, sm[0]), fit_face(model, nm[0]))
    return out


def cmd_baseline(args) -> int:
    """The neutral baseline (resources/neutral-baseline.json): per expression shape, the level the fitter
    gives real neutral faces (a percentile over the tuning half's neutral London photos).  Tuned on the
    even half only: each person's smiling photo neutralized with the levels of the other people
    (leave-one-out), recognition distance and mouth error against their real neutral, per percentile."""
    import faceedit.expression.synthesize as syn

    model = _tuning_model(args, "baseline")
    if model is None:
        return 2
    names = list(model.expression_names)
    data = _half_fits(model, "even", args.limit, args.side, args.variants)
    qs = [float(q) for q in args.percentiles.split(",") if q]
    left_out = np.array([n in set(args.leave_out.split(",")) for n in names])  # shapes kept at level 0
    rows = []
    for pid, (s_rgb, (s_lm, s_d), (n_lm, n_d), s_fit, _n_fit) in (data.items() if qs else ()):
        others = np.array([np.asarray(d[4].expression) for p, d in data.items() if p != pid])
        row = {"person": pid, "smiling_id": float(np.linalg.norm(s_d - n_d)), "smiling_mouth": mouth_error(s_lm, n_lm)}
        cache = None
        for q in [None, *qs]:
            level = np.zeros(model.n_expression) if q is None else np.where(left_out, 0.0, np.percentile(others, q, axis=0))
            saved = syn.NEUTRAL_BASELINE
            syn.NEUTRAL_BASELINE = dict(zip(names, level))
            try:
                res = syn.synthesize(s_rgb, model, s_fit, np.zeros(model.n_expression), cache=cache)
            finally:
                syn.NEUTRAL_BASELINE = saved
            cache = res.cache
            m = _measure(res.image, args.variants)
            k = "zero" if q is None else f"p{q:g}"
            row[k + "_id"] = float("nan") if m is None else float(np.linalg.norm(m[1] - n_d))
            row[k + "_mouth"] = float("nan") if m is None else mouth_error(m[0], n_lm)
            row[k + "_open_px2"] = float("nan") if m is None else syn.open_mouth_area(m[0])
        rows.append(row)
        print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}), flush=True)
    summary = {"people": len(rows)}
    for k in rows[0] if rows else ():
        if k != "person":
            summary[k] = round(float(np.nanmean([r[k] for r in rows])), 4)
    print(json.dumps(summary, indent=1))
    if args.write is not None:
        from faceedit.io.atomic import atomic_write

        allw = np.array([np.asarray(d[4].expression) for d in data.values()])
        level = np.where(left_out, 0.0, np.percentile(allw, args.write, axis=0))
        doc = {"about": ("per FACS shape, the weight level the fitter gives real neutral faces (percentile "
                         f"{args.write:g} over the fits of {len(data)} neutral London-set photos, the even-numbered "
                         "people): a fitted weight up to this level is taken as the person's own face, which "
                         "synthesis keeps; the smile and lip-parting shapes (left_out) are 0, and the lip gap the kept "
                         "ones open (jawOpen, noseSneer) is closed with mouthClose (synthesize.close_kept_lips), so "
                         "Neutralize closes the mouth; made by benchmarks/bench_synthesize.py baseline --write"),
               "percentile": args.write, "photos": len(data),
               "left_out": [n for n, out in zip(names, left_out) if out],
               "weights": {n: round(float(v), 4) for n, v in zip(names, level) if v >= 0.005}}
        with atomic_write(ROOT / "resources" / "neutral-baseline.json", "w") as f:
            f.write(json.dumps(doc, indent=1) + "\n")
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
    p.add_argument("--no-baseline", action="store_true", help="A/B: synthesize without the neutral baseline")
    p.add_argument("--baseline-file", help="A/B: the neutral levels of this JSON file (resources/neutral-baseline.json format)")
    p.add_argument("--no-lip-close", action="store_true", help="A/B: leave the lip gap of the kept weights open")
    p.set_defaults(func=cmd_london)
    p = sub.add_parser("ablate", help="which parts of the neutralized photo cost identity (even half only)")
    _tuning_args(p)
    p.add_argument("--flags", default="", help="comma-separated boolean module settings of synthesize to toggle")
    p.add_argument("--pictures", type=int, default=4, help="side-by-side PNGs in build/ablate for the first N people")
    p.add_argument("--json")
    p.set_defaults(func=cmd_ablate)
    p = sub.add_parser("baseline", help="tune and write the neutral baseline (even half only)")
    _tuning_args(p)
    p.add_argument("--percentiles", default="90,95,100", help="levels tried (leave-one-out); empty: none, only --write")
    p.add_argument("--leave-out", default=LIP_PARTING,
                   help="comma-separated shapes whose level is 0 (default: the smile and lip-parting ones, so that "
                        "Neutralize closes the mouth and removes the smile; '' for none)")
    p.add_argument("--write", type=float, help="write resources/neutral-baseline.json at this percentile")
    p.set_defaults(func=cmd_baseline)
    p = sub.add_parser("speed")
    p.add_argument("--people", type=int, default=3)
    p.add_argument("--moves", type=int, default=12)
    p.set_defaults(func=cmd_speed)
    args = ap.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
