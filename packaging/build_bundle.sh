#!/bin/sh
# A self-contained Linux folder with the editor and the CLI (PyInstaller --onedir), then its smoke
# test: `faceedit fit` on a fixture headless and the editor opened under Xvfb (fits the fixture,
# saves a screenshot, quits).  Slow (minutes), so a separate target: `make bundle`.
#   packaging/build_bundle.sh VENV_PYTHON SHARED_DIR MODEL.npz
# PyInstaller, because it freezes the whole environment (PySide6, VTK, dlib, OpenCV wheels with
# their shared libraries) into one folder without a system Python; the folder runs as
# dist/faceedit/faceedit.
set -eu
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${1:-$ROOT/.venv/bin/python}
SHARED=$(cd "${2:-$ROOT/../shared}" && pwd)
MODEL=${3:-$ROOT/build/test-model/ict-facekit.npz}
WORK=$ROOT/build/bundle
start=$(date +%s)
"$PY" -m pip install -q "pyinstaller>=6.0"
rm -rf "$WORK"
"$PY" -m PyInstaller --noconfirm --onedir --name faceedit --distpath "$WORK/dist" --workpath "$WORK/work" \
  --specpath "$WORK" --log-level WARN \
  --collect-data faceedit --collect-data face_recognition_models --collect-data skimage \
  --collect-all pyvista --collect-all pyvistaqt --collect-submodules vtkmodules \
  --hidden-import faceedit.cli.batch_cmd --collect-submodules faceedit \
  --add-data "$ROOT/resources:faceedit/resources" \
  "$ROOT/packaging/faceedit_bundle.py"
built=$(( $(date +%s) - start ))
APP=$WORK/dist/faceedit/faceedit
echo "built $APP in $built s, $(du -sh "$WORK/dist/faceedit" | cut -f1)"
cd "$WORK"   # not the source tree
FACEEDIT_MODEL="$MODEL" "$APP" fit "$SHARED/data/fixtures/takeo.jpg" --landmarks "$SHARED/data/fixtures/takeo.pts"
"$APP" presets | grep -q smiling   # the shipped resources (expression presets) are in the bundle
FACEEDIT_MODEL="$MODEL" QT_QPA_PLATFORM=xcb xvfb-run -a -s "-screen 0 1600x1000x24" \
  "$APP" editor "$SHARED/data/fixtures/takeo.jpg" --landmarks "$SHARED/data/fixtures/takeo.pts" --screenshot "$WORK/smoke.png"
test -s "$WORK/smoke.png"
echo "bundle smoke test passed (fit + editor screenshot $WORK/smoke.png), $(( $(date +%s) - start )) s in all"
