"""The simulation check of a proposed bank (symfdi.diagnosis.check) on the DC motor: the
scenario's residual filter and fault onset, the bank's observer poles, and per fault why
it was not isolated (its response below the threshold by how much, the size detected)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import symfdi
from symfdi.diagnosis import bank as bank_mod
from symfdi.diagnosis.analysis import _without_d
from symfdi.diagnosis.check import check_bank, residual_filter
from symfdi.diagnosis.structure import analyze_case

MOTOR = Path(__file__).resolve().parents[1] / "design" / "dc_motor.toml"


@pytest.fixture(scope="module")
def motor():
    """(spec, the model without ML, the bank of the case ML not decoupled)."""
    spec = symfdi.load_spec(MOTOR)
    m = _without_d(spec.plant)
    return spec, m, bank_mod.propose_bank(m, analyze_case(spec.plant, False))


def _scenario(spec, size: float) -> dict:
    sc = dict(spec.scenario)
    sc["faults"] = [dict(sc["faults"][0], size=size)]
    return sc


def test_residual_filter_is_the_largest_of_the_observers_judged_on_the_residual():
    raw = {"observer": {"a": {"filter": 0.01}, "b": {"filter": 0.02},
                        "c": {"signal": "fault", "filter": 0.5}, "d": {}}}
    assert residual_filter(raw) == 0.02
    assert residual_filter({"observer": {"c": {"signal": "fault", "filter": 0.5}}}) == 0.0
    assert residual_filter(None) == 0.0


def test_the_bank_observers_are_residual_generators_not_fast_estimators(motor):
    spec, m, bank = motor
    rate = np.abs(np.linalg.eigvals(m.A))
    for name, d in bank["designs"].items():
        poles = np.sort(np.abs(np.asarray(d.observer_poles)))
        assert np.allclose(poles, np.sort(bank_mod.SPEEDUP * rate), rtol=1e-6), name
        assert bank["observers"][name]["options"]["speedup"] == bank_mod.SPEEDUP


def test_the_dc_motor_bank_isolates_every_fault_under_the_scenario_noise(motor):
    spec, m, bank = motor
    chk = check_bank(m, bank, spec.scenario)
    assert chk["filter"] == 0.01                          # the scenario's residual filter
    assert chk["faults"]["f_VA"]["start"] == pytest.approx(0.1)    # start_sample = 100
    for f, r in chk["faults"].items():
        assert r["isolated"] and r["why"] == "", (f, r["why"])
        for n, o in r["observers"].items():
            # an observer the signature expects fires on the fault itself, not on noise
            assert (o["ratio"] > 1.0) == (o["expected"] == 1), (f, n, o)
    text = bank_mod.fragment(m, dict(bank, check=chk))
    assert "[scenario.observer.bank_f_VA]\nfilter = 0.01" in text
    assert "speedup = 3" in text


def test_a_fault_below_the_noise_says_by_how_much_and_the_size_it_needs(motor):
    spec, m, bank = motor
    small = check_bank(m, bank, _scenario(spec, 0.005))["faults"]["f_VA"]
    assert not small["isolated"]
    silent = {n: o for n, o in small["observers"].items() if o["expected"] == 1}
    assert silent and all(o["peak"] < o["threshold"] for o in silent.values())
    for n, o in silent.items():
        assert f"{n}: fault response peak" in small["why"] and "below its threshold" in small["why"]
        assert o["detected_size"] == pytest.approx(0.005 * o["threshold"] / o["peak"])
    # three times the largest size needed: every expected observer fires, f_VA is isolated
    need = max(o["detected_size"] for o in silent.values())
    big = check_bank(m, bank, _scenario(spec, 3.0 * need))["faults"]["f_VA"]
    assert big["isolated"], big["why"]
    assert all(big["observers"][n]["ratio"] > 1.0 for n in silent)
