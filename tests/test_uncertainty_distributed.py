"""``symfdi sweep --scheduler``: the same sweep in-process and on a Dask LocalCluster of
two workers gives the same records bit for bit (fixed-size chunks, the same per-point
code); without dask installed the option is a clear exit 2."""

from __future__ import annotations

import builtins
import json

import pytest

from symfdi.uncertainty import sweep as sw
from symfdi.cli import main
from symfdi.uncertainty import sweep_spec
from tests.test_sweep import ROOT, _spec

pytestmark = pytest.mark.filterwarnings("ignore::symfdi.errors.SymfdiWarning",
                                        "ignore::DeprecationWarning")
SWEEP = {"detection": False, "plots": False, "points": 5, "seed": 4,
         "parameters": {"mu13": {"distribution": "uniform", "low": 0.4, "high": 0.6},
                        "mu20": {"values": [0.6, 0.7]}}}


def test_local_cluster_gives_the_in_process_records(monkeypatch):
    dd = pytest.importorskip("dask.distributed")
    monkeypatch.setattr(sw, "CHUNK", 3)                 # 10 points: 4 chunks
    spec = _spec("three_tank.toml", SWEEP)
    local = sweep_spec(spec, SWEEP)
    with dd.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                         dashboard_address=None) as cluster:
        remote = sweep_spec(spec, SWEEP, scheduler=cluster.scheduler_address)
    assert len(remote.points) == 10
    assert [r["index"] for r in remote.points] == list(range(10))
    assert json.dumps(remote.document()) == json.dumps(local.document())   # bit for bit


def test_scheduler_without_dask_is_exit_2(monkeypatch, capsys):
    real = builtins.__import__

    def no_dask(name, *a, **k):
        if name.startswith("dask"):
            raise ImportError(name)
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_dask)
    rc = main(["sweep", str(ROOT / "design" / "three_tank.toml"), "--scheduler",
               "tcp://127.0.0.1:1", "--out", "/nonexistent-never-written"])
    err = capsys.readouterr().err
    assert rc == 2 and "--scheduler" in err and "symfdi[dask]" in err
    assert len(err.strip().splitlines()) == 1
