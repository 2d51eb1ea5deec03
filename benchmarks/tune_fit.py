"""Fast tuning loop for FitOptions on HELEN with dlib-DETECTED landmarks (the paper's protocol).

    /tmp/venv-dev/bin/python benchmarks/tune_fit.py [--cache /tmp/faceedit-helen-det.npz]
        [--set NAME=VALUE ...] [--grid NAME=V1,V2,... ...] [--methods adaptive]

The detection is what ``faceedit eval`` does (``faceedit.evaluation.runner.prepare_sample``: dlib
on the box of the annotated points), run once and cached to ``--cache`` (~35 s); each FitOptions
setting then costs one fit per image (~10 s for 330 faces). For each setting and method it prints
the contour error (mean distance of iBUG 0-16 between the annotation and the fit's projected
contour vertices / the annotation's outer-eye-corner distance 36-45, as
``faceedit.evaluation.metrics.contour_error``) per |yaw| bin, the bins taken from the adaptive fit
of the same setting (as the eval tool does), on three splits of the images sorted by name:
``even`` (indices 0, 2, ...: tune on these), ``odd`` (held out) and ``all``. The detector row is
the detected points themselves. Fit times: median over all images (noisy on a loaded machine;
the load average is printed).

``--set`` fixes options for every run; ``--grid`` runs the cartesian product of the values
(separated by ``;`` when a value has commas: ``--grid "contour_weight_yaw=(20.0,35.0);(30.0,45.0)"``).
Values are parsed as Python literals (``None``, ``1e-3``, ``'narrow_face'``).
"""

from __future__ import annotations

import argparse
import ast
import itertools
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
BIN_LABELS = ("0-15", "15-30", "30-45", "45-90")


def build_cache(dataset: Path, path: Path) -> None:
    from faceedit.evaluation.dataset import load_dataset
    from faceedit.evaluation.runner import prepare_sample

    ds = load_dataset(dataset)
    names, ann, det = [], [], []
    for s in ds.samples:
        inp = prepare_sample(s)
        names.append(s.name)
        ann.append(inp.annotation)
        det.append(inp.detected)
    np.savez(path, names=np.array(names), ann=np.array(ann), det=np.array(det))


def contour_errors(pred: np.ndarray, ann: np.ndarray) -> np.ndarray:
    """(n,) contour errors of (n,68,2) predictions vs annotations."""
    d = np.linalg.norm(pred[:, :17] - ann[:, :17], axis=2).mean(1)
    return d / np.linalg.norm(ann[:, 36] - ann[:, 45], axis=1)


def parse_value(s: str):
    try:
        return ast.literal_eval(s)
    except (ValueError, SyntaxError):
        return s


def run(model, det: np.ndarray, method: str, options) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from faceedit.fit import fit_face

    pred = np.empty_like(det)
    yaw = np.empty(det.shape[0])
    ms = np.empty(det.shape[0])
    for i, lm in enumerate(det):
        t0 = time.perf_counter()
        fit = fit_face(model, lm, method=method, options=options)
        ms[i] = (time.perf_counter() - t0) * 1000.0
        pred[i] = fit.landmarks_2d
        yaw[i] = fit.pose.yaw
    return pred, yaw, ms


def table(rows: dict[str, np.ndarray], bins: np.ndarray, splits: dict[str, np.ndarray]) -> str:
    out = []
    head = f"{'':>14}" + "".join(f"{s + ' ' + b:>12}" for s in splits for b in (*BIN_LABELS[:3], "all"))
    out.append(head)
    for name, err in rows.items():
        line = f"{name:>14}"
        for mask in splits.values():
            for b in range(3):
                sel = mask & (bins == b)
                line += f"{err[sel].mean() if sel.any() else float('nan'):12.4f}"
            line += f"{err[mask].mean():12.4f}"
        out.append(line)
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, default=SHARED / "data" / "helen-test")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/faceedit-helen-det.npz"))
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2")
    ap.add_argument("--methods", default="adaptive", help="comma list; adaptive is always run (for the bins)")
    ap.add_argument("--splits", default="even,odd,all")
    ap.add_argument("--ref-bins", action="store_true",
                    help="also print the errors binned by the yaw of a reference adaptive fit with FitOptions(**--ref) "
                         "(the same images in every bin for every setting; the fitted yaw moves with the options)")
    ap.add_argument("--ref", action="append", default=[], metavar="NAME=VALUE",
                    help="options of the reference fit for --ref-bins (default: the FitOptions defaults)")
    args = ap.parse_args(argv)

    from faceedit.evaluation.metrics import yaw_bin
    from faceedit.fit import FitOptions, prepare
    from faceedit.model import load_model

    if not args.cache.exists():
        print(f"detecting landmarks once -> {args.cache}", flush=True)
        build_cache(args.dataset, args.cache)
    data = np.load(args.cache)
    ann, det = data["ann"].astype(np.float64), data["det"].astype(np.float64)
    n = ann.shape[0]
    idx = np.arange(n)
    all_splits = {"even": idx % 2 == 0, "odd": idx % 2 == 1, "all": np.ones(n, bool)}
    splits = {s: all_splits[s] for s in args.splits.split(",")}
    fixed = {k: parse_value(v) for k, v in (s.split("=", 1) for s in args.set)}
    grid_keys, grid_vals = [], []
    for g in args.grid:
        k, v = g.split("=", 1)
        grid_keys.append(k)
        grid_vals.append([parse_value(x) for x in v.split(";" if ";" in v else ",")])
    methods = ["adaptive", *[m for m in args.methods.split(",") if m and m != "adaptive"]]

    model = load_model()
    prepare(model)
    det_err = contour_errors(det, ann)
    ref_bins = None
    if args.ref_bins:
        ref = FitOptions(**{k: parse_value(v) for k, v in (s.split("=", 1) for s in args.ref)})
        prepare(model, ref)
        ref_bins = np.array([yaw_bin(y) for y in run(model, det, "adaptive", ref)[1]])
    print(f"{n} faces, load average {os.getloadavg()[0]:.2f}")
    for combo in itertools.product(*grid_vals) if grid_vals else [()]:
        opts = dict(fixed, **dict(zip(grid_keys, combo)))
        options = FitOptions(**opts)
        prepare(model, options)
        rows = {"detector": det_err}
        times = {}
        bins = None
        for m in methods:
            pred, yaw, ms = run(model, det, m, options)
            if m == "adaptive":
                bins = np.array([yaw_bin(y) for y in yaw])
            rows[m] = contour_errors(pred, ann)
            times[m] = float(np.median(ms))
        counts = " ".join(f"{BIN_LABELS[b]}:{int(np.sum(bins == b))}" for b in range(4))
        print(f"\n== {opts or 'defaults'}  (bins {counts}; median fit ms "
              + ", ".join(f"{m} {t:.1f}" for m, t in times.items()) + f"; load {os.getloadavg()[0]:.2f})")
        print(table(rows, bins, splits), flush=True)
        if ref_bins is not None:
            print("  binned by the reference fit's yaw:")
            print(table(rows, ref_bins, splits), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
