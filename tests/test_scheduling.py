"""Gain-scheduled observers (symfdi.scheduling, symfdi.export.scheduled,
symfdi.simulation.scheduled; docs/scheduling.md)."""

from __future__ import annotations

import json
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest

import symfdi
from symfdi.errors import ConditionError, SpecError
from symfdi.export.equations import observer_rhs
from symfdi.observers.base import make_design
from symfdi.scheduling import assemble
from tests._cli import run

ROOT = Path(__file__).resolve().parents[1]
TANK = ROOT / "design" / "three_tank.toml"
FAST = {"variable": "h1", "values": [0.3, 0.45], "solve": ["Q1"], "compare": False}


@pytest.fixture(scope="module")
def tank():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return symfdi.schedule(TANK, FAST)


def _inputs(obs, seed=0):
    rng = np.random.default_rng(seed)
    n_z, m, p, _ = obs.sizes
    return rng.normal(0.3, 0.1, n_z), rng.normal(3e-5, 1e-5, m), rng.normal(0.3, 0.1, p)


# -- the grid and the operating points -------------------------------------------------
def test_points_hold_the_variable_and_are_equilibria(tank):
    lo = tank.observers["luenberger"]
    for g, d in zip(lo.grid, lo.designs):
        op = d.plant.operating_point
        assert op["h1"] == pytest.approx(g, abs=1e-12)
        assert np.max(np.abs(d.plant.residual_op)) < 1e-12
    # Q1 is solved for: more inflow for the higher level
    assert lo.designs[1].plant.operating_point["Q1"] > lo.designs[0].plant.operating_point["Q1"]


def test_interpolation_identity_at_grid_points(tank):
    """At a grid point the scheduled observer is that point's design."""
    for obs in tank.observers.values():
        for j, (g, d) in enumerate(zip(obs.grid, obs.designs)):
            z, u, y = _inputs(obs, j)
            eq = observer_rhs(d, "numpy", "absolute")
            z_d = eq.state_from_estimate(z, u, y) if obs.rule == "nearest" else z
            out, x_hat, r = obs.step(g, z_d, u, y)
            np.testing.assert_allclose(out, eq.f(z_d, u, y), rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(x_hat, eq.x_hat(z_d, u, y), rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(r, eq.r(z_d, u, y), rtol=1e-12, atol=1e-15)


def test_linear_rule_interpolates_and_nearest_switches(tank):
    lo, uio = tank.observers["luenberger"], tank.observers["uio"]
    assert (lo.rule, uio.rule) == ("linear", "nearest")
    mid = float(np.mean(lo.grid))
    L = lo.at(mid)["L"]
    np.testing.assert_allclose(L, 0.5 * (lo.arrays["L"][0] + lo.arrays["L"][1]), rtol=1e-14)
    assert not np.allclose(L, lo.arrays["L"][0])
    assert uio.point(lo.grid[0] + 0.01) == 0 and uio.point(lo.grid[1] - 0.01) == 1
    assert uio.point(-1.0) == 0 and uio.point(9.0) == 1          # clamped
    # a switch keeps the estimate
    z, u, y = _inputs(uio)
    z1 = uio.transfer(0, 1, z, u, y)
    np.testing.assert_allclose(uio.step(lo.grid[1], z1, u, y)[1],
                               uio.step(lo.grid[0], z, u, y)[1], rtol=1e-12)


def test_stability_records_and_caveat(tank):
    lo = tank.observers["luenberger"]
    assert [r["where"] for r in lo.stability] == ["grid point", "midpoint", "grid point"]
    assert all(r["stable"] for r in lo.stability)
    assert "does not prove stability while" in lo.caveat


def _hand(A, name="lo"):
    pl = symfdi.plant_from_matrices(A, C=np.eye(2))
    return make_design(name, "luenberger", pl, {"L": np.zeros((2, 2))})


def test_stability_check_fails_between_stable_points():
    """Both ends stable, the interpolated midpoint [[-1, 5], [5, -1]] has a pole at 4."""
    ds = [_hand([[-1.0, 10.0], [0.0, -1.0]]), _hand([[-1.0, 0.0], [10.0, -1.0]])]
    with pytest.raises(ConditionError) as ei:
        assemble("lo", "s", "input", [0.0, 1.0], ds)
    assert ei.value.exit_code == 3
    assert "s = 0.5 (midpoint)" in str(ei.value) and "pole 4" in str(ei.value)
    obs = assemble("lo", "s", "input", [0.0, 1.0], ds, check=False)
    assert [r["stable"] for r in obs.stability] == [True, False, True]
    ok = assemble("lo", "s", "input", [0.0, 1.0], [ds[0], _hand([[-1.0, 9.0], [0.0, -1.0]])])
    assert all(r["stable"] for r in ok.stability)


# -- exports ----------------------------------------------------------------------------
def test_every_export_is_readable(tank, tmp_path):
    import jsonschema
    import scipy.io

    written = tank.write(tmp_path, ("json", "npz", "mat", "c"))
    assert len(written) == 12
    schema = json.loads((ROOT / "symfdi/export/scheduled.schema.json").read_text())
    for name, obs in tank.observers.items():
        doc = json.loads((tmp_path / f"{name}.json").read_text())
        jsonschema.validate(doc, schema)
        assert doc["schema"] == "symfdi.scheduled/1" and doc["rule"] == obs.rule
        assert doc["grid"] == [float(g) for g in obs.grid] and doc["caveat"]
        assert len(doc["points"]) == 2 and doc["points"][0]["schema"] == "symfdi.design/2"
        assert doc["operating_points"][1]["x_op"]["h1"] == pytest.approx(obs.grid[1])
        with np.load(tmp_path / f"{name}.npz", allow_pickle=False) as z:
            for k, a in obs.arrays.items():
                assert np.array_equal(z[k], a)
            assert str(z["rule"]) == obs.rule
        mat = scipy.io.loadmat(tmp_path / f"{name}.mat")
        key = "L" if obs.rule == "linear" else "A_z"
        a = obs.arrays[key]
        assert mat[key].shape == a.shape[1:] + (2,)           # rows x cols x grid
        assert np.array_equal(mat[key][:, :, 1], a[1])
        assert np.array_equal(mat["grid"].ravel(), obs.grid)
    with pytest.raises(jsonschema.ValidationError):
        bad = json.loads((tmp_path / "uio.json").read_text())
        bad["rule"] = "cubic"
        jsonschema.validate(bad, schema)


def _smo_pair():
    ds = []
    for a in (-1.0, -1.5):
        pl = symfdi.plant_from_matrices([[a, 2.0], [0.0, -3.0]], B=[[1.0], [0.5]],
                                        C=[[1.0, 0.0]], E_f=[[1.0], [0.0]])
        ds.append(symfdi.design(pl, "smo-edwards-spurgeon", "es", delta=0.01))
    return assemble("es", "Q", "input", [0.0, 1.0], ds)


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_c_matches_numpy(tank, tmp_path):
    from symfdi.export.scheduled import scheduled_files

    rng = np.random.default_rng(3)
    for obs in [*tank.observers.values(), _smo_pair()]:
        for fname, data in scheduled_files(obs, ("c",)).items():
            (tmp_path / fname).write_bytes(data)
        exe = tmp_path / obs.name
        cc = subprocess.run(["cc", "-Wall", "-Wextra", "-Werror", "-std=c99", "-o", str(exe),
                             str(tmp_path / f"{obs.name}_main.c"),
                             str(tmp_path / f"{obs.name}.c"), "-lm"],
                            capture_output=True, text=True)
        assert cc.returncode == 0, cc.stderr
        lo, hi = float(obs.grid[0]), float(obs.grid[-1])
        for s in (lo - 0.1, lo, 0.3 * lo + 0.7 * hi, 0.5 * (lo + hi), hi, hi + 0.1):
            z, u, y = _inputs(obs, int(rng.integers(1 << 30)))
            text = " ".join(repr(float(v)) for v in (s, *z, *u, *y))
            got = subprocess.run([str(exe)], input=text, capture_output=True, text=True,
                                 check=True).stdout.splitlines()
            for line, ref in zip(got, obs.step(s, z, u, y)):
                vals = np.array([float(t) for t in line.split()[1:]])
                scale = max(1.0, float(np.max(np.abs(ref))))
                np.testing.assert_allclose(vals, ref, rtol=1e-12, atol=1e-12 * scale)
            assert got[3] == f"point {obs.point(s)}"


# -- the command line -------------------------------------------------------------------
def _spec(tmp_path, schedule: str) -> Path:
    text = TANK.read_text()
    text = text[:text.index("[schedule]")] + schedule
    p = tmp_path / "tank.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("table, key", [
    ('[schedule]\nvariable = "h9"\nvalues = [0.2, 0.3]\n', "schedule.variable"),
    ('[schedule]\nvariable = "h1"\nvalues = [0.2, 0.3]\n', "schedule.solve"),
    ('[schedule]\nvariable = "h1"\nvalues = [0.3, 0.2]\nsolve = ["Q1"]\n',
     "schedule.values"),
    ('[schedule]\nvariable = "h1"\nrange = [0.2, 0.3]\nsolve = ["Q1"]\n', "schedule.points"),
    ('[schedule]\nvariable = "Q1"\nvalues = [1e-5, 2e-5]\nsolve = ["Q2"]\n',
     "schedule.solve"),
    ('[schedule]\nvariable = "h1"\nvalues = [0.2, 0.3]\nsolve = ["Q1"]\nobservers = ["x"]\n',
     "schedule.observers"),
    ('[schedule]\nvariable = "h1"\nvalues = [0.2, 0.3]\nsolve = ["Q1"]\nspeed = 1\n',
     "schedule.speed"),
])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, table, key):
    out = tmp_path / "out"
    rc, _, err = run(["schedule", _spec(tmp_path, table), "--out", out], capsys)
    assert rc == 2, err
    assert f": {key}" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_point_without_equilibrium_exits_3_naming_it(tmp_path, capsys):
    out = tmp_path / "out"
    spec = _spec(tmp_path, '[schedule]\nvariable = "h1"\nvalues = [-0.5, 0.3]\n'
                           'solve = ["Q1"]\ncompare = false\n')
    rc, _, err = run(["schedule", spec, "--out", out], capsys)
    assert rc == 3, err
    assert "h1 = -0.5" in err and "equilibrium" in err
    assert not out.exists()


def test_spec_without_schedule_is_refused():
    spec = symfdi.load_spec(ROOT / "design" / "dc_motor.toml")
    with pytest.raises(SpecError, match="no \\[schedule\\]"):
        symfdi.schedule(spec)


# -- fixed vs scheduled on the nonlinear plant ------------------------------------------
def test_fixed_vs_scheduled_false_alarms(tmp_path, capsys):
    """The plant moving from h1 = 0.2 to 0.5 m: the fixed design, made at 0.435 m,
    alarms; the scheduled one, exact at both ends, alarms far less."""
    spec = _spec(tmp_path, '[schedule]\nvariable = "h1"\nvalues = [0.2, 0.5]\n'
                           'solve = ["Q1"]\nobservers = ["luenberger"]\n'
                           '[schedule.run]\ndwell = 150.0\nramp = 100.0\n')
    out = tmp_path / "out"
    rc, text, err = run(["schedule", spec, "--out", out], capsys)
    assert rc == 0, err
    c = json.loads((out / "luenberger.json").read_text())["comparison"]
    assert c["samples"] == 401 and c["duration"] == 400.0
    fa, n = c["false_alarms"], c["alarm_samples"]
    assert fa["fixed"] >= 1 and n["fixed"] > 100
    assert n["scheduled"] < n["fixed"] / 10
    assert c["peak"]["scheduled"] < c["peak"]["fixed"]
    assert "fixed vs scheduled" in text and "caveat:" in text


def test_run_scheduled_counts_alarm_episodes():
    from symfdi.simulation.scheduled import alarm_count

    norm = np.array([0, 2, 2, 0, 0, 2, 0, 2, 2, 2], dtype=float)
    assert alarm_count(norm, 1.0) == (6, 3)
    assert alarm_count(norm, 1.0, confirm=2) == (3, 2)
    assert alarm_count(norm, 1.0, start=2) == (5, 3)


def test_run_scheduled_discrete_steps_match_the_step_function():
    from symfdi.simulation.scheduled import run_scheduled

    ds = [make_design("lo", "luenberger",
                      symfdi.plant_from_matrices([[a]], B=[[1.0]], C=[[1.0]], time="discrete",
                                                 sample_time=0.1), {"L": [[0.5 * a]]})
          for a in (0.5, 0.9)]
    obs = assemble("lo", "u", "input", [0.0, 1.0], ds)
    u = np.linspace(0.0, 1.0, 5).reshape(-1, 1)
    y = np.full((5, 1), 0.2)
    res = run_scheduled(obs, u, y, 0.1, sigma=lambda xh, uk, yk: float(uk[0]), x0=[0.0])
    z = np.zeros(1)
    for k in range(5):
        nxt, x_hat, r = obs.step(u[k, 0], z, u[k], y[k])
        assert res["xhat"][k] == pytest.approx(x_hat) and res["r"][k] == pytest.approx(r)
        z = nxt
    assert list(res["point"]) == [0, 0, 0, 1, 1]


# -- the fast runner equals the plain loop ------------------------------------------------
def _tank_signals(K=300, seed=1):
    rng = np.random.default_rng(seed)
    h1 = np.linspace(0.25, 0.5, K)
    y = np.stack([h1, 0.55 * h1, 0.77 * h1], 1) + 1e-4 * rng.normal(size=(K, 3))
    u = np.stack([3.5e-5 * np.sqrt(h1 / 0.435), np.full(K, 3.75e-5)], 1)
    return u, y


@pytest.mark.parametrize("name", ["luenberger", "uio"])
@pytest.mark.parametrize("points", [1, 2])
def test_fast_runner_matches_the_plain_loop(tank, name, points):
    """The precomputed / scanned runner gives the per-sample loop's x̂, r and σ within
    1e-10 relative to the signal's scale, and the same grid points."""
    from symfdi.simulation.scheduled import run_scheduled

    obs = tank.observers[name]
    if points == 1:
        obs = assemble(name, "h1", "state", [0.435], [tank.fixed[name]], check=False)
    u, y = _tank_signals()
    x0 = y[0] + np.array([0.01, -0.01, 0.005])
    ref = run_scheduled(obs, u, y, 1.0, sigma=lambda xh, uk, yk: float(xh[0]), x0=x0,
                        fast=False)
    new = run_scheduled(obs, u, y, 1.0, sigma=("state", 0), x0=x0)
    for k in ("xhat", "r", "sigma"):
        scale = float(np.max(np.abs(ref[k])))
        np.testing.assert_allclose(new[k], ref[k], rtol=0, atol=1e-10 * scale)
    assert np.array_equal(new["point"], ref["point"])
    if points == 2:
        assert set(ref["point"]) == {0, 1}          # the run crosses the switch


def test_fast_runner_input_variable_and_discrete():
    from symfdi.simulation.scheduled import run_scheduled

    ds = [make_design("lo", "luenberger",
                      symfdi.plant_from_matrices([[a, 0.1], [0.0, 0.5]], B=[[1.0], [0.2]],
                                                 C=[[1.0, 0.0]], time="discrete",
                                                 sample_time=0.1), {"L": [[0.5 * a], [0.1]]})
          for a in (0.5, 0.9)]
    obs = assemble("lo", "u", "input", [0.0, 1.0], ds)
    u = np.linspace(-0.2, 1.2, 40).reshape(-1, 1)
    y = np.sin(np.arange(40.0)).reshape(-1, 1)
    ref = run_scheduled(obs, u, y, 0.1, sigma=lambda xh, uk, yk: float(uk[0]), x0=[0.1, 0.0],
                        fast=False)
    new = run_scheduled(obs, u, y, 0.1, sigma=("input", 0), x0=[0.1, 0.0])
    for k in ("xhat", "r", "sigma"):
        np.testing.assert_allclose(new[k], ref[k], rtol=1e-12, atol=1e-14)
    assert np.array_equal(new["point"], ref["point"])


# -- the scenario's settings in the comparison ------------------------------------------
_SHORT = ('[schedule]\nvariable = "h1"\nvalues = [0.3, 0.45]\nsolve = ["Q1"]\n'
          'observers = ["luenberger"]\n[schedule.run]\ndwell = 40.0\nramp = 20.0\n')


def _with_scenario(tmp_path, extra: str, threshold: str | None = None) -> Path:
    text = TANK.read_text()
    text = text[:text.index("[schedule]")] + extra + _SHORT
    if threshold is not None:
        text = text.replace('[scenario.threshold]\nmode = "fault_free"\n', threshold)
    p = tmp_path / "tank.toml"
    p.write_text(text)
    return p


def _runner(tank, tmp_path, extra="", threshold=None):
    from types import SimpleNamespace

    from symfdi.scheduling.run import _Runner
    from symfdi.simulation.scenario import parse_scenario

    spec = symfdi.load_spec(_with_scenario(tmp_path, extra, threshold))
    parsed = parse_scenario(spec.scenario, spec, file=spec.file)
    pair = {"fixed": assemble("luenberger", "h1", "state", [0.435],
                              [tank.fixed["luenberger"]], check=False),
            "scheduled": tank.observers["luenberger"]}
    u, y = _tank_signals()
    return parsed, _Runner(parsed, {"luenberger": pair}, ("state", 0)), \
        SimpleNamespace(trace=SimpleNamespace(u=u, y=y, x=y[:1]))


def test_comparison_applies_filter_and_thresholds(tank, tmp_path):
    """The scenario's filter low-pass filters r; fixed and fault-free thresholds as
    the scenario sets them."""
    from symfdi.scheduling.run import _thresholds

    _, plain, first = _runner(tank, tmp_path)
    parsed, filt, _ = _runner(tank, tmp_path, "[scenario.observer.luenberger]\nfilter = 20.0\n")
    from symfdi.simulation.residuals import lowpass
    from symfdi.simulation.scheduled import run_scheduled

    a, b = plain(first.trace)["luenberger"], filt(first.trace)["luenberger"]
    tr = first.trace
    for w, obs in filt.runners["luenberger"].items():
        r = run_scheduled(obs, tr.u, tr.y, 1.0, sigma=("state", 0), x0=tr.x[0])["r"]
        np.testing.assert_allclose(a[w], np.linalg.norm(r, axis=1), rtol=1e-12)
        np.testing.assert_allclose(b[w], np.linalg.norm(lowpass(r, np.exp(-1.0 / 20.0)),
                                                        axis=1), rtol=1e-12)
        assert not np.allclose(a[w], b[w], rtol=1e-3)
    thr, src = _thresholds(parsed, filt, first, 5)
    assert src["luenberger"] == "2 x fault-free peak"
    for w in ("fixed", "scheduled"):
        assert thr["luenberger"][w] == pytest.approx(2 * np.max(b[w][5:]), rel=1e-6)
    parsed, run_, _ = _runner(tank, tmp_path, "", '[scenario.threshold]\nvalue = 0.0123\n')
    thr, src = _thresholds(parsed, run_, None, 5)
    assert thr["luenberger"] == {"fixed": 0.0123, "scheduled": 0.0123}
    assert src["luenberger"] == "fixed"


def test_comparison_monte_carlo_threshold(tmp_path):
    """mode = "monte_carlo": thresholds from fault-free noise realizations (their
    per-run peaks' quantile), not from the one run's 2 x peak."""
    spec = _with_scenario(tmp_path, "", '[scenario.threshold]\nmode = "monte_carlo"\n'
                                        'runs = 10\nfalse_alarm_rate = 0.1\n')
    c = symfdi.schedule(spec).comparison["luenberger"]
    assert c["threshold_source"] == ("Monte-Carlo: per-run false-alarm rate 0.1 over 10 "
                                     "fault-free runs")
    for w in ("fixed", "scheduled"):      # noise-level thresholds, far below the bias
        assert 1e-5 < c["threshold"][w] < 1e-2
    assert c["threshold"]["fixed"] != c["threshold"]["scheduled"]


def test_comparison_refuses_an_injection_signal(tmp_path, capsys):
    spec = _with_scenario(tmp_path, '[scenario.observer.luenberger]\nsignal = "fault"\n')
    rc, _, err = run(["schedule", spec, "--out", tmp_path / "out"], capsys)
    assert rc == 2, err
    assert "scenario.observer.luenberger.signal" in err and "output residual only" in err


# -- reading it back ------------------------------------------------------------------------
def test_load_scheduled_round_trip(tank, tmp_path):
    tank.write(tmp_path, ("json", "npz", "mat"))
    for name, obs in tank.observers.items():
        for ext in ("json", "npz", "mat"):
            back = symfdi.load_scheduled(tmp_path / f"{name}.{ext}")
            assert (back.name, back.kind, back.rule, back.variable, back.role, back.time) == \
                (obs.name, obs.kind, obs.rule, obs.variable, obs.role, obs.time)
            assert np.array_equal(back.grid, obs.grid)
            assert sorted(back.arrays) == sorted(obs.arrays)
            for k, a in obs.arrays.items():
                assert np.array_equal(back.arrays[k], a), (ext, k)
            assert [r["stable"] for r in back.stability] == [r["stable"] for r in obs.stability]
            assert len(back.designs) == (len(obs.grid) if ext == "json" else 0)
            z, u, y = _inputs(obs)
            s = 0.4 * obs.grid[0] + 0.6 * obs.grid[-1]
            for got, ref in zip(back.step(s, z, u, y), obs.step(s, z, u, y)):
                assert np.array_equal(got, ref)
            assert back.rate() == pytest.approx(obs.rate(), rel=1e-12)
    with pytest.raises(SpecError, match="load_design"):
        (tmp_path / "d.json").write_text(json.dumps({"schema": "symfdi.design/2"}))
        symfdi.load_scheduled(tmp_path / "d.json")
