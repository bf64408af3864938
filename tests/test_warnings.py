"""Warnings of weakened or degraded designs (symfdi/observers/_warnings.py, issue 14 §2),
the kappa column of every kind, ``symfdi design --strict``, and SMO defaults on the
plant's own time scale (§5).

Each warning is produced on a fixture and absent on a well-posed design.  Fixtures:
the quadruple tank of [Johansson2000] (design/quadruple_tank.toml, minimum phase),
a linearized cart-pole whose Edwards–Spurgeon fault estimate is biased by the
boundary layer, the DC motor and the wheelchair of design/.
"""

from __future__ import annotations

import dataclasses
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import symfdi
from symfdi.errors import WeakenedDesignWarning
from symfdi.observers import _warnings as wn
from symfdi.observers import canonical as cn
from symfdi.observers.base import DesignWarning, make_design
from symfdi.pipeline import design_all
from symfdi.spec import load_spec
from tests._cli import MATRICES, MEASURED, luenberger, run, write

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = sorted((ROOT / "design").glob("*.toml"))


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", WeakenedDesignWarning)
        yield


def codes(design) -> list[str]:
    return [w.code for w in design.warnings]


def spec_designs(name: str):
    return {d.name: d for d in design_all(load_spec(ROOT / "design" / name))}


def cartpole(**faults):
    """Cart-pole on a pivot, linearized upright (M = 1 kg cart, m = 0.1 kg point mass,
    l = 0.5 m, force 1 N/V); cart position, angle and angular rate measured; the
    fault adds to the motor voltage."""
    M, m, l, g = 1.0, 0.1, 0.5, 9.81
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1], [0, -m * g / M, 0, 0],
                  [0, (M + m) * g / (M * l), 0, 0]])
    B = np.array([[0.0], [0.0], [1 / M], [-1 / (M * l)]])
    C = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]])
    return symfdi.plant_from_matrices(A, B, C, E_f=B, states=["x", "theta", "xdot", "thetadot"],
                                      inputs=["u"], faults=["f_u"],
                                      outputs=["x", "theta", "thetadot"], name="cartpole")


CARTPOLE_ES = {"poles": [-6.0, -7.0, -8.0], "rho": 1.0}


def steady_fault_estimate(d, f: float) -> float:
    """f̂ = W ν after 20 s at a constant fault f, the δ-smoothed injection integrated."""
    P, mats = d.plant, d.matrices
    rho, delta = d.scalars["rho"], d.scalars["delta"]
    A0, G_n, P0, W, C, E = (mats["A_0"], mats["G_n"], mats["P_0"], mats["W"], P.C,
                            P.E_f[:, 0])

    def nu(e):
        s = P0 @ (C @ e)
        return -rho * s / (np.linalg.norm(s) + delta)

    sol = solve_ivp(lambda t, e: A0 @ e + G_n @ nu(e) - E * f, (0, 20), np.zeros(P.n),
                    method="LSODA", rtol=1e-9, atol=1e-12)
    return float((W @ nu(sol.y[:, -1]))[0])


# -- the record and the Design field ------------------------------------------------------
def test_record_is_immutable_and_read_back_from_a_mapping():
    w = DesignWarning.coerce({"code": "slow-poles", "message": "m", "numbers": {"a": 1}})
    assert w == DesignWarning("slow-poles", "m", {"a": 1.0})
    with pytest.raises(dataclasses.FrozenInstanceError):
        w.code = "x"
    with pytest.raises(TypeError):
        w.numbers["a"] = 2.0
    d = make_design("d", "luenberger", cartpole(), {"L": np.zeros((4, 3))}, warnings=[w])
    assert d.warnings == (w,)
    assert make_design("d", "luenberger", cartpole(), {"L": np.zeros((4, 3))}).warnings == ()


def test_python_api_issues_each_warning():
    motor = symfdi.builtin_plant("dc_motor")
    with pytest.warns(WeakenedDesignWarning, match=r"^lo: sampled-use: "):
        d = symfdi.design(motor, "luenberger", "lo", speedup=10)
    assert codes(d) == ["sampled-use"]


# -- region cut ---------------------------------------------------------------------------
def test_walcott_zak_region_cut_on_the_quadruple_tank():
    d = spec_designs("quadruple_tank.toml")["pumps"]
    (w,) = [w for w in d.warnings if w.code == "region-cut"]
    lam = d.plant.poles()
    assert w.numbers["asked"] == pytest.approx(10 * np.min(np.abs(lam)), rel=1e-9)  # 0.110
    assert w.numbers["got"] == pytest.approx(d.scalars["alpha"]) and d.scalars["alpha"] < 0.01
    assert "half the slowest invariant zero" in w.message


def test_tan_edwards_default_alpha_cut_is_warned_and_explicit_alpha_is_not():
    P = load_spec(ROOT / "design" / "quadruple_tank.toml").plant
    d = symfdi.design(P, "smo-tan-edwards", "te")
    assert "region-cut" in codes(d)
    assert d.scalars["alpha"] == pytest.approx(0.0174701 / 2, rel=1e-4)
    assert "region-cut" not in codes(symfdi.design(P, "smo-tan-edwards", "te", alpha=0.005))


def test_no_region_cut_without_slow_zeros():
    assert codes(spec_designs("dc_motor.toml")["rsmo"]) == []


# -- boundary-layer bias ------------------------------------------------------------------
def test_boundary_layer_bias_on_the_cartpole_is_warned_and_real():
    d = symfdi.design(cartpole(), "smo-edwards-spurgeon", "es", **CARTPOLE_ES, delta=0.01)
    (w,) = [w for w in d.warnings if w.code == "boundary-layer-bias"]
    S = d.report["smoothing_sensitivity"]
    assert w.numbers["bias"] == pytest.approx(2 * S * 0.01 / 1.0)
    assert w.numbers["bias"] > wn.BIAS_LIMIT
    f = 0.5                                            # rho / 2
    assert abs(steady_fault_estimate(d, f) - f) > wn.BIAS_LIMIT * f


def test_thin_boundary_layer_gives_no_bias_warning():
    d = symfdi.design(cartpole(), "smo-edwards-spurgeon", "es", **CARTPOLE_ES, delta=1e-4)
    assert codes(d) == []
    f = 0.5
    assert abs(steady_fault_estimate(d, f) - f) < wn.BIAS_LIMIT * f


# -- eigenvector conditioning and the kappa of every kind ---------------------------------
def test_ill_conditioned_eigenvectors_warned():
    P = symfdi.builtin_plant("wheelchair")
    opts = dict(faults=["f_v"], sliding_poles=[-2.0, -4.0], rho=75.0, delta=0.001)
    close = symfdi.design(P, "smo-edwards-spurgeon", "es", poles=[-5.0, -5.0], **opts)
    assert "ill-conditioned-eigenvectors" in codes(close)
    assert close.report["kappa"] > wn.KAPPA_LIMIT
    apart = symfdi.design(P, "smo-edwards-spurgeon", "es", poles=[-20.0, -25.0], **opts)
    assert "ill-conditioned-eigenvectors" not in codes(apart)


@pytest.mark.parametrize("path", DESIGNS, ids=lambda p: p.name)
def test_kappa_column_filled_for_every_kind(path, tmp_path, capsys):
    code, out, _ = run(["design", path, "--out", tmp_path], capsys)
    assert code == 0
    names = [o.name for o in load_spec(path).observers]
    rows = [line.split() for line in out.splitlines()
            if line.split()[:1] and line.split()[0] in names]
    assert len(rows) == len(names) and all(r[-2] != "-" for r in rows)   # kappa column
    for d in design_all(load_spec(path)):
        assert isinstance(d.report["kappa"], float) and d.report["kappa"] >= 1


def test_every_builtin_kind_reports_kappa():
    motor, wheel = symfdi.builtin_plant("dc_motor"), symfdi.builtin_plant("wheelchair")
    designs = [symfdi.design(motor, k) for k in ("luenberger", "kalman", "uio", "smo-utkin")]
    designs.append(symfdi.design(motor, "smo-walcott-zak", E="E_d"))
    designs += [symfdi.design(wheel, "smo-edwards-spurgeon", faults=["f_v"]),
                symfdi.design(wheel, "smo-tan-edwards", faults=["f_v"], alpha=2.0)]
    for d in designs:
        assert isinstance(d.report.get("kappa"), float), d.kind


# -- placement ----------------------------------------------------------------------------
def _patched_place(monkeypatch, change):
    from symfdi.observers import _gain

    real = _gain.place
    monkeypatch.setattr(_gain, "place", lambda *a, **k: change(real(*a, **k)))


def test_placement_fallback_warned(monkeypatch):
    _patched_place(monkeypatch, lambda pl: dataclasses.replace(pl, method="scipy-YT (fallback)"))
    d = symfdi.design(symfdi.builtin_plant("dc_motor"), "luenberger", poles=[-10.0, -20.0])
    assert "placement-fallback" in codes(d)


def test_pole_error_above_its_floor_warned(monkeypatch):
    motor = symfdi.builtin_plant("dc_motor")
    good = symfdi.design(motor, "luenberger", poles=[-10.0, -20.0])
    assert codes(good) == []
    _patched_place(monkeypatch, lambda pl: dataclasses.replace(pl, K=pl.K * (1 + 1e-9)))
    bad = symfdi.design(motor, "luenberger", poles=[-10.0, -20.0])
    (w,) = [w for w in bad.warnings if w.code == "pole-error-above-floor"]
    assert w.numbers["pole_error"] > wn.FLOOR_FACTOR * w.numbers["floor"]


def test_pole_error_floor_of_a_normal_matrix():
    assert wn.pole_error_floor(np.diag([-1.0, -2.0])) == pytest.approx(2 * np.finfo(float).eps)


# -- time scale -----------------------------------------------------------------------------
def test_slow_poles_warned():
    motor = symfdi.builtin_plant("dc_motor")          # slowest plant mode -3.815 1/s
    slow = symfdi.design(motor, "luenberger", time="discrete", poles=[0.999, 0.5])
    assert codes(slow) == ["slow-poles"]
    cont = symfdi.design(motor, "luenberger", poles=[-1.0, -300.0])
    assert codes(cont) == ["slow-poles"]
    assert codes(symfdi.design(motor, "luenberger", poles=[-10.0, -300.0])) == []


def test_sampled_use_warned_for_continuous_designs_only():
    motor = symfdi.builtin_plant("dc_motor")          # sample_time 1 ms
    (w,) = symfdi.design(motor, "uio", speedup=10).warnings
    assert w.code == "sampled-use" and 'use time = "discrete"' in w.message
    assert w.numbers["product"] == pytest.approx(2190.774 * 1e-3, rel=1e-5)
    assert codes(symfdi.design(motor, "uio", speedup=10, time="discrete")) == []
    smo = symfdi.design(symfdi.builtin_plant("wheelchair"), "smo-edwards-spurgeon",
                        faults=["f_v"], sliding_poles=[-2.0, -4.0], poles=[-100.0, -120.0])
    (w,) = [w for w in smo.warnings if w.code == "sampled-use"]   # 120 x 17 ms > 1
    assert "substeps" in w.message and "discrete" not in w.message  # SMOs: continuous only


# -- the command line -----------------------------------------------------------------------
LINE = re.compile(r"^symfdi: warning: [A-Za-z0-9_-]+: [a-z-]+: \S.*$")


def test_design_prints_warnings_under_the_summary(tmp_path, capsys):
    code, out, err = run(["design", ROOT / "design" / "quadruple_tank.toml", "--out",
                          tmp_path / "o"], capsys)
    assert code == 0 and (tmp_path / "o" / "pumps.json").exists()
    assert err.splitlines() == [l for l in err.splitlines() if LINE.match(l)]
    assert err.startswith("symfdi: warning: pumps: region-cut: decay rate alpha cut from "
                          "0.110338 to 0.00873507")


def test_strict_exits_3_and_writes_nothing(tmp_path, capsys):
    code, out, err = run(["design", ROOT / "design" / "quadruple_tank.toml", "--out",
                          tmp_path / "o", "--strict"], capsys)
    assert code == 3 and not (tmp_path / "o").exists() and out == ""
    lines = err.splitlines()
    assert LINE.match(lines[0]) and "region-cut" in lines[0]
    assert re.match(r"^symfdi: error: .*quadruple_tank.toml: --strict: 1 warning\(s\) "
                    r"\(pumps\); nothing written", lines[-1])


def test_strict_passes_a_well_posed_design(tmp_path, capsys):
    spec = write(tmp_path, MATRICES + '[observers.lo]\nkind = "luenberger"\n')
    code, out, err = run(["design", spec, "--out", tmp_path / "o", "--strict"], capsys)
    assert code == 0 and err == "" and (tmp_path / "o" / "lo.json").exists()


# -- §5: defaults on the plant's own time scale ---------------------------------------------
@pytest.mark.parametrize("kind, opts", [
    ("smo-edwards-spurgeon", {}), ("smo-tan-edwards", {}), ("smo-utkin", {}),
    ("smo-walcott-zak", {})])
def test_default_observer_scales_with_the_plant(kind, opts):
    """Slowing the plant down c times (A → c A) slows the default observer down c times:
    no fixed number (the former default poles -1, -1.1 and alpha <= 1) in the defaults."""
    P = load_spec(ROOT / "design" / "quadruple_tank.toml").plant
    if kind == "smo-utkin":            # p = 2 < n = 4: two reduced poles
        P = symfdi.plant_from_matrices(P.A, P.B, P.C, states=P.states, inputs=P.inputs,
                                       outputs=P.outputs)
    c = 100.0
    Pc = symfdi.plant_from_matrices(P.A * c, P.B, P.C, E_f=P.E_f, states=P.states,
                                    inputs=P.inputs, faults=P.faults, outputs=P.outputs)
    slow, fast = symfdi.design(P, kind, **opts), symfdi.design(Pc, kind, **opts)
    key = lambda z: (round(z.real, 6), round(z.imag, 6))
    a = np.array(sorted(np.asarray(slow.observer_poles) * c, key=key))
    b = np.array(sorted(np.asarray(fast.observer_poles), key=key))
    if kind in ("smo-edwards-spurgeon", "smo-utkin"):     # placed: the poles themselves
        np.testing.assert_allclose(a, b, rtol=1e-6)
    else:                                                 # LMI: the region
        assert fast.scalars["alpha"] == pytest.approx(c * slow.scalars["alpha"], rel=1e-9)
    assert np.max(np.abs(slow.observer_poles)) < 1.0      # near the plant's 0.01-0.04 1/s


def test_default_poles_follow_the_fastest_plant_mode():
    A = np.diag([-0.01, -0.04])
    np.testing.assert_allclose(cn.default_poles(A, 2), [-0.04, -0.044])
    assert cn.plant_rates(np.zeros((2, 2))) == (1.0, 1.0)
    assert cn.plant_rates(np.array([[0.0, 3.0], [0.0, 0.0]])) == (3.0, 3.0)


def test_tan_edwards_default_alpha_on_a_slow_plant_without_zeros():
    """A plant 1000 times slower than the DC motor (no invariant zeros: p = n): alpha is
    10 x its slowest rate, 0.038 1/s, not the former fixed 1 1/s."""
    m = symfdi.builtin_plant("dc_motor").linearize()
    slow = symfdi.plant_from_matrices(m.A / 1000, m.B, m.C, E_f=m.E_f[:, :1],
                                      states=m.states, inputs=m.inputs, faults=m.faults[:1],
                                      outputs=m.outputs)
    d = symfdi.design(slow, "smo-tan-edwards")
    assert d.scalars["alpha"] == pytest.approx(10 * np.min(np.abs(slow.poles())), rel=1e-12)
    assert codes(d) == [] and np.max(np.abs(d.observer_poles)) < 1.0


def test_simulate_prints_warnings_under_its_summary(tmp_path, capsys):
    spec = write(tmp_path, MEASURED + luenberger("[-500.0, -600.0]") + """
[scenario]
model = "linear"
duration = 0.1
""")
    code, out, err = run(["simulate", spec, "--out", tmp_path / "o"], capsys)
    assert code == 0, err
    assert [l.split(": ")[2:4] for l in err.splitlines() if l.startswith("symfdi: warning")] \
        == [["lo", "sampled-use"]]
