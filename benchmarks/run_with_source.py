"""Run a benchmark with the faceedit package of another source tree, for back-to-back A/B runs
against another branch under the same load (the editable install's import finder is dropped, so
the other tree's code is imported, not this checkout's):

    rm -rf /tmp/faceedit-main && mkdir /tmp/faceedit-main && git archive main | tar -x -C /tmp/faceedit-main
    cp faceedit/render/_kernels*.so /tmp/faceedit-main/faceedit/render/   # the same compiled kernels
    FACEEDIT_SHARED=$PWD/../shared FACEEDIT_MODEL=build/test-model/ict-facekit.npz \\
        .venv/bin/python benchmarks/run_with_source.py /tmp/faceedit-main /tmp/faceedit-main/benchmarks/bench_synthesize.py speed
"""

from __future__ import annotations

import runpy
import sys


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit("usage: run_with_source.py SOURCE_TREE SCRIPT [ARGS...]")
    src = sys.argv[1]
    sys.meta_path[:] = [f for f in sys.meta_path
                        if "editable" not in type(f).__module__.lower() and "editable" not in type(f).__name__.lower()]
    for name in [m for m in sys.modules if m == "faceedit" or m.startswith("faceedit.")]:
        del sys.modules[name]
    sys.path.insert(0, src)
    sys.argv = sys.argv[2:]
    runpy.run_path(sys.argv[0], run_name="__main__")


if __name__ == "__main__":
    main()
