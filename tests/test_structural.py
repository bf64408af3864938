"""The structural construction of the LMI kinds (symfdi.observers._structural).

The contract identities on its own output (P > 0, the decay-rate inequality with a
margin, P E = Cᵀ (C E), the canonical coordinates, the pole radius), on the DC motor,
the wheelchair and random canonical systems; the kinds' fallback to the LMI where the
construction breaks down or fails its checks; and the ``method`` option's refusals.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from symfdi.errors import SpecError
from symfdi.observers import _structural
from symfdi.observers import smo_tan_edwards as te
from symfdi.observers import smo_walcott_zak as wz
from tests.strategies import (canonical_dims, canonical_system, dc_motor_matrices, seeds,
                              wheelchair_matrices)
from tests.test_smo_edwards_spurgeon import model

MARGIN = 1e-6      # relative margin of the decay-rate inequality (λmax / ‖P‖)


def check_contract(con, A, E, C, alpha, radius=None):
    P, G, T = con.P, con.G, con.T
    n, p = A.shape[0], C.shape[0]
    k = n - p
    assert np.array_equal(P, P.T) and np.min(np.linalg.eigvalsh(P)) > 0
    A0 = A - G @ C
    H = A0.T @ P + P @ A0 + 2 * alpha * P
    assert np.max(np.linalg.eigvalsh((H + H.T) / 2)) < -MARGIN * np.linalg.norm(P, 2)
    # P E = C' F' with F = (C E)': exact up to rounding
    PE = P @ E
    assert np.linalg.norm(PE - C.T @ (C @ E), 2) <= 1e-10 * np.linalg.norm(PE, 2)
    # canonical coordinates: C T^-1 = [0 I], T E = [0; C E], P = T' diag(c P1, I) T
    assert np.allclose(C @ con.Tinv, np.hstack([np.zeros((p, k)), np.eye(p)]), atol=1e-10)
    assert np.linalg.norm((T @ E)[:k]) <= 1e-10 * np.linalg.norm(E)
    Pt = con.Tinv.T @ P @ con.Tinv
    assert np.allclose(Pt[:k, :k], con.P1, rtol=1e-8, atol=1e-8 * np.linalg.norm(Pt, 2))
    assert np.allclose(Pt[k:, k:], np.eye(p), atol=1e-8 * np.linalg.norm(Pt, 2))
    lam = np.linalg.eigvals(A0)
    assert np.max(lam.real) < -alpha
    if radius is not None:
        assert np.max(np.abs(lam)) < radius


@settings(max_examples=15, deadline=None)
@given(seeds, st.data())
def test_contract_on_random_canonical_systems(seed, data):
    n, p, q, r = data.draw(canonical_dims(max_n=6))
    A, E, C, z = canonical_system(seed, n, p, q, r)
    alpha, radius, _ = wz.region(A, z, {"speedup": 1})
    con = _structural.construct(A, E, C, alpha, radius=radius)
    check_contract(con, A, E, C, alpha, radius)
    assert con.candidates >= 1 and con.theta in _structural.THETAS


def test_contract_dc_motor_and_wheelchair():
    A, _, C, E_d, _ = dc_motor_matrices()
    alpha, radius, _ = wz.region(A, np.zeros(0), {"speedup": 10})
    check_contract(_structural.construct(A, E_d, C, alpha, radius=radius), A, E_d, C,
                   alpha, radius)
    A, B, C = wheelchair_matrices()
    for alpha in (0.5, 2.0):
        check_contract(_structural.construct(A, B, C, alpha), A, B, C, alpha)


def test_sliding_rates_stay_below_the_slowest_zero():
    A, E, C, z = canonical_system(2, 5, 3, 1, 1)          # one zero at -1.15
    zdecay = -np.max(z.real)
    for alpha in (0.1, 1.0, 0.99 * zdecay):
        b = _structural.betas(A, alpha, z)
        assert all(alpha < x < zdecay for x in b)


def test_no_radius_candidate_raises():
    A, E, C, z = canonical_system(2, 5, 3, 1, 1)
    alpha, _, _ = wz.region(A, z, {"speedup": 1})
    with pytest.raises(np.linalg.LinAlgError, match="pole radius"):
        _structural.construct(A, E, C, alpha, radius=1e-3)


def _zero_system():
    A, E, C, z = canonical_system(2, 5, 3, 1, 1)
    return A, E, C, z


def test_fallback_when_the_sliding_riccati_breaks_down(monkeypatch):
    # beta past the invariant zero: (A11 + beta I, A211) is not detectable
    monkeypatch.setattr(_structural, "BETA_FRACTIONS", (3.0,))
    A, E, C, z = _zero_system()
    for mod, opts in ((wz, {"speedup": 1}), (te, {"alpha": 0.3})):
        d = mod.design(model(A, E, C), "x", {**opts, "method": "canonical"})
        assert d.report["construction"] == "lmi" and d.report["status"] == "optimal"
        assert "broke down" in d.report["fallback"] and "solved the LMI" in d.report["fallback"]


def test_fallback_when_the_construction_fails_its_checks(monkeypatch):
    real = _structural.construct

    def bad(A, E, C, alpha, **kw):        # a gain that does not stabilize: G = 0
        con = real(A, E, C, alpha, **kw)
        return _structural.Construction(con.P, 0 * con.G, con.T, con.Tinv, con.L, con.P1,
                                        con.beta, con.nu, con.theta, con.c, con.objective,
                                        con.candidates, con.form)

    monkeypatch.setattr(_structural, "construct", bad)
    A, E, C, z = _zero_system()           # the open loop is unstable: G = 0 fails
    for mod, opts in ((wz, {"speedup": 1}), (te, {"alpha": 0.3})):
        d = mod.design(model(A, E, C), "x", {**opts, "method": "canonical"})
        assert d.report["construction"] == "lmi"
        assert "failed its checks" in d.report["fallback"]


def test_canonical_report_and_no_fallback():
    A, E, C, z = _zero_system()
    d = wz.design(model(A, E, C), "x", {"speedup": 1, "method": "canonical"})
    rep = d.report
    assert rep["construction"] == "canonical" and rep["fallback"] is None
    assert rep["solver"] is None and rep["status"] == "constructed"
    assert set(rep["canonical"]) >= {"beta", "nu", "theta", "c", "objective", "T_cond"}
    assert rep["gain_norm"] == pytest.approx(np.linalg.norm(d.matrices["G"], 2))


@pytest.mark.parametrize("mod", [wz, te])
@pytest.mark.parametrize("bad", ["fast", "LMI", 1, None])
def test_bad_method_is_refused(mod, bad):
    A, E, C, z = _zero_system()
    for call in (mod.validate, lambda pl, o: mod.design(pl, "x", o)):
        with pytest.raises(SpecError, match='must be "canonical" or "lmi"') as exc:
            call(model(A, E, C), {"method": bad})
        assert exc.value.key == "method"


def test_bad_method_exits_2(tmp_path, capsys):
    from symfdi.cli import main

    spec = tmp_path / "s.toml"
    spec.write_text('[plant]\nA = [[-1.0, 1.0], [0.0, -2.0]]\nB = [[0.0], [1.0]]\n'
                    'C = [[1.0, 0.0], [0.0, 1.0]]\nE_f = [[0.0], [1.0]]\n\n'
                    '[[observer]]\nname = "wz"\nkind = "smo-walcott-zak"\nmethod = "fast"\n')
    assert main(["check", str(spec)]) == 2
    assert "method" in capsys.readouterr().err
