"""symfdi.pipeline: every kind's pre-solve step and design run their linear algebra on
one BLAS thread from order SINGLE_THREAD_MIN_N on, and the previous limits are back
afterwards."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info

import symfdi
from symfdi._numerics import SINGLE_THREAD_MIN_N
from symfdi.analysis.conditions import Condition
from symfdi.observers import ObserverKind
from symfdi.observers.base import make_design
from symfdi.observers.registry import unregister_kind


def _threads():
    return sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})


class Probe(ObserverKind):
    """A kind that records the BLAS threads its conditions and design see."""

    name = "thread-probe"
    seen: list = []

    def conditions(self, plant, options):
        self.seen.append(("validate", _threads()))
        return (Condition("probe", True, "ok"),)

    def design(self, plant, name, options):
        self.seen.append(("design", _threads()))
        L = np.zeros((plant.n, plant.p))
        return make_design(name, self.name, plant, {"L": L}, observer_poles=plant.poles())

    def form(self, design):   # pragma: no cover - not simulated here
        raise NotImplementedError


@pytest.fixture
def probe():
    import scipy.linalg  # noqa: F401 - every BLAS of a design loaded
    import slycot  # noqa: F401

    kind = symfdi.register_kind(Probe())
    Probe.seen = []
    try:
        yield kind
    finally:
        unregister_kind(kind.name)


def _plant(n):
    A = -np.eye(n) + np.diag(np.ones(n - 1), 1)
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return symfdi.plant_from_matrices(A, np.ones((n, 1)), C)


@pytest.mark.parametrize("n", [SINGLE_THREAD_MIN_N, 2 * SINGLE_THREAD_MIN_N])
def test_design_runs_on_one_blas_thread_and_restores(probe, n):
    before = _threads()
    symfdi.design(_plant(n), "thread-probe", "p")
    assert Probe.seen == [("validate", [1]), ("design", [1])]
    assert _threads() == before


def test_small_designs_leave_the_threads_alone(probe):
    before = _threads()
    symfdi.design(_plant(SINGLE_THREAD_MIN_N - 1), "thread-probe", "p")
    assert Probe.seen == [("validate", before), ("design", before)]
