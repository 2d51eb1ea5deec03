"""The compiled inner loops of the renderer (``faceedit.render._kernels``, C built at install by
setup.py), or None where they are not built.

No Qt.  Each caller keeps its numpy code as the reference and the fall-back: the kernels compute
the same values (tests/test_kernels.py compares the two on real meshes).  ``FACEEDIT_NO_KERNELS=1``
in the environment turns them off (for comparisons).
"""

from __future__ import annotations

from faceedit.native import load, switched_off

_native = load("faceedit.render._kernels")
AVAILABLE = _native is not None


def native():
    """The compiled module, or None (not built, or ``FACEEDIT_NO_KERNELS`` set)."""
    return None if switched_off() else _native
