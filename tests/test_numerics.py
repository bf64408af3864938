"""Shared numerical helpers (symfdi._numerics): the spectral norm and the
single-thread BLAS context."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from threadpoolctl import threadpool_info

from symfdi._numerics import norm2, rank_tol, single_blas_thread
from tests.strategies import seeds


@settings(max_examples=20, deadline=None)
@given(seed=seeds, m=st.integers(0, 6), n=st.integers(0, 6), cplx=st.booleans())
def test_norm2_is_numpys_spectral_norm(seed, m, n, cplx):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((m, n)) + (1j * rng.standard_normal((m, n)) if cplx else 0)
    ref = float(np.linalg.norm(M, 2)) if M.size else 0.0
    assert abs(norm2(M) - ref) <= 1e-14 * max(ref, 1.0)


def test_rank_tol_uses_the_spectral_norm():
    M = np.diag([3.0, 1e-20])
    assert rank_tol(M) == 2 * np.finfo(float).eps * 3.0
    assert rank_tol(M, scale=10.0) == 2 * np.finfo(float).eps * 10.0


def _blas_threads():
    return [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]


def test_single_blas_thread_limits_every_blas_and_restores():
    import scipy.linalg  # noqa: F401 - scipy's and slycot's BLAS loaded as in a design
    import slycot  # noqa: F401

    before = _blas_threads()
    assert len(before) >= 1
    with single_blas_thread():
        assert _blas_threads() == [1] * len(before)
    assert _blas_threads() == before


def test_single_blas_thread_leaves_small_problems_alone():
    from symfdi._numerics import SINGLE_THREAD_MIN_N

    before = _blas_threads()
    with single_blas_thread(SINGLE_THREAD_MIN_N - 1):
        assert _blas_threads() == before
    with single_blas_thread(SINGLE_THREAD_MIN_N):
        assert _blas_threads() == [1] * len(before)


def test_single_blas_thread_covers_slycots_blas_even_when_loaded_later():
    # a fresh process in which the first limit comes before any SLICOT call
    import subprocess
    import sys

    code = ("from symfdi._numerics import single_blas_thread\n"
            "from threadpoolctl import threadpool_info\n"
            "with single_blas_thread():\n"
            "    import slycot\n"
            "    print(sorted({i['num_threads'] for i in threadpool_info() "
            "if i['user_api'] == 'blas'}))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[1]"


def test_single_blas_thread_nested_keeps_the_limit_until_the_outermost_exits():
    import scipy.linalg  # noqa: F401
    import slycot  # noqa: F401

    before = _blas_threads()
    with single_blas_thread():
        with single_blas_thread():
            assert _blas_threads() == [1] * len(before)
        assert _blas_threads() == [1] * len(before)     # the inner exit keeps it
    assert _blas_threads() == before
    # two threads' designs overlapping (not nested): the first to leave keeps the limit
    # for the other, the last restores
    a, b = single_blas_thread(), single_blas_thread()
    a.__enter__()
    b.__enter__()
    a.__exit__(None, None, None)
    assert _blas_threads() == [1] * len(before)
    b.__exit__(None, None, None)
    assert _blas_threads() == before


def test_relative_error_matches_the_assignment_and_needs_no_scipy_optimize():
    from scipy.optimize import linear_sum_assignment

    from symfdi._numerics import relative_error

    rng = np.random.default_rng(3)
    for trial in range(30):
        r = rng.standard_normal(6) + 1j * rng.standard_normal(6)
        if trial % 3 == 0:
            r[1] = r[0]                               # repeated poles: the assignment
        a = rng.permutation(r) + 1e-3 * rng.standard_normal(6)
        cost = np.abs(a[:, None] - r[None, :])
        i, j = linear_sum_assignment(cost)
        ref = float(np.max(cost[i, j] / np.maximum(1.0, np.abs(r[j]))))
        assert relative_error(a, r) == pytest.approx(ref, rel=1e-12, abs=1e-15)
    # distinct poles: decided without importing scipy.optimize (a 0.1-0.3 s import)
    import subprocess
    import sys

    code = ("import sys; from symfdi._numerics import relative_error; "
            "e = relative_error([-1, -2 + 1j, -2 - 1j], [-2 - 1j, -1.0001, -2 + 1j]); "
            "print(round(e, 6), 'scipy.optimize' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["0.0001", "False"]
