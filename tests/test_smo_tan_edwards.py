"""Tan–Edwards LMI design (kind smo-tan-edwards).

The exported matrices satisfy the identities of the Edwards–Spurgeon observer
(docs/design-file.md) plus the Tan–Edwards ones (P = Tᵀ diag(P11, P_0) T, P G_n =
‖C E‖ Cᵀ P_0, P E = Cᵀ P_0 C E, decay rate α); LMI examples are few and small
(cvxpy canonicalization costs ~0.05 s each once cvxpy is imported).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symfdi.errors import ConditionError, SolverError, SpecError
from symfdi.observers import _lmi
from symfdi.observers import canonical as cn
from symfdi.observers import smo_tan_edwards as te
from tests.strategies import canonical_dims, canonical_system, seeds, wheelchair_matrices
from tests.test_smo_edwards_spurgeon import model, simulate, wheelchair_model

TOL = 1e-9


def check_te(d, A, E, C):
    T, G_l, G_n, P0, A0, W = (d.matrices[k] for k in ("T", "G_l", "G_n", "P_0", "A_0", "W"))
    n, p = A.shape[0], C.shape[0]
    k = n - p
    Ti = np.linalg.inv(T)
    kap = np.linalg.cond(T)
    alpha = d.scalars["alpha"]
    # canonical-form structure (C T^-1 = [0 I], T E = [0; E2]) and a stable sliding motion
    assert np.linalg.norm(C @ Ti - np.hstack([np.zeros((p, k)), np.eye(p)]), 2) <= TOL * kap
    assert np.linalg.norm((T @ E)[:k], 2) <= TOL * kap * np.linalg.norm(E, 2)
    if k:
        assert np.max(np.linalg.eigvals((T @ A @ Ti)[:k, :k]).real) < -alpha
    assert np.linalg.norm(A0 - (A - G_l @ C), 2) <= TOL * max(np.linalg.norm(A, 2), 1)
    assert np.max(np.linalg.eigvals(A0).real) < -alpha          # decay-rate bound
    assert np.linalg.norm(P0 - P0.T, 2) <= TOL and np.min(np.linalg.eigvalsh(P0)) > 0
    assert abs(np.linalg.norm(P0, 2) - 1.0) <= 1e-12            # normalization
    g = np.linalg.norm(C @ E, 2)
    assert np.linalg.norm(C @ G_n - g * np.eye(p), 2) <= TOL * g * kap
    # Tan & Edwards: P = T' diag(P11, P_0) T is a Lyapunov matrix of A_0 with decay alpha
    P = np.array(d.report["P"])
    Pb = Ti.T @ P @ Ti
    assert np.linalg.norm(Pb[:k, k:], 2) <= 1e-8 * np.linalg.norm(Pb, 2)
    assert np.linalg.norm(Pb[k:, k:] - P0, 2) <= 1e-8 * np.linalg.norm(Pb, 2)
    H = A0.T @ P + P @ A0 + 2 * alpha * P
    assert np.max(np.linalg.eigvalsh((H + H.T) / 2)) < 0
    # ... and a Walcott-Zak observer: P E = C' (P_0 C E), P G_n = ||C E|| C' P_0
    assert np.linalg.norm(P @ E - C.T @ P0 @ C @ E, 2) <= 1e-8 * np.linalg.norm(P @ E, 2)
    assert np.linalg.norm(P @ G_n - g * C.T @ P0, 2) <= 1e-8 * np.linalg.norm(P @ G_n, 2)
    assert np.linalg.norm(W @ C @ E - g * np.eye(E.shape[1]), 2) <= TOL * g * np.linalg.cond(C @ E)
    # A22s (output-error block of T A_0 T^-1) has P_0 as a Lyapunov matrix
    assert d.report["A22s_lyapunov_max_eig"] < 0


def sliding_observability(A, E, C):
    """How observable the free modes of the sliding motion are (PBH): over the
    eigenvalues λ of the observable part (A°22, A°21) of (A11, A211) (the
    invariant zeros, eig A°11, left out), min σ_min([A°22 − λ I; A°21]) / max(1, ‖A11‖)."""
    f = cn.output_form(A, E, C)
    _, _, A22o, A21o = f.staircase_blocks()
    k = A22o.shape[0]
    if k == 0:
        return np.inf
    return min(np.linalg.svd(np.vstack([A22o - lam * np.eye(k), A21o]), compute_uv=False)[-1]
               for lam in np.linalg.eigvals(A22o)) / max(1.0, np.linalg.norm(f.A11, 2))


@settings(max_examples=6, deadline=None)
@given(seeds, st.sampled_from([True, False]), st.sampled_from(te.METHODS), st.data())
def test_identities_random_systems(seed, square, method, data):
    n, p, q, r = data.draw(canonical_dims(square=square, max_n=5))
    A, E, C, z = canonical_system(seed, n, p, q, r)
    try:
        d = te.design(model(A, E, C), "te", {"method": method})
    except SolverError as exc:
        # refused only where the sliding motion has a nearly unobservable mode
        # (nearly an invariant zero): placing it needs a P of condition ~1e7,
        # and the strict check is then at rounding level (e.g. seed 1412982,
        # (3, 2, 1, 0): coupling 8.4e-4 of the mode +0.91)
        assert "fails" in str(exc)
        assert sliding_observability(A, E, C) < 1e-2
        return
    check_te(d, A, E, C)
    zdecay = -np.max(z.real) if z.size else np.inf
    # on the plant's own time scale: 10 x its slowest rate, capped by the zeros (§5)
    a_min = np.min(np.abs(np.linalg.eigvals(A)))
    assert d.scalars["alpha"] == pytest.approx(min(10 * a_min, zdecay / 2))
    assert d.report["construction"] == method and d.report["fallback"] is None
    assert d.report["status"] == {"lmi": "optimal", "canonical": "constructed"}[method]


def test_alpha_is_a_decay_rate_bound():
    A, E, C, z = canonical_system(2, 5, 3, 1, 1)          # zero at -1.15
    d = te.design(model(A, E, C), "te", {"alpha": 0.8})
    check_te(d, A, E, C)
    assert d.report["margins"]["decay_rate"] > 0.8
    with pytest.raises(SpecError, match=r"alpha = 1.2 must be below 1.15.*slowest invariant "
                                         r"zero") as exc:
        te.design(model(A, E, C), "te", {"alpha": 1.2})
    assert exc.value.key == "alpha"


@pytest.mark.parametrize("method", te.METHODS)
def test_wheelchair_design(method):
    m = wheelchair_model()
    d = te.design(m, "te", {"alpha": 2.0, "rho": 75.0, "delta": 0.01, "method": method})
    check_te(d, m.A, m.E_f, m.C)
    assert np.allclose(d.matrices["W"], [[0.0, -1.0]], atol=1e-14)
    assert d.report["total_time_s"] < 5.0


def test_closed_loop_sliding_and_reconstruction():
    # a non-square system (n = 4, p = 2, q = 1, one zero), unstable in open loop
    A, E, C, z = canonical_system(5, 4, 2, 1, 1)
    assert np.max(np.linalg.eigvals(A).real) > 0
    d = te.design(model(A, E, C), "te", {"rho": 2.0, "delta": 1e-3})
    S = d.report["smoothing_sensitivity"]
    f0 = 0.5
    predicted = S * 1e-3 * f0 / (2.0 - f0)                   # 1.0e-3 (S = 3.1)
    assert predicted < 2e-3
    ts, ney, fh = simulate(d, A, np.zeros((4, 0)), C, E, np.array([f0]), 1.0,
                           np.array([0.1, 0.0, 0.0, 0.0]), 4.0, 5e-4)
    assert np.all(ney[ts >= 3.0] < 2e-3)                     # in the boundary layer
    assert np.all(np.abs(fh[ts >= 3.5, 0] - f0) < 5e-3)      # f_hat within 1 % of f


def test_refusals():
    A, E, C, _ = canonical_system(3, 5, 2, 1, 2, zeros_stable=False)
    with pytest.raises(ConditionError, match="closed right half plane"):
        te.design(model(A, E, C), "te", {})
    with pytest.raises(SpecError, match="unknown key"):
        te.design(model(A, E, C), "te", {"poles": [-1.0]})
    with pytest.raises(SpecError, match="must be >= 0"):
        te.design(model(A, E, C), "te", {"alpha": -1.0})


def test_solver_status_is_checked(monkeypatch):
    import cvxpy as cp

    def infeasible(self, *args, **kwargs):
        self._status = cp.INFEASIBLE
        return None

    monkeypatch.setattr(cp.Problem, "solve", infeasible)
    monkeypatch.setattr(cp.Problem, "status", property(lambda self: self._status))
    A, B, C = wheelchair_matrices()
    with pytest.raises(SolverError, match=r"Tan–Edwards LMI fails: clarabel status 'infeasible'"
                                          r" with default tolerances \(the LMIs are infeasible\);"
                                          r" tried decay rate alpha = 2"):
        te.design(model(A, B, C), "te", {"alpha": 2.0, "method": "lmi"})


def solver_always_inaccurate(monkeypatch) -> list[dict]:
    """Make every cvxpy solve end 'optimal_inaccurate'; returns the list that
    records the keyword arguments of each solve call."""
    import cvxpy as cp

    calls: list[dict] = []

    def inaccurate(self, *args, **kwargs):
        calls.append(kwargs)
        self._status = cp.OPTIMAL_INACCURATE

    monkeypatch.setattr(cp.Problem, "solve", inaccurate)
    monkeypatch.setattr(cp.Problem, "status", property(lambda self: self._status))
    return calls


def test_solver_inaccurate_retries_then_fails(monkeypatch):
    calls = solver_always_inaccurate(monkeypatch)
    A, E, C, _ = canonical_system(1, 4, 2, 1, 1)
    with pytest.raises(SolverError, match="'optimal_inaccurate' with default tolerances; then "
                                          "'optimal_inaccurate' with duality gap 1e-6"):
        te.design(model(A, E, C), "te", {"method": "lmi"})
    assert len(calls) == 2 and calls[1]["tol_gap_rel"] == 1e-6
    assert _lmi.DEFAULT_SOLVER == "CLARABEL" and calls[0]["solver"] == "CLARABEL"
