"""The observer options of a bank (``outputs``, ``decouple``), the pasteable spec fragment
of ``symfdi analyze`` and its simulation check, on the three-tank benchmark."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import symfdi
from symfdi.diagnosis.signatures import design_signature
from symfdi.export import design_files, load_design
from symfdi.export.equations import observer_rhs
from symfdi.observers.form import observer_form
from tests._cli import run

ROOT = Path(__file__).resolve().parents[1]
TANK = ROOT / "design" / "three_tank.toml"
TEXT = TANK.read_text()


@pytest.fixture(scope="module")
def tank():
    return symfdi.load_spec(TANK).plant


def _spec(tmp_path, extra: str) -> Path:
    p = tmp_path / "tank.toml"
    p.write_text(TEXT + "\n" + extra)
    return p


# -- the options -----------------------------------------------------------------------
def test_an_observer_on_an_output_subset_uses_only_those_outputs(tank):
    lo = symfdi.design(tank, "luenberger", "lo", outputs=["h3", "h2"])
    L, S = lo.matrices["L"], lo.matrices["S_y"]
    assert np.array_equal(S, np.eye(3)[[1, 2]])                 # the plant's order
    assert np.all(L[:, 0] == 0) and np.all(np.abs(L[:, 1:]).sum(axis=0) > 0)
    assert max(np.linalg.eigvals(tank.A - L @ tank.C).real) < 0
    assert np.array_equal(observer_form(lo).residual_map, np.diag([0.0, 1.0, 1.0]))
    sig = design_signature(lo, E_w=tank.E_f, D_w=tank.D_f, names=tank.faults)
    seen = dict(zip(sig.channels, sig.seen))
    assert seen == {"f_leak": True, "f_Q1": True, "f_h1": False, "f_h2": True, "f_h3": True}


def test_a_uio_decouples_the_listed_faults(tank):
    u = symfdi.design(tank, "uio", "u", decouple=["f_leak", "f_Q1"], outputs=["h1", "h3"])
    H, T = u.matrices["H"], u.matrices["T"]
    assert np.all(H[:, 1] == 0) and np.all(u.matrices["K"][:, 1] == 0)
    E = np.hstack([tank.E_d, tank.E_f[:, :2]])
    assert np.linalg.norm(T @ E) < 1e-12 * np.linalg.norm(E)
    sig = design_signature(u, E_w=tank.E_f, D_w=tank.D_f, names=tank.faults)
    seen = dict(zip(sig.channels, sig.seen))
    assert seen == {"f_leak": False, "f_Q1": False, "f_h1": True, "f_h2": False, "f_h3": True}
    assert u.report["decoupled_faults"] == ["f_leak", "f_Q1"]


@pytest.mark.parametrize("table, key, words", [
    ('kind = "luenberger"\noutputs = ["h9"]', "outputs", "unknown output(s) h9"),
    ('kind = "uio"\noutputs = ["h1", "h1"]', "outputs", "more than once"),
    ('kind = "uio"\noutputs = []', "outputs", "non-empty list"),
    ('kind = "uio"\ndecouple = ["f_x"]', "decouple", "unknown fault(s) f_x"),
    ('kind = "uio"\ndecouple = ["q_in1"]', "decouple", "decoupled already"),
    ('kind = "uio"\ndecouple = ["f_h2"]', "decouple", "enters the output(s) h2"),
    ('kind = "luenberger"\ndecouple = ["f_leak"]', "decouple", "unknown key(s) decouple"),
])
def test_bad_options_exit_2_with_one_line(tmp_path, capsys, table, key, words):
    spec = _spec(tmp_path, f"[observers.bad]\n{table}\n")
    code, _, err = run(["check", spec], capsys)
    assert code == 2, err
    line, = err.strip().splitlines()
    assert f"observers.bad.{key}" in line and words in line, line


def test_a_uio_whose_extended_E_d_fails_the_rank_condition_exits_3(tmp_path, capsys):
    # without h1, q_in1 and the leak reach the outputs only through a derivative
    spec = _spec(tmp_path, '[observers.bad]\nkind = "uio"\ndecouple = ["f_leak"]\n'
                           'outputs = ["h2", "h3"]\n')
    code, out, err = run(["design", spec, "--out", tmp_path / "o"], capsys)
    assert code == 3, err
    assert "rank(C E_d) = 0, rank(E_d) = 1" in err and "f_leak" in err


def test_the_decoupled_sensor_fault_may_enter_an_output_left_out(tank):
    u = symfdi.design(tank, "uio", "u", decouple=["f_h2"], outputs=["h1", "h3"])
    assert np.all(u.matrices["H"][:, 1] == 0)


# -- every form and export of a subset observer ------------------------------------------
@pytest.mark.parametrize("kind, opts", [("luenberger", {"outputs": ["h1", "h3"]}),
                                        ("uio", {"outputs": ["h1", "h2"],
                                                 "decouple": ["f_leak"]})])
def test_exports_of_a_subset_observer_keep_its_residual(tmp_path, tank, kind, opts):
    d = symfdi.design(tank, kind, "sub", **opts)
    rng = np.random.default_rng(3)
    z, u, y = (rng.standard_normal(k) for k in (tank.n, tank.m, tank.p))
    eq = observer_rhs(d, coordinates="deviation")
    r = eq.r(z, u, y)
    unused = [i for i, o in enumerate(tank.outputs) if o not in opts["outputs"]]
    assert np.all(r[unused] == 0) and np.all(r[[i for i in range(3) if i not in unused]] != 0)
    # the CasADi function is what the C export generates code from
    ca = observer_rhs(d, "casadi", coordinates="deviation").function()
    assert np.allclose(np.asarray(ca(z, u, y)[2]).ravel(), r, rtol=1e-12, atol=1e-15)
    assert "sub.c" in design_files(d, ["c"])
    for fmt in ("json", "npz", "mat"):
        path, = symfdi.write_design(d, tmp_path / fmt, [fmt])
        back = load_design(path)
        assert np.array_equal(back.matrices["S_y"], d.matrices["S_y"]), fmt
        r2 = observer_rhs(back, coordinates="deviation").r(z, u, y)
        assert np.allclose(r2, r, rtol=1e-12, atol=1e-15), fmt
    ctl = pytest.importorskip("control")
    from symfdi.export.control import to_control

    sys = to_control(d)
    assert isinstance(sys, ctl.StateSpace) and sys.ninputs == tank.m + tank.p


def test_the_simulated_residual_is_zero_in_the_outputs_not_used(tank):
    lo = symfdi.design(tank, "luenberger", "lo", outputs=["h2", "h3"])
    res = symfdi.simulate(tank, lo, {"model": "linear", "duration": 100.0,
                                     "noise": {"measurement": {"h1": 1e-3, "h2": 1e-3,
                                                               "h3": 1e-3}, "seed": 1},
                                     "threshold": {"value": 1.0}})
    r = res.residual("lo")
    assert np.all(r[:, 0] == 0) and np.all(np.abs(r[:, 1:]).max(axis=0) > 1e-4)


# -- the bank: fragment pasted, and its simulation check ---------------------------------
@pytest.fixture(scope="module")
def analysis(tmp_path_factory):
    out = tmp_path_factory.mktemp("an")
    code = symfdi.cli.main(["analyze", str(TANK), "--out", str(out)])
    assert code == 0
    return json.loads((out / "analysis.json").read_text())


@pytest.mark.parametrize("case", ["decoupled", "not_decoupled"])
def test_the_pasted_fragment_checks_designs_and_isolates_as_analysed(tmp_path, capsys,
                                                                     analysis, case):
    bank = analysis["models"]["continuous"]["cases"][case]["bank"]
    assert "# [observers" not in bank["fragment"]              # nothing commented out
    spec = _spec(tmp_path, bank["fragment"])
    for cmd in (["check", spec], ["design", spec, "--out", tmp_path / "d"]):
        code, _, err = run(cmd, capsys)
        assert code == 0, err
    # simulated on the linear model (the nonlinear run takes seconds; the notebook has it)
    spec.write_text(spec.read_text().replace('model = "nonlinear"', 'model = "linear"', 1))
    code, out, err = run(["simulate", spec, "--out", tmp_path / "s"], capsys)
    assert code == 0, err
    # the spec's scenario has the leak: the analysis' simulation said what to expect
    leak = bank["check"]["faults"]["f_leak"]
    if leak["isolated"]:
        assert f"matches hypothesis {leak['matched']!r}" in out
    else:
        assert "matches hypothesis" not in out


def test_the_simulation_check_isolates_every_isolable_group(analysis):
    cases = analysis["models"]["continuous"]["cases"]
    raw = cases["not_decoupled"]["bank"]["check"]
    assert raw["done"] and raw["noise"] and raw["all_isolated"]
    assert raw["groups_isolated"] == {"f_leak_f_Q1": True, "f_h1": True, "f_h2": True,
                                      "f_h3": True}
    assert raw["faults"]["f_leak"]["source"] == "scenario"
    assert raw["faults"]["f_Q1"]["source"] == "unit step"
    assert raw["faults"]["f_Q1"]["matched"] == "f_leak_f_Q1"
    assert "bank_f_leak_f_Q1" not in raw["faults"]["f_leak"]["fired"]
    assert raw["faults"]["f_h2"]["fired"] == ["bank_f_h1", "bank_f_h3", "bank_f_leak_f_Q1"]
    dec = cases["decoupled"]["bank"]["check"]
    assert dec["all_isolated"] and set(dec["groups_isolated"]) == {"f_h1", "f_h2", "f_h3"}
    # with q_in1 decoupled the leak is not detectable: no observer fires, not isolated
    assert dec["faults"]["f_leak"]["fired"] == [] and not dec["faults"]["f_leak"]["isolated"]
    for c in (raw, dec):
        assert all(not f["false_alarms"] for f in c["faults"].values())


def test_without_a_scenario_every_fault_channel_is_a_unit_step():
    # two tanks in a row, both levels measured: an inflow fault and two sensor biases
    m = symfdi.plant_from_matrices([[-1.0, 0.0], [1.0, -2.0]], C=np.eye(2),
                                   E_f=[[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]],
                                   D_f=[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                                   faults=["f_in", "f_s1", "f_s2"], sample_time=0.01)
    bank = symfdi.analyze(m).models["continuous"].banks["decoupled"]
    chk = bank["check"]
    assert {f: r["source"] for f, r in chk["faults"].items()} == \
        {f: "unit step" for f in m.faults}
    assert not chk["noise"] and chk["all_isolated"], chk
    assert {f: r["matched"] for f, r in chk["faults"].items()} == \
        {f: f for f in m.faults}
