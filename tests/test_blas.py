"""faceedit.fit._blas: single-threaded BLAS blocks that overlap in several threads leave the
process's BLAS thread count as it was (the OpenBLAS numpy ships shares the "per-thread" setting
between threads, so each block restoring what it saw could leave the process on one thread)."""

from __future__ import annotations

import threading

import pytest


def test_overlapping_blocks_in_two_threads_restore_the_setting():
    from faceedit.fit import _blas

    setters = _blas._get_setters()
    if not setters:
        pytest.skip("no OpenBLAS with openblas_set_num_threads_local in this numpy/scipy")
    fn = setters[0]
    start = fn(2)  # a known starting value (returns the previous one)
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()

    def a():  # enters first, leaves first
        with _blas.single_threaded_blas():
            a_in.set()
            b_in.wait(5)
        a_out.set()

    inside = []

    def b():  # enters second, leaves last
        a_in.wait(5)
        with _blas.single_threaded_blas():
            b_in.set()
            a_out.wait(5)
            # a has left, b is still inside: with shared setters the setting must still be 1 here
            # (read by setting the value it should have, inside b's block, so nothing is left changed)
            if all(_blas._shared):
                inside.append(fn(1))

    threads = [threading.Thread(target=t) for t in (a, b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(10)
    after = fn(start)
    assert after == 2, f"the BLAS thread setting was left at {after}"
    if inside:
        assert inside[0] == 1
