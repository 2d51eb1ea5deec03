"""Expression-wrinkle benchmarks on the London set (../shared/data read in place).

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_wrinkles.py loo
    ... bench_wrinkles.py speed
    ... bench_wrinkles.py build     # (re)builds build/wrinkles/london.sqlite: photos/s on the usable cores

The table (all 70 people, neutral + smiling) lives in build/wrinkles/london.sqlite (built when
missing; never committed).  loo: leave-one-person-out (the person's own rows are excluded from
every match).  Settings (SETTINGS: how the goal energy is predicted, how much of it) are chosen on the even-numbered people (the energy objective, then the identity cost of the best IDENTITY_CHECKED) and the
numbers are reported on the odd-numbered ones.
- Neutralize each smiling photo: the masked region energy (features.wrinkle_energy over the
  region's blend mask) of the texture the result is rendered from, with wrinkles and geometry only
  (= the photo's texture), against the person's real neutral photo: |E - E_real| per region.
  Measured in UV space: the rendered output is that texture warped by the known output geometry.
- Synthesize a smile (preset smiling) on each neutral photo: the same against the real smiling photo.
- Identity: dlib face-recognition distance (faceedit.evaluation.embedding) between the synthesized
  photo (faceedit.expression.synthesize, photo pose, with / without the hook) and the real photo of
  the target expression, in the input's face box.
speed: Eq. 5 + Eq. 6 over a table of 400 people x 8 expressions (rows copied from the real ones,
timing only); the hook (neutralize, synthesize) on a 1024 px photo after the fit.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sqlite3
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
LONDON = SHARED / "data" / "london-set"
TABLE = ROOT / "build" / "wrinkles" / "london.sqlite"
OUT = ROOT / "build" / "wrinkles"
REGIONS_SHORT = {"eye_corner_left": "eye L", "eye_corner_right": "eye R", "glabella": "glabella",
                 "nasolabial_left": "naso L", "nasolabial_right": "naso R"}
#: the candidates tuned on the even people, for each task apart (options of apply.WrinkleHook; a
#: task's "strength" is its share of the predicted change): how the region's goal energy is predicted
#: (the median change over Eq. 6's nearest people, or over all the table's people), and how much of it
SETTINGS = {
    "neutralize": {
        "peers5 x1": {"pool": {"neutralize": "peers"}, "peers": 5, "strength": 1.0},
        "peers5 x0.75": {"pool": {"neutralize": "peers"}, "peers": 5, "strength": 0.75},
        "peers10 x1": {"pool": {"neutralize": "peers"}, "peers": 10, "strength": 1.0},
        "peers10 x1 mix0": {"pool": {"neutralize": "peers"}, "peers": 10, "strength": 1.0, "mix": 0.0},
        "all x1": {"pool": {"neutralize": "all"}, "strength": 1.0},
        "all x0.75": {"pool": {"neutralize": "all"}, "strength": 0.75},
    },
    "synthesize": {
        "all x1": {"pool": {"synthesize": "all"}, "strength": 1.0},
        "all x0.75": {"pool": {"synthesize": "all"}, "strength": 0.75},
        "all x0.5": {"pool": {"synthesize": "all"}, "strength": 0.5},
        "peers20 x1": {"pool": {"synthesize": "peers"}, "peers": 20, "strength": 1.0},
        "all x0.75 detail1.5": {"pool": {"synthesize": "all"}, "strength": 0.75, "detail_sigma": 1.5},
        "all x0.5 detail1.5": {"pool": {"synthesize": "all"}, "strength": 0.5, "detail_sigma": 1.5},
    },
}
#: how many of each task's best settings (energy objective) have their identity cost measured on the
#: even people; the chosen one is the best by energy whose mean identity distance with wrinkles is no
#: higher than without (else the one whose is the lowest)
IDENTITY_CHECKED = 2
TASKS = ("neutralize", "synthesize")


def build(path: Path = TABLE, workers: int | None = None) -> dict:
    from faceedit.wrinkles.build import build_table

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".building.sqlite")
    tmp.unlink(missing_ok=True)
    s = build_table(LONDON, tmp, workers=workers, model_path=os.environ.get("FACEEDIT_MODEL"))
    os.replace(tmp, path)
    out = {"photos": s.total, "added": s.added, "failed": len(s.failures), "seconds": s.elapsed, "photos_per_s": s.rate,
           "workers": workers or len(os.sched_getaffinity(0))}
    print(f"build: {s.added} photos added, {len(s.failures)} failed in {s.elapsed:.1f} s = {s.rate:.2f} photos/s "
          f"on {out['workers']} worker processes")
    (OUT / "build.json").write_text(json.dumps(out, indent=1))
    return out


def _table():
    from faceedit.wrinkles.table import WrinkleTable

    if not TABLE.exists():
        build()
    return WrinkleTable.open(TABLE)


def _photo_fit(table, person: str, expression: str):
    from faceedit.fit import FitResult
    from faceedit.io.images import load_image

    src = next(s for s in table.sources() if s.person == person and s.expression == expression)
    return load_image(src.path).rgb, FitResult.from_dict(json.loads(src.fit))


def _energies(model, atlas, image) -> dict[str, float]:
    from faceedit.wrinkles.features import cut_patches, patch_mask, wrinkle_energy

    p = cut_patches(image, model, atlas)
    return {r: wrinkle_energy(p[r], r, patch_mask(model, r)) for r in REGIONS_SHORT}


def _features(model, atlas, image) -> dict:
    from faceedit.wrinkles.features import cut_patches, patch_features

    return {r: patch_features(p, r) for r, p in cut_patches(image, model, atlas).items()}


def _faces(model, table, people):
    """Per person: (rgb, fit, 512-tile filled texture) of the neutral and the smiling photo."""
    from faceedit.wrinkles.features import face_texture

    out = {}
    for p in people:
        for e in ("neutral", "smiling"):
            rgb, fit = _photo_fit(table, p, e)
            out[p, e] = (rgb, fit, face_texture(rgb, model, fit, 512))
    return out


def _hook_options(setting: dict, task: str) -> dict:
    opts = dict(setting)
    if task == "synthesize":
        opts["synthesis_strength"] = opts.pop("strength", 1.0)
    return opts


def _energy_rows(model, table, faces, people, settings: dict, tasks=TASKS):
    """``settings`` {task: setting}."""
    from faceedit.expression.presets import load_preset, weights_vector
    from faceedit.render.frontalize import frontal_parts
    from faceedit.wrinkles.apply import WrinkleHook

    atlas = frontal_parts(model, 512).atlas
    smile = weights_vector(load_preset("smiling").weights, model.expression_names)
    zero = np.zeros(model.n_expression)
    rows = []
    for p in people:
        e_real = {e: _energies(model, atlas, faces[p, e][2].image) for e in ("neutral", "smiling")}
        for task, src, dst, target in (("neutralize", "smiling", "neutral", zero), ("synthesize", "neutral", "smiling", smile)):
            if task not in tasks:
                continue
            rgb, fit, tex = faces[p, src]
            # the photo's expression is known here (the file name); the label the hook would read
            # from the wrinkles alone is recorded beside it
            hook = WrinkleHook(table, exclude_person=p, source=src, **_hook_options(settings[task], task))
            out = hook(tex, {"model": model, "fit": fit, "expression": target,
                             "source_expression": np.asarray(fit.expression), "atlas": atlas})
            label = hook.source_label({r: f for r, f in _features(model, atlas, tex.image).items()})
            e_geo = e_real[src]                       # geometry only: the photo's own texture
            e_wr = _energies(model, atlas, out.image)
            rows.append({"person": p, "task": task, "source_label": label,
                         "donor": (hook.last.neutralize or hook.last.synthesize).get("person", ""),
                         "gap_geometry": {r: abs(e_geo[r] - e_real[dst][r]) for r in REGIONS_SHORT},
                         "gap_wrinkles": {r: abs(e_wr[r] - e_real[dst][r]) for r in REGIONS_SHORT},
                         "energy": {"real": e_real[dst], "geometry": e_geo, "wrinkles": e_wr}})
    return rows


def _summary(rows, task: str) -> dict:
    sel = [r for r in rows if r["task"] == task]
    out = {}
    for reg in REGIONS_SHORT:
        g = np.array([r["gap_geometry"][reg] for r in sel])
        w = np.array([r["gap_wrinkles"][reg] for r in sel])
        out[reg] = {"gap_geometry": float(g.mean()), "gap_wrinkles": float(w.mean()),
                    "median_geometry": float(np.median(g)), "median_wrinkles": float(np.median(w)),
                    "improved": float((w < g).mean())}
    return out


def _score(rows, tasks=TASKS) -> float:
    """Tuning objective (even people): mean over the tasks and the two nasolabial regions, and half
    weight on the rest, of gap_wrinkles / gap_geometry."""
    s, n = 0.0, 0.0
    for task in tasks:
        summ = _summary(rows, task)
        for reg, v in summ.items():
            k = 1.0 if reg.startswith("nasolabial") else 0.5
            s += k * v["gap_wrinkles"] / max(v["gap_geometry"], 1e-9)
            n += k
    return s / n


def _identity(model, table, faces, people, settings: dict, tasks=TASKS, base: dict | None = None):
    """dlib distances to the real photo of the target expression: the input, geometry only, with
    wrinkles (``settings`` {task: setting}).  ``base``: a dict to keep the parts that do not depend on
    the setting in (geometry-only syntheses, the real photos' descriptors) across calls."""
    from faceedit.evaluation.embedding import face_descriptor
    from faceedit.expression.presets import load_preset, weights_vector
    from faceedit.expression.synthesize import synthesize
    from faceedit.wrinkles.apply import WrinkleHook

    smile = weights_vector(load_preset("smiling").weights, model.expression_names)
    zero = np.zeros(model.n_expression)
    base = {} if base is None else base
    out = []
    for p in people:
        for task, src, dst, target in (("neutralize", "smiling", "neutral", zero), ("synthesize", "neutral", "smiling", smile)):
            if task not in tasks:
                continue
            rgb, fit, _ = faces[p, src]
            lm = np.asarray(fit.target_landmarks)
            box = (*lm.min(0), *lm.max(0))
            if (p, task) not in base:
                real, real_fit, _ = faces[p, dst]
                lm_r = np.asarray(real_fit.target_landmarks)
                d_real = face_descriptor(real, (*lm_r.min(0), *lm_r.max(0)))   # each photo in its own face box
                geo = synthesize(rgb, model, fit, target)
                base[p, task] = (d_real, geo, float(np.linalg.norm(face_descriptor(rgb, box) - d_real)),
                                 float(np.linalg.norm(face_descriptor(geo.image, box) - d_real)))
            d_real, geo, d_input, d_geo = base[p, task]
            hook = WrinkleHook(table, exclude_person=p, source=src, **_hook_options(settings[task], task))
            wr = synthesize(rgb, model, fit, target, cache=geo.cache, texture_hook=hook)
            out.append({"person": p, "task": task, "input": d_input, "geometry": d_geo,
                        "wrinkles": float(np.linalg.norm(face_descriptor(wr.image, box) - d_real))})
    return out


def _identity_mean(rows, task: str) -> tuple[float, float]:
    sel = [r for r in rows if r["task"] == task]
    return float(np.mean([r["geometry"] for r in sel])), float(np.mean([r["wrinkles"] for r in sel]))


def loo(args) -> None:
    from faceedit.fit import prepare
    from faceedit.model import load_model

    model = load_model()
    prepare(model)
    table = _table()
    people = table.persons()
    if args.limit:
        people = people[: args.limit]
    even = [p for p in people if int(p) % 2 == 0]
    odd = [p for p in people if int(p) % 2 == 1]
    t0 = time.perf_counter()
    faces = _faces(model, table, people)
    print(f"{len(people)} people ({len(even)} even for tuning, {len(odd)} odd for the report), textures in "
          f"{time.perf_counter() - t0:.0f} s", flush=True)
    scores, best = {t: {} for t in TASKS}, {}
    if args.choose:  # the settings chosen by an earlier tuning run: report the odd people only
        best = dict(part.split("=", 1) for part in args.choose.split(";"))
        if set(best) != set(TASKS) or any(best[t] not in SETTINGS[t] for t in TASKS):
            raise SystemExit(f"--choose: give neutralize=NAME;synthesize=NAME of {SETTINGS}")
    for task in TASKS if not args.choose else ():
        for name, setting in SETTINGS[task].items():
            scores[task][name] = _score(_energy_rows(model, table, faces, even, {task: setting}, (task,)), (task,))
            print(f"  tune (even): {task:<10} {name:<18} objective (wrinkle gap / geometry gap, lower is better): "
                  f"{scores[task][name]:.3f}", flush=True)
    ident_tune = {t: {} for t in TASKS}
    base: dict = {}
    for task in TASKS if not args.choose else ():
        ranked = sorted(scores[task], key=scores[task].get)
        checked = ranked[: IDENTITY_CHECKED] if not args.no_identity else ranked[:1]
        for name in checked:
            if args.no_identity:
                break
            rows_i = _identity(model, table, faces, even, {task: SETTINGS[task][name]}, (task,), base)
            ident_tune[task][name] = _identity_mean(rows_i, task)
            g, w = ident_tune[task][name]
            print(f"  identity (even): {task:<10} {name:<18} dlib distance geometry only {g:.4f}, with wrinkles {w:.4f}",
                  flush=True)
        ok = [n for n in checked if n not in ident_tune[task] or ident_tune[task][n][1] <= ident_tune[task][n][0]]
        best[task] = ok[0] if ok else min(checked, key=lambda n: ident_tune[task][n][1] - ident_tune[task][n][0])
    print(f"chosen on the even people: {best}")
    chosen = {t: SETTINGS[t][best[t]] for t in TASKS}
    rows = _energy_rows(model, table, faces, odd, chosen)
    report = {"setting": best, "settings": chosen, "tuning": scores, "identity_tuning": ident_tune, "people_tune": even,
              "people_report": odd, "rows": rows}
    for task in ("neutralize", "synthesize"):
        summ = _summary(rows, task)
        report[task] = summ
        target = "real neutral" if task == "neutralize" else "real smiling"
        print(f"\n{task} (odd people, n={len(odd)}): mean |E - E({target})|, masked region energy")
        print("| region | geometry only | geometry + wrinkles | median geo / wr | people improved |")
        print("|---|---|---|---|---|")
        for reg, v in summ.items():
            print(f"| {reg} | {v['gap_geometry']:.3f} | {v['gap_wrinkles']:.3f} | {v['median_geometry']:.3f} / "
                  f"{v['median_wrinkles']:.3f} | {100 * v['improved']:.0f}% |")
    lab = [r for r in rows if r["task"] == "neutralize"]
    acc = np.mean([r["source_label"] == "smiling" for r in lab])
    lab_n = [r for r in rows if r["task"] == "synthesize"]
    acc_n = np.mean([r["source_label"] == "neutral" for r in lab_n])
    print(f"\nexpression told from the wrinkles alone (Eq. 6 over each expression's rows; the runs above are "
          f"given the file's label): smiling photos {100 * acc:.0f}% smiling, neutral photos {100 * acc_n:.0f}% neutral")
    report["label_accuracy"] = {"smiling": float(acc), "neutral": float(acc_n)}
    print("\nper person (odd): naso L+R gap geometry -> wrinkles")
    for r in rows:
        g = r["gap_geometry"]["nasolabial_left"] + r["gap_geometry"]["nasolabial_right"]
        w = r["gap_wrinkles"]["nasolabial_left"] + r["gap_wrinkles"]["nasolabial_right"]
        print(f"  {r['person']} {r['task']:<10} {g:.3f} -> {w:.3f}  (donor {r['donor']}; the wrinkles alone read "
              f"the photo as {r['source_label']})")
    if not args.no_identity:
        t0 = time.perf_counter()
        ident = _identity(model, table, faces, odd, chosen)
        report["identity"] = ident
        for task in ("neutralize", "synthesize"):
            sel = [r for r in ident if r["task"] == task]
            g = np.array([r["geometry"] for r in sel])
            w = np.array([r["wrinkles"] for r in sel])
            i = np.array([r["input"] for r in sel])
            print(f"identity {task}: dlib distance to the real photo: the input photo {i.mean():.4f}, geometry only "
                  f"{g.mean():.4f}, with wrinkles {w.mean():.4f} (higher for {int((w > g).sum())} of {len(sel)} people; "
                  f"{time.perf_counter() - t0:.0f} s)")
            report[f"identity_{task}"] = {"geometry": float(g.mean()), "wrinkles": float(w.mean()),
                                          "worse": int((w > g).sum()), "n": len(sel)}
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "loo.json").write_text(json.dumps(report, indent=1))
    print(f"-> {OUT / 'loo.json'}")


def _big_table(src: Path, dst: Path, people: int = 400, expressions: int = 8) -> None:
    """A copy of ``src`` grown to ``people`` x ``expressions`` (x 5 regions) rows by copying real rows
    under new person/expression names (timing only)."""
    from faceedit.wrinkles.table import EXPRESSIONS

    shutil.copy(src, dst)
    c = sqlite3.connect(dst)
    with c:
        c.execute("DELETE FROM rows")
        c.execute("ATTACH DATABASE ? AS src", (str(src),))
        cols = ("person, expression, region, source_path, source_sha256, neutral_sha256, added_at, included, flag, tag, "
                "note, patch, neutral_patch, features")
        real_people = [r[0] for r in c.execute("SELECT DISTINCT person FROM src.rows ORDER BY person")]
        for k in range(people):
            pid = real_people[k % len(real_people)]
            for e in EXPRESSIONS[:expressions]:
                real_e = "neutral" if e == "neutral" else "smiling"
                c.execute(f"INSERT INTO rows ({cols}) SELECT ?, ?, region, source_path, source_sha256, neutral_sha256, "
                          f"added_at, included, flag, tag, note, patch, neutral_patch, features FROM src.rows "
                          "WHERE person = ? AND expression = ?", (f"p{k:03d}", e, pid, real_e))
    c.execute("DETACH DATABASE src")
    c.close()


def speed(args) -> None:
    import cv2

    from faceedit.expression.synthesize import synthesize
    from faceedit.fit import fit_face, prepare
    from faceedit.landmarks.photo import read_photo_landmarks
    from faceedit.model import load_model
    from faceedit.wrinkles.apply import WrinkleHook
    from faceedit.wrinkles.match import FeatureIndex, match_person, match_regions
    from faceedit.wrinkles.table import WrinkleTable

    model = load_model()
    prepare(model)
    _table().close()
    report = {}
    with tempfile.TemporaryDirectory() as tmp:
        big = Path(tmp) / "big.sqlite"
        _big_table(TABLE, big)
        with WrinkleTable.open(big) as t:
            n = t.count()
            t0 = time.perf_counter()
            idx = FeatureIndex(t, "smiling")
            load_ms = 1000 * (time.perf_counter() - t0)
        with WrinkleTable.open(TABLE) as real:
            queries = []
            for p in real.persons()[:20]:
                rows = real.rows(person=p, expression="smiling")
                queries.append({r.region: real.feature(r.id) for r in rows})
        ts5, ts6 = [], []
        for rep in range(5):
            for q in queries:
                t0 = time.perf_counter()
                match_regions(idx, q)
                t1 = time.perf_counter()
                match_person(idx, q)
                t2 = time.perf_counter()
                ts5.append(1000 * (t1 - t0))
                ts6.append(1000 * (t2 - t1))
        both = [a + b for a, b in zip(ts5, ts6)]
        report["match"] = {"rows": n, "rows_per_expression_region": int(idx.ids["glabella"].size),
                           "index_load_ms": load_ms, "eq5_ms": statistics.median(ts5), "eq6_ms": statistics.median(ts6),
                           "eq5_eq6_ms_median": statistics.median(both), "eq5_eq6_ms_max": max(both)}
        print(f"matching, {n} rows (400 people x 8 expressions x 5 regions): Eq. 5 {statistics.median(ts5):.2f} ms, "
              f"Eq. 6 {statistics.median(ts6):.2f} ms, both {statistics.median(both):.2f} ms median "
              f"(max {max(both):.2f}); reading one expression's features once: {load_ms:.0f} ms")
    # the hook on a 1024 px photo, after the fit
    from faceedit.expression.presets import load_preset, weights_vector

    path = LONDON / "021_smiling.jpg"
    read = read_photo_landmarks(path, None, None, "auto")
    s = 1024 / max(read.rgb.shape[:2])
    rgb = cv2.resize(read.rgb, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
    fit = fit_face(model, read.landmarks * s)
    smile = weights_vector(load_preset("smiling").weights, model.expression_names)
    with WrinkleTable.open(TABLE) as t:
        res = synthesize(rgb, model, fit, np.zeros(model.n_expression))
        tex, atlas = res.cache.texture, res.cache.parts.atlas
        out = {}
        for task, target, kw in (("neutralize", np.zeros(model.n_expression), {}),
                                 ("synthesize", smile, {"source": "neutral"})):
            ctx = {"model": model, "fit": fit, "expression": target, "source_expression": np.asarray(fit.expression),
                   "atlas": atlas}
            hook = WrinkleHook(t, exclude_person="021", **kw)
            t0 = time.perf_counter()
            hook(tex, ctx)
            cold = 1000 * (time.perf_counter() - t0)
            warm = []
            for _ in range(7):
                t0 = time.perf_counter()
                hook(tex, ctx)
                warm.append(1000 * (time.perf_counter() - t0))
            c0 = time.process_time()
            hook(tex, ctx)
            cpu = 1000 * (time.process_time() - c0)
            out[task] = {"first_call_ms": cold, "median_ms": statistics.median(warm), "cpu_ms": cpu,
                         "atlas": list(atlas.shape)}
            print(f"{task} wrinkles on a {rgb.shape[1]}x{rgb.shape[0]} photo (atlas {atlas.shape[1]}x{atlas.shape[0]}): "
                  f"first call {cold:.0f} ms (reads the table's features), then {statistics.median(warm):.0f} ms median "
                  f"({cpu:.0f} ms CPU)")
        # the same through synthesize (the hook's share of a full call)
        t0 = time.perf_counter()
        r2 = synthesize(rgb, model, fit, np.zeros(model.n_expression), cache=res.cache, texture_hook=WrinkleHook(t))
        out["synthesize_call"] = {"ms": 1000 * (time.perf_counter() - t0), "timings": r2.timings}
        report["hook"] = out
    (OUT / "speed.json").write_text(json.dumps(report, indent=1))
    print(f"-> {OUT / 'speed.json'}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build")
    b.add_argument("--workers", type=int)
    lo = sub.add_parser("loo")
    lo.add_argument("--limit", type=int, help="first N people only (a quick run)")
    lo.add_argument("--no-identity", action="store_true")
    lo.add_argument("--choose", help='skip the tuning: "neutralize=NAME;synthesize=NAME" (names of SETTINGS, as an '
                    'earlier run chose them on the even people); reports the odd people')
    sub.add_parser("speed")
    args = ap.parse_args()
    if args.cmd == "build":
        build(workers=args.workers)
    elif args.cmd == "loo":
        loo(args)
    else:
        speed(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
