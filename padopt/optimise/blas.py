"""BLAS threads inside the optimisers' own solvers.

SLSQP's least-squares subproblems (SciPy's LAPACK, through numpy's OpenBLAS) and MUMPS' frontal matrices
inside IPOPT (casadi's bundled OpenBLAS, `libcasadi-tp-openblas`, loaded with IPOPT's plugin) are small
dense blocks: more BLAS threads do not make them faster, and beside a study's own threads (the re-check's
model built beside the optimiser, the second start, the evaluation workers) they take cores from that work.
Measured on cn18 on 2 cores (benchmarks/RESULTS.md, "fourth session"): the casadi continuous stage alone
1.5 s with two BLAS threads or one; within the whole study, beside the re-check model's build, 2.33 / 2.49 s
with two and 1.76 / 1.81 s with one (the whole casadi run 8.94 / 9.12 -> 7.92 / 7.80 s).

`one_blas_thread(user_api)` limits a BLAS library to one thread for a block (threadpoolctl) and gives the
previous number back when the last block open on it ends: blocks that overlap (the second start's SLSQP
beside the first start's, on two threads) share one limit, set and given back from whichever thread. casadi's OpenBLAS is not among threadpoolctl's
known libraries, so it is registered here under the user API "casadi_blas", with its own controlling
thread (IPOPT_LOCK serialises IPOPT's solves, the only users of that library).
"""
from __future__ import annotations

import threading
from contextlib import contextmanager

from threadpoolctl import OpenBLASController, ThreadpoolController, register

NUMPY_BLAS = "blas"  # threadpoolctl's user API of numpy's and SciPy's OpenBLAS (and other BLAS)
CASADI_BLAS = "casadi_blas"


class CasadiOpenBLASController(OpenBLASController):
    """casadi's bundled OpenBLAS, which MUMPS calls inside IPOPT."""

    user_api = CASADI_BLAS
    internal_api = "casadi_openblas"
    filename_prefixes = ("libcasadi-tp-openblas",)

    class _SHARED_STATE:  # its own controlling thread, apart from numpy's OpenBLAS
        controlling_thread = None
        lock = threading.Lock()


register(CasadiOpenBLASController)


_OPEN: dict[str, tuple[int, object]] = {}  # user API -> (blocks open on it, their threadpoolctl limiter)
_OPEN_LOCK = threading.Lock()


@contextmanager
def one_blas_thread(user_api: str):
    """A context in which the BLAS libraries of `user_api` (NUMPY_BLAS or CASADI_BLAS) use one thread, on
    every thread of the process (a BLAS library has one number of threads). The first block to open sets
    the limit, the last to end gives the number back: each block restoring on its own (threadpoolctl's
    limit alone) let a block that ended first give two threads back to a block still inside its solve, on
    another thread, and the last to end leave one thread behind; SLSQP's round-off, and so its path, then
    depended on the timing. A new ThreadpoolController looks at the libraries loaded now: casadi loads its
    OpenBLAS with IPOPT's plugin, which a controller cached before would not know."""
    with _OPEN_LOCK:
        count, limiter = _OPEN.get(user_api, (0, None))
        if count == 0:
            _release_control()
            limiter = ThreadpoolController().limit(limits=1, user_api=user_api)
            _release_control()
        _OPEN[user_api] = (count + 1, limiter)
    try:
        yield
    finally:
        with _OPEN_LOCK:
            count, limiter = _OPEN.pop(user_api)
            if count > 1:
                _OPEN[user_api] = (count - 1, limiter)
            else:
                _release_control()
                limiter.restore_original_limits()
                _release_control()


def _release_control() -> None:
    """No thread holds threadpoolctl's control of an OpenBLAS (with its own thread pool for the whole
    process, threadpoolctl lets only the first thread that set its number set it again, and silently
    ignores the others): the block that opens the limit and the one that ends it may be on different
    threads. Called under _OPEN_LOCK."""
    for controller in (OpenBLASController, CasadiOpenBLASController):
        controller.clear_controlling_thread(force=True)
