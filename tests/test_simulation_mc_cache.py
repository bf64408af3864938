"""The Monte-Carlo thresholds of ``symfdi simulate`` in the user cache
(symfdi.simulation.run.monte_carlo(cache=True), symfdi._cache.canonical): a second
run of an unchanged fault-free scenario reads them instead of running JAX again,
with the same numbers; anything the runs depend on gives a new entry."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from symfdi import _cache
from symfdi.pipeline import design_all
from symfdi.simulation import parse_scenario
from symfdi.simulation.run import _mc_content, monte_carlo, prepare, simulate
from tests._cli import MEASURED, luenberger, run, write

SPEC = MEASURED + luenberger() + """
[scenario]
model = "linear"
samples = 60
[scenario.noise]
measurement = 0.1
seed = {seed}
[scenario.threshold]
runs = 10
[[scenario.faults]]
channel = "u1"
size = {size}
start_sample = 30
"""


def _setup(tmp_path, seed=1, size=1.0, name="toy.toml"):
    from symfdi.spec import load_spec

    path = write(tmp_path, SPEC.format(seed=seed, size=size), name)
    spec = load_spec(path)
    return spec, prepare(parse_scenario(spec.scenario, spec), design_all(spec))


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv(_cache.ENV, str(tmp_path / "cache"))
    return tmp_path / "cache" / "montecarlo"


def test_second_run_reads_the_same_thresholds(tmp_path, folder):
    _, st = _setup(tmp_path)
    first = monte_carlo(st, 10, rate=0.25, progress=False, cache=True)
    assert not first.cached and len(list(folder.glob("*.pickle"))) == 1
    again = monte_carlo(st, 10, rate=0.25, progress=False, cache=True)
    assert again.cached and again.thresholds == first.thresholds
    assert all(np.array_equal(again.peaks[k], first.peaks[k]) for k in first.peaks)
    # without the cache: computed, the same numbers
    plain = monte_carlo(st, 10, rate=0.25, progress=False)
    assert not plain.cached and plain.thresholds == first.thresholds


def test_the_key_follows_what_the_runs_depend_on(tmp_path, folder):
    _, st = _setup(tmp_path)
    monte_carlo(st, 10, rate=0.25, progress=False, cache=True)
    # another fault: the fault-free runs are the same
    _, st_fault = _setup(tmp_path, size=3.0, name="fault.toml")
    assert monte_carlo(st_fault, 10, rate=0.25, progress=False, cache=True).cached
    # another noise seed, rate or number of runs: computed again
    _, st_seed = _setup(tmp_path, seed=2, name="seed.toml")
    assert not monte_carlo(st_seed, 10, rate=0.25, progress=False, cache=True).cached
    assert not monte_carlo(st, 10, rate=0.5, progress=False, cache=True).cached
    assert not monte_carlo(st, 12, rate=0.25, progress=False, cache=True).cached


def test_a_design_read_back_from_the_cache_gives_the_same_key(tmp_path):
    # a pickle of the object graph differs (shared parts, memory layout); the canonical form not
    spec, st = _setup(tmp_path)
    designs = design_all(spec)
    back = pickle.loads(_cache._dumps(designs))
    sc = st.scenario
    st_back = prepare(sc, back)
    a = repr(_cache.canonical(_mc_content(st, 10, 0.25, 2)))
    b = repr(_cache.canonical(_mc_content(st_back, 10, 0.25, 2)))
    assert a == b
    with pytest.raises(TypeError):
        _cache.canonical(object())


def test_cli_second_run_says_cached_and_writes_the_same_files(tmp_path, folder, capsys):
    path = write(tmp_path, SPEC.format(seed=1, size=1.0))
    outs = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        code, stdout, err = run(["simulate", path, "--out", out], capsys)
        assert code == 0, err
        outs.append((out, stdout))
    assert "from the user cache" not in outs[0][1] and "from the user cache" in outs[1][1]
    for f in ("lo.csv", "plant.csv", "summary.csv"):
        assert (outs[0][0] / f).read_bytes() == (outs[1][0] / f).read_bytes()


def test_library_simulate_does_not_cache_by_default(tmp_path, folder):
    _, st = _setup(tmp_path)
    res = simulate(st.scenario, setup=st, progress=False)
    assert res.monte_carlo is not None and not res.monte_carlo.cached
    assert not folder.exists()
