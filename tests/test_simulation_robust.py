"""`simulate` on extreme input: non-finite runs (exit 3), size limits and ranges (exit 2).

Every refusal names the spec file and the key; nothing is written and no
detection is claimed.  The specs are small (few samples, few Monte-Carlo runs);
the memory limit is tested with a small ``--max-memory``, never by allocating.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from symfdi.errors import NonFiniteError, SpecError
from symfdi.simulation import parse_scenario
from symfdi.simulation.limits import (available_memory, check_limits, memory_budget,
                                      parse_size)
from symfdi.simulation.residuals import isolate, threshold_for_rate
from symfdi.simulation.run import monte_carlo, prepare, simulate
from tests import test_simulation_scenario as tss
from tests._cli import MEASURED, luenberger, run, write

#: An open-loop unstable plant (eigenvalues 1 and -2): e^t overflows float64 after ~710 s.
UNSTABLE = """
[plant]
name = "toy"
A = [[0.0, 1.0], [2.0, -1.0]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0], [0.0, 1.0]]
sample_time = 1.0

[observers.lo]
kind = "luenberger"
poles = [-0.5, -0.6]

[scenario]
model = "linear"
initial_state = { x1 = 1.0 }
"""

STABLE = MEASURED + luenberger() + """
[scenario]
model = "linear"
"""


def _spec(tmp_path, text):
    from symfdi.spec import load_spec

    path = write(tmp_path, text)
    return path, load_spec(path)


def _designs(spec):
    from symfdi.pipeline import design_all
    return design_all(spec)


# -- item 2: a run that overflows stops with exit 3 -----------------------------------
def test_unstable_run_exits_3_names_time_and_quantity_and_writes_nothing(tmp_path, capsys):
    path = write(tmp_path, UNSTABLE + "duration = 800.0\n[scenario.threshold]\nvalue = 1.0\n"
                 "[[scenario.faults]]\nchannel = \"u1\"\nsize = 1.0\nstart = 400.0\n")
    out = tmp_path / "out"
    code, stdout, err = run(["simulate", path, "--out", out], capsys)
    assert code == 3, err
    assert err.count("\n") == 1 and str(path) in err
    assert "not finite from t = " in err and "plant state x" in err
    assert "nan" not in stdout.lower() and "FALSE ALARM" not in stdout
    assert "detected" not in stdout
    assert not out.exists()


def test_monte_carlo_threshold_refuses_a_diverged_realization(tmp_path):
    _, spec = _spec(tmp_path, UNSTABLE + "samples = 800\n[scenario.noise]\n"
                    "measurement = 0.1\n[scenario.threshold]\nruns = 10\n")
    sc = parse_scenario(spec.scenario, spec)
    setup = prepare(sc, _designs(spec))
    with pytest.raises(NonFiniteError, match="realization 0 of 10: not finite from") as e:
        monte_carlo(setup, 10, rate=0.1, progress=False)
    assert e.value.exit_code == 3


def test_threshold_for_rate_refuses_non_finite_peaks():
    peaks = np.r_[np.linspace(0.0, 1.0, 99), np.nan]
    with pytest.raises(NonFiniteError, match="1 of the 100 fault-free peaks"):
        threshold_for_rate(peaks, 0.01)


# -- item 3: memory and work limits ----------------------------------------------------
def test_max_memory_option_refuses_the_run(tmp_path, capsys):
    path = write(tmp_path, STABLE + "duration = 1.0\n[scenario.threshold]\nvalue = 1.0\n")
    out = tmp_path / "out"
    code, _, err = run(["simulate", path, "--out", out, "--max-memory", "10K"], capsys)
    assert code == 2, err
    assert f"{path}: scenario.duration: the simulation needs about" in err
    assert "over the limit of 10 KiB (--max-memory)" in err and err.count("\n") == 1
    assert not out.exists()
    code, _, err = run(["simulate", path, "--out", out, "--max-memory", "1G"], capsys)
    assert code == 0, err
    assert (out / "summary.csv").is_file()


def test_monte_carlo_runs_over_the_memory_budget(tmp_path, capsys):
    path = write(tmp_path, STABLE + "duration = 1.0\n[scenario.noise]\nmeasurement = 0.1\n"
                 "[scenario.threshold]\nruns = 100000\n")
    code, _, err = run(["simulate", path, "--out", tmp_path / "o", "--max-memory", "1M"],
                       capsys)
    assert code == 2, err
    assert "scenario.threshold.runs: the simulation needs about" in err
    assert "100000 Monte-Carlo runs x 101 samples" in err and "lower runs" in err


@pytest.mark.parametrize("size", ["0", "1x", "-2G", "G", ""])
def test_bad_max_memory(size, tmp_path, capsys):
    path = write(tmp_path, STABLE + "duration = 1.0\n[scenario.threshold]\nvalue = 1.0\n")
    code, _, err = run(["simulate", path, "--out", tmp_path / "o", f"--max-memory={size}"],
                       capsys)
    assert code == 2 and "--max-memory: must be a positive size" in err


def test_a_billion_samples_is_refused_before_allocating(tmp_path):
    _, spec = _spec(tmp_path, STABLE + "samples = 1000000000\n[scenario.threshold]\n"
                    "value = 1.0\n")
    sc = parse_scenario(spec.scenario, spec)
    with pytest.raises(SpecError, match=r"needs about \d.* GiB of memory \(1000000000 "
                       r"samples\), over the limit of 64 GiB") as e:
        simulate(sc, _designs(spec), max_memory="64G")
    assert e.value.key == "scenario.samples" and e.value.file == spec.file


def test_work_limit_names_substeps_or_length(tmp_path):
    _, spec = _spec(tmp_path, STABLE + "samples = 10001\nsubsteps = 5000\n"
                    "[scenario.threshold]\nvalue = 1.0\n")
    designs = _designs(spec)
    sc = parse_scenario(spec.scenario, spec)
    with pytest.raises(SpecError, match=r"needs 5e\+07 internal steps \(10001 samples x "
                       r"5000 substeps x 1 observer\(s\)\), over the limit of 2e\+07") as e:
        simulate(sc, designs)
    assert e.value.key == "scenario.substeps"
    small = parse_scenario({"samples": 50, "model": "linear", "threshold": {"value": 1.0}},
                           spec)
    with pytest.raises(SpecError, match="over the limit of 10;") as e:
        simulate(small, designs, max_work=10)
    assert e.value.key == "scenario.samples"
    with pytest.raises(SpecError, match="allowed range is \\[1, 5000\\]"):
        prepare(small, designs, substeps=10**6)


def test_monte_carlo_work_limit(tmp_path):
    _, spec = _spec(tmp_path, STABLE + "samples = 100\n[scenario.noise]\nmeasurement = 0.1\n"
                    "[scenario.threshold]\nruns = 1000\n")
    sc = parse_scenario(spec.scenario, spec)
    with pytest.raises(SpecError, match="Monte-Carlo thresholds need 1e\\+05 internal") as e:
        simulate(sc, _designs(spec), max_work=500)
    assert e.value.key == "scenario.threshold.runs"


def test_memory_budget_and_sizes():
    avail = available_memory()
    assert avail is None or avail > 0
    budget, source = memory_budget()
    assert budget > 0 and (avail is None or budget <= avail)
    assert memory_budget("2G") == (2 * 2**30, "--max-memory")
    assert parse_size("512M") == 512 * 2**20 and parse_size("1.5GiB") == 3 * 2**29
    assert parse_size("100000") == 100000 and parse_size(4096) == 4096
    with pytest.raises(SpecError, match="positive size"):
        parse_size("2 apples")


def test_estimate_of_a_small_run_fits(tmp_path):
    _, spec = _spec(tmp_path, STABLE + "samples = 101\n[scenario.threshold]\nvalue = 1.0\n")
    sc = parse_scenario(spec.scenario, spec)
    setup = prepare(sc, _designs(spec))
    est = check_limits(sc, setup.engine, max_memory="1M")
    assert 0 < est["run"] < 2**20 and est["monte_carlo"] == 0 and est["work"] == 101


# -- item 4: every number within a range where the computation stays finite -----------
_DEL = tss._DEL
RANGES = [
    ({"duration": 1e308}, "scenario.duration", r"1e\+308 is out of range: .*\(0, 1e\+09\] s"),
    ({"duration": 1e30}, "scenario.duration", "is out of range"),
    ({"duration": 1e8}, "scenario.duration", r"gives 1e\+11 samples .* more than the 1e\+09"),
    ({"duration": 10**400}, "scenario.duration", "is too large"),
    ({"duration": _DEL, "samples": 10**30}, "scenario.samples",
     r"is out of range: the allowed range is \[2, 1000000000\]"),
    ({"sample_time": 1e300}, "scenario.sample_time", "is out of range"),
    ({"evaluate_from": 1e308}, "scenario.evaluate_from", "is out of range"),
    ({"evaluate_from": 0.5}, "scenario.evaluate_from", r"after the last sample \(0.2 s\)"),
    ({"confirm": 10**30}, "scenario.confirm", r"the allowed range is \[1, 201\]"),
    ({"confirm": 202}, "scenario.confirm", "out of range"),
    ({"substeps": 10**6}, "scenario.substeps", r"the allowed range is \[1, 5000\]"),
    ({"seed": 2**63 - 1}, "scenario.seed", r"\[0, 4294967295\]"),
    ({"noise": {"measurement": 0.1, "seed": 2**63}}, "scenario.noise.seed", "out of range"),
    ({"inputs": {"VA": {"type": "noise", "std": 1, "seed": 2**40}}},
     "scenario.inputs.VA.seed", "out of range"),
    ({"noise": {"measurement": 1e300}}, "scenario.noise.measurement",
     r"the allowed range is \[0, 1e\+100\]"),
    ({"noise": {"process": {"IA": 1e200}}}, "scenario.noise.process.IA", "out of range"),
    ({"inputs": {"VA": {"type": "sine", "amplitude": 1, "frequency": 1e308}}},
     "scenario.inputs.VA.frequency", "out of range"),
    ({"inputs": {"VA": 1e300}}, "scenario.inputs.VA", r"\[-1e\+100, 1e\+100\]"),
    ({"inputs": {"VA": {"type": "step", "final": 1, "time": 1e300}}},
     "scenario.inputs.VA.time", "out of range"),
    ({"inputs": {"VA": {"type": "piecewise", "times": [0, 1e300], "values": [1, 2]}}},
     "scenario.inputs.VA.times[1]", "out of range"),
    ({"inputs": {"VA": {"type": "csv", "file": "huge.csv", "column": "VA"}}},
     "scenario.inputs.VA.file", "beyond"),
    ({"initial_state": {"IA": -1e300}}, "scenario.initial_state.IA", "out of range"),
    ({"faults": [{"channel": "f_VA", "size": 1e300, "start": 0.1}]},
     "scenario.faults[0].size", "out of range"),
    ({"faults": [{"channel": "f_VA", "size": 1.0, "start": 1e308}]},
     "scenario.faults[0].start", "out of range"),
    ({"faults": [{"channel": "f_VA", "size": 1.0, "start": 10**400}]},
     "scenario.faults[0].start", "is too large"),
    ({"faults": [{"channel": "f_VA", "size": 1.0, "start": 0.5}]},
     "scenario.faults[0].start", r"after the last sample \(0.2 s\)"),
    ({"faults": [{**tss.F0, "end": 1e308}]}, "scenario.faults[0].end", "out of range"),
    ({"observer": {"lo": {"filter": 1e308}}}, "scenario.observer.lo.filter", "out of range"),
    ({"observer": {"lo": {"threshold": 1e300}}}, "scenario.observer.lo.threshold",
     "out of range"),
    ({"threshold": {"value": 1e300}}, "scenario.threshold.value", "out of range"),
    ({"threshold": {"mode": "fault_free", "margin": 1e300}}, "scenario.threshold.margin",
     "out of range"),
    ({"threshold": {"mode": "fault_free", "runs": 10**12}}, "scenario.threshold.runs",
     r"\[10, 100000000\]"),
    ({"isolation": {"signatures": {"a": {"lo": 1}}, "window": 1e308}},
     "scenario.isolation.window", "out of range"),
    ({"controller": {"Q": 1e308}}, "scenario.controller.Q", r"entry \[0, 0\] = 1e\+308"),
    ({"controller": {"kind": "gain", "K": [[1.0, 1e300]]}}, "scenario.controller.K",
     "out of range"),
]


@pytest.mark.parametrize("changes,key,message", RANGES,
                         ids=[f"{k}:{m[:24]}" for _, k, m in RANGES])
def test_range(changes, key, message, tmp_path):
    (tmp_path / "huge.csv").write_text("t,VA\n0,1\n1,1e300\n")
    sym = tss.builtin("dc_motor")
    lm = sym.linearize()
    spec = tss.ref.fake_spec(lm, sym, ["lo", "ko"], lm.discretize(1e-3))
    raw = copy.deepcopy(tss.BASE)
    for path, value in changes.items():
        tss._set(raw, path, value)
    with pytest.raises(SpecError, match=message) as info:
        parse_scenario(raw, spec, file=str(tmp_path / "spec.toml"))
    assert info.value.key == key and info.value.file == str(tmp_path / "spec.toml")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("line", ["duration = 1e308", "duration = 1e30",
                                  "duration = 1.0\nevaluate_from = 1e308",
                                  "duration = 1.0\nconfirm = 9223372036854775807"])
def test_extreme_values_exit_2_on_the_command_line(line, tmp_path, capsys):
    path = write(tmp_path, STABLE + line + "\n[scenario.threshold]\nvalue = 1.0\n")
    code, _, err = run(["simulate", path, "--out", tmp_path / "o"], capsys)
    assert code == 2, err
    assert err.startswith(f"symfdi: error: {path}: scenario.") and "allowed range" in err


def test_isolation_window_longer_than_the_run():
    from symfdi.simulation.residuals import Evaluation

    norm = np.r_[np.zeros(5), np.ones(5)]
    ev = Evaluation("a", "luenberger", "output", ("r",), 0.5, "fixed", {}, 0.0, 1.0, False,
                    None, 5, 5e-3, 0.0, 0)
    iso = isolate({"a": ev}, {"a": norm}, {"h": {"a": 1}}, 1e9, sample_time=1e-300)
    assert iso.hypothesis == "h"


def test_capped_substeps():
    from symfdi.simulation.engine import _capped_steps

    assert _capped_steps(float("inf"), 50) == 50 and _capped_steps(float("nan"), 50) == 50
    assert _capped_steps(0.0, 50) == 1 and _capped_steps(3.2, 50) == 4


# -- item 9: errors found while preparing the run name the spec file -------------------
def test_sample_time_mismatch_names_the_file(tmp_path, capsys):
    text = STABLE.replace('kind = "luenberger"\npoles = [-5.0, -6.0]',
                          'kind = "kalman"\ntime = "discrete"\nQ = [1.0, 1.0]\nR = [1.0, 1.0]')
    path = write(tmp_path, text + "duration = 1.0\nsample_time = 0.02\n"
                 "[scenario.threshold]\nvalue = 1.0\n")
    code, _, err = run(["simulate", path, "--out", tmp_path / "o"], capsys)
    assert code == 2, err
    assert err.startswith(f"symfdi: error: {path}: scenario.sample_time: observer 'lo'")
    assert err.count("\n") == 1


def test_bad_signal_for_the_observer_names_the_file(tmp_path, capsys):
    path = write(tmp_path, STABLE + "duration = 1.0\n[scenario.threshold]\nvalue = 1.0\n"
                 "[scenario.observer.lo]\nsignal = \"injection\"\n")
    code, _, err = run(["simulate", path, "--out", tmp_path / "o"], capsys)
    assert code == 2, err
    assert err.startswith(f"symfdi: error: {path}: scenario.observer.lo.signal:")
