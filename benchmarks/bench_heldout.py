"""Held-out check: every measured target of the product run on photos that are NOT in ../shared.

    .venv/bin/python benchmarks/bench_heldout.py fetch [--from DIR]      # -> build/heldout/photos
    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_heldout.py run \
        [--photos build/heldout/photos] [--out build/heldout/report] [--repeats 5]

``fetch`` takes the test photos that two public packages ship in their source distributions (from
PyPI, the one registry this machine reaches; ``--from DIR`` reads the same .tar.gz files from a local
folder instead): face_recognition 1.3.0 (``tests/test_images``: three photos of one person, one of
another, two partial faces, a 32-bit PNG) and insightface 2.1 (``data/images``: a 112 px face and a
group photo).  Nothing was tuned on them: they are used here only, after the fact.

``run``, per photo: detection, the adaptive fit on the detected landmarks (median of ``--repeats``,
wall and CPU ms; target <= 16 ms), frontalize at 512 px (target <= 60 ms), expression re-synthesis
of the photo scaled to 1024 px after a slider move, full and preview (targets <= 80 / <= 40 ms), the
GLB export with its 53 morph targets (target <= 1 s) and its size; and identity: the dlib distance of
each photo of a person to that person's first photo (the gallery) as it is and frontalized (issue 8's
measure) and with the expression neutralized (issue 9's).  The images go to ``--out`` for a look;
``report.json`` holds the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DIR = ROOT / "build" / "heldout"
#: (distribution, version, folder inside the sdist that holds the photos)
SOURCES = (("face_recognition", "1.3.0", "tests/test_images/"),
           ("insightface", "2.1", "insightface/data/images/"))
PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png")
SKIP = re.compile(r"^mask_")   # insightface's face-mask overlays are not photos


def cmd_fetch(args) -> int:
    photos = Path(args.dir) / "photos"
    photos.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(args.source) if args.source else Path(tmp)
        for name, version, _ in SOURCES:
            if args.source:
                continue
            cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:",
                   f"{name}=={version}", "-d", str(src)]
            if subprocess.run(cmd, capture_output=True, text=True).returncode != 0:
                print(f"bench_heldout: pip could not download {name}=={version}; pass --from DIR with its "
                      f"source archive", file=sys.stderr)
                return 1
        n = 0
        for name, version, inner in SOURCES:
            archive = next(iter(sorted(src.glob(f"{name}-{version}.tar.gz"))), None)
            if archive is None:
                print(f"bench_heldout: {name}-{version}.tar.gz is not in {src}", file=sys.stderr)
                return 1
            with tarfile.open(archive) as tar:
                for member in tar.getmembers():
                    rel = member.name.split("/", 1)[-1]
                    base = Path(rel).name
                    if (member.isfile() and rel.startswith(inner) and Path(base).suffix.lower() in PHOTO_SUFFIXES
                            and not SKIP.match(base)):
                        with tar.extractfile(member) as f, open(photos / base, "wb") as out:
                            shutil.copyfileobj(f, out)
                        n += 1
    print(f"{n} photos in {photos}")
    return 0


def _timed(fn, repeats: int):
    """(result, median wall ms, median CPU ms) of ``repeats`` calls (bench_frontalize's timer)."""
    out, wall, cpu = _bench_frontalize()._timed(fn, repeats)
    return out, statistics.median(wall), statistics.median(cpu)


def _bench_frontalize():
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    import bench_frontalize

    return bench_frontalize


def person_of(name: str) -> str | None:
    """'obama2' -> 'obama', 'obama_partial_face' -> 'obama', 'Tom_Hanks_54745' -> 'tom'; None for a
    name that names nobody ('32bit': face_recognition's format test, a copy of another photo)."""
    m = re.match(r"[a-z]+", name.lower())
    return m.group(0) if m else None


def _scaled(rgb: np.ndarray, side: int) -> np.ndarray:
    import cv2

    s = side / max(rgb.shape[:2])
    return rgb if s >= 1 else cv2.resize(rgb, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)


def _descriptor(rgb: np.ndarray):
    """The dlib descriptor of the largest HOG face in ``rgb``, or None."""
    from faceedit.errors import NoFaceError
    from faceedit.evaluation.embedding import face_descriptor
    from faceedit.landmarks.detect import detect_landmarks

    try:
        det = detect_landmarks(np.ascontiguousarray(rgb[..., :3]), variants=1)
    except NoFaceError:
        return None
    return face_descriptor(np.ascontiguousarray(rgb[..., :3]), det.box)


def _save(path: Path, rgb: np.ndarray) -> None:
    import cv2

    cv2.imwrite(str(path), cv2.cvtColor(np.ascontiguousarray(rgb[..., :3]), cv2.COLOR_RGB2BGR))


def cmd_run(args) -> int:
    from faceedit.errors import FaceEditError
    from faceedit.expression.synthesize import synthesize
    from faceedit.fit import fit_face, prepare
    from faceedit.fit.export import face_texture, fitted_mesh
    from faceedit.io.gltf import glb_bytes
    from faceedit.io.images import load_image
    from faceedit.landmarks.detect import detect_landmarks
    from faceedit.model import load_model
    from faceedit.render.frontalize import frontalize

    photos = sorted(p for p in Path(args.photos).iterdir() if p.suffix.lower() in PHOTO_SUFFIXES)
    if not photos:
        print(f"bench_heldout: no photos in {args.photos}; run `bench_heldout.py fetch` first", file=sys.stderr)
        return 1
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model = load_model()
    prepare(model)
    names = list(model.expression_names)
    rows, ids = [], {}
    for path in photos:
        row: dict = {"photo": path.name}
        try:
            rgb = load_image(path).rgb
            row["size"] = f"{rgb.shape[1]}x{rgb.shape[0]}"
            det, row["detect_ms"], _ = _timed(lambda: detect_landmarks(rgb, variants=1), 1)
            row["detector"] = det.detector
            fit, row["fit_ms"], row["fit_cpu_ms"] = _timed(lambda: fit_face(model, det.landmarks), args.repeats)
            row["yaw"] = round(float(fit.pose.yaw), 1)
            frontalize(rgb, model, fit)  # warm: the atlas of this tile size
            fr, row["frontalize_ms"], row["frontalize_cpu_ms"] = _timed(
                lambda: frontalize(rgb, model, fit, background="photo"), max(1, args.repeats // 2 + 1))
            _save(out / f"{path.stem}.frontal.png", fr.image)
            # synthesis at <= 1024 px, its own fit
            small = _scaled(rgb, 1024)
            sfit = fit_face(model, detect_landmarks(small, variants=1).landmarks)
            cache = synthesize(small, model, sfit, np.asarray(sfit.expression)).cache
            for quality in ("full", "preview"):
                walls, cpus = [], []
                for k in range(args.repeats):
                    e = np.asarray(sfit.expression, np.float64).copy()
                    e[names.index("jawOpen")] = 0.05 + 0.4 * k / args.repeats
                    e[names.index("mouthSmile_L")] = e[names.index("mouthSmile_R")] = 0.6 - 0.4 * k / args.repeats
                    _, w, c = _timed(lambda: synthesize(small, model, sfit, e, cache=cache, quality=quality), 1)
                    walls.append(w)
                    cpus.append(c)
                row[f"synth_{quality}_ms"] = statistics.median(walls)
                row[f"synth_{quality}_cpu_ms"] = statistics.median(cpus)
            neutral = synthesize(small, model, sfit, np.zeros(model.n_expression), cache=cache).image
            _save(out / f"{path.stem}.neutral.png", neutral)
            e = np.zeros(model.n_expression)
            e[names.index("mouthSmile_L")] = e[names.index("mouthSmile_R")] = 0.8
            _save(out / f"{path.stem}.smile.png", synthesize(small, model, sfit, e, cache=cache).image)
            t0 = time.perf_counter()
            data = glb_bytes(fitted_mesh(model, fit, texture=face_texture(model, fit, rgb)))
            row["glb_ms"] = 1000 * (time.perf_counter() - t0)
            row["glb_mb"] = len(data) / 1e6
            ids[path.name] = {"original": _descriptor(rgb), "frontal": _descriptor(fr.image),
                              "neutralized": _descriptor(neutral)}
        except FaceEditError as exc:
            row["error"] = str(exc)
        rows.append({k: round(v, 2) if isinstance(v, float) else v for k, v in row.items()})
        print(json.dumps(rows[-1]), flush=True)

    # identity: each later photo of a person against that person's first photo (as it is)
    groups: dict[str, list[str]] = {}
    for r in rows:
        person = person_of(Path(r["photo"]).stem)
        if person and "error" not in r and ids.get(r["photo"], {}).get("original") is not None:
            groups.setdefault(person, []).append(r["photo"])
    pairs = []
    for person, members in groups.items():
        gallery = ids[members[0]]["original"]
        others = [ids[m]["original"] for p, ms in groups.items() if p != person for m in ms[:1]]
        for m in members[1:]:
            pair = {"person": person, "gallery": members[0], "probe": m}
            for cond, d in ids[m].items():
                pair[cond] = None if d is None else round(float(np.linalg.norm(d - gallery)), 4)
                # rank-1 against the other people's first photos
                if d is not None:
                    pair[f"{cond}_rank1"] = bool(all(np.linalg.norm(d - gallery) < np.linalg.norm(d - o)
                                                     for o in others))
            pairs.append(pair)
            print(json.dumps(pair), flush=True)

    ok = [r for r in rows if "error" not in r]
    summary = {"photos": len(rows), "fitted": len(ok), "load_average": [round(x, 1) for x in os.getloadavg()]}
    for key, target in (("fit_ms", 16), ("frontalize_ms", 60), ("synth_full_ms", 80), ("synth_preview_ms", 40),
                        ("glb_ms", 1000)):
        vals = [r[key] for r in ok if key in r]
        if vals:
            summary[key] = {"median": round(statistics.median(vals), 1), "target": target,
                            "cpu_median": round(statistics.median([r[key.replace("_ms", "_cpu_ms")] for r in ok
                                                                   if key.replace("_ms", "_cpu_ms") in r]), 1)
                            if key != "glb_ms" else None}
    for cond in ("original", "frontal", "neutralized"):
        d = [p[cond] for p in pairs if p.get(cond) is not None]
        if d:
            summary[f"identity_{cond}"] = {"mean_distance": round(float(np.mean(d)), 4), "pairs": len(d),
                                           "rank1": round(float(np.mean([p[f"{cond}_rank1"] for p in pairs
                                                                         if f"{cond}_rank1" in p])), 3)}
    (out / "report.json").write_text(json.dumps({"summary": summary, "photos": rows, "pairs": pairs}, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("fetch", help="the held-out photos from two packages' source archives")
    p.add_argument("--dir", default=str(DEFAULT_DIR))
    p.add_argument("--from", dest="source", help="a folder holding the .tar.gz source archives (no download)")
    p = sub.add_parser("run", help="every target on the held-out photos")
    p.add_argument("--photos", default=str(DEFAULT_DIR / "photos"))
    p.add_argument("--out", default=str(DEFAULT_DIR / "report"))
    p.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    return cmd_fetch(args) if args.cmd == "fetch" else cmd_run(args)


if __name__ == "__main__":
    sys.exit(main())
