"""The ``faceedit`` command line: argument parsing and calls into the engine, nothing else.

Each subcommand lives in its own module (``faceedit/cli/<name>_cmd.py``) exposing
``register(subparsers)``, which adds its parser and sets ``func`` to a function
``run(args) -> int``.  ``faceedit`` with no subcommand (or with an image path)
starts the editor.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from faceedit import __version__
from faceedit.errors import FaceEditError

# subcommand modules, in the order `faceedit --help` lists them
COMMAND_MODULES = ("model_cmd", "landmarks_cmd", "fit_cmd", "frontalize_cmd", "synthesize_cmd", "presets_cmd",
                   "batch_cmd", "eval_cmd", "identity_cmd",
                   "wrinkles_cmd",
                   "editor_cmd")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="faceedit",
        description="FaceEdit: fit a 3D face model to a photo and edit its expression and pose.",
    )
    parser.add_argument("--version", action="version", version=f"faceedit {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"faceedit.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"faceedit.cli.{name}":
                continue  # subcommand not built yet
            raise
        module.register(sub)
    return parser


#: exit status when standard output was closed early (`faceedit ... | head`): 128 + SIGPIPE, as a shell reports
EXIT_BROKEN_PIPE = 141


def main(argv: list[str] | None = None) -> int:
    """The ``faceedit`` entry point -> exit status (errors for the user on stderr, never a traceback)."""
    try:
        status = _run(argv)
        sys.stdout.flush()  # a cut pipe shows here, not in the interpreter's exit
    except BrokenPipeError:
        # the reader went away (`faceedit model info | head`): stop quietly; point stdout at
        # /dev/null so the flush at exit does not fail again
        _stdout_to_devnull()
        return EXIT_BROKEN_PIPE
    return status


def _run(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    known = set(parser._subparsers._group_actions[0].choices) if parser._subparsers else set()
    # `faceedit`, `faceedit IMAGE` and `faceedit demo` open the editor
    if (not argv or (argv[0] not in known and not argv[0].startswith("-"))) and "editor" in known:
        argv = ["editor", *argv]
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except FaceEditError as exc:
        print(f"faceedit: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("faceedit: interrupted", file=sys.stderr)
        return 130


def _stdout_to_devnull() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is not a file (replaced, e.g. under a test's capture)
        pass
