"""BLAS threads inside the optimisers' own solvers.

SLSQP's least-squares subproblems (SciPy's LAPACK, through numpy's OpenBLAS) and MUMPS' frontal matrices
inside IPOPT (casadi's bundled OpenBLAS, `libcasadi-tp-openblas`, loaded with IPOPT's plugin) are small
dense blocks: more BLAS threads do not make them faster, and beside a study's own threads (the re-check's
model built beside the optimiser, the second start, the evaluation workers) they take cores from that work.
Measured on cn18 on 2 cores (benchmarks/RESULTS.md, "fourth session"): the casadi continuous stage alone
1.5 s with two BLAS threads or one; within the whole study, beside the re-check model's build, 2.33 / 2.49 s
with two and 1.76 / 1.81 s with one (the whole casadi run 8.94 / 9.12 -> 7.92 / 7.80 s).

`one_blas_thread(user_api)` limits a BLAS library to one thread for a block (threadpoolctl, which restores
the previous number after it). casadi's OpenBLAS is not among threadpoolctl's known libraries, so it is
registered here under the user API "casadi_blas", with its own controlling thread (IPOPT_LOCK serialises
IPOPT's solves, the only users of that library).
"""
from __future__ import annotations

import threading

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


def one_blas_thread(user_api: str):
    """A context in which the BLAS libraries of `user_api` (NUMPY_BLAS or CASADI_BLAS) use one thread. A new
    ThreadpoolController looks at the libraries loaded now: casadi loads its OpenBLAS with IPOPT's plugin,
    which a controller cached before would not know."""
    return ThreadpoolController().limit(limits=1, user_api=user_api)
