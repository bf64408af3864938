"""Pole placement at the conditioning floor (symfdi.observers.placement, Step 6):
the correction of the gain (Newton steps on simple poles, the invariant-subspace
correction on repeated ones) brings a spoiled gain back to within
FLOOR_FACTOR of the floor max_j κ_j ε ‖A − B K‖₂ / max(1, |λ_j|), computed here
from ``numpy.linalg.eig`` of the closed loop (not from the Placement); a
few-input problem that used to fall back to scipy's Yang–Tits is accepted at
its floor; the closed-form pair update maximises the same determinant as the
2 × 2 eigenproblem it replaces."""

from __future__ import annotations

import warnings

import numpy as np
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

import symfdi.observers.placement as placement
from symfdi._numerics import EPS, relative_error
from symfdi.observers.placement import FLOOR_FACTOR, place
from tests.strategies import random_system, seeds, stable_poles


def floor_of(A, B, K, poles):
    """The conditioning floor of the gain K, from eig of A − B K."""
    Acl = A - B @ K
    w, V = np.linalg.eig(Acl)
    cond = np.linalg.norm(np.linalg.inv(V), axis=1) * np.linalg.norm(V, axis=0)
    lam = np.array([poles[np.argmin(np.abs(np.asarray(poles) - z))] for z in w])
    return float(np.max(cond * EPS * np.linalg.norm(Acl, 2) / np.maximum(1.0, np.abs(lam))))


def spoil(monkeypatch, size, seed=0):
    """Make Steps 1–4 return K + size·(random), so that Step 6 has work to do."""
    good = placement._knv
    rng = np.random.default_rng(seed)

    def spoiled(*args, **kw):
        K, *rest = good(*args, **kw)
        return (K + size * rng.standard_normal(K.shape), *rest)

    monkeypatch.setattr(placement, "_knv", spoiled)


def at_floor(A, B, poles, pl):
    achieved = np.linalg.eigvals(A - B @ pl.K)
    err = relative_error(achieved, poles)
    assert err <= FLOOR_FACTOR * floor_of(A, B, pl.K, poles), (err, floor_of(A, B, pl.K, poles))
    assert pl.pole_error == relative_error(pl.achieved, poles)
    return err


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=seeds, n=st.integers(3, 16), size=st.sampled_from([1e-7, 1e-5, 1e-3]))
def test_correction_reaches_the_floor(seed, n, size):
    """A gain spoiled by up to 1e-3 is corrected to the floor (no fallback)."""
    import pytest
    mp = pytest.MonkeyPatch()
    try:
        rng = np.random.default_rng(seed)
        m = int(rng.integers(2, max(3, n // 2) + 1))
        A, B, *_ = random_system(seed, n, m, 1)
        poles = np.array(stable_poles(rng, n, repeated=True, max_multiplicity=min(m, 3)))
        spoil(mp, size, seed)
        pl = place(A, B, poles, fallback=False)
    finally:
        mp.undo()
    at_floor(A, B, poles, pl)
    assert pl.method == "knv0-yt"


@settings(max_examples=10, deadline=None, derandomize=True)
@given(seed=seeds, m=st.integers(2, 4))
def test_repeated_poles_up_to_multiplicity_m_are_corrected(seed, m):
    """Each pole repeated m = rank B times: the cluster correction (not the
    Newton step of a simple eigenvalue) reaches the floor from a spoiled gain."""
    import pytest
    rng = np.random.default_rng(seed)
    n = 3 * m
    A, B, *_ = random_system(seed, n, m, 1)
    poles = np.repeat(-rng.uniform(0.5, 5.0, 3), m)
    mp = pytest.MonkeyPatch()
    try:
        spoil(mp, 1e-5, seed)
        pl = place(A, B, poles, fallback=False)
    finally:
        mp.undo()
    at_floor(A, B, poles, pl)
    assert pl.refined >= 1


def test_without_correction_the_spoiled_gain_misses(monkeypatch):
    """The check above can fail: with ``refine=0`` the spoiled gain stays off."""
    A, B, *_ = random_system(9, 8, 3, 1)
    poles = np.array([-1, -2, -3, -4, complex(-1, 1), complex(-1, -1), -5, -6])
    spoil(monkeypatch, 1e-3)
    pl = place(A, B, poles, fallback=False, refine=0)
    assert pl.pole_error > 1e3 * FLOOR_FACTOR * floor_of(A, B, pl.K, poles)
    assert pl.refined == 0


def few_outputs_case():
    """n = 10, two inputs (the dual of two outputs), κ(X) ≈ 4e5: before the
    floor criterion its error (≈ 1e-8, the rounding of eig itself) exceeded the
    absolute 1e-8 and it fell back to scipy's Yang–Tits."""
    seed = 10_036
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(4, 16)), int(rng.integers(2, 5))
    assert (n, m) == (10, 2)
    A, B, *_ = random_system(seed, n, m, 1)
    return A, B, np.array(stable_poles(rng, n, repeated=True, max_multiplicity=min(m, 3)))


def test_few_outputs_case_no_fallback_and_no_worse_than_yang_tits():
    A, B, poles = few_outputs_case()
    pl = place(A, B, poles)
    assert pl.method == "knv0-yt"
    err = at_floor(A, B, poles, pl)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yt = scipy.signal.place_poles(A, B, poles, method="YT")
    K_yt = np.real(yt.gain_matrix)
    err_yt = relative_error(np.linalg.eigvals(A - B @ K_yt), poles)
    # no worse than Yang–Tits up to Yang–Tits's own rounding floor
    assert err <= max(err_yt, floor_of(A, B, K_yt, poles))
    assert pl.kappa <= 2 * np.linalg.cond(yt.X)


def test_pair_vector_maximises_the_determinant():
    """The closed-form 2 × 2 step equals the eigenvector of J (W Wᴴ) it replaces."""
    rng = np.random.default_rng(3)
    n, r = 9, 3
    S = np.linalg.qr(rng.standard_normal((n, r)) + 1j * rng.standard_normal((n, r)))[0]
    R = rng.standard_normal((2, n))
    x = placement._pair_vector(R, S.view(float), S)
    Y = np.linalg.qr(R.T)[0]
    W = Y.T @ S
    J = np.array([[0.0, 1.0], [-1.0, 0.0]]) / 2j
    ev, V = np.linalg.eig(J @ (W @ W.conj().T))
    z = V[:, np.argmax(np.abs(ev))]
    x_ref = S @ (W.conj().T @ z)
    x_ref /= np.linalg.norm(x_ref)

    def vol(v):
        return abs(np.linalg.det(Y.T @ np.stack([v.real, v.imag], 1)))

    assert np.isclose(np.linalg.norm(x), 1.0)
    assert np.isclose(vol(x), vol(x_ref), rtol=1e-10)
    assert vol(x) >= max(vol(v / np.linalg.norm(v)) for v in
                         (S @ (rng.standard_normal(r) + 1j * rng.standard_normal(r))
                          for _ in range(50)))
