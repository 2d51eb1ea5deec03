"""Benchmark: ``faceedit eval`` on helen-test (all 330) and aflw2000-subset (3D convention), with eos.

    /tmp/venv-dev/bin/python benchmarks/bench_eval.py [--shared ../shared] [--out /tmp/faceedit-bench-eval] [--limit N]

Prints the Markdown tables and compares the detector and eos rows on helen-test with the reference
numbers measured for eos-py 1.5 (Surrey model, 5 iterations) on the same dlib landmarks.  Speed and
accuracy targets live here, never in the unit tests.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# contour error (Eq. 8-9) per |yaw| bin and overall, and eos's median fit time (ms)
REFERENCE = {
    "eos": {"0-15": 0.0474, "15-30": 0.0549, "30-45": 0.0608, "overall": 0.0507, "median_ms": 54.0},
    "detector": {"0-15": 0.0361, "15-30": 0.0455, "30-45": 0.0480, "overall": 0.0397},
}
TOLERANCE = 0.003  # normalised error; a larger gap means the metric or the eos runner changed


def compare(summary: dict) -> list[str]:
    """Lines comparing the helen-test contour errors with REFERENCE (and flags beyond TOLERANCE)."""
    lines = ["| row | bin | measured | reference | diff |", "|---|---|---:|---:|---:|"]
    for row, ref in REFERENCE.items():
        if row not in summary["rows"]:
            continue
        got = summary["rows"][row]["contour"]
        for key, value in ref.items():
            if key == "median_ms":
                m = summary["rows"][row]["median_time_ms"]
                lines.append(f"| {row} | median fit ms | {m:.1f} | {value:.1f} | {m - value:+.1f} |")
                continue
            m = got["overall"]["mean"] if key == "overall" else got["bins"][key]["mean"]
            flag = "" if abs(m - value) <= TOLERANCE else "  <-- beyond tolerance"
            lines.append(f"| {row} | {key} | {m:.4f} | {value:.4f} | {m - value:+.4f}{flag} |")
    return lines


def main(argv=None) -> int:
    from faceedit.evaluation import run_evaluation, tables_markdown

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", type=Path, default=ROOT.parent / "shared")
    ap.add_argument("--out", type=Path, default=Path("/tmp/faceedit-bench-eval"))
    ap.add_argument("--limit", type=int)
    args = ap.parse_args(argv)
    eos_dir = args.shared / "anchors" / "eos-sfm"
    runs = [("helen-test", None), ("aflw2000-subset", "3d")]
    for name, convention in runs:
        t0 = time.perf_counter()
        res = run_evaluation(args.shared / "data" / name, args.out / name, eos_model_dir=eos_dir,
                             convention=convention, limit=args.limit)
        wall = time.perf_counter() - t0
        print(f"## {name} ({res.summary['n_evaluated']} images, {wall:.0f} s)\n")
        print(tables_markdown(res.summary))
        if name == "helen-test":
            print("\n### helen-test vs the eos-py 1.5 reference\n")
            print("\n".join(compare(res.summary)))
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
