"""Kalman observer (thesis §4.3.2): steady-state gains against scipy and
python-control, the time-varying filter against the DARE, refusals."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st

from symfdi._numerics import relative_error
from symfdi.errors import ConditionError, SolverError, SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import kalman
from symfdi.observers.kalman import KalmanFilter
from tests.strategies import random_system, seeds, unobservable_system
from tests.test_luenberger import dc_motor

control = pytest.importorskip("control")

TOL = 1e-8   # acceptance: exported P equals scipy's Riccati solution, relative


def rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


def random_covariances(rng, g, p):
    Mq = rng.standard_normal((g, g))
    Q = Mq @ Mq.T / g + 0.1 * np.eye(g)
    Mr = rng.standard_normal((p, p))
    R = Mr @ Mr.T / p + 0.5 * np.eye(p)
    return Q, R


# -- steady state, random systems ------------------------------------------------
@settings(max_examples=10, deadline=None)
@given(seed=seeds, n=st.integers(1, 30), p=st.integers(1, 3), g=st.integers(1, 3),
       discrete=st.booleans())
def test_random_matches_scipy_riccati(seed, n, p, g, discrete):
    # noise and output ranks grow with n: a rank-one G and C at n = 20 give a
    # Riccati equation that scipy solves only to ~1e-6 (refused as SolverError)
    p, g = min(n, p + n // 4), min(n, g + n // 3)
    rng = np.random.default_rng(seed)
    A, _, C, _, _ = random_system(seed, n, 1, p)
    if discrete:
        A = A / max(1.0, np.max(np.abs(np.linalg.eigvals(A)))) * 1.2  # some unstable modes
    G = rng.standard_normal((n, g))
    Q, R = random_covariances(rng, g, p)
    kw = {"time": "discrete", "sample_time": 0.1} if discrete else {}
    pl = LinearModel.from_matrices(A, np.ones((n, 1)), C, **kw)
    d = kalman.design(pl, "ko", {"Q": Q.tolist(), "R": R.tolist(), "G": G.tolist()})
    W = G @ Q @ G.T
    if discrete:
        P = sla.solve_discrete_are(A.T, C.T, W, R)
        K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
        assert rel(d.matrices["K"], K) < TOL
        assert rel(d.matrices["L"], A @ K) < TOL
    else:
        P = sla.solve_continuous_are(A.T, C.T, W, R)
        assert rel(d.matrices["L"], P @ C.T @ np.linalg.inv(R)) < TOL
    assert rel(d.matrices["P"], P) < TOL
    assert set(d.matrices) == ({"L", "P", "Q", "R", "G", "K"} if discrete
                               else {"L", "P", "Q", "R", "G"})
    assert d.report["riccati_residual"] < 1e-9
    assert relative_error(d.observer_poles,
                          np.linalg.eigvals(A - d.matrices["L"] @ C)) < 1e-10


@settings(max_examples=6, deadline=None)
@given(seed=seeds, n=st.integers(1, 10), p=st.integers(1, 3))
def test_matches_python_control_lqe_and_dlqe(seed, n, p):
    rng = np.random.default_rng(seed)
    A, _, C, _, _ = random_system(seed, n, 1, p)
    Q, R = random_covariances(rng, n, p)
    pl = LinearModel.from_matrices(A, np.ones((n, 1)), C)
    d = kalman.design(pl, "ko", {"Q": Q.tolist(), "R": R.tolist()})
    L, P, _ = control.lqe(A, np.eye(n), C, Q, R)
    # Two backward-stable solvers agree to about cond * eps (forward error bound);
    # 100 * eps * cond allows for the gain's extra solve, 1e-7 on well-conditioned draws.
    tol = max(1e-7, 100 * np.finfo(float).eps * d.report["riccati_condition"])
    assert rel(d.matrices["L"], L) < tol and rel(d.matrices["P"], P) < tol
    # discrete: python-control's dlqe returns the predictor gain A K
    Ad = sla.expm(A * 0.1)
    pd = LinearModel.from_matrices(Ad, np.ones((n, 1)), C, time="discrete", sample_time=0.1)
    d = kalman.design(pd, "ko", {"Q": Q.tolist(), "R": R.tolist()})
    L, P, _ = control.dlqe(Ad, np.eye(n), C, Q, R)
    tol = max(1e-7, 100 * np.finfo(float).eps * d.report["riccati_condition"])
    assert rel(d.matrices["L"], L) < tol and rel(d.matrices["P"], P) < tol


def test_g_omitted_is_identity_and_not_exported():
    pl = dc_motor()
    d = kalman.design(pl, "ko", {"Q": [1.0, 2.0], "R": 0.5})
    assert "G" not in d.matrices
    assert np.array_equal(d.matrices["Q"], np.diag([1.0, 2.0]))
    assert np.array_equal(d.matrices["R"], 0.5 * np.eye(2))


# -- DC motor ---------------------------------------------------------------------
def test_dc_motor_continuous_and_discrete():
    pl = dc_motor()
    Q = np.diag([1e-2, 1e2])
    R = np.diag([1e-4, 1e-2])
    d = kalman.design(pl, "ko", {"Q": Q.tolist(), "R": R.tolist()})
    P = sla.solve_continuous_are(pl.A.T, pl.C.T, Q, R)
    assert rel(d.matrices["P"], P) < TOL
    assert np.all(np.real(d.observer_poles) < 0)
    assert [c.name for c in d.conditions] == [
        "R > 0", "Q ≥ 0", "(A, C) detectable",
        "(A, G Q^½) has no uncontrollable mode on the imaginary axis"]
    pd = pl.discretize(1e-3)
    d = kalman.design(pd, "ko", {"Q": (Q * 1e-3).tolist(), "R": R.tolist(), "time": "discrete"})
    P = sla.solve_discrete_are(pd.A.T, pd.C.T, Q * 1e-3, R)
    assert rel(d.matrices["P"], P) < TOL
    assert np.all(np.abs(d.observer_poles) < 1)
    assert d.conditions[-1].name.endswith("on the unit circle")


# -- time-varying filter ------------------------------------------------------------
def test_filter_covariance_converges_to_dare():
    pd = dc_motor().discretize(1e-3)
    Q, R = np.diag([1e-3, 1e-1]), np.diag([1e-4, 1e-2])
    d = kalman.design(pd, "ko", {"Q": Q.tolist(), "R": R.tolist()})
    f = KalmanFilter.from_matrices(pd.A, pd.B, pd.C, Q=Q, R=R, P0=100 * np.eye(2))
    for _ in range(400):
        f = f.step([0.0], [0.0, 0.0])
    assert f.stage == "prior" and f.k == 400
    assert rel(f.P, d.matrices["P"]) < 1e-10          # a-priori P → DARE solution
    assert rel(f.K, d.matrices["K"]) < 1e-9           # gain → steady-state K


def test_filter_one_step_by_hand_and_immutable():
    A = np.array([[1.0, 0.1], [0.0, 0.9]])
    B = np.array([[0.0], [0.1]])
    C = np.array([[1.0, 0.0]])
    Q, R = 0.01 * np.eye(2), np.array([[0.04]])
    f0 = KalmanFilter.from_matrices(A, B, C, Q=Q, R=R, x0=[1.0, 0.0], P0=np.eye(2))
    f1 = f0.correct([1.5])
    # Eqs 4.27–4.31 by hand
    S = 1.0 + 0.04
    K = np.array([[1.0 / S], [0.0]])
    assert np.allclose(f1.innovation, [0.5]) and np.allclose(f1.S, [[S]])
    assert np.allclose(f1.K, K)
    assert np.allclose(f1.x, [1.0 + 0.5 / S, 0.0])
    assert np.allclose(f1.P, (np.eye(2) - K @ C) @ np.eye(2))
    f2 = f1.predict([2.0])
    assert np.allclose(f2.x, A @ f1.x + B @ [2.0])
    assert np.allclose(f2.P, A @ f1.P @ A.T + Q)
    # the original is unchanged (immutable style)
    assert np.array_equal(f0.x, [1.0, 0.0]) and f0.stage == "prior"
    with pytest.raises(ValueError):
        f2.x[0] = 0.0


def test_filter_from_design_starts_in_steady_state():
    pd = dc_motor().discretize(1e-3)
    d = kalman.design(pd, "ko", {"Q": [1e-3, 1e-1], "R": [1e-4, 1e-2]})
    f = KalmanFilter.from_design(d).step([1.0], [0.0, 0.0])
    assert rel(f.P, d.matrices["P"]) < 1e-12
    with pytest.raises(SpecError, match="needs a discrete 'kalman' design"):
        KalmanFilter.from_design(kalman.design(dc_motor(), "ko", {}))


def test_filter_shape_errors():
    with pytest.raises(SpecError, match=r"Q: must have shape \(2, 2\)"):
        KalmanFilter.from_matrices(np.eye(2), np.ones((2, 1)), np.eye(2), Q=np.eye(3), R=np.eye(2))
    with pytest.raises(SpecError, match=r"R: must have shape \(2, 2\)"):
        KalmanFilter.from_matrices(np.eye(2), np.ones((2, 1)), np.eye(2), Q=np.eye(2), R=np.eye(1))


# -- refusals -------------------------------------------------------------------
def test_r_not_positive_definite():
    with pytest.raises(ConditionError, match=r"R > 0 fails: eigenvalues of R: \[0, 1\]; "
                                             r"smallest 0 is not > 0"):
        kalman.design(dc_motor(), "ko", {"R": [[1.0, 0.0], [0.0, 0.0]]})


def test_q_not_positive_semidefinite():
    with pytest.raises(ConditionError, match=r"Q ≥ 0 fails: eigenvalues of Q: \[-1, 1\]"):
        kalman.design(dc_motor(), "ko", {"Q": [1.0, -1.0]})


def test_undetectable():
    A, C, _ = unobservable_system(6, 3, [0.75, -2.0], 1)
    pl = LinearModel.from_matrices(A, np.ones((5, 1)), C)
    with pytest.raises(ConditionError, match=r"\(A, C\) detectable fails: unobservable "
                                             r"mode\(s\) \[0.75\] not stable"):
        kalman.design(pl, "ko", {})


def test_uncontrollable_mode_on_imaginary_axis():
    # an undamped oscillator that the noise does not drive
    A = np.array([[0.0, 1.0, 0.0], [-4.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    pl = LinearModel.from_matrices(A, np.ones((3, 1)), [[1.0, 0.0, 1.0]])
    G = [[0.0], [0.0], [1.0]]
    with pytest.raises(ConditionError, match=r"\(A, G Q\^½\) has no uncontrollable mode on the "
                                             r"imaginary axis fails: uncontrollable mode\(s\) "
                                             r"\[0-2j, 0\+2j\] on the imaginary axis"):
        kalman.design(pl, "ko", {"G": G, "Q": 1.0})
    conds = kalman.conditions(pl, {"G": G, "Q": 1.0})
    assert [c.holds for c in conds] == [True, True, True, False]


def test_uncontrollable_mode_on_unit_circle():
    A = np.diag([1.0, 0.5])
    pl = LinearModel.from_matrices(A, np.ones((2, 1)), [[1.0, 1.0]], time="discrete",
                                   sample_time=0.1)
    with pytest.raises(ConditionError, match=r"on the unit circle fails: uncontrollable "
                                             r"mode\(s\) \[1\] on the unit circle"):
        kalman.design(pl, "ko", {"G": [[0.0], [1.0]], "Q": 1.0})


def test_zero_q_refused_for_marginal_mode():
    # Q = 0 makes every mode uncontrollable from the noise: an integrator fails
    pl = LinearModel.from_matrices([[0.0, 0.0], [0.0, -1.0]], np.ones((2, 1)), np.eye(2))
    with pytest.raises(ConditionError, match="uncontrollable mode"):
        kalman.design(pl, "ko", {"Q": 0.0})


def test_asymmetric_q_refused():
    with pytest.raises(SpecError, match=r"Q: must be symmetric \(a covariance\)"):
        kalman.design(dc_motor(), "ko", {"Q": [[1.0, 0.5], [0.0, 1.0]]})


def test_wrong_shapes_refused():
    with pytest.raises(SpecError, match=r"R: must have shape 2x2, got 3x3"):
        kalman.conditions(dc_motor(), {"R": np.eye(3).tolist()})
    with pytest.raises(SpecError, match=r"Q: must have shape 1x1, got 2x2"):
        kalman.conditions(dc_motor(), {"G": [[1.0], [0.0]], "Q": np.eye(2).tolist()})
    with pytest.raises(SpecError, match=r"G: must have shape 2x"):
        kalman.conditions(dc_motor(), {"G": [[1.0, 0.0, 0.0]]})


def test_unknown_key_refused():
    with pytest.raises(SpecError, match=r"unknown key\(s\) poles for kind 'kalman'"):
        kalman.design(dc_motor(), "ko", {"poles": [-1, -2]})


def _fail(*args, **kw):
    raise np.linalg.LinAlgError("failed to find a finite solution")


def test_solver_failure_is_solver_error(monkeypatch):
    monkeypatch.setattr(kalman, "_slicot", _fail)
    monkeypatch.setattr(kalman.sla, "solve_continuous_are", _fail)
    with pytest.raises(SolverError, match=r"stabilizing Riccati solution fails: "
                                          r"slycot.sb02md failed: failed to find a finite "
                                          r"solution; scipy.linalg.solve_continuous_are failed"):
        kalman.design(dc_motor(), "ko", {})


def test_non_stabilizing_solution_is_solver_error(monkeypatch):
    zero = lambda *a, **k: np.zeros((2, 2))    # noqa: E731
    monkeypatch.setattr(kalman, "_slicot", zero)
    monkeypatch.setattr(kalman.sla, "solve_continuous_are", zero)
    # (from P = 0 the Newton step gives the Lyapunov solution of the stable A: still refused)
    with pytest.raises(SolverError, match=r"slycot.sb02md( \+ 1 Newton step)? returned P with "
                                          r"relative residual 0.00699, smallest eigenvalue .*; "
                                          r"scipy.linalg.solve_continuous_are.* returned P"):
        kalman.design(dc_motor(), "ko", {})


# -- the solvers: SLICOT first, a Newton step, scipy as the fall-back ------------
def test_report_names_slicot_and_residual_at_rounding_level():
    pl = dc_motor()
    d = kalman.design(pl, "ko", {"Q": [1e-2, 1e2], "R": [1e-4, 1e-2]})
    assert d.report["solver"].startswith("slycot.sb02md")
    assert d.report["riccati_residual"] < 1e-14
    d = kalman.design(pl.discretize(1e-3), "ko", {"Q": [1e-5, 1e-1], "R": [1e-4, 1e-2]})
    assert d.report["solver"].startswith("slycot.sb02od")
    assert d.report["riccati_residual"] < 1e-14


@pytest.mark.parametrize("discrete", [False, True])
def test_newton_step_repairs_an_inaccurate_solution(monkeypatch, discrete):
    pl = dc_motor()
    if discrete:
        pl = pl.discretize(1e-2)
    exact = kalman._scipy(pl.A, pl.C, np.eye(2), np.eye(2), discrete)
    off = exact * (1 + 1e-6 * np.array([[1.0, -2.0], [-2.0, 3.0]]))
    monkeypatch.setattr(kalman, "_slicot", lambda *a: off)
    d = kalman.design(pl, "ko", {})
    res_off = kalman._equation(pl.A, pl.C, np.eye(2), np.eye(2), off, discrete)[3]
    assert res_off > 1e-8                                # the stub is visibly wrong ...
    assert d.report["solver"].endswith(" + 1 Newton step")
    assert d.report["riccati_residual"] < 1e-12          # ... Newton converges quadratically
    assert rel(d.matrices["P"], exact) < 1e-11


def test_scipy_takes_over_when_slicot_is_not_stabilizing(monkeypatch):
    monkeypatch.setattr(kalman, "_slicot", lambda *a: -np.eye(2))
    d = kalman.design(dc_motor(), "ko", {})
    assert d.report["solver"].startswith("scipy.linalg.solve_continuous_are")
    P = sla.solve_continuous_are(dc_motor().A.T, dc_motor().C.T, np.eye(2), np.eye(2))
    assert rel(d.matrices["P"], P) < TOL


@settings(max_examples=10, deadline=None)
@given(seed=seeds, n=st.integers(1, 12), discrete=st.booleans())
def test_lyapunov_on_schur_form_matches_scipy(seed, n, discrete):
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((n, n))
    w = np.linalg.eigvals(M)
    Ac = M / (1.1 * np.max(np.abs(w))) if discrete else M - (np.max(w.real) + 0.5) * np.eye(n)
    F = rng.standard_normal((n, n))
    F = F + F.T
    T, U, _ = kalman.real_schur(Ac)
    X = kalman._lyapunov_schur(T, U, F, discrete)
    ref = sla.solve_discrete_lyapunov(Ac, -F) if discrete else \
        sla.solve_continuous_lyapunov(Ac, F)
    assert rel(X, ref) < 1e-9


@pytest.mark.parametrize("Q", [np.diag([4.0, 0.0, 2.0]),
                               np.array([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 1.0]])])
def test_sqrt_psd_squares_back(Q):
    S = kalman._sqrt_psd(Q)
    assert np.allclose(S, S.T, atol=1e-15) and np.allclose(S @ S, Q, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(S) >= -1e-15)
