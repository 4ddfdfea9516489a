"""The optimisers' own solvers run their BLAS on one thread and give the number back afterwards
(padopt.optimise.blas): IPOPT's MUMPS through casadi's bundled OpenBLAS, SLSQP's subproblems through numpy's.

Each test first sets the library to two threads, so that a solve which left the limit out would be seen
with two; the number the library reports is read inside the solve, at every evaluation the solver asks for.
"""
import numpy as np
import pytest
from threadpoolctl import ThreadpoolController

from padopt.design.model import design_plates
from padopt.fe.evaluator import Evaluator
from padopt.optimise.blas import CASADI_BLAS, NUMPY_BLAS
from padopt.optimise.methods import solve_casadi, solve_scipy
from padopt.optimise.problem import SCALE, Problem, Settings


def _threads(user_api: str, paths=None) -> dict[str, int]:
    """{library path: its number of threads} of the libraries of user_api (those in paths, if given)."""
    return {i["filepath"]: i["num_threads"] for i in ThreadpoolController().info()
            if i["user_api"] == user_api and (paths is None or i["filepath"] in paths)}


def _solve_and_count(one_stiff_pad, solve, user_api: str) -> tuple[list, dict]:
    """(threads seen at each evaluation inside the solve, threads after it) of the libraries of user_api
    that can run two threads, each set to two before the solve."""
    lay, _ = one_stiff_pad
    problem = Problem(Evaluator(lay), Settings(band=0.10))
    x0 = np.array([lay.plates[p].pad_modulus / SCALE for p in design_plates(lay)])
    if user_api == CASADI_BLAS:
        solve_casadi(problem, x0, max_iterations=1)  # loads casadi's OpenBLAS with IPOPT's plugin
    seen = []
    evaluate = problem.evaluate
    with ThreadpoolController().limit(limits=2, user_api=user_api):
        two = {path for path, n in _threads(user_api).items() if n == 2}  # some builds cap at one thread
        if not two:
            pytest.skip(f"no {user_api} library here runs two threads")

        def counted(*args, **kwargs):
            seen.append(_threads(user_api, two))
            return evaluate(*args, **kwargs)

        problem.evaluate = counted
        solve(problem, x0)
        after = _threads(user_api, two)
    return seen, after


def test_ipopt_runs_mumps_blas_on_one_thread_and_restores_the_number(one_stiff_pad):
    seen, after = _solve_and_count(one_stiff_pad, solve_casadi, CASADI_BLAS)
    inside = seen[1:-1]  # the first evaluation is the start, before IPOPT; the last, the result after it
    assert inside and all(set(t.values()) == {1} for t in inside)
    assert set(after.values()) == {2}


def test_slsqp_runs_its_blas_on_one_thread_and_restores_the_number(one_stiff_pad):
    seen, after = _solve_and_count(one_stiff_pad, solve_scipy, NUMPY_BLAS)
    assert seen and all(set(t.values()) == {1} for t in seen)
    assert set(after.values()) == {2}



def test_overlapping_limits_on_two_threads_keep_one_thread_until_the_last_ends():
    # the second start's SLSQP runs beside the first start's: the block that ends first must not give the
    # threads back while the other is still inside its solve, and the last gives back the number before
    import threading

    from padopt.optimise.blas import one_blas_thread

    with ThreadpoolController().limit(limits=2, user_api=NUMPY_BLAS):
        two = {path for path, n in _threads(NUMPY_BLAS).items() if n == 2}
        if not two:
            pytest.skip("no BLAS library here runs two threads")
        first_open, second_open, first_ended, seen = threading.Event(), threading.Event(), threading.Event(), {}

        def first():
            with one_blas_thread(NUMPY_BLAS):
                first_open.set()
                second_open.wait()
            first_ended.set()

        def second():
            first_open.wait()
            with one_blas_thread(NUMPY_BLAS):
                second_open.set()
                first_ended.wait()
                seen["inside the second, after the first ended"] = _threads(NUMPY_BLAS, two)

        threads = [threading.Thread(target=first), threading.Thread(target=second)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=30)
        after = _threads(NUMPY_BLAS, two)
    assert set(seen["inside the second, after the first ended"].values()) == {1}
    assert set(after.values()) == {2}
