"""The shared LMI plumbing (symfdi.observers._lmi): the cached (DPP) problems
against freshly built ones, the projection onto {Nᵀ P E = 0}, the SCS path
(the ``solver`` argument of the designs) and the benchmark entry point
(benchmarks/bench_lmi.py).

Designs are checked with the identities of tests/test_smo_walcott_zak.py
(``check_wz``) and tests/test_smo_tan_edwards.py (``check_te``).
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks._common import random_lmi_plant
from benchmarks.bench_lmi import benchmark_problem
from symfdi.errors import SolverError
from symfdi.observers import _lmi
from symfdi.observers import smo_tan_edwards as te
from symfdi.observers import smo_walcott_zak as wz
from symfdi.observers.canonical import output_coordinates
from tests.strategies import canonical_system
from tests.test_smo_edwards_spurgeon import model
from tests.test_smo_tan_edwards import check_te, solver_always_inaccurate
from tests.test_smo_walcott_zak import check_wz

SAME = 1e-8        # cached vs fresh problem: same data, same solver (relative)
MAX_N = _lmi.CACHE_MAX_N
LMI = {"method": "lmi"}   # the convex programs (the kinds' default; "canonical" is the construction)


def rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300)


def designs(kind_mod, systems, monkeypatch, *, cache, max_n=None):
    """Design every system in turn from a fresh cache; without ``cache`` the cache
    is emptied before each design (every problem built afresh)."""
    _lmi.clear_cache()
    monkeypatch.setattr(_lmi, "CACHE_MAX_N", MAX_N if max_n is None else max_n)
    out = []
    for A, E, C in systems:
        if not cache:
            _lmi.clear_cache()
        out.append(kind_mod.design(model(A, E, C), "x", LMI))
    return out


@pytest.mark.parametrize("kind_mod, names", [(wz, ("G", "P", "F")), (te, ("T", "G_l", "P_0"))])
def test_cached_problem_gives_the_fresh_answer(kind_mod, names, monkeypatch):
    # two systems of one shape: the second design re-solves the cached problem
    # with new Parameter values; a freshly built problem gives the same matrices
    systems = [canonical_system(s, 5, 3, 1, 1)[:3] for s in (21, 22)]
    cached = designs(kind_mod, systems + systems[:1], monkeypatch, cache=True)
    fresh = designs(kind_mod, systems, monkeypatch, cache=False)
    assert [d.report["cached_problem"] for d in cached] == [False, True, True]
    assert not any(d.report["cached_problem"] for d in fresh)
    assert cached[1].report["build_time_s"] == 0.0
    for dc, df in zip(cached, fresh):
        for k in names:
            assert rel(dc.matrices[k], df.matrices[k]) < SAME, k
    # the first system solved again from the cache: the same design
    for k in names:
        assert rel(cached[2].matrices[k], cached[0].matrices[k]) < SAME
    for d, (A, E, C) in zip(cached, systems):
        (check_wz if kind_mod is wz else check_te)(d, A, E, C)


@pytest.mark.parametrize("kind_mod", [wz, te])
def test_above_cache_max_n_problems_are_built_with_constants(kind_mod, monkeypatch):
    # the data as constants: another conic form of the same problem, so the
    # design agrees with the parametrized one to the solver's accuracy
    A, E, C, _ = canonical_system(23, 5, 3, 1, 1)
    (d_big,) = designs(kind_mod, [(A, E, C)], monkeypatch, cache=True, max_n=4)
    assert d_big.report["cached_problem"] is False and d_big.report["build_time_s"] > 0
    assert not _lmi._CACHE
    (d_small,) = designs(kind_mod, [(A, E, C)], monkeypatch, cache=True)
    assert len(_lmi._CACHE) == 1
    (check_wz if kind_mod is wz else check_te)(d_big, A, E, C)
    key = "G" if kind_mod is wz else "G_l"
    assert rel(d_big.matrices[key], d_small.matrices[key]) < 1e-4


def test_cache_keeps_at_most_cache_size_problems(monkeypatch):
    _lmi.clear_cache()
    monkeypatch.setattr(_lmi, "CACHE_SIZE", 2)
    for n in (3, 4, 5):
        A, E, C, _ = canonical_system(n, n, 2, 1, 1)
        te.design(model(A, E, C), "x", LMI)
    assert [k[1] for k in _lmi._CACHE] == [4, 5]


def test_project_equality_is_the_orthogonal_projection():
    # the smallest symmetric correction is the orthogonal projection onto
    # {P = P' : N' P E = 0}, computed independently from an orthonormal basis
    rng = np.random.default_rng(4)
    n, p, q = 6, 3, 2
    C, E = rng.standard_normal((p, n)), rng.standard_normal((n, q))
    N = output_coordinates(C)[1][:, :n - p]
    P = rng.standard_normal((n, n))
    P = P + P.T
    Pp = _lmi.project_equality(P, N, E)
    basis = _lmi.symmetric_basis(n, [(N.T, E)])
    ref = np.einsum("k,kij->ij", np.einsum("kij,ij->k", basis, P), basis)
    assert np.linalg.norm(N.T @ Pp @ E) < 1e-14 * np.linalg.norm(P)
    assert np.array_equal(Pp, Pp.T)
    assert rel(Pp, ref) < 1e-12
    # already in the subspace: unchanged
    assert rel(_lmi.project_equality(ref, N, E), ref) < 1e-14


@pytest.mark.parametrize("seed", [31, 32])
def test_scs_designs_satisfy_the_identities(seed):
    A, E, C, _ = canonical_system(seed, 4, 2, 1, 1)
    d = wz.design(model(A, E, C), "x", LMI, solver="SCS")
    check_wz(d, A, E, C)
    assert d.report["solver"] == "scs" and d.report["status"] == "optimal"
    assert d.report["region"]["eps"] == pytest.approx(1e-3 * max(1.0, np.linalg.norm(A, 2)))
    d = te.design(model(A, E, C), "x", LMI, solver="scs")
    check_te(d, A, E, C)
    assert d.report["solver"] == "scs"
    # the choice was an argument: the next design uses the default solver again
    assert te.design(model(A, E, C), "x", LMI).report["solver"] == "clarabel"


def test_scs_status_is_checked_in_one_attempt(monkeypatch):
    calls = solver_always_inaccurate(monkeypatch)
    A, E, C, _ = canonical_system(1, 4, 2, 1, 1)
    with pytest.raises(SolverError, match=r"scs status 'optimal_inaccurate' with eps 1e-6 "
                                          r"\(the solver stopped short of its accuracy\)"):
        te.design(model(A, E, C), "te", LMI, solver="SCS")
    assert len(calls) == 1 and calls[0]["solver"] == "SCS" and calls[0]["eps_abs"] == 1e-6
    assert calls[0]["warm_start"] is False


def test_unknown_solver_is_refused():
    A, E, C, _ = canonical_system(1, 4, 2, 1, 1)
    with pytest.raises(ValueError, match="unknown LMI solver 'MOSEK'; expected one of "
                                         "CLARABEL, SCS"):
        te.design(model(A, E, C), "te", {}, solver="MOSEK")
    with pytest.raises(ValueError, match="unknown LMI solver"):
        benchmark_problem(5, 2, 1, solver="mosek")


def test_benchmark_problem():
    _lmi.clear_cache()
    first = benchmark_problem(6, 3, 1, seed=2, kind="smo-walcott-zak", options=LMI)
    again = benchmark_problem(6, 3, 1, seed=3, kind="smo-walcott-zak", options=LMI)
    assert first["ok"] and again["ok"] and first["error"] is None
    assert first["cached"] is False and again["cached"] is True and again["build_s"] == 0.0
    for r in (first, again):
        m = r["margins"]
        assert m["decay_lmi_max_eig"] < 0 and m["disk_max_eig"] < 0 and m["P_min_eig"] > 0
        assert r["solve_s"] > 0 and r["compile_s"] >= 0 and r["total_s"] >= r["solve_s"]
        assert r["solver"] == "CLARABEL" and r["status"] == "optimal"
    scs = benchmark_problem(6, 3, 1, seed=2, solver="scs", kind="smo-tan-edwards",
                            cache=False, options=LMI)
    assert scs["ok"] and scs["solver"] == "SCS" and scs["cached"] is False
    assert scs["eps"] > first["eps"] and scs["margins"]["decay_lmi_max_eig"] < 0
    # the plant: rank(C E_f) = q, stable zeros, unstable open loop
    pl = random_lmi_plant(6, 3, 1, seed=2)
    assert np.linalg.matrix_rank(pl.C @ pl.E_f) == 1
    assert np.max(np.linalg.eigvals(pl.A).real) > 0
    # a failing design is a result, not an exception
    bad = benchmark_problem(6, 3, 1, seed=2, kind="smo-tan-edwards",
                            options={"alpha": 50.0})
    assert not bad["ok"] and "alpha = 50 must be below" in bad["error"]
    with pytest.raises(ValueError, match="need 1 <= q <= p < n"):
        random_lmi_plant(3, 3, 1)
