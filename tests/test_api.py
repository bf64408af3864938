"""The public API (``import symfdi``): its doctests, and designs bit-identical to the CLI's."""

from __future__ import annotations

import doctest
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import symfdi
from symfdi.errors import ConditionError, SpecError

ROOT = Path(__file__).resolve().parents[1]
SPECS = ["dc_motor.toml", "wheelchair.toml"]
#: Report fields that measure the machine, not the design.
TIMING = ("time_s", "cached_problem", "cached")


def test_public_names_are_importable_from_symfdi():
    for name in symfdi.__all__:
        assert getattr(symfdi, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        symfdi.nope  # noqa: B018


def test_doctests_of_the_public_api(monkeypatch):
    import symfdi.api

    monkeypatch.chdir(ROOT)
    res = doctest.testmod(symfdi.api, extraglobs={"symfdi": symfdi, "np": np, "Path": Path},
                          optionflags=doctest.NORMALIZE_WHITESPACE, report=True)
    assert res.attempted >= 20 and res.failed == 0


def _untimed(value):
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items()
                if not any(k.endswith(t) for t in TIMING)}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def _json(design) -> dict:
    from symfdi.export import design_files

    (data,) = design_files(design, ("json",)).values()
    return _untimed(json.loads(data))


@pytest.mark.parametrize("spec_name", SPECS)
def test_api_designs_are_bit_identical_to_the_cli(spec_name):
    from symfdi.pipeline import design_all

    path = ROOT / "design" / spec_name
    cli = {d.name: d for d in design_all(symfdi.load_spec(path))}
    table = tomllib.loads(path.read_text())
    plant = symfdi.plant_from_equations(**table["plant"])
    for name, opts in table["observers"].items():
        opts = dict(opts)
        api = symfdi.design(plant, opts.pop("kind"), name, **opts)
        ref = cli[name]
        assert api.kind == ref.kind and api.time == ref.time
        for k, M in ref.matrices.items():
            assert api.matrices[k].dtype == M.dtype and np.array_equal(api.matrices[k], M), k
        assert _json(api) == _json(ref), name


def test_check_returns_failing_conditions_and_design_raises_them():
    # E_d in ker C: rank(C E_d) = 0 < rank(E_d) = 1
    pl = symfdi.plant_from_matrices([[-1.0, 1.0], [0.0, -2.0]], [[1.0], [0.0]], [[1.0, 0.0]],
                                    E_d=[[0.0], [1.0]])
    conds = symfdi.check(pl, "uio")
    assert conds[0].name == "rank(C E_d) = rank(E_d)" and not conds[0].holds
    with pytest.raises(ConditionError, match="rank\\(C E_d\\) = rank\\(E_d\\) fails"):
        symfdi.design(pl, "uio")


def test_bad_options_and_plants_raise_the_spec_error():
    motor = symfdi.builtin_plant("dc_motor")
    with pytest.raises(SpecError, match="observers.luenberger.poles"):
        symfdi.design(motor, "luenberger", poles=[-1.0])
    with pytest.raises(SpecError, match="unknown kind 'nope'"):
        symfdi.check(motor, "nope")
    unsampled = symfdi.plant_from_matrices([[-1.0]], [[1.0]], [[1.0]])
    with pytest.raises(SpecError, match="needs plant.sample_time"):
        symfdi.design(unsampled, "kalman", time="discrete")
    with pytest.raises(SpecError, match="must be a plant"):
        symfdi.design({"A": 1}, "luenberger")
    with pytest.raises(SpecError, match="C"):
        symfdi.plant_from_matrices([[1.0, 0.0], [0.0, 1.0]], C=[[1.0, 0.0, 0.0]])
    with pytest.raises(SpecError, match="unknown built-in model"):
        symfdi.builtin_plant("tank")


def test_discrete_design_uses_the_sampled_model():
    motor = symfdi.builtin_plant("dc_motor", sample_time=0.001)
    kf = symfdi.design(motor, "kalman", time="discrete", name="kf")
    assert kf.name == "kf" and kf.time == "discrete" and kf.sample_time == 0.001
    lin = motor.linearize()
    assert np.array_equal(kf.plant.A, lin.discretize(0.001).A)


def test_simulate_takes_designs_by_name_and_a_scenario_mapping(tmp_path):
    motor = symfdi.builtin_plant("dc_motor", sample_time=0.001)
    lo = symfdi.design(motor, "luenberger", name="lo")
    (tmp_path / "va.csv").write_text("t,VA\n0,12\n1,12\n")
    sc = {"samples": 150, "model": "linear",
          "inputs": {"VA": {"type": "csv", "file": "va.csv", "column": "VA"}},
          "faults": [{"channel": "f_omega", "size": 1.0, "start_sample": 100}],
          "observer": {"lo": {"threshold": 0.5}}}
    res = symfdi.simulate(motor, {"lo": lo}, sc, base_dir=tmp_path)
    ev = res.evaluations["lo"]
    assert ev.threshold == 0.5 and not ev.false_alarm and ev.detection_sample >= 100
    assert "lo" in res.summary()
    with pytest.raises(SpecError, match="does not exist"):
        symfdi.simulate(motor, lo, sc)                 # va.csv is not in the current folder
    with pytest.raises(SpecError, match="must be designs"):
        symfdi.simulate(motor, ["lo"], sc, base_dir=tmp_path)


def test_write_design_to_a_folder_or_a_file(tmp_path):
    lo = symfdi.design(symfdi.builtin_plant("dc_motor"), "luenberger")
    one = symfdi.write_design(lo, tmp_path / "x" / "mine.npz")
    assert [p.name for p in one] == ["mine.npz"]
    back = symfdi.load_design(one[0])
    assert np.array_equal(back.matrices["L"], lo.matrices["L"])
    with pytest.raises(SpecError, match="takes its one format from its suffix"):
        symfdi.write_design(lo, tmp_path / "y.json", ("json", "mat"))
    assert not (tmp_path / "y.json").exists()


def test_simulate_reuses_an_earlier_result_for_new_signals():
    motor = symfdi.builtin_plant("dc_motor", sample_time=0.001)
    lo = symfdi.design(motor, "luenberger", name="lo")
    base = {"samples": 150, "model": "linear", "observer": {"lo": {"threshold": 0.5}}}
    first = symfdi.simulate(motor, lo, base)
    fault = {**base, "faults": [{"channel": "f_omega", "size": 1.0, "start_sample": 100}]}
    again = symfdi.simulate(motor, lo, fault, reuse=first)
    assert again.setup.engine is first.setup.engine
    fresh = symfdi.simulate(motor, lo, fault)
    np.testing.assert_array_equal(again.residual("lo"), fresh.residual("lo"))
    with pytest.raises(SpecError):
        symfdi.simulate(motor, lo, {**base, "samples": 160}, reuse=first)


def test_monte_carlo_gives_the_realizations_behind_a_false_alarm_threshold():
    motor = symfdi.builtin_plant("dc_motor", sample_time=0.001)
    lo = symfdi.design(motor, "luenberger", name="lo")
    sc = {"samples": 120, "model": "linear", "evaluate_from": 0.01,
          "noise": {"measurement": {"IA": 0.01, "omega": 0.1}, "seed": 4},
          "faults": [{"channel": "f_VA", "size": 2.0, "start_sample": 60}],
          "observer": {"lo": {"filter": 0.01}},
          "threshold": {"false_alarm_rate": 0.05, "runs": 40}}
    res = symfdi.simulate(motor, lo, sc)
    free = symfdi.monte_carlo(res, 40, seed=5)          # the scenario's threshold runs: seed 4 + 1
    assert set(free) == {"lo"} and free["lo"].shape == (40, 120)
    peaks = free["lo"][:, 10:].max(axis=1)              # evaluated from sample 10 on
    thr = symfdi.threshold_for_rate(peaks, 0.05)
    assert np.isclose(thr, res.evaluations["lo"].threshold, rtol=1e-9, atol=0)
    faulty = symfdi.monte_carlo(res, 40, seed=5, faults=True)
    np.testing.assert_allclose(faulty["lo"][:, :60], free["lo"][:, :60], rtol=1e-12, atol=1e-15)
    assert np.all(faulty["lo"][:, -1] > 10 * free["lo"][:, -1])   # the fault shows after onset
    with pytest.raises(SpecError, match="runs: must be >= 1"):
        symfdi.monte_carlo(res, 0)
    with pytest.raises(SpecError, match="seed"):
        symfdi.monte_carlo(res, 5, seed=-1)
    with pytest.raises(SpecError, match="must be a result of symfdi.simulate"):
        symfdi.monte_carlo(lo, 5)
    with pytest.raises(SpecError, match="lower runs"):
        symfdi.monte_carlo(res, 1000, max_memory=1000)


def test_analyze_takes_a_plant_and_designs_and_refuses_other_values():
    motor = symfdi.builtin_plant("dc_motor", sample_time=0.001)
    kal = symfdi.design(motor, "kalman", time="discrete", Q=[1.7e-4, 6.8e-6], R=[1e-4, 1e-2])
    a = symfdi.analyze(motor, {"k": kal}, bank=False)
    assert set(a.models) == {"continuous", "discrete"}   # a discrete design: the ZOH model too
    assert a.models["discrete"].cases["decoupled"].strong["f_VA"].at == "z = 1"
    assert a.document()["observers"]["kalman"]["time"] == "discrete"
    with pytest.raises(SpecError, match="must be designs"):
        symfdi.analyze(motor, ["not a design"])


def test_sweep_takes_a_spec_or_a_path_and_a_table():
    spec = symfdi.load_spec(ROOT / "design" / "three_tank.toml")
    table = {"detection": False, "plots": False, "parameters": {"mu20": {"values": [0.6]}}}
    res = symfdi.sweep(spec, table)
    same = symfdi.sweep(ROOT / "design" / "three_tank.toml", table)
    assert res.points[0]["parameters"] == {"mu20": 0.6}
    assert res.points[0]["observers"]["uio"]["bias"] == same.points[0]["observers"]["uio"]["bias"]
    lin = spec.symbolic.with_values(parameters={"mu20": 0.6}).linearize()
    assert res.points[0]["plant"]["equilibrium"]["h2"] == pytest.approx(lin.operating_point["h2"])
    assert sorted(res.files()) == ["sweep.csv", "sweep.json"]
    with pytest.raises(SpecError, match="no \\[sweep\\] table") as exc:
        symfdi.sweep(ROOT / "design" / "dc_motor.toml")
    assert exc.value.key == "sweep"
