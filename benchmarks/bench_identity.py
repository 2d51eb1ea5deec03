"""Benchmark: ``faceedit eval-identity`` on lfw-dev (tuned on one half, reported on the other), london-set, yale.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_identity.py \
        [tune] [report] [london] [yale] [--shared ../shared] [--out /tmp/faceedit-bench-identity] [--workers 2] \
        [--no-frontal-gallery]

Never tune on what is reported: lfw-dev's identities are split by ``zlib.crc32(name) % 2``.

- ``tune`` (even half): every probe with |yaw| >= 25 and the first probe below 25 of each
  even identity, run under each candidate setting of :data:`CANDIDATES` (frontal size, background);
  the chosen setting (lowest mean same-identity distance of the frontal variants over the probes at
  |yaw| >= 25, then highest rank-1) and the headline variant (frontal or frontal_neutral, the same
  criterion) are written to ``OUT/tuned.json``.
  Then the chosen setting once more with the gallery frontalized alike (``frontal_gallery``).
- ``report`` (odd half, every probe): the tuned setting (or the defaults when ``tuned.json`` is
  absent), with the gallery as it is (the paper's protocol, the target) and frontalized alike.
- ``london``: london-set, gallery ``NNN_neutral.jpg``, probe ``NNN_smiling.jpg`` (no yaw: the fit's).
- ``yale``: yale, gallery ``subjectNN.normal.png``, probes the expressions happy, sad, sleepy,
  surprised, wink.

Manifests are made on the fly in ``OUT`` (absolute paths into ../shared; nothing is copied).
Embeddings, fits and detections are cached in ``OUT/cache``, shared by every stage.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
import zlib
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# the settings tuned on the even half: (frontal size px, background); the size stays at the
# product default (512): each candidate costs ~10 min of the shared 2 cores
CANDIDATES = ((512, "none"), (512, "photo"))
YALE_EXPRESSIONS = ("happy", "sad", "sleepy", "surprised", "wink")


def half(identity: str) -> str:
    """``even`` (the tuning half) or ``odd`` (the reported half) of an identity name."""
    return "even" if zlib.crc32(identity.encode("utf-8")) % 2 == 0 else "odd"


def write_manifest(path: Path, rows: list[dict]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = ["identity", "path", "role", "yaw"]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols + [c for c in rows[0] if c not in cols], extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def lfw_rows(shared: Path, which: str, tuning_subset: bool) -> list[dict]:
    root = shared / "data" / "lfw-dev"
    with open(root / "manifest.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if half(r["identity"]) == which]
    out, below = [], {}
    for r in rows:
        r["path"] = str(root / r["path"])
        if tuning_subset and r["role"] == "probe" and abs(float(r["yaw"])) < 25:
            below[r["identity"]] = below.get(r["identity"], 0) + 1
            if below[r["identity"]] > 1:
                continue
        out.append(r)
    return out


def paired_rows(root: Path, gallery_glob: str, identity_of, probe_paths) -> list[dict]:
    """Manifest rows of a folder: each file matching ``gallery_glob`` is a gallery photo of
    ``identity_of(path)``; ``probe_paths(identity)`` that exist are its probes (no yaw: the fit's)."""
    rows = []
    for g in sorted(root.glob(gallery_glob)):
        ident = identity_of(g)
        rows.append({"identity": ident, "path": str(g), "role": "gallery", "yaw": ""})
        rows += [{"identity": ident, "path": str(p), "role": "probe", "yaw": ""} for p in probe_paths(ident) if p.exists()]
    return rows


def london_rows(shared: Path) -> list[dict]:
    root = shared / "data" / "london-set"
    return paired_rows(root, "*_neutral.jpg", lambda p: p.name.split("_")[0], lambda i: [root / f"{i}_smiling.jpg"])


def yale_rows(shared: Path) -> list[dict]:
    root = shared / "data" / "yale"
    return paired_rows(root, "subject*.normal.png", lambda p: p.name.split(".")[0],
                       lambda i: [root / f"{i}.{e}.png" for e in YALE_EXPRESSIONS])


def run(name: str, manifest: Path, out: Path, settings, workers: int):
    from faceedit.evaluation.identity import run_identity_evaluation
    from faceedit.evaluation.identity_report import tables_markdown

    t0 = time.perf_counter()
    res = run_identity_evaluation(manifest, out / name, settings=settings, workers=workers,
                                  cache_dir=out / "cache", progress=True)
    s = res.summary
    print(f"\n## {name}: {s['n_identities']} identities, {s['n_probes']} probes, "
          f"{time.perf_counter() - t0:.0f} s ({s['n_cached']} cached embeddings)\n", flush=True)
    print(f"settings: {s['settings']}\nmedian ms: {s['median_ms']}\n")
    print(tables_markdown(s), flush=True)
    return res


def turned_score(summary: dict, condition: str) -> tuple[float, float]:
    """(mean same-identity distance, -rank-1) over the common probes at |yaw| >= 25 (lower is better)."""
    cells = [summary["rows"][condition]["bins"][b] for b in ("25-40", "40+") if b in summary["bins"]]
    n = sum(c["n_common"] for c in cells)
    if n == 0:
        return float("inf"), 0.0
    dist = sum(c["mean_same_distance"] * c["n_common"] for c in cells if c["n_common"]) / n
    rank1 = sum(c["rank1"] * c["n_common"] for c in cells if c["n_common"]) / n
    return dist, -rank1


def main(argv=None) -> int:
    from faceedit.evaluation.identity import IdentitySettings

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("stages", nargs="*", default=["tune", "report", "london"],
                    choices=["tune", "report", "london", "yale"])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--out", type=Path, default=Path("/tmp/faceedit-bench-identity"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-frontal-gallery", action="store_true",
                    help="report: only the gallery as it is (the paper's protocol, the target), not also frontalized")
    args = ap.parse_args(argv)
    args.shared = args.shared.expanduser().resolve()  # the manifests in OUT hold absolute paths
    out = args.out
    tuned_file = out / "tuned.json"
    if "tune" in args.stages:
        m = write_manifest(out / "lfw-even-tune.csv", lfw_rows(args.shared, "even", True))
        scores = []
        for size, bg in CANDIDATES:
            res = run(f"tune-even-{size}-{bg}", m, out, IdentitySettings(size=size, background=bg), args.workers)
            for variant in ("frontal", "frontal_neutral"):
                scores.append((turned_score(res.summary, variant), size, bg, variant))
        best = min(scores, key=lambda t: t[0])
        # then: the same frontal setting against a gallery frontalized alike (the paper keeps the gallery as it is)
        size, bg = best[1], best[2]
        res = run(f"tune-even-{size}-{bg}-frontal-gallery", m, out,
                  IdentitySettings(size=size, background=bg, frontal_gallery=True), args.workers)
        for variant in ("frontal", "frontal_neutral"):
            scores.append((turned_score(res.summary, variant), size, bg, variant + "+frontal_gallery"))
        print("\n### tuning (even half, |yaw| >= 25): mean same-identity distance, rank-1\n")
        for (dist, neg_rank1), size, bg, variant in scores:
            print(f"- size {size}, background {bg}, {variant}: distance {dist:.4f}, rank-1 {-neg_rank1:.3f}")
        headline = min(scores, key=lambda t: t[0])
        choice = {"size": size, "background": bg, "headline": headline[3],
                  "criterion": "lowest mean same-identity distance at |yaw| >= 25 on the even half, then rank-1 "
                               "(size and background among the gallery-as-is runs)"}
        out.mkdir(parents=True, exist_ok=True)
        tuned_file.write_text(json.dumps(choice, indent=1))
        print(f"\nchosen: {choice}")
    tuned = json.loads(tuned_file.read_text()) if tuned_file.exists() else {}
    settings = IdentitySettings(**{k: tuned[k] for k in ("size", "background") if k in tuned})
    if "report" in args.stages:
        m = write_manifest(out / "lfw-odd.csv", lfw_rows(args.shared, "odd", False))
        run("lfw-odd", m, out, settings, args.workers)
        if not args.no_frontal_gallery:
            run("lfw-odd-frontal-gallery", m, out, replace(settings, frontal_gallery=True), args.workers)
        print(f"\nheadline variant (chosen on the even half): {tuned.get('headline', 'frontal (default)')}")
    if "london" in args.stages:
        run("london-set", write_manifest(out / "london.csv", london_rows(args.shared)), out, settings, args.workers)
    if "yale" in args.stages:
        run("yale", write_manifest(out / "yale.csv", yale_rows(args.shared)), out, settings, args.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
