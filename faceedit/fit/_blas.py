"""Run small linear algebra on one BLAS thread.

The fitter does thousands of tiny matrix products. With OpenBLAS's default thread pool these
are *slower* than single-threaded, and catastrophically so when another process keeps the other
cores busy (measured on a 2-core machine: one L-BFGS-B solve of 153 unknowns took 176 ms with
2 OpenBLAS threads and a busy second core, 1.0 ms with 1 thread). OpenBLAS >= 0.3.27 has
``openblas_set_num_threads_local``, a per-calling-thread limit, so limiting the fitter's thread
does not touch the GUI's or other workers' BLAS. Libraries without it are left alone.
"""

from __future__ import annotations

import ctypes
import glob
import os
import threading
from contextlib import contextmanager

_lock = threading.Lock()
_setters: list | None = None


def _find_setters() -> list:
    """``openblas_set_num_threads_local`` of the OpenBLAS builds numpy and scipy ship (may be [])."""
    dirs = []
    for modname in ("numpy", "scipy"):
        try:
            mod = __import__(modname)
        except ImportError:  # pragma: no cover - numpy/scipy are dependencies
            continue
        base = os.path.dirname(mod.__file__)
        dirs += [base + ".libs", os.path.join(base, ".dylibs"), os.path.join(os.path.dirname(base), modname + ".libs")]
    setters = []
    seen = set()
    for d in dirs:
        for path in sorted(glob.glob(os.path.join(d, "*openblas*"))):
            real = os.path.realpath(path)
            if real in seen:
                continue
            seen.add(real)
            try:
                lib = ctypes.CDLL(real)
                fn = lib.openblas_set_num_threads_local
            except (OSError, AttributeError):
                continue
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_int]
            setters.append(fn)
    return setters


def _get_setters() -> list:
    global _setters
    with _lock:
        if _setters is None:
            _setters = _find_setters()
        return _setters


@contextmanager
def single_threaded_blas():
    """Context manager: OpenBLAS calls made by *this* thread use one thread inside the block."""
    setters = _get_setters()
    previous = [fn(1) for fn in setters]
    try:
        yield
    finally:
        for fn, n in zip(setters, previous):
            fn(max(int(n), 1))
