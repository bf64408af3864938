"""``symfdi.simulate(..., backend=...)``: the engine of a single run through the API.

The numpy loop and the JAX scan evaluate the same step (the engine's agreement is
tested in test_simulation.py); here: the API passes the choice on, also to a
``reuse``d simulator (whose compiled function it keeps), and refuses a bad name.
"""

from __future__ import annotations

import numpy as np
import pytest

import symfdi
from symfdi.errors import SpecError

pytest.importorskip("jax")


@pytest.fixture(scope="module")
def motor_smo():
    motor = symfdi.builtin_plant("dc_motor", sample_time=1e-3)
    return motor, symfdi.design(motor, "smo-utkin", "SMO", M=[200.0, 50.0], delta=5e-3)


def _scenario(size):
    return {"samples": 80, "model": "linear", "substeps": 10,
            "inputs": {"VA": {"type": "step", "final": 12.0}}, "unknown_inputs": {"ML": 0.1},
            "noise": {"measurement": {"IA": 0.01, "omega": 0.1}, "seed": 5},
            "faults": [{"channel": "f_VA", "size": size, "start_sample": 40}],
            "threshold": {"value": 1.0}}


def test_jax_backend_runs_the_same_scenario_as_numpy(motor_smo):
    motor, smo = motor_smo
    a = symfdi.simulate(motor, smo, _scenario(0.5), backend="numpy")
    b = symfdi.simulate(motor, smo, _scenario(0.5), backend="jax")
    assert getattr(a.setup.engine, "_jax_trace_fn", None) is None       # numpy: nothing compiled
    assert b.setup.engine._jax_trace_fn is not None
    scale = np.abs(a.residual("SMO")).max()
    np.testing.assert_allclose(b.residual("SMO"), a.residual("SMO"), rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(b.trace.observers["SMO"]["fhat"], a.trace.observers["SMO"]["fhat"],
                               rtol=0, atol=1e-9 * np.abs(a.trace.observers["SMO"]["fhat"]).max())


def test_reuse_keeps_the_compiled_jax_simulator(motor_smo):
    motor, smo = motor_smo
    first = symfdi.simulate(motor, smo, _scenario(0.5), backend="jax")
    fn = first.setup.engine._jax_trace_fn
    again = symfdi.simulate(motor, smo, _scenario(2.0), reuse=first, backend="jax")
    assert again.setup.engine._jax_trace_fn is fn
    ref = symfdi.simulate(motor, smo, _scenario(2.0), backend="numpy")
    scale = np.abs(ref.residual("SMO")).max()
    np.testing.assert_allclose(again.residual("SMO"), ref.residual("SMO"), rtol=0, atol=1e-9 * scale)
    assert not np.allclose(again.residual("SMO"), first.residual("SMO"))   # the new fault ran


def test_unknown_backend_is_refused(motor_smo):
    motor, smo = motor_smo
    with pytest.raises(SpecError, match="unknown backend 'gpu'") as err:
        symfdi.simulate(motor, smo, _scenario(0.5), backend="gpu")
    assert err.value.key == "backend"
