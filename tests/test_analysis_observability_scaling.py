"""The balancing of the PBH tests without its iteration where it cannot gain
(symfdi.analysis.observability: _similarity_floor, _cannot_gain, _row_scale), and
symfdi._numerics.real_schur calling LAPACK directly: the same pairs, the same Schur
forms, and for badly scaled data the balancing still applied."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from symfdi._numerics import real_schur
from symfdi.analysis import observability as obs
from symfdi.analysis.observability import balance_pair, detectable, unobservable_modes
from tests.strategies import random_system

BIG = 1e150


def _reference(A, C, monkeypatch):
    """balance_pair with every certificate off (dgebal and the SVD every time)."""
    with monkeypatch.context() as m:
        m.setattr(obs, "_cannot_gain", lambda *a, **k: False)
        m.setattr(obs, "_row_scale", _row_scale_exact)
        return balance_pair(A, C)


def _row_scale_exact(A, C):
    s = np.ones(C.shape[0])
    nA = np.linalg.norm(A, 2)
    r = np.linalg.norm(C, axis=1)
    off = (r > 0) & ((r > obs.SCALE_GAIN * nA) | (r * obs.SCALE_GAIN < nA)) & (nA > 0)
    s[off] = np.exp2(np.round(np.log2(nA / r[off])))
    return s


@pytest.mark.parametrize("seed", range(6))
def test_well_scaled_pairs_skip_dgebal_and_come_back_unchanged(seed, monkeypatch):
    A, _, C, _, _ = random_system(seed, 10, 1, 3)
    ref = _reference(A, C, monkeypatch)
    monkeypatch.setattr(sla, "matrix_balance", lambda *a, **k: pytest.fail("dgebal called"))
    sc = balance_pair(A, C)
    assert sc.identity and ref.identity
    assert np.array_equal(sc.A, ref.A) and np.array_equal(sc.C, ref.C)


@pytest.mark.parametrize("case", ["state", "output", "hidden"])
def test_badly_scaled_pairs_are_still_balanced(case, monkeypatch):
    d = np.array([1.0, 1e100, 1e-100])
    A0 = np.array([[0.0, 1.0, 0.0], [-2.0, -3.0, 0.0], [0.0, 0.0, -5.0]])
    C0 = np.array([[1.0, 0.0, 0.0]])
    A, C = {"state": (A0 * d[:, None] / d[None, :], C0 / d[None, :]),
            "output": (A0, 1e150 * C0),
            "hidden": (A0 * d[:, None] / d[None, :], 1e50 * C0 / d[None, :])}[case]
    sc = balance_pair(A, C)
    ref = _reference(A, C, monkeypatch)
    assert not sc.identity
    assert np.array_equal(sc.d, ref.d) and np.array_equal(sc.s, ref.s)
    # and it decides: the hidden mode -5 is the only unobservable one (the pair as
    # given, with tolerances from its norm, is not tested)
    assert np.allclose(unobservable_modes(A, C), [-5.0], rtol=1e-12)
    assert detectable(A, C).holds


def test_the_floor_bounds_every_diagonal_similarity():
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = int(rng.integers(2, 8))
        M = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-3, 3, (n, n))
        D = 2.0 ** rng.integers(-30, 30, n)
        floor = obs._similarity_floor(M)
        assert np.abs(M / D[:, None] * D).sum(0).max() >= floor * (1 - 1e-15)
    # no overflow for huge entries (the product of two entries would)
    assert obs._similarity_floor(np.array([[0.0, BIG], [BIG, 0.0]])) == pytest.approx(BIG)


@pytest.mark.parametrize("scale", [1.0, 1e3, 1e-3, 1e-4, 1e4])
def test_row_scale_certificate_decides_as_the_svd(scale):
    rng = np.random.default_rng(1)
    A = rng.standard_normal((6, 6))
    nA = np.linalg.norm(A, 2)
    C = np.vstack([rng.standard_normal(6), rng.standard_normal(6)])
    C = C / np.linalg.norm(C, axis=1)[:, None] * nA * scale * np.array([[1.0], [0.9]])
    assert np.array_equal(obs._row_scale(A, C), _row_scale_exact(A, C))


@pytest.mark.parametrize("n", [1, 2, 5, 12, 60])
def test_real_schur_is_scipys_schur(n):
    rng = np.random.default_rng(n)
    A = rng.standard_normal((n, n)) * 10.0 ** rng.uniform(-3, 3)
    T, Z, w = real_schur(A)
    T0, Z0 = sla.schur(A, output="real")
    assert np.array_equal(T, T0) and np.array_equal(Z, Z0)
    assert np.allclose(np.sort_complex(w), np.sort_complex(np.linalg.eigvals(A)),
                       rtol=1e-8, atol=1e-8 * np.abs(A).max())
    for i in np.flatnonzero(np.diagonal(T, -1)):     # a pair: + imaginary part first
        assert w[i].imag > 0 and w[i + 1] == np.conj(w[i])
    with pytest.raises(ValueError, match="infs or NaNs"):
        real_schur(np.full((2, 2), np.nan))
