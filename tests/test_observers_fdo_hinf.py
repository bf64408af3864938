"""The H−/H∞ fault-detection observer (kind ``fdo-hinf``): its bounds re-computed
independently from the exported matrices, the unified solution, the guaranteed
threshold in simulation, the exports and the refusals."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import symfdi
from symfdi.errors import ConditionError, SpecError
from symfdi.observers import fdo_hinf as fh
from tests._cli import run, write

pytestmark = pytest.mark.filterwarnings("ignore::symfdi.errors.WeakenedDesignWarning")


@pytest.fixture(scope="module")
def motor():
    return symfdi.builtin_plant("dc_motor").linearize()


def _G(A, B, C, D, w):
    return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D


def _sweep(design, w):
    """σ_max(G_rd(jω)) and σ_min(G_rf(jω)) on the grid w, from the exported L, V and
    the plant alone (no code of the kind)."""
    pl, L, V = design.plant, design.matrices["L"], design.matrices["V"]
    faults = design.report["faults"]
    idx = [pl.faults.index(f) for f in faults]
    E_d, D_d = pl.E_d, np.zeros((pl.p, pl.E_d.shape[1]))
    if "D_n" in design.matrices:
        E_d = np.hstack([E_d, np.zeros((pl.n, pl.p))])
        D_d = np.hstack([D_d, design.matrices["D_n"]])
    E_f, D_f = pl.E_f[:, idx], pl.D_f[:, idx]
    A_L = pl.A - L @ pl.C
    smax = [np.linalg.svd(V @ _G(A_L, E_d - L @ D_d, pl.C, D_d, x), compute_uv=False)[0]
            for x in w]
    smin = [np.linalg.svd(V @ _G(A_L, E_f - L @ D_f, pl.C, D_f, x), compute_uv=False)[-1]
            for x in w]
    return np.array(smax), np.array(smin)


def _check_bounds(d):
    g, b = d.scalars["gamma"], d.scalars["beta"]
    w1, w2 = d.scalars["omega_1"], d.scalars["omega_2"]
    smax, _ = _sweep(d, np.concatenate([[0.0], np.geomspace(1e-3, 1e6, 300)]))
    _, smin = _sweep(d, np.linspace(w1, w2, 301))
    assert smax.max() <= g * (1 + 1e-6), (smax.max(), g)
    assert smin.min() >= b * (1 - 1e-6), (smin.min(), b)
    assert d.report["gamma_true"] <= g * (1 + 1e-6) and d.report["beta_true"] >= b * (1 - 1e-6)
    assert {c.name for c in d.conditions} >= {"gamma_true <= gamma", "beta_true >= beta"}
    assert np.all(np.linalg.eigvals(d.plant.A - d.matrices["L"] @ d.plant.C).real < 0)


def test_dc_motor_bounds_hold_on_the_exported_matrices(motor):
    d = symfdi.design(motor, "fdo-hinf", noise=[0.01, 0.1], band=[0.0, 5.0])
    _check_bounds(d)
    assert d.matrices["V"].shape == (2, 2) and np.isclose(np.linalg.norm(d.matrices["V"], 2), 1)
    assert "threshold" not in d.scalars             # D_n reaches r: no energy-to-peak bound
    d0 = symfdi.design(motor, "fdo-hinf", band=[1.0, 10.0])   # complex GKYP (ω1 > 0)
    _check_bounds(d0)
    assert d0.scalars["threshold"] == pytest.approx(d0.scalars["energy_to_peak"])


def test_unified_solution_is_optimal_and_the_lmi_design_reaches_it(motor):
    """[Ding2008] Theorem 7.6: G_rd co-inner (‖G_rd‖∞ = 1).  The design starts from
    it and keeps its ratio (the V step is exact for a fixed L); the LMI iteration
    from the H∞-filter start stays within a factor 10 of it (measured 4.6 on this
    plant with 10 iterations)."""
    s = fh._setup(motor, {"noise": 0.1})
    L, V = fh.unified_solution(motor, s.E_d, s.D_d)
    b = fh.recomputed_bounds(motor, L, V, s)
    assert b["gamma_true"] == pytest.approx(1.0, rel=1e-6)
    opt = b["beta_true"] / b["gamma_true"]
    d = symfdi.design(motor, "fdo-hinf", noise=0.1)
    assert d.scalars["beta"] / d.scalars["gamma"] >= opt * (1 - 1e-3)
    L2, fix, _, _ = fh._iterate(motor, s, "x", start=True)
    b2 = fh.recomputed_bounds(motor, L2, fh._sqrt_psd(fix["W"]), s)
    assert opt / 10 <= b2["beta_true"] / b2["gamma_true"] <= opt * (1 + 1e-6)


@settings(max_examples=4, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_random_plants(seed):
    rng = np.random.default_rng(seed)
    n = 3
    A = rng.normal(size=(n, n)) - 2.0 * np.eye(n)
    pl = symfdi.plant_from_matrices(A, B=rng.normal(size=(n, 1)), C=rng.normal(size=(2, n)),
                                    E_d=rng.normal(size=(n, 1)), E_f=rng.normal(size=(n, 1)),
                                    faults=["f"], unknown_inputs=["d"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        d = symfdi.design(pl, "fdo-hinf", noise=0.1, band=[0.0, 1.0], iterations=3)
    _check_bounds(d)


def _exps(A, dt, N):
    """[e^{A k dt} for k = 0 … N − 1], stepped by e^{A dt}."""
    from scipy.linalg import expm

    step, out = expm(A * dt), [np.eye(A.shape[0])]
    for _ in range(N - 1):
        out.append(out[-1] @ step)
    return out


def _worst_disturbance(A, B, C, T, t):
    """The energy-1 input on [0, T] that maximizes ‖r(T)‖ (zero initial state):
    d(t) = Bᵀ e^{Aᵀ (T − t)} Cᵀ v / sqrt(vᵀ C W_c(T) Cᵀ v), v the top eigenvector."""
    dt = t[1] - t[0]
    Phi = _exps(A, dt, t.size)[::-1]                  # e^{A (T − t_k)}
    Wc = sum(P @ B @ B.T @ P.T for P in Phi) * dt
    lam, U = np.linalg.eigh(C @ Wc @ C.T)
    v = U[:, -1]
    return np.array([B.T @ P.T @ C.T @ v for P in Phi]) / np.sqrt(lam[-1])


def test_threshold_holds_for_a_disturbance_at_the_bound_and_a_fault_is_detected(motor):
    import control

    from symfdi.export.control import plant_to_control

    energy = 0.05
    d = symfdi.design(motor, "fdo-hinf", band=[0.0, 5.0], energy=energy)
    thr = d.scalars["threshold"]
    pl, L, V = d.plant, d.matrices["L"], d.matrices["V"]
    plant, obs = plant_to_control(d), symfdi.to_control(d)
    t = np.linspace(0.0, 0.1, 4001)
    A_L = pl.A - L @ pl.C
    shapes = [_worst_disturbance(A_L, pl.E_d, V @ pl.C, t[-1], t)[:, 0] * energy,
              np.full(t.size, energy / np.sqrt(t[-1]))]                  # a step, energy δ_d

    def peak(dist, fault):
        U = np.vstack([np.zeros_like(t), dist, fault, np.zeros((2, t.size))])
        y = control.forced_response(plant, t, U).outputs
        out = control.forced_response(obs, t, np.vstack([np.zeros_like(t), y])).outputs
        r = V @ (y - pl.C @ out[:pl.n])
        np.testing.assert_allclose(out[pl.n:], r, atol=1e-9 * max(1.0, abs(r).max()))
        return np.linalg.norm(r, axis=0).max()

    zero = np.zeros_like(t)
    peaks = [peak(dd, zero) for dd in shapes]
    assert max(peaks) <= thr * 1.01, (peaks, thr)       # the guarantee (ZOH grid: 1 %)
    assert peaks[0] >= 0.5 * thr                          # the worst case comes close
    assert peak(shapes[0], np.where(t > 0.05, 0.5, 0.0)) > thr


def test_exports_carry_v_and_the_residual_is_weighted(motor, tmp_path):
    from symfdi.export import observer_rhs
    from symfdi.simulation.forms import observer_form

    d = symfdi.design(motor, "fdo-hinf", noise=0.1)
    symfdi.write_design(d, tmp_path / "o.json")
    back = symfdi.load_design(tmp_path / "o.json")
    for k in ("L", "V"):
        np.testing.assert_array_equal(back.matrices[k], d.matrices[k])
    for k in ("gamma", "beta", "omega_1", "omega_2"):
        assert back.scalars[k] == d.scalars[k]
    eq = observer_rhs(d, coordinates="deviation")
    z, y = np.array([0.3, -1.0]), np.array([1.0, 2.0])
    V, C = d.matrices["V"], d.plant.C
    np.testing.assert_allclose(eq.r(z, [0.0], y), V @ (y - C @ z), atol=1e-12)
    fm = observer_form(d)
    np.testing.assert_allclose(fm.H_r @ y - fm.C_r @ z, V @ (y - C @ z), atol=1e-12)


SPEC = """
[plant]
name = "toy"
A = [[-1.0, 1.0], [0.0, -2.0]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0], [0.0, 1.0]]
E_d = [[1.0], [0.5]]
E_f = [[0.0], [1.0]]
unknown_inputs = ["d"]
faults = ["f"]

[observers.o]
kind = "fdo-hinf"
"""


@pytest.mark.parametrize("line, key", [
    ("band = [2.0, 1.0]", "band"), ("band = [1.0]", "band"), ("iterations = -1", "iterations"),
    ("radius = 0.5\nalpha = 1.0", "radius"), ("faults = [\"g\"]", "faults"),
    ("noise = [1.0]", "noise"), ("energy = 0", "energy"), ("time = \"discrete\"", "time")])
def test_bad_options_exit_2(tmp_path, capsys, line, key):
    text = SPEC.replace("[plant]", "[plant]\nsample_time = 0.1") + line + "\n"
    code, _, err = run(["check", write(tmp_path, text)], capsys)
    assert code == 2 and f"observers.o.{key}" in err, err


NO_DISTURBANCE = SPEC.replace("E_d = [[1.0], [0.5]]\n", "").replace(
    'unknown_inputs = ["d"]\n', "")
#: two faults on one output: the normal rank of G_f is 1 < 2
RANK = SPEC.replace("C = [[1.0, 0.0], [0.0, 1.0]]", "C = [[1.0, 0.0]]").replace(
    "E_f = [[0.0], [1.0]]", "E_f = [[0.0, 1.0], [1.0, 0.0]]").replace(
    'faults = ["f"]', 'faults = ["f", "g"]')


@pytest.mark.parametrize("text, what", [(NO_DISTURBANCE, "a disturbance channel fails"),
                                        (RANK, "normal rank of G_f = number of faults fails")])
def test_failing_conditions_exit_3(tmp_path, capsys, text, what):
    spec = write(tmp_path, text)
    code, out, err = run(["check", spec], capsys)
    assert code == 3, out + err
    code, _, err = run(["design", spec, "--out", tmp_path / "o"], capsys)
    assert code == 3 and what in err, err


def test_zero_on_the_band_exit_3(motor):
    # f = a step through an integrator-free channel whose zero sits at s = 0
    pl = symfdi.plant_from_matrices([[-1.0, 0.0], [1.0, -2.0]], C=[[0.0, 1.0]],
                                    E_d=[[0.0], [1.0]], E_f=[[1.0], [-1.0]],
                                    faults=["f"], unknown_inputs=["d"])
    with pytest.raises(ConditionError, match="invariant zero"):
        symfdi.design(pl, "fdo-hinf", band=[0.0, 1.0])
    with pytest.raises(SpecError, match="omega_1 < omega_2"):
        symfdi.design(motor, "fdo-hinf", band=[3.0, 3.0])


def test_cli_design_and_simulate(tmp_path, capsys):
    text = SPEC + """
[scenario]
model = "linear"
duration = 2.0
sample_time = 0.01
[scenario.unknown_inputs]
d = { type = "step", initial = 0.0, final = 0.0, time = 0.0 }
[[scenario.faults]]
channel = "f"
kind = "abrupt"
size = 1.0
start_sample = 100
[scenario.threshold]
value = 0.01
"""
    spec = write(tmp_path, text)
    code, _, err = run(["design", spec, "--out", tmp_path / "o", "--format", "json,c"], capsys)
    assert code == 0, err
    assert (tmp_path / "o" / "o.c").exists()
    code, _, err = run(["simulate", spec, "--out", tmp_path / "s"], capsys)
    assert code == 0, err
    summary = (tmp_path / "s" / "summary.csv").read_text()
    assert "fdo-hinf" in summary and "False" in summary


def test_to_control_gives_the_residual_after_the_estimate(motor):
    d = symfdi.design(motor, "fdo-hinf", noise=0.1)
    for coords in ("deviation", "absolute"):
        sys = symfdi.to_control(d, coordinates=coords)
        assert list(sys.output_labels) == ["IA_hat", "omega_hat", "r1", "r2"]
    sys = symfdi.to_control(d)
    u, y = np.array([0.7]), np.array([1.0, -2.0])
    x = np.array([0.3, 0.5])
    out = sys.C @ x + sys.D @ np.concatenate([u, y])
    V, C, D = d.matrices["V"], d.plant.C, d.plant.D
    np.testing.assert_allclose(out[2:], V @ (y - C @ out[:2] - D @ u), atol=1e-12)


def _structural_bound(pl, band):
    """β/γ ≤ 1/σ_max(G_d(jω)) at every ω of the band for sensor faults on every output
    (a fault f = G_d(jω) d gives the residual of d): here the ω = 0 value."""
    G = pl.C @ np.linalg.solve(-pl.A, pl.E_d)
    return 1.0 / np.linalg.norm(G, 2)


def test_sensor_faults_design_and_reach_their_structural_bound(motor):
    d = symfdi.design(motor, "fdo-hinf", faults=["f_IA", "f_omega"])
    _check_bounds(d)
    bound = _structural_bound(motor, (0.0, d.scalars["omega_2"]))
    ratio = d.report["beta_true"] / d.report["gamma_true"]
    assert 0.9 * bound <= ratio <= bound * (1 + 1e-6), (ratio, bound)
    assert d.report["beta_solver"] > 0 and d.scalars["beta"] <= d.report["beta_true"]


def test_singular_noise_starts_from_the_regularized_unified_solution(motor):
    """With noise on one output only (D̄ D̄ᵀ singular) the ratio is at least the unified
    optimum with noise 0.1 on both outputs (less disturbance); the H∞-filter start
    alone stays far below it (measured 1.16 against 6.43)."""
    s = fh._setup(motor, {"noise": 0.1})
    L, V = fh.unified_solution(motor, s.E_d, s.D_d)
    b = fh.recomputed_bounds(motor, L, V, s)
    opt = b["beta_true"] / b["gamma_true"]
    d = symfdi.design(motor, "fdo-hinf", noise=[0.1, 0.0])
    _check_bounds(d)
    assert d.scalars["beta"] / d.scalars["gamma"] >= opt * (1 - 1e-3)


def test_peak_to_peak_bounds_the_l1_norm_of_the_impulse_response(motor):
    d = symfdi.design(motor, "fdo-hinf", noise=0.1)
    s = fh._setup(motor, {"noise": 0.1})
    A, B, C, D = fh.residual_systems(motor, d.matrices["L"], d.matrices["V"], s.E_d,
                                     s.D_d, s.E_f, s.D_f)[0]
    sigma = -np.linalg.eigvals(A).real.max()
    t = np.linspace(0.0, 40.0 / sigma, 20001)
    h = [np.linalg.norm(C @ P @ B, 2) for P in _exps(A, t[1] - t[0], t.size)]
    l1 = np.linalg.norm(D, 2) + np.trapezoid(h, t)      # trapezoid: within ~1e-5 here
    pp = d.scalars["peak_to_peak"]
    assert l1 * (1 - 1e-4) <= pp <= l1 * (1 + 1e-3), (pp, l1)
    assert pp >= d.report["gamma_true"] * (1 - 1e-9)         # L1 ≥ H∞


def test_amplitude_threshold_holds_for_a_disturbance_at_the_bound(motor):
    import control

    from symfdi.export.control import plant_to_control

    a = 0.1                                                  # sup |ML(t)| [N m]
    d = symfdi.design(motor, "fdo-hinf", amplitude=a)
    thr = d.scalars["threshold"]
    assert thr == pytest.approx(d.scalars["peak_to_peak"] * a)
    assert "energy" not in d.scalars and d.scalars["amplitude"] == a
    pl, V = d.plant, d.matrices["V"]
    plant, obs = plant_to_control(d), symfdi.to_control(d)
    A_L = pl.A - d.matrices["L"] @ pl.C
    t = np.linspace(0.0, 0.05, 5001)
    h = np.array([(V @ pl.C @ P @ pl.E_d)[:, 0]
                  for P in _exps(A_L, t[1] - t[0], t.size)[::-1]])   # h(T − t)
    v = h[np.argmax(np.linalg.norm(h, axis=1))]
    worst = a * np.sign(h @ v)               # the bang-bang input that peaks at t[-1]

    def peak(dist, fault):
        U = np.vstack([np.zeros_like(t), dist, fault, np.zeros((2, t.size))])
        y = control.forced_response(plant, t, U).outputs
        r = control.forced_response(obs, t, np.vstack([np.zeros_like(t), y])).outputs[pl.n:]
        return np.linalg.norm(r, axis=0).max()

    zero = np.zeros_like(t)
    peaks = [peak(worst, zero), peak(np.full(t.size, a), zero), peak(-worst, zero)]
    assert max(peaks) <= thr * 1.01, (peaks, thr)          # the guarantee (ZOH grid: 1 %)
    assert peaks[0] >= 0.5 * thr, (peaks, thr)            # the worst case comes close
    assert peak(np.full(t.size, a), np.where(t > 0.025, 5.0, 0.0)) > thr


def test_cli_signal_residual(tmp_path, capsys):
    text = SPEC + """
[scenario]
model = "linear"
duration = 1.0
sample_time = 0.01
[[scenario.faults]]
channel = "f"
kind = "abrupt"
size = 1.0
start_sample = 50
[scenario.threshold]
value = 0.01
[scenario.observer.o]
signal = "residual"
"""
    spec = write(tmp_path, text)
    code, _, err = run(["simulate", spec, "--out", tmp_path / "s"], capsys)
    assert code == 0, err
    assert "r1 r2" in (tmp_path / "s" / "summary.csv").read_text()
    bad = text.replace('kind = "fdo-hinf"', 'kind = "luenberger"')
    code, _, err = run(["simulate", write(tmp_path, bad), "--out", tmp_path / "t"], capsys)
    assert code == 2 and "scenario.observer.o.signal" in err, err
