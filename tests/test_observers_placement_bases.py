"""Step 1 of symfdi.observers.placement from one Schur form: the bases of the
admissible subspaces S_j = ker U1ᵀ(A − λ_j I), computed in the coordinates
Q = [U0, U1 Z] by triangular solves, against the dense null space they
replace (SVD of U1ᵀ(A − λ_j I) per pole), for real and complex poles, poles
near an eigenvalue of U1ᵀ A U1, and the gain of Step 4 in those coordinates."""

from __future__ import annotations

import numpy as np
import pytest

import symfdi.observers.placement as placement
from symfdi._numerics import relative_error
from tests.strategies import random_system


def dense_null(A, U1, lam):
    """Orthonormal basis of ker U1ᵀ(A − λ I): the dense computation replaced."""
    M = U1.T @ (A - lam * np.eye(A.shape[0]))
    return np.linalg.svd(M)[2][U1.shape[1]:].conj().T


def same_subspace(S, N):
    """Largest sine of the principal angles between range S and range N."""
    return float(np.linalg.norm(S - N @ (N.conj().T @ S), 2))


@pytest.mark.parametrize("seed,n,m", [(1, 6, 2), (2, 12, 3), (3, 20, 5), (4, 9, 4)])
def test_bases_equal_the_dense_null_spaces(seed, n, m, monkeypatch):
    A, B, *_ = random_system(seed, n, m, 1)
    U, _, _ = np.linalg.svd(B)
    F = placement._frame(A, U, m)
    assert np.allclose(F.Q.T @ F.Q, np.eye(n), atol=1e-13)
    ev = np.linalg.eigvals(U[:, m:].T @ A @ U[:, m:])
    near = ev[np.argmax(np.abs(ev.imag))] * (1 + 1e-9)   # next to an eigenvalue of A11
    far = [(np.array([-1.0, -0.3, -2.5]), float), (np.array([complex(-1, 2), complex(-0.5, 0.1)]),
                                                  complex)]
    real_ev = ev.real[np.argmin(np.abs(ev.imag))]
    close = [(np.array([real_ev * (1 + 1e-10)]), float), (np.array([near]), complex)]

    def no_fallback(F, lam):
        raise AssertionError(f"the triangular solve was rejected at {lam}")

    for cases, patch in ((far, True), (close, False)):
        with monkeypatch.context() as mp:
            if patch:       # the triangular-solve kernel itself, not the SVD fallback
                mp.setattr(placement, "_svd_basis", no_fallback)
            for lams, dtype in cases:
                check_against_dense(A, U, m, F, lams, dtype)


def check_against_dense(A, U, m, F, lams, dtype):
    n = A.shape[0]
    S = placement._bases(F, lams, dtype)
    assert S.shape == (lams.size, n, m) and S.dtype == np.dtype(dtype)
    for j, lam in enumerate(lams):
        X = F.Q @ S[j]
        assert np.allclose(X.conj().T @ X, np.eye(m), atol=1e-12)
        assert same_subspace(X, dense_null(A, U[:, m:], lam)) < 1e-8
        res = np.linalg.norm(U[:, m:].T @ (A - lam * np.eye(n)) @ X)
        assert res < 1e-11 * max(1.0, np.linalg.norm(A), abs(lam))


def test_full_rank_B_bases_are_the_whole_space():
    A, B, *_ = random_system(5, 4, 4, 1)
    U, _, _ = np.linalg.svd(B)
    F = placement._frame(A, U, 4)
    S = placement._bases(F, np.array([complex(-1, 1)]), complex)
    assert np.allclose(F.Q @ S[0] @ S[0].conj().T @ F.Q.T, np.eye(4), atol=1e-13)


def test_gain_from_the_coordinates_Q_places_the_poles():
    """Step 4 with X in the coordinates Q (U0ᵀ X = X[:r]) gives eig(A − B K) = Λ."""
    A, B, *_ = random_system(7, 14, 4, 1)
    poles = np.array([-1, -2, -3, -4, -5, -6, complex(-1, 1), complex(-1, -1),
                      complex(-2, 3), complex(-2, -3), -7, -8, -9, -10])
    pl = placement.place(A, B, poles, fallback=False, refine=0)
    assert relative_error(np.linalg.eigvals(A - B @ pl.K), poles) < 1e-10
