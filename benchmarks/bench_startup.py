"""Start-up benchmark (issue 13): where the seconds before a fitted, textured face go.

    xvfb-run -a -s "-screen 0 1600x1000x24" .venv/bin/python benchmarks/bench_startup.py \\
        [--photo PATH] [--second PATH] [--repeats 5] [--compare OLD_TREE] [--json OUT]

Three parts, each run ``--repeats`` times in fresh processes; medians are reported with the load
average (``os.getloadavg``) seen at each run, since the machine is shared:

- steps: one process runs every start-up step in sequence and times each (import the engine,
  load the compiled model, the fitter's per-model caches, the texture layout, dlib's models,
  import Qt, import pyvista/pyvistaqt, load the photo, detect + 68 points, fit, project the photo);
  less sensitive to the load than wall times, and it shows what each change removed;
- cli: ``faceedit fit PHOTO --json OUT`` wall time from the shell (interpreter start included);

every run also records ``child_cpu_ms`` (the child's user + system CPU time), which the load
inflates far less than the wall time;
- editor: ``bench_editor.py``'s start-up child (a fresh process to the window shown, then to the
  photo detected, fitted and textured), plus opening ``--second`` in the running editor.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DEFAULT_SECOND = ROOT.parent / "shared" / "data" / "london-set" / "001_neutral.jpg"


def steps_child(photo: str | None) -> None:
    """In a fresh process: every start-up step once, in sequence -> JSON {step: ms}."""
    t0 = time.perf_counter()
    out: dict[str, float] = {}

    def step(name, fn):
        t = time.perf_counter()
        value = fn()
        out[name] = round((time.perf_counter() - t) * 1000, 1)
        return value

    def imports():
        import faceedit.fit  # noqa: F401
        import faceedit.model  # noqa: F401

    step("import engine", imports)
    from faceedit.model import load_model

    model = step("load compiled model", load_model)
    from faceedit.fit import fit_face, prepare

    try:
        from faceedit.precompute import prepare_model
    except ImportError:  # before issue 13: computed
        prepare_model = None
    step("fitter caches", lambda: prepare_model(model, texture=False) if prepare_model else prepare(model))

    def layout():
        try:
            from faceedit.precompute import texture_atlas
        except ImportError:  # before issue 13: what the editor's controller built
            from faceedit.render.atlas import atlas_for

            return atlas_for(model, skin_tiles=2, skin_tile=512)
        return texture_atlas(model)

    atlas = step("texture atlas", layout)
    from faceedit.landmarks.detect import detect_landmarks, load_models

    step("dlib models", load_models)

    def qt():
        from PySide6.QtWidgets import QApplication

        return QApplication.instance() or QApplication(sys.argv[:1])

    app = step("import Qt + QApplication", qt)  # noqa: F841

    def pv():
        import pyvista  # noqa: F401
        import pyvistaqt  # noqa: F401

    step("import pyvista/pyvistaqt", pv)
    from faceedit.demo import demo_image_path
    from faceedit.io.images import load_image

    target = photo or str(demo_image_path())
    rgb = step("load photo", lambda: load_image(target).rgb)
    det = step("detect + 68 points", lambda: detect_landmarks(rgb))
    fit = step("fit", lambda: fit_face(model, det.landmarks))

    def texture():  # what the editor's controller does (skin texture, eye and mouth colours)
        from faceedit.fit.export import face_texture

        return face_texture(model, fit, rgb)

    step("project photo", texture)
    out["total"] = round((time.perf_counter() - t0) * 1000, 1)
    print(json.dumps(out))


def run_child(args: list[str], timeout: float = 300, env: dict | None = None) -> tuple[dict | None, float, str]:
    """Run ``args`` -> (its last JSON line (with ``child_cpu_ms``: its user + system time), wall ms, error)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(args, capture_output=True, text=True, timeout=timeout, env=env)
    wall = (time.perf_counter() - t) * 1000
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime) * 1000
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0:
        return None, wall, p.stderr[-2000:]
    out = json.loads(lines[-1]) if lines else {}
    out["child_cpu_ms"] = round(cpu, 1)
    return out, wall, ""


def median_table(rows: list[dict]) -> dict:
    keys = [k for k in rows[0] if isinstance(rows[0][k], (int, float)) and not isinstance(rows[0][k], bool)]
    return {k: round(statistics.median(r[k] for r in rows if r.get(k) is not None), 1) for k in keys}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--photo", help="photo (default: the demo photo)")
    ap.add_argument("--second", default=str(DEFAULT_SECOND), help="second photo opened in the running editor")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--parts", default="steps,cli,editor")
    ap.add_argument("--compare", type=Path, metavar="DIR",
                    help="also run every measure with the faceedit package of DIR (e.g. `git archive` of an "
                         "earlier commit) first on PYTHONPATH, interleaved with this one's runs")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--steps-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.steps_child:
        steps_child(args.photo)
        return 0
    parts = [p for p in ("steps", "cli", "editor") if p in set(args.parts.split(","))]
    versions = {"this": None} if args.compare is None else {"this": None, "compare": args.compare.resolve()}
    results: dict = {"cpus": os.cpu_count(), "compare_tree": str(args.compare) if args.compare else None}
    photo = ["--photo", args.photo] if args.photo else []
    exe = str(Path(sys.executable).with_name("faceedit"))
    from faceedit.demo import demo_image_path

    target = args.photo or str(demo_image_path())
    tmp = tempfile.mkdtemp(prefix="bench-startup-")
    commands = {
        "steps": [sys.executable, __file__, "--steps-child", *photo],
        "cli": [exe, "fit", target, "--json", f"{tmp}/out.json"],
        "editor": [sys.executable, str(HERE / "bench_editor.py"), "--startup-child", *photo, "--second", args.second],
    }
    for part in parts:
        rows: dict = {v: [] for v in versions}
        loads: dict = {v: [] for v in versions}
        for _ in range(args.repeats):
            for version, folder in versions.items():  # interleaved: both see the same load
                env = dict(os.environ)
                if folder is not None:
                    env["PYTHONPATH"] = str(folder) + os.pathsep + env.get("PYTHONPATH", "")
                loads[version].append(round(os.getloadavg()[0], 1))
                r, wall, err = run_child(commands[part], env=env)
                if r is None:
                    print(err, file=sys.stderr)
                    return 1
                r["process_wall_ms"] = round(wall, 1)
                rows[version].append(r)
        for version in versions:
            res = {"median_ms": median_table(rows[version]), "runs": rows[version], "load": loads[version]}
            results.setdefault(version, {})[part] = res
            print(part, version, json.dumps(res["median_ms"]), "load", loads[version], flush=True)
        if part == "editor":
            print("start-up log of the last run:\n  " + "\n  ".join(rows["this"][-1].get("startup_log", [])), flush=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
