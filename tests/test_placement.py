"""MIMO pole placement (symfdi.observers.placement): the defining identity
eig(A − B K) = poles on random systems with complex pairs and repeated
poles, κ(X) against scipy's Yang–Tits, the unique single-input gain against
Ackermann's formula (python-control), the KNV/Yang–Tits test example, the
inner branches (basis fallback, scipy fallback) and every refusal."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

import symfdi.observers.placement as placement
from symfdi._numerics import relative_error
from symfdi.errors import SpecError
from symfdi.observers.placement import Placement, place
from tests.strategies import random_system, seeds, stable_poles

POLE_TOL = 1e-8     # acceptance: relative pole error of a well-conditioned placement
KAPPA_RATIO = 10.0  # acceptance: κ(X) at most this times scipy's on the same problem


def well_posed(seed: int, n: int, *, max_mult: int = 3):
    """Random (A, B, poles): m between ⌈n/3⌉ and ⌈n/3⌉ + 2 (at least 2)
    inputs, poles from ``stable_poles`` with pairs and repeats (≤ 3, ≤ m).

    Enough inputs for a well-conditioned X: over 3000 seeds the largest
    pole error was 5e-11 (κ(X) ≤ 5e4).  With fewer inputs (m ≈ n/4 and
    triple poles) about one draw in 1500 has κ(X) ≈ 1e7–1e8 for scipy's YT
    as well, and no method reaches 1e-8 there.
    """
    rng = np.random.default_rng(seed)
    lo = max(2, -(-n // 3))
    m = min(n, int(rng.integers(lo, lo + 3)))
    A, B, *_ = random_system(seed, n, m, 1)
    poles = stable_poles(rng, n, repeated=True, max_multiplicity=min(m, max_mult))
    return A, B, np.array(poles)


def check_identity(A, B, poles, pl: Placement, tol=POLE_TOL):
    """eig(A − B K) recomputed here, not taken from the Placement."""
    achieved = np.linalg.eigvals(A - B @ pl.K)
    assert relative_error(achieved, poles) <= tol
    assert relative_error(pl.achieved, achieved) <= 1e-12
    assert pl.pole_error <= tol
    assert pl.K.shape == (B.shape[1], A.shape[0])
    assert np.isrealobj(pl.K)


# -- defining identity on random systems --------------------------------------
@settings(max_examples=60, deadline=None)
@given(seed=seeds, n=st.integers(2, 30))
def test_random_systems_pole_error(seed, n):
    A, B, poles = well_posed(seed, n)
    pl = place(A, B, poles, fallback=False)
    check_identity(A, B, poles, pl)
    assert pl.method == "knv0-yt"
    assert pl.kappa >= 1.0


@settings(max_examples=12, deadline=None)
@given(seed=seeds, n=st.integers(3, 14))
def test_kappa_not_worse_than_scipy(seed, n):
    A, B, poles = well_posed(seed, n)
    pl = place(A, B, poles, fallback=False)
    check_identity(A, B, poles, pl)
    ref = scipy.signal.place_poles(A, B, poles, method="YT")
    kappa_scipy = np.linalg.cond(ref.X)
    assert pl.kappa <= KAPPA_RATIO * kappa_scipy, (pl.kappa, kappa_scipy)


@settings(max_examples=15, deadline=None)
@given(seed=seeds, n=st.integers(4, 20))
def test_repeated_pole_is_non_defective(seed, n):
    """A pole of multiplicity k ≤ rank B gets k independent eigenvectors:
    A − B K − λ I has k singular values at rounding level (a Jordan block
    would give only one)."""
    rng = np.random.default_rng(seed)
    lo = max(2, -(-n // 3))
    m = min(n, int(rng.integers(lo, lo + 3)))
    k = int(rng.integers(2, min(m, 3) + 1))
    A, B, *_ = random_system(seed, n, m, 1)
    rest = stable_poles(rng, n - k, repeated=False)
    lam = -float(rng.uniform(0.5, 3.0))
    poles = np.array([lam] * k + rest)
    pl = place(A, B, poles, fallback=False)
    check_identity(A, B, poles, pl)
    s = np.linalg.svd(A - B @ pl.K - lam * np.eye(n), compute_uv=False)
    assert np.all(s[n - k:] <= 1e-9 * max(s[0], 1.0))


def test_observer_duality():
    """Observers place on (Aᵀ, Cᵀ): L = Kᵀ gives eig(A − L C) = poles."""
    A, _, C, _, _ = random_system(3, 8, 1, 3)
    poles = [-1, -2, -3, complex(-1, 2), complex(-1, -2), -4, -5, -6]
    pl = place(A.T, C.T, poles)
    L = pl.K.T
    assert relative_error(np.linalg.eigvals(A - L @ C), poles) <= POLE_TOL


# -- independent references ---------------------------------------------------
def test_single_input_equals_ackermann():
    """With one input the gain is unique, so it must equal Ackermann's
    K = e_nᵀ 𝒞⁻¹ φ(A) (python-control ``acker``) — here on a small,
    well-conditioned system."""
    control = pytest.importorskip("control")
    A, B, *_ = random_system(11, 4, 1, 1)
    poles = [-1.0, -2.0, complex(-1.5, 1.0), complex(-1.5, -1.0)]
    pl = place(A, B, poles)
    K_ack = np.asarray(control.acker(A, B, poles))
    assert np.allclose(pl.K, K_ack, rtol=1e-9, atol=1e-9 * np.abs(K_ack).max())
    assert pl.sweeps == 0   # X is fixed by the one-dimensional subspaces
    check_identity(A, B, poles, pl)


def test_yang_tits_example_against_scipy():
    """The 4 × 4, two-input example of Kautsky, Nichols & Van Dooren (1985)
    used by Yang & Tits and by scipy's tests: κ(X) close to scipy's YT."""
    A = np.array([[1.380, -0.2077, 6.715, -5.676],
                  [-0.5814, -4.290, 0, 0.6750],
                  [1.067, 4.273, -6.654, 5.893],
                  [0.0480, 4.273, 1.343, -2.104]])
    B = np.array([[0, 5.679], [1.136, 1.136], [0, 0], [-3.146, 0]])
    poles = np.array([-0.2, -0.5, -5.0566, -8.6659])
    pl = place(A, B, poles, fallback=False)
    check_identity(A, B, poles, pl, tol=1e-12)
    ref = scipy.signal.place_poles(A, B, poles, method="YT")
    assert pl.kappa <= 1.05 * np.linalg.cond(ref.X)


def test_full_rank_input_and_complex_only():
    """m = n: every direction admissible; all poles complex."""
    rng = np.random.default_rng(5)
    A = rng.standard_normal((6, 6))
    B = rng.standard_normal((6, 6))
    poles = [complex(-1, 1), complex(-1, -1), complex(-2, 3), complex(-2, -3),
             complex(-0.5, 0.2), complex(-0.5, -0.2)]
    pl = place(A, B, poles)
    check_identity(A, B, poles, pl, tol=1e-12)
    # an orthogonal-as-possible X: u ⊥ v can be reached in each pair
    assert pl.kappa < 10


def test_rank_deficient_B_gives_minimum_norm_gain():
    """A repeated input column: the gain uses range(B) and splits evenly."""
    A, B1, *_ = random_system(7, 6, 2, 1)
    B = np.hstack([B1, B1[:, :1]])
    poles = [-1, -2, -3, -4, complex(-1, 1), complex(-1, -1)]
    pl = place(A, B, poles)
    check_identity(A, B, poles, pl)
    assert np.allclose(pl.K[0], pl.K[2], atol=1e-10 * np.abs(pl.K).max())


def test_discrete_poles():
    A, B, *_ = random_system(2, 10, 3, 1)
    rng = np.random.default_rng(2)
    poles = stable_poles(rng, 10, discrete=True, repeated=True, max_multiplicity=2)
    pl = place(A, B, poles)
    check_identity(A, B, poles, pl)


def test_empty_system():
    pl = place(np.zeros((0, 0)), np.zeros((0, 2)), [])
    assert pl.K.shape == (2, 0) and pl.pole_error == 0.0


def test_result_is_reproducible():
    A, B, poles = well_posed(123, 20)
    p1, p2 = place(A, B, poles), place(A, B, poles)
    assert np.array_equal(p1.K, p2.K)


def test_fields_backwards_compatible():
    A, B, poles = well_posed(1, 6)
    pl = place(A, B, poles)
    K, req, ach, err, kappa, method = (pl.K, pl.requested, pl.achieved, pl.pole_error,
                                       pl.kappa, pl.method)
    assert isinstance(err, float) and isinstance(kappa, float) and isinstance(method, str)
    assert req.shape == ach.shape == (6,)
    assert Placement(K, req, ach, err, kappa, method).sweeps == 0


# -- inner branches -------------------------------------------------------------
def test_basis_fallback_when_shifted_A11_is_singular():
    """A pole equal to an eigenvalue of A11 = U1ᵀ A U1 makes the triangular
    solve of Step 1 singular; the SVD basis takes over and is exact."""
    n, m = 5, 2
    rng = np.random.default_rng(4)
    A = rng.standard_normal((n, n))
    A[m:, m:] = np.triu(A[m:, m:])
    A[m:, m:][np.diag_indices(n - m)] = [-1.0, -2.0, -3.0]
    B = np.vstack([np.eye(m), np.zeros((n - m, m))])
    U, _, _ = np.linalg.svd(B)
    U1 = U[:, m:]
    lam = np.array([-2.0])
    assert np.min(np.abs(np.linalg.eigvals(U1.T @ A @ U1) - lam[0])) < 1e-12
    F = placement._frame(A, U, m)
    S = F.Q @ placement._bases(F, lam, float)[0]      # back from the coordinates Q
    assert np.allclose(S.T @ S, np.eye(m), atol=1e-12)
    assert np.linalg.norm(U1.T @ (A - lam[0] * np.eye(n)) @ S) < 1e-12
    poles = [-2.0, -1.0, -3.0, complex(-1, 1), complex(-1, -1)]
    check_identity(A, B, poles, place(A, B, poles))


def test_scipy_fallback_when_inaccurate(monkeypatch):
    """A gain that misses the poles is replaced by scipy's YT (n ≤ 40),
    and the method says so; with ``fallback=False`` the miss is reported."""
    A, B, *_ = random_system(9, 8, 3, 1)
    poles = np.array([-1, -2, -3, -4, complex(-1, 1), complex(-1, -1), -5, -6])
    good = placement._knv

    def spoiled(*args, **kw):
        K, *rest = good(*args, **kw)
        return (K + 1e-3, *rest)

    monkeypatch.setattr(placement, "_knv", spoiled)
    pl = place(A, B, poles, refine=0)      # without the correction of Step 6
    assert pl.method == "scipy-YT (fallback)"
    check_identity(A, B, poles, pl)
    bad = place(A, B, poles, fallback=False, refine=0)
    assert bad.method == "knv0-yt" and bad.pole_error > 1e-6
    assert relative_error(np.linalg.eigvals(A - B @ bad.K), poles) == pytest.approx(
        bad.pole_error, rel=1e-6)


# -- refusals -----------------------------------------------------------------
def test_refuses_non_square_A():
    with pytest.raises(SpecError, match="A must be a square matrix"):
        place(np.zeros((2, 3)), np.zeros((2, 1)), [-1, -2])


def test_refuses_B_with_wrong_rows():
    with pytest.raises(SpecError, match="B must have 2 rows"):
        place(np.eye(2), np.zeros((3, 1)), [-1, -2])


def test_refuses_non_finite_matrices():
    with pytest.raises(SpecError, match="finite numbers only"):
        place(np.array([[np.nan, 0], [0, 1]]), np.ones((2, 1)), [-1, -2])


def test_refuses_wrong_pole_count():
    with pytest.raises(SpecError, match="3 pole\\(s\\) given for a system of order 2"):
        place(np.eye(2), np.ones((2, 1)), [-1, -2, -3])


def test_refuses_non_finite_poles():
    with pytest.raises(SpecError, match="poles must be finite"):
        place(np.eye(2), np.ones((2, 1)), [-1, np.inf])


def test_refuses_missing_conjugate():
    with pytest.raises(SpecError, match="has no conjugate"):
        place(np.eye(2), np.eye(2), [complex(-1, 1), complex(-1, 2)])
    with pytest.raises(SpecError, match="has no conjugate"):
        place(np.eye(3), np.eye(3), [complex(-1, 1), complex(-1, -1), complex(-2, 1)])


def test_refuses_multiplicity_above_rank():
    A, B, *_ = random_system(0, 4, 2, 1)
    with pytest.raises(SpecError, match="repeated 3 times but rank\\(B\\) = 2"):
        place(A, B, [-1, -1, -1, -2])


def test_refuses_zero_B():
    with pytest.raises(SpecError, match="B is zero"):
        place(np.eye(2), np.zeros((2, 1)), [-1, -2])


def test_refuses_uncontrollable_pole():
    """diag(1, 2) with b = e1: the mode 2 cannot move, X would be singular."""
    with pytest.raises(SpecError, match="not controllable at some requested pole"):
        place(np.diag([1.0, 2.0]), np.array([[1.0], [0.0]]), [-1, -2])


def test_singular_eigenvector_matrix_is_an_ill_conditioned_placement():
    # an integrator chain with one input, 20 poles: X is fixed by the poles and singular
    # to working precision; the refusal carries kappa(X) for the observers to report
    n = 20
    A = np.diag(np.ones(n - 1), -1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    with pytest.raises(placement.IllConditionedPlacement) as info:
        place(A, B, -np.arange(1.0, n + 1))
    assert info.value.kappa > 1e3 / np.finfo(float).eps and info.value.key == "poles"
    assert isinstance(info.value, SpecError)    # callers that catch SpecError still do
