"""GLB export benchmark (issue 9): time and size of the morph-target GLB of a fitted face.

    FACEEDIT_MODEL=build/test-model/ict-facekit.npz .venv/bin/python benchmarks/bench_gltf.py \\
        [--repeats 5] [--london 3] [--json OUT]

Photos: the four fixtures (their .pts landmarks) and the first ``--london`` London-set neutral
photos (1350 px; landmarks detected).  Per photo, after the fit, each step is timed ``--repeats``
times and the median kept:

- texture: ``fit.export.face_texture`` (photo -> filled atlas texture and interior colours; the
  editor has it already when File > Export runs, ``faceedit fit --mesh`` computes it);
- mesh: ``fit.export.fitted_mesh`` (the ExportMesh with the 53 morph targets);
- glb: ``io.gltf.glb_bytes`` (normals, normal targets, sparse accessors, PNG, JSON);
- write: the atomic write of the bytes.

"editor" = mesh + glb + write (File > Export), "cli" = texture + that (``--mesh X.glb``), wall
time (median of per-step medians) and the process's CPU time (``time.process_time``, less
sensitive to other sessions on the shared cores; it can exceed the wall time where a library runs
threads), with the 1-minute load average seen.
Also the file size and how many morph-target elements the sparse accessors store.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SHARED = ROOT.parent / "shared"


def photos(london: int) -> list[tuple[Path, Path | None]]:
    fixtures = SHARED / "data" / "fixtures"
    out = [(fixtures / f"{n}.jpg", fixtures / f"{n}.pts") for n in ("breakingbad", "einstein", "lfpw_image_0010", "takeo")]
    london_dir = SHARED / "data" / "london-set"
    out += [(p, None) for p in sorted(london_dir.glob("*_neutral.jpg"))[:london]]
    return out


def stored_fraction(data: bytes) -> tuple[float, int]:
    """(elements the morph-target accessors store / elements they describe, number of targets)."""
    import pygltflib

    g = pygltflib.GLTF2.load_from_bytes(data)
    stored = total = targets = 0
    for prim in g.meshes[0].primitives:
        for t in prim.targets:
            targets += 1
            for key in ("POSITION", "NORMAL"):
                acc = g.accessors[t[key]]
                total += acc.count
                stored += acc.sparse.count if acc.sparse is not None else (0 if acc.bufferView is None else acc.count)
    return stored / max(total, 1), targets // len(g.meshes[0].primitives)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--london", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)

    import numpy as np

    from faceedit.fit import fit_face
    from faceedit.fit.export import face_texture, fitted_mesh
    from faceedit.io.gltf import glb_bytes
    from faceedit.io.images import load_image
    from faceedit.io.landmark_files import read_landmarks
    from faceedit.io.meshes import atomic_write_bytes
    from faceedit.landmarks.detect import detect_landmarks
    from faceedit.model import load_model
    from faceedit.precompute import prepare_model, texture_atlas

    model = load_model()
    prepare_model(model)
    texture_atlas(model)
    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="bench_gltf_"))
    for photo, pts in photos(args.london):
        rgb = load_image(photo).rgb
        landmarks = read_landmarks(pts) if pts is not None else detect_landmarks(rgb).landmarks
        fit = fit_face(model, landmarks)
        times: dict[str, list[float]] = {"texture": [], "mesh": [], "glb": [], "write": []}
        loads, cpu_editor, cpu_cli = [], [], []
        for _ in range(args.repeats):
            loads.append(os.getloadavg()[0])
            c0 = time.process_time()
            t0 = time.perf_counter()
            texture = face_texture(model, fit, rgb)
            t1 = time.perf_counter()
            c1 = time.process_time()
            mesh = fitted_mesh(model, fit, texture=texture)
            t2 = time.perf_counter()
            data = glb_bytes(mesh)
            t3 = time.perf_counter()
            atomic_write_bytes(tmp / "face.glb", data)
            t4 = time.perf_counter()
            c4 = time.process_time()
            cpu_editor.append(1000 * (c4 - c1))
            cpu_cli.append(1000 * (c4 - c0))
            for key, a, b in (("texture", t0, t1), ("mesh", t1, t2), ("glb", t2, t3), ("write", t3, t4)):
                times[key].append(1000 * (b - a))
        med = {k: statistics.median(v) for k, v in times.items()}
        frac, targets = stored_fraction(data)
        row = {"photo": photo.name, "size": "x".join(map(str, rgb.shape[1::-1])), **{f"{k}_ms": round(v, 1) for k, v in med.items()},
               "editor_ms": round(med["mesh"] + med["glb"] + med["write"], 1),
               "cli_ms": round(sum(med.values()), 1),
               "editor_cpu_ms": round(statistics.median(cpu_editor), 1), "cli_cpu_ms": round(statistics.median(cpu_cli), 1),
               "file_mb": round(len(data) / 1e6, 2),
               "targets": targets, "stored_fraction": round(frac, 3), "load": round(statistics.median(loads), 1)}
        rows.append(row)
        print(json.dumps(row), flush=True)
    summary = {k: round(statistics.median(r[k] for r in rows), 1)
               for k in ("editor_ms", "cli_ms", "glb_ms", "texture_ms", "editor_cpu_ms", "cli_cpu_ms", "load")}
    summary["file_mb"] = round(statistics.median(r["file_mb"] for r in rows), 2)
    summary["max_cli_ms"] = max(r["cli_ms"] for r in rows)
    summary["max_editor_ms"] = max(r["editor_ms"] for r in rows)
    print("summary (median over photos):", json.dumps(summary))
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
