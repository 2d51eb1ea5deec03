"""The optional compiled modules (C built at install by setup.py: ``faceedit.render._kernels``,
``faceedit.fit._kernels``), found or not, and the switch that turns them all off.

No Qt, no imports from the rest of the package (both ``faceedit.fit`` and ``faceedit.render`` use
it).  Every caller keeps its numpy code as the reference and the fall-back; ``FACEEDIT_NO_KERNELS=1``
in the environment makes :func:`compiled` callers take that path (for comparisons).
"""

from __future__ import annotations

import importlib
import os


def load(name: str):
    """The compiled module ``name`` (e.g. "faceedit.fit._kernels"), or None where it is not built (the
    build is optional, so a missing compiler never breaks the install)."""
    try:
        return importlib.import_module(name)
    except ImportError:  # pragma: no cover - depends on the install
        return None


def switched_off() -> bool:
    """True when ``FACEEDIT_NO_KERNELS`` is set (to anything but "" or "0")."""
    return os.environ.get("FACEEDIT_NO_KERNELS", "") not in ("", "0")
