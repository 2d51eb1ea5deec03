#!/bin/sh
# The wheel check (issue 12): build the wheel with `python -m build` in a throw-away venv, install
# it in another fresh venv, and run `faceedit fit` on a fixture from a folder outside the source
# tree (so the installed package and its resources are what runs, not the checkout).
#   packaging/wheel_check.sh [SHARED_DIR] [MODEL.npz]      (make wheel-check)
set -eu
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SHARED=$(cd "${1:-$ROOT/../shared}" && pwd)
MODEL=${2:-$ROOT/build/test-model/ict-facekit.npz}
PYTHON=${PYTHON:-python3}
TMP=$(mktemp -d /tmp/faceedit-wheel.XXXXXX)
trap 'rm -rf "$TMP"' EXIT
start=$(date +%s)
$PYTHON -m venv "$TMP/buildenv"
"$TMP/buildenv/bin/python" -m pip install -q --upgrade build "setuptools>=68" wheel
# a clean copy of the committed tree: no .venv, build/ or egg-info of the checkout leaks in
git -C "$ROOT" archive --format=tar HEAD | (mkdir "$TMP/src" && tar -x -C "$TMP/src")
"$TMP/buildenv/bin/python" -m build --wheel --no-isolation --outdir "$TMP/dist" "$TMP/src" >"$TMP/build.log" 2>&1 \
  || { cat "$TMP/build.log"; exit 1; }
WHEEL=$(ls "$TMP"/dist/faceedit-*.whl)
echo "built $(basename "$WHEEL") ($(du -k "$WHEEL" | cut -f1) kB)"
unzip -l "$WHEEL" | grep -q "faceedit/resources/facs.json" || { echo "error: facs.json is not in the wheel"; exit 1; }
unzip -l "$WHEEL" | grep -q "faceedit/batch/runner.py" || { echo "error: faceedit.batch is not in the wheel"; exit 1; }
unzip -l "$WHEEL" | grep -q "faceedit/render/_kernels" || { echo "error: the compiled renderer kernels are not in the wheel"; exit 1; }
unzip -l "$WHEEL" | grep -q "faceedit/fit/_kernels" || { echo "error: the compiled fit kernels are not in the wheel"; exit 1; }
$PYTHON -m venv "$TMP/venv"
"$TMP/venv/bin/python" -m pip install -q "$WHEEL"
cd "$TMP"   # nowhere near the source tree
FACEEDIT_MODEL="$MODEL" "$TMP/venv/bin/faceedit" fit "$SHARED/data/fixtures/takeo.jpg" \
  --landmarks "$SHARED/data/fixtures/takeo.pts" --json "$TMP/takeo.json"
"$TMP/venv/bin/python" -c "import faceedit, sys; from faceedit.model.facs import load_facs; \
assert '$ROOT' not in faceedit.__file__, faceedit.__file__; load_facs(); print('installed at', faceedit.__file__); \
from faceedit.render import kernels; assert kernels.AVAILABLE, 'faceedit.render._kernels did not import'; \
from faceedit.fit import kernels as fk; assert fk.AVAILABLE, 'faceedit.fit._kernels did not import'"
"$TMP/venv/bin/python" -c "import json; d = json.load(open('$TMP/takeo.json')); assert abs(d['pose']['yaw']) < 30, d['pose']"
echo "wheel check passed in $(( $(date +%s) - start )) s"
