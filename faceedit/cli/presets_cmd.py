"""``faceedit presets [--json]``: the expression presets (built-in and the user's)."""

from __future__ import annotations

import argparse
import json
import sys


def register(subparsers) -> None:
    p = subparsers.add_parser("presets", help="list the expression presets (for `faceedit synthesize --preset`)",
                              description="List the expression presets: the eight built-in ones and those saved in "
                                          "the user's data folder (the editor's expression dock saves them).")
    p.add_argument("--json", action="store_true", help="print them as JSON (name, builtin, description, weights)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from faceedit.expression.presets import list_presets, user_preset_dir, user_preset_problems

    presets = list_presets()
    if args.json:
        print(json.dumps([{"name": p.name, "builtin": p.builtin, "description": p.description,
                           "path": str(p.path) if p.path else None, "weights": p.weights} for p in presets], indent=2))
    else:
        width = max(len(p.name) for p in presets)
        for p in presets:
            kind = "built-in" if p.builtin else "user"
            print(f"{p.name:<{width}}  {kind:<8}  {len(p.weights):2d} shapes  {p.description}")
        print(f"(user presets: {user_preset_dir()})")
    for problem in user_preset_problems():
        print(f"faceedit: warning: {problem}", file=sys.stderr)
    return 0
