"""Where the tests find the real data: ../shared beside the checkout (or $FACEEDIT_SHARED).

Import it as ``from datapaths import shared_path`` (tests/ is on sys.path for every test module;
``conftest`` is not a safe module name to import from, since tests/gui has its own).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("FACEEDIT_SHARED", ROOT.parent / "shared"))
MODEL_ARCHIVE = SHARED / "models" / "ict-facekit.tar.xz"


def shared_path(*parts: str) -> Path:
    """A path under ../shared that must exist (the test fails, not skips, when it does not)."""
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.fail(f"test data missing: {p} (the tests need ../shared beside the checkout)")
    return p
