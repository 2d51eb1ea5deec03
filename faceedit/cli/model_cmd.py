"""``faceedit model install [SOURCE] [--dest PATH]`` and ``faceedit model info [PATH]``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from faceedit.paths import compiled_model_path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "model",
        help="install or inspect the face model",
        description="Install the ICT Face Model Light (ICT-FaceKit, MIT licence) or show what is installed.",
    )
    actions = parser.add_subparsers(dest="model_action", metavar="ACTION")
    install = actions.add_parser(
        "install",
        help="compile the ICT Face Model from a folder, .zip or .tar.* (or download it)",
        description=(
            "Read the ICT Face Model Light (the FaceXModel/ folder of ICT-VGL/ICT-FaceKit) from a folder, "
            "a .zip as downloaded from GitHub or a .tar.* archive, check it and write the compiled model. "
            "Without SOURCE the upstream .zip is downloaded first."
        ),
    )
    install.add_argument("source", nargs="?", type=Path, help="folder, .zip or .tar.* of ICT-FaceKit (default: download)")
    install.add_argument(
        "--dest", type=Path, default=None, help=f"compiled model file to write (default: {compiled_model_path()})"
    )
    install.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    info = actions.add_parser("info", help="show the installed face model", description="Describe a compiled face model.")
    info.add_argument("path", nargs="?", type=Path, help=f"compiled model file (default: {compiled_model_path()})")
    parser.set_defaults(func=_run, model_parser=parser)


def _run(args: argparse.Namespace) -> int:
    action = getattr(args, "model_action", None)
    if action == "install":
        return run_install(args)
    if action == "info":
        return run_info(args)
    args.model_parser.print_help(sys.stderr)
    return 2


class _Bar:
    """A tqdm progress bar on stderr fed by ``progress(done, total, what)`` callbacks (bytes)."""

    def __init__(self, desc: str, quiet: bool):
        self.desc, self.quiet, self.bar = desc, quiet, None

    def __call__(self, done: int, total: int, what: str) -> None:
        if self.quiet:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total or None, desc=self.desc, unit="B", unit_scale=True, unit_divisor=1024,
                            file=sys.stderr, dynamic_ncols=True)
        self.bar.update(done - self.bar.n)
        if what:
            self.bar.set_postfix_str(what, refresh=False)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_install(args: argparse.Namespace) -> int:
    from faceedit.model.install import install_model
    from faceedit.precompute import build_caches

    reading, downloading = _Bar("reading", args.quiet), _Bar("downloading", args.quiet)
    try:
        result = install_model(args.source, args.dest, progress=reading, download_progress=downloading,
                               caches=build_caches)
    finally:
        downloading.close()
        reading.close()
    for w in result.warnings:
        print(f"faceedit: warning: {w}", file=sys.stderr)
    m = result.model
    size = result.path.stat().st_size / 1e6
    print(
        f"installed {m.name} ({m.n_vertices} vertices, {m.n_identity} identity modes, {m.n_expression} expressions) "
        f"from {result.source} to {result.path} ({size:.1f} MB, {result.seconds:.1f} s)"
    )
    from faceedit.landmarks.detect import prepare_predictor_cache

    note = prepare_predictor_cache()
    if note:
        print(note)
    return 0


def run_info(args: argparse.Namespace) -> int:
    from faceedit.model.store import model_info

    print("\n".join(model_info(args.path).lines()))
    return 0
