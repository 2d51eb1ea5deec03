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
    global _setters, _shared
    with _lock:
        if _setters is None:
            _setters = _find_setters()
            _shared = [_is_shared(fn) for fn in _setters]
        return _setters


def _is_shared(fn) -> bool:
    """Whether ``fn``'s setting is seen by other threads (measured: in the OpenBLAS that numpy 2.4
    ships, a value set in one thread is what the next thread reads), so that concurrent blocks must
    share one save/restore instead of each restoring what it saw."""
    seen = []
    before = fn(7)
    t = threading.Thread(target=lambda: seen.append(fn(before)))
    t.start()
    t.join()
    fn(before)
    return bool(seen) and seen[0] == 7


_shared: list[bool] = []
_depth = 0          # blocks open in any thread (for the shared setters)
_saved: list[int] = []


@contextmanager
def single_threaded_blas():
    """Context manager: OpenBLAS calls made by *this* thread use one thread inside the block.

    Where the library's per-thread setting is in fact shared by all threads, blocks open in several
    threads at once (a fit, a frontalization and its geometry thread) share one saved value, set on
    the first entry and restored on the last exit; otherwise two overlapping blocks could restore
    each other's 1 and leave the whole process single-threaded."""
    global _depth, _saved
    setters = _get_setters()
    local = [fn for fn, sh in zip(setters, _shared) if not sh]
    shared = [fn for fn, sh in zip(setters, _shared) if sh]
    previous = [fn(1) for fn in local]
    if shared:
        with _lock:
            if _depth == 0:
                _saved = [fn(1) for fn in shared]
            else:
                for fn in shared:
                    fn(1)
            _depth += 1
    try:
        yield
    finally:
        for fn, n in zip(local, previous):
            fn(max(int(n), 1))
        if shared:
            with _lock:
                _depth -= 1
                if _depth == 0:
                    for fn, n in zip(shared, _saved):
                        fn(max(int(n), 1))
