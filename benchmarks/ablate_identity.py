"""Ablation: what costs identity in frontalization, on lfw-dev's EVEN (tuning) half only.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz nice -n 5 .venv/bin/python benchmarks/ablate_identity.py \
        [VARIANT ...] [--out build/ablate-identity] [--workers 2] [--limit N]

The probes are bench_identity's tuning subset of the even half (every probe at |yaw| >= 25 and
the first probe below 25 of each even identity; ``bench_identity.half``), the gallery the even
identities' gallery photos as they are.  Each variant embeds every probe one way (dlib ResNet on
a 5-point aligned chip, as ``faceedit eval-identity``) and is scored like it: mean same-identity
distance and rank-1 per |yaw| bin (0-25, 25+).  Fits, detections and the original descriptors
are cached in ``OUT/base.pkl``; each variant's descriptors in ``OUT/<variant>.pkl``.

Variants (see :data:`VARIANTS`): ``original``; ``frontal`` (the product's default frontalize, the
chip from the 5 points detected on the frontal image); ``own*`` the fit rendered in the photo's
OWN pose through the same texture/fill/render steps and composited over the photo, chipped with
the photo's own detection (the round-trip loss with no pose change: the render's fidelity);
``*_sp`` with ``sample_photo`` (seen pixels straight from the photo, one resampling); ``*_known5``
the chip aligned on the known frontal positions of the 5 points (the mesh's landmark vertices
projected) instead of detecting them; ``*_none`` background none (grey); ``*_256`` 256 px output.
frontid2's: ``frontal_idwNN`` the drawn identity weights x NN/100 (``frontalize(identity_weight=)``; 0 = the
mean shape, Hassner et al. 2015), ``frontal_pitch*`` the fit's pitch kept (``keep_pitch``),
``*_margin*`` the fill's margin, ``*_silNN`` the far side limited by the photo's jaw contour over NN/10 cm
(``silhouette_cm``).
Never run this on the odd half: that half is reported once with the chosen setting.
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

#: name -> options: kind ("original" | "own" | "frontal"), sample_photo, size, background, chip
#: ("detect": dlib's 5 points on the rendered image | "known": the mesh's)
VARIANTS = {
    "original": dict(kind="original"),
    "own": dict(kind="own", sample_photo=False),
    "own_nofill": dict(kind="own", sample_photo=False, fill_only_seen=True),
    "frontal": dict(kind="frontal", sample_photo=False, size=512, background="photo", chip="detect"),
    "frontal_sp": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="detect"),
    "frontal_sp_known5": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="known"),
    "frontal_sp_none": dict(kind="frontal", sample_photo=True, size=512, background="none", chip="detect"),
    "frontal_sp_256": dict(kind="frontal", sample_photo=True, size=256, background="photo", chip="detect"),
    "frontal_sp_160": dict(kind="frontal", sample_photo=True, size=160, background="photo", chip="detect"),
    # the fill's threshold: a texel keeps the photo's colour at confidence >= keep (product: 0.5)
    "frontal_sp_keep03": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="detect", keep=0.3),
    "frontal_sp_keep07": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="detect", keep=0.7),
    "frontal_sp_keep015": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="detect", keep=0.15),
    "frontal_sp_keep03_paste": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="detect",
                                    keep=0.3, blend=False),
    # frontid2: the frontal geometry's identity shrunk toward the model's mean (Hassner et al. 2015:
    # a generic shape; "idw" = frontalize(identity_weight=)), the fit's pitch kept (frontalize(keep_pitch=)),
    # the fill's margin (the mirror must be this much more confident; fill.MARGIN 0.1)
    **{f"frontal_idw{int(round(100 * w)):02d}": dict(kind="frontal", sample_photo=True, size=512, background="photo",
                                                    chip="detect", keep=0.3, identity_weight=w)
       for w in (0.0, 0.25, 0.5, 0.75)},
    "frontal_pitch": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="detect", keep=0.3,
                          keep_pitch=True),
    "frontal_margin0": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="detect", keep=0.3,
                            margin=0.0),
    "frontal_margin03": dict(kind="frontal", sample_photo=True, size=512, background="photo", chip="detect", keep=0.3,
                             margin=0.3),
    # the fit's pitch kept, combined with an identity weight above / below 1 or another fill keep
    **{f"frontal_pitch_idw{int(round(100 * w)):03d}": dict(kind="frontal", sample_photo=True, size=512,
                                                          background="photo", chip="detect", keep=0.3,
                                                          keep_pitch=True, identity_weight=w)
       for w in (0.75, 1.25, 1.5)},
    **{f"frontal_pitch_keep{int(round(100 * k)):03d}": dict(kind="frontal", sample_photo=True, size=512,
                                                           background="photo", chip="detect", keep=k,
                                                           keep_pitch=True)
       for k in (0.15, 0.5)},
    # the far side's confidence limited by the photo's detected jaw contour (frontalize(silhouette_cm=))
    **{f"frontal{p}_sil{int(round(10 * c)):02d}": dict(kind="frontal", sample_photo=True, size=512, background="photo",
                                                     chip="detect", keep=0.3, keep_pitch=bool(p), silhouette_cm=c)
       for c in (0.5, 1.0, 2.0) for p in ("", "_pitch")},
    # step 1 undone: the atlas's eye part with ICT's inner iris spheres again (the smear)
    "frontal_old_eyes": dict(kind="frontal", sample_photo=False, size=512, background="photo", chip="detect",
                             old_eyes=True),
}
#: dlib's 5 points (shape_predictor_5_face_landmarks order) as iBUG 68 indices (checked on takeo:
#: each within 2.2 px of the detected 68-point landmark)
FIVE_OF_68 = (45, 42, 36, 39, 33)

_MODEL = None
_EYE_SHELL = []


def _eyes(old: bool) -> None:
    """Switch the atlas's eye part to the pre-fix one (inner iris spheres included) or back."""
    import faceedit.render.atlas as A
    import faceedit.render.frontalize as FZ

    if not _EYE_SHELL:
        _EYE_SHELL.append(A.eye_shell)
    want = (lambda model, name: np.ones(model.n_triangles, bool)) if old else _EYE_SHELL[0]
    if getattr(A, "_ablate_old", False) != old:
        A.eye_shell = want
        A._CACHE.clear()
        FZ._PARTS.clear()
        A._ablate_old = old


def _model():
    global _MODEL
    if _MODEL is None:
        from faceedit.model import load_model

        _MODEL = load_model(os.environ.get("FACEEDIT_MODEL"))
    return _MODEL


def _chip_known(img: np.ndarray, pts5: np.ndarray) -> np.ndarray:
    """dlib's aligned chip of ``img`` from given 5 points (the frontal image's known positions)."""
    import dlib

    from faceedit.evaluation.embedding import CHIP_PADDING, CHIP_SIZE

    lo, hi = pts5.min(0), pts5.max(0)
    rect = dlib.rectangle(int(lo[0]) - 20, int(lo[1]) - 20, int(hi[0]) + 20, int(hi[1]) + 20)
    shape = dlib.full_object_detection(rect, [dlib.point(int(round(x)), int(round(y))) for x, y in pts5])
    return np.asarray(dlib.get_face_chip(np.ascontiguousarray(img), shape, size=CHIP_SIZE, padding=CHIP_PADDING))


def own_pose_render(photo: np.ndarray, model, fit, sample_photo: bool, fill_only_seen: bool = False) -> np.ndarray:
    """The fit rendered in the photo's own pose through frontalization's steps (texture with
    confidence, symmetric fill, the same drawn parts) over the photo -> (H,W,3) uint8.
    ``fill_only_seen``: only the pixels the photo saw are drawn (the rest is the photo)."""
    from faceedit.render.fill import PHOTO, symmetric_fill
    from faceedit.render.frontalize import composite, frontal_parts, hidden_interior, skin_tile_for
    from faceedit.render.renderer import lookup, render_geometry, retexel, shade
    from faceedit.render.texture import camera_points, facing_cosine, texture_with_confidence

    v = model.vertices(fit.identity, fit.expression)
    parts = frontal_parts(model, skin_tile_for(16.0 * float(fit.pose.scale)))
    atlas = parts.atlas
    tex = texture_with_confidence(photo, v, fit.pose, atlas, occluders=parts.occluders)
    filled = symmetric_fill(tex, atlas.mirror)
    xy, z = camera_points(v, fit.pose)
    view = np.asarray(fit.pose.rotation, np.float64)[2].astype(np.float32)
    toward = facing_cosine(np.asarray(v, np.float32), atlas.triangles, view, normalize=False)
    cull = ~parts.draw | (toward <= 0) | hidden_interior(parts, xy, np.asarray(fit.landmark_vertices, np.int64))
    geom = render_geometry(xy, z, atlas.triangles, atlas.corner_px, photo.shape[:2], cull=cull)
    r = shade(geom, filled.image)
    src = lookup(r.texel, r.coverage, filled.source, fill=255)
    if sample_photo:
        from dataclasses import replace

        direct = shade(replace(geom, texel=retexel(geom, xy, atlas.triangles, xy[atlas.triangles])), photo).image
        np.copyto(r.image, direct, where=(r.coverage & (src == PHOTO))[:, :, None])
    cov = r.coverage & (src == PHOTO) if fill_only_seen else r.coverage
    return composite(r.image, cov, photo)


def embed(task):
    """(row, variant names) -> (path, {variant: descriptor (128,) | error str}, base record)."""
    from faceedit.evaluation.embedding import chip_descriptor, face_descriptor
    from faceedit.evaluation.identity import detect_box, frontal_box, frontal_rgb
    from faceedit.fit import FitResult, fit_face
    from faceedit.fit._blas import single_threaded_blas
    from faceedit.io.images import load_image

    row, names, base = task
    model = _model()
    photo = load_image(row["path"]).rgb
    out = {}
    with single_threaded_blas():
        if base is None:
            hint = tuple(float(row[k]) for k in ("face_x", "face_y", "face_w", "face_h")) if row.get("face_x") else None
            if hint is not None:
                hint = (hint[0], hint[1], hint[0] + hint[2], hint[1] + hint[3])
            try:
                box, _, lm = detect_box(photo, hint)
                fit = fit_face(model, lm)
                base = {"box": box, "fit": {k: v for k, v in fit.to_dict().items() if k != "rounds"},
                        "original": face_descriptor(photo, box)}
            except Exception as exc:  # noqa: BLE001 - a probe without a face: recorded
                return row["path"], {n: f"base: {exc}" for n in names}, {"error": str(exc)}
        if "error" in base:
            return row["path"], {n: "base: " + base["error"] for n in names}, base
        fit = FitResult.from_dict(base["fit"])
        for n in names:
            o = VARIANTS[n]
            try:
                if o["kind"] == "original":
                    out[n] = base["original"]
                elif o["kind"] == "own":
                    img = own_pose_render(photo, model, fit, o["sample_photo"], o.get("fill_only_seen", False))
                    out[n] = face_descriptor(img, base["box"])
                else:
                    from faceedit.render import fill as F
                    from faceedit.render.frontalize import frontalize

                    from faceedit.render.texture import camera_points

                    _eyes(o.get("old_eyes", False))
                    res = frontalize(photo, model, fit, size=o["size"], background=o["background"],
                                     sample_photo=o["sample_photo"], parallel=False, blend=o.get("blend", True),
                                     fill_keep=o.get("keep", F.KEEP), fill_margin=o.get("margin"),
                                     identity_weight=o.get("identity_weight", 1.0),
                                     keep_pitch=o.get("keep_pitch", False),
                                     silhouette_cm=o.get("silhouette_cm", 0.0))
                    img = frontal_rgb(res.image, 128)
                    if o["chip"] == "known":
                        v = model.vertices(fit.identity, fit.expression)
                        lm = camera_points(v[np.asarray(fit.landmark_vertices, np.int64)], res.pose)[0]
                        out[n] = chip_descriptor(_chip_known(img, lm[list(FIVE_OF_68)]))
                    else:
                        out[n] = face_descriptor(img, frontal_box(img))
            except Exception as exc:  # noqa: BLE001 - e.g. no face found in the frontal image
                out[n] = f"{type(exc).__name__}: {exc}"
    return row["path"], out, base


def score(rows, desc: dict, gallery: dict) -> dict:
    """{bin: (n, mean same-identity distance, rank-1 %)} of the probes embedded in ``desc``."""
    ids = sorted(gallery)
    g = np.stack([gallery[i] for i in ids])
    bins: dict = {}
    for r in rows:
        d = desc.get(r["path"])
        if r["role"] != "probe" or not isinstance(d, np.ndarray) or r["identity"] not in gallery:
            continue
        dist = np.linalg.norm(g - d, axis=1)
        b = "0-25" if abs(float(r["yaw"])) < 25 else "25+"
        bins.setdefault(b, []).append((dist[ids.index(r["identity"])], ids[int(np.argmin(dist))] == r["identity"]))
    return {b: (len(v), float(np.mean([x[0] for x in v])), 100.0 * float(np.mean([x[1] for x in v])))
            for b, v in sorted(bins.items())}


def main(argv=None) -> int:
    from bench_identity import lfw_rows

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("variants", nargs="*", default=["original", "frontal", "frontal_sp"])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "ablate-identity")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=int, default=0, help="only the first N probes of each bin (a quick look)")
    args = ap.parse_args(argv)
    bad = [v for v in args.variants if v not in VARIANTS]
    if bad:
        ap.error(f"unknown variant(s) {bad}; choose among {', '.join(VARIANTS)}")
    rows = lfw_rows(args.shared.resolve(), "even", True)  # the tuning half only
    if args.limit:  # every gallery photo (rank-1 over all), the first N probes of each |yaw| bin
        count: dict = {}
        keep = []
        for r in rows:
            b = "gallery" if r["role"] == "gallery" else abs(float(r["yaw"])) < 25
            count[b] = count.get(b, 0) + 1
            if b == "gallery" or count[b] <= args.limit:
                keep.append(r)
        rows = keep
    args.out.mkdir(parents=True, exist_ok=True)
    base_file = args.out / "base.pkl"
    base = pickle.loads(base_file.read_bytes()) if base_file.exists() else {}
    descs = {}
    for n in args.variants:
        f = args.out / f"{n}.pkl"
        descs[n] = pickle.loads(f.read_bytes()) if f.exists() else {}
    tasks = []
    for r in rows:
        names = [n for n in args.variants if r["path"] not in descs[n]] if r["role"] == "probe" else \
            (["original"] if r["path"] not in base else [])
        if names or r["path"] not in base:
            tasks.append((r, names, base.get(r["path"])))
    t0, c0 = time.perf_counter(), time.process_time()
    with Pool(args.workers) as pool:
        for i, (path, out, b) in enumerate(pool.imap_unordered(embed, tasks, chunksize=2)):
            base[path] = b
            for n, d in out.items():
                if n in descs:
                    descs[n][path] = d
            if (i + 1) % 25 == 0:
                print(f"{i + 1}/{len(tasks)} {time.perf_counter() - t0:.0f} s", flush=True)
    base_file.write_bytes(pickle.dumps(base))
    for n in args.variants:
        (args.out / f"{n}.pkl").write_bytes(pickle.dumps(descs[n]))
    gallery = {r["identity"]: base[r["path"]]["original"] for r in rows
               if r["role"] == "gallery" and "original" in (base.get(r["path"]) or {})}
    print(f"\neven half, {len(gallery)} gallery identities; {len(tasks)} images embedded in "
          f"{time.perf_counter() - t0:.0f} s wall (parent CPU {time.process_time() - c0:.0f} s)")
    common = None
    for n in args.variants:
        ok = {p for p, d in descs[n].items() if isinstance(d, np.ndarray)}
        common = ok if common is None else common & ok
    print("variant | " + " | ".join(["0-25 n / dist / rank-1", "25+ n / dist / rank-1", "failed"]))
    for n in args.variants:
        s = score(rows, {p: d for p, d in descs[n].items() if p in common}, gallery)
        failed = sum(1 for r in rows if r["role"] == "probe" and not isinstance(descs[n].get(r["path"]), np.ndarray))
        cells = [f"{s[b][0]} / {s[b][1]:.4f} / {s[b][2]:.1f}" if b in s else "-" for b in ("0-25", "25+")]
        print(f"{n} | " + " | ".join(cells) + f" | {failed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
