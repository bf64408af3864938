"""The simulation engine against independent references.

References: scipy.signal.lsim / dlsim (ZOH simulation of the joint plant +
observer system), hand-written recursions of the discrete Kalman predictor
(thesis Eqs 4.25–4.30) and of the Chen–Patton UIO, the defining properties of
the observers (a UIO's residual does not see the unknown input; a Luenberger
residual is C e^{(A − L C) t} e0), RK4 on the symbolic plant against the exact
ZOH of its (exact) linear model, and numpy against JAX.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ss

from symfdi.errors import SpecError
from symfdi.models.linear import LinearModel
from symfdi.models.plants import builtin
from symfdi.simulation import parse_scenario, simulate
from symfdi.simulation.engine import Engine, Exogenous
from symfdi.simulation.forms import observer_form
from symfdi.simulation.run import exogenous, prepare
from tests import test_fdi_reference as ref

TS = 1e-3


@pytest.fixture(scope="module")
def motor():
    sym = builtin("dc_motor")
    lm = sym.linearize()
    return sym, lm, lm.discretize(TS)


def _exo(K, plant, u=None, d=None, f=None, f_y=None, v=None, w=None, f_in=None):
    z = lambda c: np.zeros((K, c))
    return Exogenous(u if u is not None else z(plant.m), d if d is not None else
                     z(plant.E_d.shape[1]), f_in if f_in is not None else z(plant.m),
                     f if f is not None else z(plant.E_f.shape[1]),
                     f_y if f_y is not None else z(plant.p), v if v is not None else z(plant.p),
                     w if w is not None else z(plant.n))


def _random_plant(seed, n=3, m=1, p=2, nd=1):
    A, B, C, E_d, _ = ref_random(seed, n, m, p, nd)
    return LinearModel.from_matrices(A, B, C, E_d=E_d)


def ref_random(seed, n, m, p, nd):
    from tests.strategies import random_system
    return random_system(seed, n, m, p, stable_shift=0.5, nd=nd)


# -- plant and linear observers, exact ZOH ---------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_luenberger_matches_lsim_of_joint_system(seed):
    """Plant + continuous Luenberger observer driven by the continuous y(t): the
    engine's exact ZOH equals scipy.signal.lsim (ZOH inputs) of the joint system."""
    plant = _random_plant(seed)
    A, B, C = plant.A, plant.B, plant.C
    poles = [-3.0, -4.0, -5.0]
    lo = ref.luenberger(plant, poles)
    L = np.asarray(lo.matrices["L"])
    K = 200
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.standard_normal((K // 20, 1)), 20, axis=0)
    d = np.repeat(rng.standard_normal((K // 25, 1)), 25, axis=0)
    eng = Engine(plant, [observer_form(lo)], 0.01)
    x0 = rng.standard_normal(3)
    tr = eng.run(x0, {"lo": np.zeros(3)}, _exo(K, plant, u=u, d=d))
    # joint [x; x̂]: x' = A x + B u + E_d d, x̂' = (A − L C) x̂ + B u + L C x
    AJ = np.block([[A, np.zeros((3, 3))], [L @ C, A - L @ C]])
    BJ = np.block([[B, plant.E_d], [B, np.zeros((3, 1))]])
    sys = ss.StateSpace(AJ, BJ, np.eye(6), np.zeros((6, 2)))
    t = np.arange(K) * 0.01
    _, yj, _ = ss.lsim(sys, np.hstack([u, d]), t, X0=np.concatenate([x0, np.zeros(3)]),
                       interp=False)
    np.testing.assert_allclose(tr.x, yj[:, :3], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tr.observers["lo"]["xhat"], yj[:, 3:], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(tr.observers["lo"]["r"], (yj[:, :3] - yj[:, 3:]) @ C.T,
                               rtol=1e-9, atol=1e-9)


def test_residual_of_initial_error_is_C_expm(motor):
    """r(t_k) = C e^{(A − L C) t_k} (x0 − x̂0) for any input (error dynamics, thesis Eq 4.19)."""
    _, lm, _ = motor
    lo = ref.luenberger(lm, 10 * np.linalg.eigvals(lm.A))
    L = np.asarray(lo.matrices["L"])
    eng = Engine(lm, [observer_form(lo)], TS)
    K = 300
    u = np.full((K, 1), 12.0)
    ex = _exo(K, lm, u=u, d=np.full((K, 1), 0.1))
    x0 = np.array([0.2, 30.0])
    e0 = np.array([0.05, -1.0])
    tr = eng.run(x0, {"lo": x0 - e0}, ex)
    A0 = lm.A - L @ lm.C
    want = np.array([lm.C @ sla.expm(A0 * k * TS) @ e0 for k in range(K)])
    np.testing.assert_allclose(tr.observers["lo"]["r"], want, atol=1e-10)


def test_plant_state_is_the_zoh_recursion(motor):
    _, lm, dm = motor
    K = 100
    rng = np.random.default_rng(3)
    u = rng.uniform(0, 12, (K, 1))
    d = rng.uniform(0, 0.2, (K, 1))
    eng = Engine(lm, [], TS)
    x0 = np.array([0.1, 3.0])
    tr = eng.run(x0, {}, _exo(K, lm, u=u, d=d))
    x = x0 - np.array([lm.operating_point[s] for s in lm.states])
    uop, dop = lm.operating_point["VA"], lm.operating_point["ML"]
    for k in range(K):
        np.testing.assert_allclose(tr.x[k] - [lm.operating_point[s] for s in lm.states], x,
                                   atol=1e-9)
        x = dm.A @ x + dm.B @ (u[k] - uop) + dm.E_d @ (d[k] - dop)


def test_discrete_kalman_is_the_predictor_recursion(motor):
    """The discrete Kalman predictor (thesis Eqs 4.25–4.30, steady gain) by hand."""
    _, lm, dm = motor
    ko = ref.kalman_discrete(dm, np.diag([1e-4, 1e-2]), np.diag([1e-4, 1e-2]))
    K_ = np.asarray(ko.matrices["K"])
    K = 150
    rng = np.random.default_rng(4)
    v = rng.standard_normal((K, 2)) * [0.01, 0.1]
    u = np.full((K, 1), 12.0)
    eng = Engine(lm, [observer_form(ko)], TS)
    x0 = np.array([lm.operating_point["IA"], lm.operating_point["omega"]])
    ex = _exo(K, lm, u=u, d=np.full((K, 1), 0.1), v=v)
    tr = eng.run(x0, {"ko": x0}, ex)
    op = x0
    xp = np.zeros(2)                       # a-priori estimate (deviation)
    for k in range(K):
        y = tr.y[k] - op                    # measured deviation (C = I, equilibrium start)
        innov = y - dm.C @ xp               # Eq 4.27
        np.testing.assert_allclose(tr.observers["ko"]["r"][k], innov, atol=1e-10)
        xf = xp + K_ @ innov                # Eq 4.30
        xp = dm.A @ xf                      # Eq 4.25 (u at the operating point)


def test_kalman_filter_class_agrees(motor):
    """symfdi.observers.kalman.KalmanFilter (predict/correct) converges to the same
    innovations as the steady-state predictor the engine runs."""
    kalman = pytest.importorskip("symfdi.observers.kalman")
    spec = ref.fake_spec(motor[1], None, ["ko"], motor[2])
    ko = kalman.design(motor[2], "ko", {"Q": [1.7e-4, 6.8e-6], "R": [1e-4, 1e-2]})
    K = 400
    v = np.random.default_rng(5).standard_normal((K, 2)) * [0.01, 0.1]
    eng = Engine(motor[1], [observer_form(ko)], TS)
    x0 = np.array([motor[1].operating_point[s] for s in motor[1].states])
    tr = eng.run(x0, {"ko": x0}, _exo(K, motor[1], u=np.full((K, 1), 12.0),
                                       d=np.full((K, 1), 0.1), v=v))
    kf = kalman.KalmanFilter.from_design(ko, x0=np.zeros(2), P0=np.asarray(ko.matrices["P"]))
    for k in range(K):
        kf = kf.correct(tr.y[k] - x0, np.zeros(1))
        np.testing.assert_allclose(kf.innovation, tr.observers["ko"]["r"][k], atol=1e-9)
        kf = kf.predict(np.zeros(1))
    assert spec.plant is motor[1]


def test_uio_residual_ignores_the_unknown_input(motor):
    """Chen & Patton: e' = F e whatever d is, so r = 0 under any load torque ML(t)."""
    _, lm, _ = motor
    uio = ref.uio(lm, 10 * np.linalg.eigvals(lm.A))
    lo = ref.luenberger(lm, 10 * np.linalg.eigvals(lm.A))
    K = 400
    t = np.arange(K) * TS
    d = (0.1 + 0.3 * np.sin(2 * np.pi * 5 * t) + 0.2 * (t > 0.1))[:, None]
    eng = Engine(lm, [observer_form(uio), observer_form(lo)], TS)
    tr = eng.run(np.zeros(2), {"uio": np.zeros(2), "lo": np.zeros(2)},
                 _exo(K, lm, u=np.full((K, 1), 12.0), d=d))
    assert np.max(np.abs(tr.observers["uio"]["r"])) < 1e-9
    assert np.max(np.abs(tr.observers["lo"]["r"])) > 1e-3      # the Luenberger residual does
    # and the UIO's state estimate converges to the state despite d
    np.testing.assert_allclose(tr.observers["uio"]["xhat"][-1], tr.x[-1], atol=1e-8)


def test_nonlinear_rk4_matches_exact_zoh_for_the_linear_motor(motor):
    """The motor's equations are linear: RK4 on them equals the exact ZOH of its model."""
    sym, lm, _ = motor
    lo = ref.luenberger(lm, 10 * np.linalg.eigvals(lm.A))
    raw = {"samples": 200, "initial_state": {"IA": 0.0, "omega": 0.0},
           "inputs": {"VA": {"type": "step", "final": 12.0}}, "unknown_inputs": {"ML": 0.1},
           "faults": [{"channel": "f_VA", "size": 1.0, "start_sample": 50}],
           "threshold": {"value": 1.0}}
    spec = ref.fake_spec(lm, sym, ["lo"], None)
    out = {}
    for model in ("linear", "nonlinear"):
        sc = parse_scenario(dict(raw, model=model, sample_time=TS), spec)
        st = prepare(sc, [lo])
        out[model] = st.engine.run(st.x0, st.xhat0, st.base, backend="numpy")
    assert out["nonlinear"].x.shape == (200, 2)
    np.testing.assert_allclose(out["nonlinear"].x, out["linear"].x, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(out["nonlinear"].observers["lo"]["r"],
                               out["linear"].observers["lo"]["r"], atol=1e-6)


def test_numpy_and_jax_backends_agree(motor):
    sym, lm, dm = motor
    pl = 10 * np.linalg.eigvals(lm.A)
    des = [ref.luenberger(lm, pl), ref.kalman_discrete(dm, np.eye(2) * 1e-4, np.eye(2) * 1e-4),
           ref.uio(lm, pl), ref.utkin(lm, np.diag([300.0, 30.0]))]
    raw = {"samples": 120, "sample_time": TS, "model": "linear", "substeps": 10,
           "initial_state": {"IA": 0.0, "omega": 0.0},
           "inputs": {"VA": {"type": "step", "final": 12.0}},
           "unknown_inputs": {"ML": {"type": "noise", "mean": 0.1, "std": 0.05, "seed": 3}},
           "noise": {"measurement": [0.01, 0.1], "process": [0.01, 0.0], "seed": 7},
           "faults": [{"channel": "f_VA", "size": 0.5, "start_sample": 60}],
           "threshold": {"value": 1.0}}
    sc = parse_scenario(raw, ref.fake_spec(lm, sym, [d.name for d in des], dm))
    st = prepare(sc, des)
    a = st.engine.run(st.x0, st.xhat0, st.base, backend="numpy")
    b = st.engine.run(st.x0, st.xhat0, st.base, backend="jax")
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    for nm in a.observers:
        for key in a.observers[nm]:
            np.testing.assert_allclose(a.observers[nm][key], b.observers[nm][key], atol=1e-8,
                                       err_msg=f"{nm}.{key}")


# -- sliding-mode observers -----------------------------------------------------
def test_utkin_slides_and_reconstructs_the_actuator_fault(motor):
    """p = n: in sliding ν_eq = −C E_f f, so f̂ = W ν_eq with W = −(C E_f)⁺ → f."""
    sym, lm, _ = motor
    smo = ref.utkin(lm, np.diag([300.0, 30.0]))
    CE = lm.C @ lm.E_f[:, :1]
    W = -np.linalg.pinv(CE)
    from symfdi.observers.base import make_design
    smo = make_design("smo", "smo-utkin", lm, {**smo.matrices, "W": W})
    raw = {"duration": 0.5, "sample_time": TS, "model": "linear",
           "initial_state": {"IA": 0.0, "omega": 0.0},
           "inputs": {"VA": {"type": "step", "final": 12.0}}, "unknown_inputs": {"ML": 0.1},
           "faults": [{"channel": "f_VA", "size": 1.0, "start_sample": 100}],
           "observer": {"smo": {"signal": "fault", "filter": 0.01}}, "threshold": {"value": 0.5}}
    res = simulate(parse_scenario(raw, ref.fake_spec(lm, sym, ["smo"], None)), [smo])
    tr = res.trace.observers["smo"]
    h = TS / res.setup.engine.substeps
    # sliding: |e_y| stays within the chattering band M h (2 steps of margin)
    assert np.max(np.abs(tr["r"][:, 0])) < 2 * 300 * h + 1e-9
    assert np.max(np.abs(tr["r"][:, 1])) < 2 * 30 * h + 1e-9
    # the sample average of sgn has a resolution 2 M_11 |W_11| / N; the 10 ms low-pass
    # filter of the equivalent injection removes it
    fhat = tr["fhat"][:, 0]
    assert np.max(np.abs(fhat[150:] - 1.0)) < 0.02
    assert np.max(np.abs(fhat[5:100])) < 0.02
    ev = res.evaluations["smo"]
    # the filtered estimate crosses half the fault after τ ln 2 = 6.9 ms (+1 sample of
    # causality, +1 of the filter's discretization)
    assert ev.detection_sample is not None and not ev.false_alarm
    assert ev.delay_samples <= int(np.ceil(0.01 * np.log(2) / TS)) + 2


def test_walcott_zak_boundary_layer_substeps_and_equivalent_injection(motor):
    """A Walcott–Żak SMO for the full-state-measured motor (E = E_d): the boundary layer
    sets the internal step (h Lip ≤ 1/2), and ν_eq reconstructs a load-torque step."""
    sym, lm, _ = motor
    E = np.asarray(lm.E_d)
    wz = ref.walcott_zak_full_state(lm, 10 * np.linalg.eigvals(lm.A), E, rho=1.0,
                                    delta=5e-3)
    fm = observer_form(wz)
    assert np.isfinite(fm.injection.lipschitz)
    raw = {"duration": 0.4, "sample_time": TS, "model": "linear",
           "unknown_inputs": {"ML": {"type": "step", "initial": 0.1, "final": 0.4,
                                     "time": 0.1}},
           "threshold": {"value": 1.0}}
    spec = ref.fake_spec(lm, sym, ["rsmo"], None)
    res = simulate(parse_scenario(raw, spec), [wz])
    N = res.setup.engine.substeps
    assert (TS / N) * fm.injection.lipschitz <= 0.5 + 1e-12
    v = res.trace.observers["rsmo"]["v"]
    # v = E ν with ν → ξ = ML − 0.1 (the matched unknown input relative to the model):
    # W = (EᵀE)⁻¹Eᵀ recovers it
    xi = v @ np.linalg.pinv(E).T
    assert np.max(np.abs(xi[50:100, 0])) < 2e-3
    np.testing.assert_allclose(xi[250:, 0], 0.3, atol=0.01)


def test_discrete_plant_with_discrete_observers(motor):
    _, lm, dm = motor
    dplant = LinearModel.from_matrices(dm.A, dm.B, dm.C, E_d=dm.E_d, states=dm.states,
                                       inputs=dm.inputs, unknown_inputs=dm.unknown_inputs,
                                       outputs=dm.outputs, time="discrete", sample_time=TS)
    lo = ref.luenberger(dplant, [0.5, 0.6])
    K = 50
    eng = Engine(dplant, [observer_form(lo)], TS)
    u = np.full((K, 1), 1.0)
    tr = eng.run(np.array([0.1, 2.0]), {"lo": np.zeros(2)}, _exo(K, dplant, u=u))
    _, y, x = ss.dlsim((dplant.A, dplant.B, np.eye(2), np.zeros((2, 1)), TS), u,
                       x0=[0.1, 2.0])
    np.testing.assert_allclose(tr.x, x, atol=1e-12)
    L = np.asarray(lo.matrices["L"])
    e = np.array([0.1, 2.0])
    for k in range(K):
        np.testing.assert_allclose(tr.observers["lo"]["r"][k], dplant.C @ e, atol=1e-12)
        e = (dplant.A - L @ dplant.C) @ e


def test_discrete_observer_needs_matching_sample_time(motor):
    _, lm, _ = motor
    d2 = lm.discretize(2e-3)
    ko = ref.kalman_discrete(d2, np.eye(2), np.eye(2))
    with pytest.raises(SpecError, match="discrete with sample time 0.002 s but the grid is "
                                        "0.001 s"):
        Engine(lm, [observer_form(ko)], TS)


def test_dedicated_observer_on_an_output_subset(motor):
    """An observer designed on a sub-model (one output) takes that output by name."""
    _, lm, _ = motor
    sub = LinearModel.from_matrices(lm.A, lm.B, lm.C[1:], E_d=lm.E_d, states=lm.states,
                                    inputs=lm.inputs, unknown_inputs=lm.unknown_inputs,
                                    outputs=("omega",), operating_point=lm.operating_point)
    lo = ref.luenberger(sub, [-50.0, -60.0], name="lo_w")
    K = 100
    eng = Engine(lm, [observer_form(lo)], TS)
    f_y = np.zeros((K, 2))
    f_y[50:, 0] = 1.0                    # a current-sensor fault: unseen by lo_w
    x0 = np.array([lm.operating_point[s] for s in lm.states])
    tr = eng.run(x0, {"lo_w": x0}, _exo(K, lm, u=np.full((K, 1), 12.0),
                                         d=np.full((K, 1), 0.1), f_y=f_y))
    assert tr.observers["lo_w"]["r"].shape == (K, 1)
    assert np.max(np.abs(tr.observers["lo_w"]["r"])) < 1e-9
    f_y[50:, :] = [0.0, 1.0]             # a speed-sensor fault: seen
    tr = eng.run(x0, {"lo_w": x0}, _exo(K, lm, u=np.full((K, 1), 12.0),
                                         d=np.full((K, 1), 0.1), f_y=f_y))
    assert abs(tr.observers["lo_w"]["r"][50, 0] - 1.0) < 1e-12


def test_state_feedback_controller_is_dlqr():
    control = pytest.importorskip("control")
    from symfdi.simulation.control import dlqr
    plant = builtin("wheelchair").linearize()
    Q, R = np.diag([100.0, 1.0, 10.0, 1.0]), np.eye(1)
    K = dlqr(plant, 0.017, Q, R)
    d = plant.discretize(0.017)
    Kc, _, _ = control.dlqr(d.A, d.B, Q, R)
    np.testing.assert_allclose(K, Kc, rtol=1e-8)
    assert np.max(np.abs(np.linalg.eigvals(d.A - d.B @ K))) < 1


def test_dlqr_refusals():
    from symfdi.simulation.control import dlqr
    plant = builtin("wheelchair").linearize()
    with pytest.raises(SpecError, match="positive semi-definite"):
        dlqr(plant, 0.017, -np.eye(4), np.eye(1))
    with pytest.raises(SpecError, match="positive definite"):
        dlqr(plant, 0.017, np.eye(4), np.zeros((1, 1)))
    unstab = LinearModel.from_matrices([[1.0, 0.0], [0.0, 2.0]], [[1.0], [0.0]], np.eye(2))
    with pytest.raises(SpecError, match="no stabilizing solution|not stable"):
        dlqr(unstab, 0.1, np.eye(2), np.eye(1))


def test_noise_is_seeded_and_reproducible(motor):
    sym, lm, _ = motor
    lo = ref.luenberger(lm, 10 * np.linalg.eigvals(lm.A))
    raw = {"samples": 50, "sample_time": TS, "model": "linear",
           "noise": {"measurement": {"IA": 0.01}, "process": [0.0, 0.1], "seed": 11},
           "threshold": {"value": 1.0}}
    spec = ref.fake_spec(lm, sym, ["lo"], None)
    a = exogenous(parse_scenario(raw, spec))
    b = exogenous(parse_scenario(raw, spec))
    c = exogenous(parse_scenario({**raw, "noise": {**raw["noise"], "seed": 12}}, spec))
    np.testing.assert_array_equal(a.v, b.v)
    assert not np.allclose(a.v, c.v)
    assert np.all(a.v[:, 1] == 0) and np.all(a.w[:, 0] == 0)
    assert 0.005 < np.std(a.v[:, 0]) < 0.015 and 0.05 < np.std(a.w[:, 1]) < 0.15


def test_equilibrium_start_stays_at_rest_with_observers_silent(motor):
    """From the operating point, with the operating-point inputs, nothing moves (the
    deviation bookkeeping of the nonlinear plant and of the observers agrees)."""
    sym, lm, dm = motor
    pl = 10 * np.linalg.eigvals(lm.A)
    des = [ref.luenberger(lm, pl), ref.uio(lm, pl),
           ref.kalman_discrete(dm, np.eye(2) * 1e-4, np.eye(2) * 1e-4)]
    raw = {"samples": 100, "sample_time": TS, "threshold": {"value": 1.0}}
    res = simulate(parse_scenario(raw, ref.fake_spec(lm, sym, [d.name for d in des], dm)), des)
    x_op = np.array([lm.operating_point[s] for s in lm.states])
    np.testing.assert_allclose(res.trace.x, np.tile(x_op, (100, 1)), rtol=1e-9)
    for nm in res.trace.observers:
        assert np.max(np.abs(res.trace.observers[nm]["r"])) < 1e-8


# -- random systems -----------------------------------------------------------------
from hypothesis import given, settings  # noqa: E402

from tests.strategies import random_system, seeds, stable_poles  # noqa: E402


@settings(max_examples=10, deadline=None)
@given(seed=seeds)
def test_random_luenberger_error_decays_as_expm(seed):
    """Any stable random plant, any placed observer, any known input: the residual is
    exactly C e^{(A − L C) t_k} e0 (the input cancels in the error), to 1e-9 relative
    for a well-conditioned A − L C."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 5))
    p = int(rng.integers(1, n + 1))
    A, B, C, E_d, _ = random_system(seed, n, 1, p, stable_shift=0.2, nd=1)
    plant = LinearModel.from_matrices(A, B, C, E_d=E_d)
    poles = stable_poles(rng, n)
    lo = ref.luenberger(plant, poles)
    L = np.asarray(lo.matrices["L"])
    K = 40
    ts = 0.05
    u = rng.standard_normal((K, 1))
    d = np.zeros((K, 1))                 # an unknown input would drive the error
    e0 = rng.standard_normal(n)
    x0 = rng.standard_normal(n)
    tr = Engine(plant, [observer_form(lo)], ts).run(x0, {"lo": x0 - e0}, _exo(K, plant, u=u,
                                                                             d=d))
    A0 = A - L @ C
    want = np.array([C @ sla.expm(A0 * k * ts) @ e0 for k in range(K)])
    scale = 1.0 + np.abs(want).max()
    # both sides carry rounding of order eps·κ(V)·‖A0 ts‖ per step (V the eigenvectors
    # of A0): a single-output placement can give κ ~ 1e5 and ‖L‖ ~ 1e4 (seed 1979)
    kappa = np.linalg.cond(np.linalg.eig(A0)[1])
    rtol = max(1e-9, 10 * np.finfo(float).eps * kappa * np.linalg.norm(A0, 2) * ts)
    np.testing.assert_allclose(tr.observers["lo"]["r"], want, atol=rtol * scale)
