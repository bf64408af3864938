"""Walcott–Żak robust SMO (kind smo-walcott-zak), thesis §4.5.

P > 0, the Lyapunov inequality with its margin, P E = Cᵀ Fᵀ, the LMI region,
the DC motor with its load-torque channel E_d, refusals, and a closed-loop
simulation reconstructing the matched input.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from symfdi.errors import ConditionError, SolverError, SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import smo_walcott_zak as wz
from tests.strategies import (canonical_dims, canonical_system, dc_motor_matrices, rk4, seeds)
from tests.test_smo_edwards_spurgeon import model

# DC motor spec of design/dc_motor.toml: robust to the load torque |ML| <= 0.2 N m
MOTOR = {"E": "E_d", "bound": 0.2, "eta": 0.05, "speedup": 10, "delta": 1e-3}


def motor():
    A, B, C, E_d, E_f = dc_motor_matrices()
    return LinearModel.from_matrices(A, B, C, E_d=E_d, E_f=np.hstack([E_f, np.zeros((2, 2))]),
                                     states=["IA", "omega"], inputs=["VA"], unknown_inputs=["ML"],
                                     faults=["f_VA", "f_IA", "f_omega"], outputs=["IA", "omega"])


def check_wz(d, A, E, C):
    G, P, F, W = (d.matrices[k] for k in ("G", "P", "F", "W"))
    alpha, radius = d.scalars["alpha"], d.scalars["radius"]
    A0 = A - G @ C
    # P > 0 (symmetric), the Lyapunov inequality with a margin, the matching P E = C' F'
    assert np.linalg.norm(P - P.T, 2) <= 1e-12 * np.linalg.norm(P, 2)
    assert np.min(np.linalg.eigvalsh(P)) > 0
    H = A0.T @ P + P @ A0
    lmax = np.max(np.linalg.eigvalsh((H + H.T) / 2))
    assert lmax < 0
    assert d.report["margins"]["lyapunov_max_eig"] == pytest.approx(lmax, rel=1e-9,
                                                                           abs=1e-12)
    PE = P @ E
    assert np.linalg.norm(PE - C.T @ F.T, 2) <= 1e-6 * np.linalg.norm(PE, 2)
    assert d.report["equality_residual"] <= 1e-12
    # F C E = E' P E > 0, so v = E nu, nu = -rho F e_y/|F e_y| (docs/design-file.md)
    assert np.allclose(np.linalg.solve(P, C.T @ F.T), E, rtol=1e-9, atol=1e-12)
    assert np.min(np.linalg.eigvalsh((F @ C @ E + (F @ C @ E).T) / 2)) > 0
    # the LMI region {Re < -alpha, |lambda| < r}
    lam = np.linalg.eigvals(A0)
    assert np.max(lam.real) < -alpha and np.max(np.abs(lam)) < radius
    assert np.allclose(W @ E, np.eye(E.shape[1]), atol=1e-12)


@settings(max_examples=6, deadline=None)
@given(seeds, st.sampled_from([True, False]), st.sampled_from(wz.METHODS), st.data())
def test_identities_random_systems(seed, square, method, data):
    n, p, q, r = data.draw(canonical_dims(square=square, max_n=5))
    A, E, C, z = canonical_system(seed, n, p, q, r)
    d = wz.design(model(A, E, C), "wz", {"speedup": 1, "method": method})
    check_wz(d, A, E, C)
    assert d.report["construction"] == method and d.report["fallback"] is None
    if z.size:                   # the region contains the zeros (they stay in the sliding motion)
        assert d.scalars["alpha"] < -np.max(z.real)


@pytest.mark.parametrize("method", wz.METHODS)
def test_dc_motor_load_torque_channel(method):
    m = motor()
    d = wz.design(m, "rsmo", {**MOTOR, "method": method})
    check_wz(d, m.A, m.E_d, m.C)
    assert d.report["channel"] == "E_d" and d.report["channels"] == ["ML"]
    assert d.scalars["rho"] == pytest.approx(0.25) and d.scalars["bound"] == 0.2
    # motor poles -3.81, -219.1: alpha = 10 * 3.81, r = 2 * 10 * 219.1
    lam = np.linalg.eigvals(m.A)
    assert d.scalars["alpha"] == pytest.approx(10 * np.min(np.abs(lam)), rel=1e-12)
    assert d.scalars["radius"] == pytest.approx(20 * np.max(np.abs(lam)), rel=1e-12)
    # C = I, E_d = [0; -1/J]: F' = P E_d and W = E_d^+ = [0, -J]
    assert np.allclose(d.matrices["W"], [[0.0, -0.0192]], atol=1e-15)
    assert d.report["status"] == {"lmi": "optimal", "canonical": "constructed"}[method]


def test_dc_motor_default_channel_is_the_actuator_fault():
    d = wz.design(motor(), "rsmo", {})
    assert d.report["channel"] == "E_f" and d.report["channels"] == ["f_VA"]
    assert d.report["sensor_faults_left_out"] == ["f_IA", "f_omega"]
    check_wz(d, motor().A, motor().E_f[:, :1], motor().C)


def test_dc_motor_closed_loop_reconstructs_load_torque():
    m = motor()
    d = wz.design(m, "rsmo", MOTOR)
    A, B, C, E = m.A, m.B, m.C, m.E_d
    G, P, F, W = (d.matrices[k] for k in ("G", "P", "F", "W"))
    rho, delta = d.scalars["rho"], d.scalars["delta"]
    PiCF = np.linalg.solve(P, C.T @ F.T)

    def v(ey):
        s = F @ ey
        return -rho * PiCF @ s / (np.linalg.norm(s) + delta)

    def ML(t):
        return 0.1 if t >= 0.05 else 0.0          # the thesis's load torque, applied at 50 ms

    def f(t, s):
        x, xh = s[:2], s[2:]
        u = np.array([12.0])
        ey = C @ xh - C @ x
        return np.concatenate([A @ x + B @ u + E[:, 0] * ML(t), A @ xh + B @ u - G @ ey + v(ey)])

    x0 = np.array([1.0, 20.0])
    # stiffness of the smoothed injection: rho |E_d| |F| / delta = 0.25 * 52 / 1e-3 = 1.3e4
    ts, X = rk4(f, np.concatenate([x0, np.zeros(2)]), 0.3, 5e-5, record_every=20)
    ey = (X[:, 2:] - X[:, :2]) @ C.T
    ney = np.linalg.norm(ey, axis=1)
    ml_hat = np.array([W @ v(e) for e in ey])[:, 0]
    # decay rate >= 38.1 1/s: e(t) <= ~cond(P)^0.5 e^(-38 t) |e0|, and the boundary layer
    # |F e_y| <= delta |ML| / (rho - |ML|) = 1e-3 * 0.1 / 0.15 = 6.7e-4 (|F| = 1)
    assert np.linalg.norm(F, 2) == pytest.approx(1.0, rel=1e-12)
    late = ts >= 0.25
    assert np.all(ney[late] < 2e-3)
    pred = d.report["smoothing_sensitivity"] * 1e-3 * 0.1 / 0.15
    assert pred < 1e-3
    assert np.all(np.abs(ml_hat[late] - 0.1) < 2e-3)       # 2 % of the load torque


def test_poles_give_the_region_and_zeros_must_lie_in_it():
    A, E, C, z = canonical_system(2, 5, 3, 1, 1)          # one zero at -1.15
    d = wz.design(model(A, E, C), "wz", {"poles": [-0.5, -1.0, [-2.0, 1.0], [-2.0, -1.0]]})
    assert d.scalars["alpha"] == 0.5 and d.scalars["radius"] == pytest.approx(2 * np.sqrt(5))
    check_wz(d, A, E, C)
    with pytest.raises(SpecError, match=r"must contain the invariant zeros \[-1.15") as exc:
        wz.design(model(A, E, C), "wz", {"poles": [-2.0, -3.0]})
    assert exc.value.key == "poles"
    d = wz.design(model(A, E, C), "wz", {"speedup": 10})   # region adapted to the zero
    assert "decay rate reduced" in d.report["region_note"]
    assert d.scalars["alpha"] == pytest.approx(-z.real.max() / 2)


@pytest.mark.parametrize("options, key, match", [
    ({"poles": [-1.0], "speedup": 2}, "speedup", "not both"),
    ({"rho": 0.2, "bound": 0.2}, "rho", r"below bound \+ eta = 0.3"),
    ({"eta": 0}, "eta", "must be > 0"),
    ({"E": "E_x"}, "E", "must be"),
    ({"poles": [1.0]}, "poles", "not in the open left half plane"),
    ({"poles": []}, "poles", "at least one pole"),
    ({"speedup": -1}, "speedup", "must be > 0"),
    ({"alpha": 1}, "alpha", "unknown key"),
])
def test_option_refusals(options, key, match):
    with pytest.raises(SpecError, match=match) as exc:
        wz.design(motor(), "rsmo", options)
    assert exc.value.key == key


def test_refuses_nonminimum_phase_and_rank_deficiency():
    A, E, C, z = canonical_system(3, 5, 2, 1, 2, zeros_stable=False)
    with pytest.raises(ConditionError, match=r"invariant zeros of \(A, E_f, C\).*closed right"):
        wz.design(model(A, E, C), "wz", {})
    A, E, C, _ = canonical_system(4, 5, 2, 1, 1)
    E2 = np.hstack([E, sla.null_space(C)[:, :1]])
    with pytest.raises(ConditionError, match=r"rank\(C E_f\) = 1, rank\(E_f\) = 2"):
        wz.design(model(A, E2, C), "wz", {})


def test_solver_status_is_checked(monkeypatch):
    import cvxpy as cp

    def infeasible(self, *args, **kwargs):
        self._status = cp.INFEASIBLE

    monkeypatch.setattr(cp.Problem, "solve", infeasible)
    monkeypatch.setattr(cp.Problem, "status", property(lambda self: self._status))
    with pytest.raises(SolverError, match=r"constrained Lyapunov problem \(Walcott–Żak\) fails: "
                                          r"clarabel status 'infeasible'.*tried decay rate alpha "
                                          r"= 38.1"):
        wz.design(motor(), "rsmo", {**MOTOR, "method": "lmi"})


def test_cvxpy_is_imported_only_when_solving():
    import subprocess
    import sys

    code = ("import sys; import symfdi.observers.smo_walcott_zak, symfdi.observers.smo_tan_edwards,"
            " symfdi.observers.smo_edwards_spurgeon, symfdi.observers.smo_utkin;"
            " sys.exit('cvxpy' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


def test_recovered_matrices_are_checked(monkeypatch):
    # an 'optimal' answer whose matrices fail the strict inequality is still refused
    from symfdi.observers import _lmi

    real = _lmi.margins

    def bad(*args, **kwargs):
        out = real(*args, **kwargs)
        out["decay_lmi_max_eig"] = 1e-9
        return out

    monkeypatch.setattr(_lmi, "margins", bad)
    with pytest.raises(SolverError, match=r"returned 'optimal' but the recovered matrices fail "
                                          r"the checks: .*2 alpha P\) = 1e-09"):
        wz.design(motor(), "rsmo", MOTOR)
