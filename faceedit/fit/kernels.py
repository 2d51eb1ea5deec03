"""The compiled inner loops of the fitter (``faceedit.fit._kernels``, C built at install by
setup.py), or None where they are not built.

No Qt.  Each caller keeps its numpy code as the reference and the fall-back: the kernels compute
the same values (tests/test_fit_kernels.py compares the two on real fits).  ``FACEEDIT_NO_KERNELS=1``
in the environment turns them off (as it does the renderer's, :mod:`faceedit.render.kernels`).
"""

from __future__ import annotations

import os

try:  # built by `pip install` (setup.py); optional, so a missing compiler never breaks the install
    from faceedit.fit import _kernels as _native
except ImportError:  # pragma: no cover - depends on the install
    _native = None

AVAILABLE = _native is not None


def native():
    """The compiled module, or None (not built, or ``FACEEDIT_NO_KERNELS`` set)."""
    if _native is None or os.environ.get("FACEEDIT_NO_KERNELS", "") not in ("", "0"):
        return None
    return _native
