"""The user cache (symfdi._cache): where it is, what a key depends on, corrupt and
foreign entries, and the design cache of ``symfdi simulate``
(symfdi.pipeline.design_all_cached) never returning a stale design."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from symfdi import _cache, pipeline
from symfdi.spec import load_spec

SPEC = """
[plant]
name = "motor"
A = [[-2.0, 1.0], [0.0, -3.0]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0]]

[observers.lo]
kind = "luenberger"
speedup = {speedup}

[observers.kf]
kind = "kalman"
"""


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "cache"
    monkeypatch.setenv(_cache.ENV, str(folder))
    return folder


def _spec(tmp_path, speedup=2.0):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC.format(speedup=speedup))
    return load_spec(path)


def test_cache_dir_follows_the_variable_then_xdg_then_home(tmp_path, monkeypatch):
    monkeypatch.setenv(_cache.ENV, str(tmp_path / "x"))
    assert _cache.cache_dir("designs") == tmp_path / "x" / "designs"
    for off in ("off", "0", "", "None"):
        monkeypatch.setenv(_cache.ENV, off)
        assert _cache.cache_dir("designs") is None
    monkeypatch.delenv(_cache.ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert _cache.cache_dir("jax") == tmp_path / "xdg" / "symfdi" / "jax"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/is/ignored")
    assert _cache.cache_dir("jax") == Path.home() / ".cache" / "symfdi" / "jax"


def test_cached_computes_once_then_reads(cache):
    calls = []
    compute = lambda: calls.append(1) or {"x": np.arange(3.0)}
    first = _cache.cached("t", ("a", 1), compute)
    again = _cache.cached("t", ("a", 1), compute)
    other = _cache.cached("t", ("a", 2), compute)
    assert len(calls) == 2 and np.array_equal(again["x"], first["x"])
    assert other["x"] is not first["x"] and len(list((cache / "t").glob("*.pickle"))) == 2


@pytest.mark.parametrize("damage", ["garbage", "other key", "empty"])
def test_a_corrupt_or_foreign_entry_is_ignored_and_rewritten(cache, damage):
    _cache.cached("t", "k", lambda: 1)
    (path,) = (cache / "t").glob("*.pickle")
    if damage == "garbage":
        path.write_bytes(b"not a pickle")
    elif damage == "empty":
        path.write_bytes(b"")
    else:
        path.write_bytes(_cache._dumps({"key": "another", "value": 666}))
    assert _cache.cached("t", "k", lambda: 2) == 2
    assert _cache.cached("t", "k", lambda: 3) == 2      # rewritten


def test_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv(_cache.ENV, "off")
    calls = []
    for _ in range(2):
        _cache.cached("t", "k", lambda: calls.append(1))
    assert len(calls) == 2 and not any(tmp_path.iterdir())


def test_only_the_newest_entries_are_kept(cache, monkeypatch):
    monkeypatch.setattr(_cache, "MAX_DESIGNS", 3)
    for i in range(5):
        _cache.cached("t", i, lambda: i)
    assert len(list((cache / "t").glob("*.pickle"))) == 3


def test_design_cache_returns_the_same_designs_without_designing(cache, tmp_path,
                                                                 monkeypatch):
    spec = _spec(tmp_path)
    first = pipeline.design_all_cached(spec)

    def refuse(spec):
        raise AssertionError("designed again")

    monkeypatch.setattr(pipeline, "design_all", refuse)
    again = pipeline.design_all_cached(_spec(tmp_path))
    assert [d.name for d in again] == ["lo", "kf"]
    for a, b in zip(first, again):
        assert a.kind == b.kind and set(a.matrices) == set(b.matrices)
        assert all(np.array_equal(a.matrices[k], b.matrices[k]) for k in a.matrices)
        assert not b.matrices["L"].flags.writeable           # still immutable
        assert [c.detail for c in a.conditions] == [c.detail for c in b.conditions]
        assert a.warnings == b.warnings


def test_design_cache_never_returns_a_stale_design(cache, tmp_path):
    slow = pipeline.design_all_cached(_spec(tmp_path, speedup=2.0))
    fast = pipeline.design_all_cached(_spec(tmp_path, speedup=5.0))
    direct = pipeline.design_all(_spec(tmp_path, speedup=5.0))
    p_slow = np.sort(np.real(slow[0].observer_poles))
    p_fast = np.sort(np.real(fast[0].observer_poles))
    assert np.allclose(p_fast, np.sort(np.real(direct[0].observer_poles)))
    assert np.allclose(p_fast, 2.5 * p_slow)


def test_a_changed_library_or_source_changes_the_key(cache, monkeypatch):
    key = _cache.content_key("designs", "same")
    env = _cache._environment()
    monkeypatch.setattr(_cache, "_environment", lambda: env[:2] + (("numpy", "0"),) + env[3:])
    assert _cache.content_key("designs", "same") != key


def test_simulate_turns_on_jax_persistent_cache_in_the_cache_folder(tmp_path):
    code = ("import jax; from symfdi.simulation.batch import compilation_cache; "
            "compilation_cache(); print(jax.config.jax_compilation_cache_dir)")
    env = {**os.environ, _cache.ENV: str(tmp_path / "c")}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True).stdout.strip()
    assert out == str(tmp_path / "c" / "jax")
    env["JAX_COMPILATION_CACHE_DIR"] = str(tmp_path / "mine")   # the user's own setting
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True).stdout.strip()
    assert out == str(tmp_path / "mine")
