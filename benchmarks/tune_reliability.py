"""Tune / check the unreliable-landmarks limits of ``faceedit.fit.reliability`` (issue 11).

    .venv/bin/python benchmarks/tune_reliability.py --split even   # chooses the limits
    .venv/bin/python benchmarks/tune_reliability.py --split odd    # reports on held-out faces

For each HELEN test face (even or odd positions by name) and every AFLW2000-3D subset face:
detect the landmarks on the annotation's box (refined, the default), fit "adaptive", and record
the fit's |yaw|, the jaw residual and the jaw ratio (``reliability``), and the label: the
detected jaw line is *bad* when its contour error (Eq. 8, outer-eye-corner normalised) against
the annotation exceeds ``BAD_CONTOUR`` (for AFLW2000-3D, whose jaw follows the 3D convention, the
label is |ground-truth yaw| > 45).  With ``--split even`` it prints, for each limit alone, the
value that flags the most bad faces while flagging at most ``MAX_FALSE`` of the good ones.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from faceedit.evaluation import metrics
from faceedit.evaluation.dataset import load_dataset
from faceedit.evaluation.runner import prepare_sample
from faceedit.fit import fit_face, prepare
from faceedit.fit.reliability import JAW_RATIO_LIMIT, JAW_RESIDUAL_LIMIT, YAW_LIMIT, assess_landmarks
from faceedit.model import load_model

ROOT = Path(__file__).resolve().parents[1]
BAD_CONTOUR = 0.10
MAX_FALSE = 0.01


def features(model, sample, convention):
    inp = prepare_sample(sample, variants=4)
    fit = fit_face(model, inp.refined, method="adaptive")
    r = assess_landmarks(fit, "cnn" if inp.detect_source == "cnn" else None)
    if convention == "3d":
        bad = abs(sample.pose.yaw_deg) > YAW_LIMIT
    else:
        bad = metrics.contour_error(inp.refined, inp.annotation) > BAD_CONTOUR
    return {"name": sample.name, "yaw": r.yaw_deg, "res": r.jaw_residual, "ratio": r.jaw_ratio,
            "bad": bool(bad), "flag": r.unreliable, "source": inp.detect_source}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--split", choices=("even", "odd"), required=True)
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    args = ap.parse_args()
    model = load_model()
    prepare(model)
    helen = load_dataset(args.shared / "data" / "helen-test")
    samples = helen.samples[0::2] if args.split == "even" else helen.samples[1::2]
    rows = [features(model, s, "300w") for s in samples]
    aflw = load_dataset(args.shared / "data" / "aflw2000-subset")
    arows = [features(model, s, "3d") for s in aflw.samples]
    out = ROOT / "build" / f"reliability-{args.split}.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"helen": rows, "aflw": arows}, indent=1))
    bad = np.array([r["bad"] for r in rows])
    print(f"HELEN {args.split}: {len(rows)} faces, {bad.sum()} with a bad jaw line (contour error > {BAD_CONTOUR})")
    if args.split == "even":
        for key, sign in (("res", 1), ("ratio", -1)):
            v = np.array([r[key] for r in rows]) * sign
            good_v = np.sort(v[~bad])
            limit = good_v[int(np.floor((1 - MAX_FALSE) * (len(good_v) - 1)))]  # flags <= MAX_FALSE of good
            print(f"  {key}: limit {sign * limit:.3f} flags {np.sum(v[bad] > limit)}/{bad.sum()} bad, "
                  f"{np.sum(v[~bad] > limit)}/{(~bad).sum()} good")
    flag = np.array([r["flag"] for r in rows])
    print(f"  with the shipped limits (yaw {YAW_LIMIT}, residual {JAW_RESIDUAL_LIMIT}, ratio {JAW_RATIO_LIMIT}): "
          f"flagged {np.sum(flag & bad)}/{bad.sum()} bad, {np.sum(flag & ~bad)}/{(~bad).sum()} good")
    for r in arows:
        print(f"  AFLW {r['name']}: |fit yaw| {r['yaw']:.1f}, jaw residual {r['res']:.3f}, ratio {r['ratio']:.2f}, "
              f"{'FLAGGED' if r['flag'] else 'ok'}{' (|gt yaw| > 45)' if r['bad'] else ''}, found by {r['source']}")


if __name__ == "__main__":
    main()
