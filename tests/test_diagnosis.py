"""symfdi.diagnosis: rank decisions on planted structure, the three-tank verdicts,
the signatures of designs, the proposed bank and the analysis.json of ``symfdi analyze``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import symfdi
from symfdi.diagnosis.ranks import channels, normal_rank
from symfdi.diagnosis.structure import analyze_case
from tests._cli import run

ROOT = Path(__file__).resolve().parents[1]
TANK = ROOT / "design" / "three_tank.toml"


def _random_plant(seed, n=5, p=3, *, planted):
    """A random plant with three faults, f_x drawn at random and f_a, f_b planted."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) - 2.0 * np.eye(n)
    C = rng.standard_normal((p, n))
    E_d = rng.standard_normal((n, 1))
    v = rng.standard_normal(n)
    if planted == "shared":            # f_a, f_b through the same column
        cols = [v, -2.5 * v]
    elif planted == "range_Ed":        # f_a in the range of E_d
        cols = [1.7 * E_d[:, 0], v]
    cols.append(rng.standard_normal(n))
    return symfdi.plant_from_matrices(A, C=C, E_d=E_d, E_f=np.column_stack(cols),
                                      faults=["f_a", "f_b", "f_x"])


def _unobservable_plant(seed, n=5, p=2):
    """f_a enters only the unobservable block x_u of [[A11, 0], [A21, A22]], C = [C1 0],
    hidden by a random orthogonal change of coordinates."""
    rng = np.random.default_rng(seed)
    k = 2                               # unobservable states
    A = rng.standard_normal((n, n)) - 2 * np.eye(n)
    A[: n - k, n - k:] = 0.0
    C = np.hstack([rng.standard_normal((p, n - k)), np.zeros((p, k))])
    e_a = np.concatenate([np.zeros(n - k), rng.standard_normal(k)])
    e_x = rng.standard_normal(n)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return symfdi.plant_from_matrices(Q @ A @ Q.T, C=C @ Q.T,
                                      E_f=np.column_stack([Q @ e_a, Q @ e_x]),
                                      faults=["f_a", "f_x"])


def _rank_at_points(m, names, points=(0.31 + 0.77j, -1.3 + 2.1j, 2.2 - 0.4j)):
    """normrank by evaluating G(s) = C (sI − A)⁻¹ E + D at random points (independent)."""
    ch = channels(m)
    E, D = ch.blocks(names)
    ranks = []
    for s in points:
        R = np.linalg.inv(s * np.eye(ch.A.shape[0]) - ch.A)
        G = ch.C @ R @ E + D
        scale = (np.linalg.norm(ch.C, 2) * np.linalg.norm(R, 2) * np.linalg.norm(E, 2)
                 + np.linalg.norm(D, 2))   # the size of G without cancellation
        sv = np.linalg.svd(G, compute_uv=False)
        ranks.append(int(np.sum(sv > 1e-8 * scale)))
    return max(ranks)


def _margin(test):
    """A holding test is decided by a sigma far above its tolerance, a failing one by a
    sigma at rounding level: no decision on random data near a tolerance."""
    if test.holds:
        assert test.sigma > 1e6 * test.tol, test
    else:
        assert test.sigma < 1e2 * test.tol, test


@pytest.mark.parametrize("seed", range(6))
def test_faults_sharing_a_column_are_not_isolable(seed):
    m = _random_plant(seed, planted="shared")
    case = analyze_case(m, decouple=True)
    for f in ("f_a", "f_b", "f_x"):
        assert case.detectable[f].holds
        _margin(case.detectable[f])
    assert not case.isolable[("f_a", "f_b")].holds and not case.isolable[("f_b", "f_a")].holds
    assert case.isolable[("f_x", "f_a")].holds and case.isolable[("f_a", "f_x")].holds
    for t in case.isolable.values():
        _margin(t)
    (names, reason), = case.groups
    assert names == ("f_a", "f_b") and "same column of E_f" in reason
    assert case.sensors["f_a"]["fixes"] == [] and "parallel" in case.sensors["f_a"]["note"]


@pytest.mark.parametrize("seed", range(6))
def test_a_fault_in_the_range_of_E_d_is_undetectable_when_d_is_decoupled(seed):
    m = _random_plant(seed, planted="range_Ed")
    dec, raw = analyze_case(m, decouple=True), analyze_case(m, decouple=False)
    assert not dec.detectable["f_a"].holds and dec.detectable["f_b"].holds
    assert "range of E_d" in dec.reasons["f_a"]
    assert raw.detectable["f_a"].holds and not raw.reasons
    for t in list(dec.detectable.values()) + list(raw.detectable.values()):
        _margin(t)


@pytest.mark.parametrize("seed", range(6))
def test_a_fault_entering_only_an_unobservable_mode_is_undetectable(seed):
    m = _unobservable_plant(seed)
    case = analyze_case(m, decouple=True)
    assert not case.detectable["f_a"].holds and case.detectable["f_x"].holds
    assert "unobservable" in case.reasons["f_a"]
    _margin(case.detectable["f_a"])
    _margin(case.detectable["f_x"])


@pytest.mark.parametrize("seed", range(4))
def test_normal_ranks_agree_with_evaluating_G(seed):
    for m in (_random_plant(seed, planted="shared"), _random_plant(seed, planted="range_Ed"),
              _unobservable_plant(seed)):
        ch = channels(m)
        names = list(m.unknown_inputs) + list(m.faults)
        for k in range(len(names)):
            for sub in (names[k:k + 1], names[:k + 1], names[k:]):
                assert normal_rank(ch, sub) == _rank_at_points(m, sub), (seed, sub)


def test_normal_ranks_agree_with_slycot():
    slycot = pytest.importorskip("slycot")
    for seed in range(4):
        m = _random_plant(seed, planted="shared")
        ch = channels(m)
        d = m.unknown_inputs[0]
        for sub in ([d, "f_a"], ["f_a", "f_b"], [d, "f_a", "f_b", "f_x"]):
            E, D = ch.blocks(sub)
            n, mm, p = ch.A.shape[0], E.shape[1], ch.C.shape[0]
            out = slycot.ab08nd(n, mm, p, ch.A, E, ch.C, D)
            assert normal_rank(ch, sub) == out[1], sub      # rank: the normal rank


def test_strong_detectability_uses_the_pencil_at_zero():
    # G = s/(s + 1): detectable, not at steady state
    m = symfdi.plant_from_matrices([[-1.0]], C=[[-1.0]], E_f=[[1.0]], D_f=[[1.0]],
                                   faults=["f"])
    case = analyze_case(m, decouple=True)
    assert case.detectable["f"].holds and not case.strong["f"].holds
    _margin(case.strong["f"])
    # G = 1/s: a pole at 0, strongly detectable (the pencil, not G, is evaluated)
    m = symfdi.plant_from_matrices([[0.0]], C=[[1.0]], E_f=[[1.0]], faults=["f"])
    case = analyze_case(m, decouple=True)
    assert case.strong["f"].holds and case.strong["f"].at == "s = 0"
    _margin(case.strong["f"])
    # discrete: z = 1
    m = symfdi.plant_from_matrices([[1.0]], C=[[1.0]], E_f=[[1.0]], time="discrete",
                                   sample_time=0.1, faults=["f"])
    assert analyze_case(m, decouple=True).strong["f"].at == "z = 1"


def test_an_extra_sensor_on_the_unobservable_mode_fixes_detectability():
    A = np.array([[-1.0, 0.0], [1.0, -2.0]])
    m = symfdi.plant_from_matrices(A, C=[[1.0, 0.0]], E_f=[[0.0], [1.0]], states=["a", "b"],
                                   faults=["f"])
    case = analyze_case(m, decouple=True)
    assert not case.detectable["f"].holds
    assert case.sensors["f"]["fixes"] == ["b"]


# -- the three-tank benchmark -------------------------------------------------------------
@pytest.fixture(scope="module")
def tank():
    return symfdi.load_spec(TANK)


def test_three_tank_leak_and_pump_are_not_isolable_and_undetectable_with_the_inflow(tank):
    dec = analyze_case(tank.plant, decouple=True)
    raw = analyze_case(tank.plant, decouple=False)
    for f in ("f_leak", "f_Q1"):
        assert not dec.detectable[f].holds and "range of E_d (q_in1)" in dec.reasons[f]
        assert raw.detectable[f].holds and raw.strong[f].holds
    for f in ("f_h1", "f_h2", "f_h3"):
        assert dec.detectable[f].holds and raw.detectable[f].holds
    assert not raw.isolable[("f_leak", "f_Q1")].holds
    assert not raw.isolable[("f_Q1", "f_leak")].holds
    (names, reason), = raw.groups
    assert names == ("f_leak", "f_Q1") and "same column of E_f" in reason
    assert raw.sensors["f_leak"]["fixes"] == []


def test_three_tank_bank_isolates_every_group_by_its_computed_structure(tank):
    a = symfdi.analyze(tank.plant)
    bank = a.models["continuous"].banks["not_decoupled"]
    assert bank["scheme"] == "generalized" and bank["mismatches"] == []
    assert set(bank["designs"]) == {"bank_f_leak_f_Q1", "bank_f_h1", "bank_f_h2", "bank_f_h3"}
    rows = {f: tuple(r.values()) for f, r in bank["signatures"].items()}
    assert rows["f_leak"] == rows["f_Q1"]           # the group: one signature
    distinct = {rows[f] for f in ("f_leak", "f_h1", "f_h2", "f_h3")}
    assert len(distinct) == 4                        # every group told apart
    assert "[scenario.isolation.signatures]" in bank["fragment"]


def test_signatures_of_the_spec_designs(tank):
    designs = [symfdi.design(tank.plant, "uio"), symfdi.design(tank.plant, "luenberger")]
    a = symfdi.analyze(tank.plant, designs, bank=False)
    sm = a.structure_matrix()
    assert sm["f_leak"] == {"uio": 0, "luenberger": 1}
    assert sm["f_h2"] == {"uio": 1, "luenberger": 1}
    ch = a.observers["uio"]["evaluated"]["channels"]
    assert not ch["q_in1"]["seen"] and ch["f_h2"]["relative_peak"] > 0.1


def test_sliding_mode_fault_estimate_under_ideal_sliding():
    motor = symfdi.builtin_plant("dc_motor")
    smo = symfdi.design(motor, "smo-utkin", M=[200.0, 50.0], delta=1e-3)
    a = symfdi.analyze(motor, smo, signals={"smo-utkin": "injection"}, bank=False)
    sig = a.observers["smo-utkin"]["signals"]
    assert sig["output"]["channels"]["f_VA"]["seen"] is False     # r = 0 while sliding
    assert sig["injection"]["channels"]["f_VA"]["seen"]
    assert a.structure_matrix()["f_VA"] == {"smo-utkin": 1}


# -- the command ---------------------------------------------------------------------------
def test_analyze_writes_analysis_json(tmp_path, capsys):
    code, out, err = run(["analyze", TANK, "--out", tmp_path], capsys)
    assert code == 0, err
    assert "not isolable from each other: f_leak, f_Q1" in out
    assert f"wrote {tmp_path / 'analysis.json'}" in out
    doc = json.loads((tmp_path / "analysis.json").read_text())
    assert doc["schema"] == "symfdi.analysis/1" and doc["plant"] == "three_tank"
    cases = doc["models"]["continuous"]["cases"]
    assert cases["decoupled"]["detectable"] == {"f_leak": False, "f_Q1": False, "f_h1": True,
                                                "f_h2": True, "f_h3": True}
    assert cases["not_decoupled"]["detectable"]["f_leak"] is True
    iso = cases["not_decoupled"]["isolability"]
    assert iso["faults"][:2] == ["f_leak", "f_Q1"] and iso["matrix"][0][:2] == [None, False]
    d = cases["decoupled"]["detectability"]["f_leak"]
    assert d["rank_with"] == d["rank_without"] == 1 and d["tol"] > 0
    assert doc["structure_matrix"]["f_leak"] == {"luenberger": 1, "uio": 0}


def test_analyze_refuses_an_output_that_is_a_file_and_writes_nothing(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    code, _, err = run(["analyze", TANK, "--out", target], capsys)
    assert code == 2 and "--out" in err and target.read_text() == "x"


@pytest.mark.parametrize("seed", range(4))
def test_strong_detectability_agrees_with_G_at_zero_and_slycot_zeros(seed):
    """A fault with a planted transmission zero at s = 0 (D_f = C A⁻¹ e, so G_f(0) = 0)
    is detectable but not strongly; a random one is both.  Checked against G(0)
    evaluated directly (A is nonsingular here) and slycot's invariant zeros (ab08nd)."""
    rng = np.random.default_rng(100 + seed)
    n, p = 4, 2
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    assert np.min(np.abs(np.linalg.eigvals(A))) > 0.1          # margin: G(0) is finite
    C = rng.standard_normal((p, n))
    e_z, e_x = rng.standard_normal(n), rng.standard_normal(n)
    d_z = C @ np.linalg.solve(A, e_z)
    m = symfdi.plant_from_matrices(A, C=C, E_f=np.column_stack([e_z, e_x]),
                                   D_f=np.column_stack([d_z, np.zeros(p)]),
                                   faults=["f_z", "f_x"])
    case = analyze_case(m, decouple=True)
    G0 = -C @ np.linalg.solve(A, np.column_stack([e_z, e_x])) + m.D_f
    for j, f in enumerate(("f_z", "f_x")):
        assert case.detectable[f].holds
        _margin(case.strong[f])
        assert case.strong[f].holds == (np.linalg.norm(G0[:, j]) > 1e-8 * np.linalg.norm(e_z))
    assert not case.strong["f_z"].holds and case.strong["f_x"].holds
    slycot = pytest.importorskip("slycot")
    from scipy.linalg import eigvals
    for i in range(p):          # each output's transfer from f_z has the planted zero at 0
        out = slycot.ab08nd(n, 1, 1, A.copy(), e_z[:, None].copy(), C[i:i + 1].copy(),
                            d_z[i:i + 1, None].copy())
        nu, Af, Bf = out[0], out[8], out[9]
        zeros = eigvals(Af[:nu, :nu], Bf[:nu, :nu])
        assert nu == n and np.min(np.abs(zeros)) < 1e-8, zeros
