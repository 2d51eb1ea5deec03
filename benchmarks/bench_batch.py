"""``faceedit batch`` throughput and memory on a fixed part of HELEN test (read in place).

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_batch.py [--limit 40] [--out /tmp/bench-batch]

For fit and for fit+frontalize (512 px, background none), with 1 and 2 workers, locally (process
pool; 1 = in the main process) and on a Dask LocalCluster (n_workers = workers, 1 thread each):
photos/s over the whole run (pool/cluster start and the model loads included) and the median
per-photo work in the workers; per-photo memory = the workers' peak RSS less a process that only
loaded the model.  The subset is the first N photos of helen-test by name (annotated landmarks);
nothing is tuned on them.  Prints a Markdown table; the machine's load average is printed too
(a shared machine: rates vary with what else runs).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
LFW_PHOTOS = 13233


def _baseline_rss_mb(model: str) -> float:
    code = ("import resource; from faceedit.batch.worker import _model; _model(%r); "
            "from faceedit.landmarks import detect; "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)") % model
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)


def main() -> None:
    from faceedit.batch import BatchOptions, parse_operations, run_batch
    from faceedit.batch.source import read_source
    from faceedit.paths import compiled_model_path

    ap = argparse.ArgumentParser()
    ap.add_argument("--limit", type=int, default=40)
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench-batch"))
    ap.add_argument("--ops", default="fit;fit,frontalize")
    args = ap.parse_args()
    model = str(compiled_model_path())
    subset = args.out / "subset"
    shutil.rmtree(args.out, ignore_errors=True)
    subset.mkdir(parents=True)
    photos = sorted((SHARED / "data" / "helen-test").glob("*.jpg"))[: args.limit]
    for p in photos:
        (subset / p.name).symlink_to(p)
        (subset / p.with_suffix(".pts").name).symlink_to(p.with_suffix(".pts"))
    jobs = read_source(subset)
    base = _baseline_rss_mb(model)
    print(f"load average before: {os.getloadavg()}; {len(jobs)} photos; model-only process RSS {base:.0f} MB")
    print("| operations | where | workers | photos/s (whole run) | median work per photo (s) | peak worker RSS (MB) | per-photo memory (MB) | failed |")
    print("|---|---|---|---|---|---|---|---|")
    rates = {}
    for ops in args.ops.split(";"):
        for where in ("local", "LocalCluster"):
            for workers in (1, 2):
                out = args.out / f"{ops.replace(',', '+')}-{where}-{workers}"
                opts = BatchOptions(parse_operations(ops), model=model)
                t = time.perf_counter()
                s = run_batch(jobs, out, opts, workers=workers, dask="local" if where == "LocalCluster" else None)
                wall = time.perf_counter() - t
                ok = [r for r in s.rows if r["status"] == "ok"]
                work = statistics.median(r["total_ms"] for r in ok) / 1000
                rss = max(r["rss_mb"] for r in ok)
                rates[(ops, where, workers)] = (len(jobs) / wall, work)
                print(f"| {ops} | {where} | {workers} | {len(jobs) / wall:.2f} | {work:.2f} | {rss:.0f} | {rss - base:.0f} | {s.failed} |",
                      flush=True)
    print(f"load average after: {os.getloadavg()}")
    for ops in args.ops.split(";"):
        per_core = 1 / rates[(ops, "local", 1)][1]
        scale = rates[(ops, "local", 2)][0] / rates[(ops, "local", 1)][0]
        print(f"{ops}: one worker does {per_core:.2f} photos/s of work; 2 workers ran {scale:.2f}x one; "
              f"64 cores at that per-core rate: {LFW_PHOTOS / (64 * per_core) / 60:.1f} min for LFW's {LFW_PHOTOS} photos")


if __name__ == "__main__":
    main()
