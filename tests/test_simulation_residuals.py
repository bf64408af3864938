"""symfdi.simulation.residuals.lowpass: the first-order filter of the residuals, by its
own loop (no scipy.signal import) rounding exactly as scipy.signal.lfilter."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy.signal import lfilter

from symfdi.simulation import residuals


@pytest.mark.parametrize("shape", [(1001, 2), (300,), (57, 3)])
@pytest.mark.parametrize("a", [0.9048374180359595, 0.5, 1e-3])
def test_lowpass_rounds_as_lfilter(shape, a):
    x = np.random.default_rng(7).standard_normal(shape) * 1e3
    assert np.array_equal(residuals.lowpass(x, a), lfilter([1.0 - a], [1.0, -a], x, axis=0))


def test_lowpass_of_a_long_signal_and_without_filter(monkeypatch):
    x = np.random.default_rng(8).standard_normal((40, 2))
    short = residuals.lowpass(x, 0.8)
    monkeypatch.setattr(residuals, "LOWPASS_LOOP_MAX", 10)     # lfilter's path
    assert np.array_equal(residuals.lowpass(x, 0.8), short)
    assert residuals.lowpass(x, 0.0) is x


def test_lowpass_needs_no_scipy_signal():
    code = ("import sys, numpy as np; from symfdi.simulation.residuals import lowpass; "
            "lowpass(np.ones((1001, 2)), 0.9); print('scipy.signal' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"
