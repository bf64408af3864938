"""The batched chunk (symfdi.uncertainty.batched): the scenario runs of a chunk simulated
together equal the per-point runs (traces within 1e-12 relative of their scale, the same
detection outcomes), and the stacked eigenvalues equal the per-matrix ones."""

from __future__ import annotations

import numpy as np
import pytest

from symfdi.uncertainty import sweep as sw
from symfdi.uncertainty.batched import batched_poles, detection_runs
from tests.test_sweep import _data, ROOT

pytestmark = pytest.mark.filterwarnings("ignore::symfdi.errors.SymfdiWarning")


@pytest.fixture(scope="module")
def tank_chunk():
    """Three points of the three-tank (its levels are solved for: the operating point
    moves), a 260 s scenario (the leak at 200 s)."""
    from symfdi.spec import spec_from_dict

    data = _data("three_tank.toml")
    data["scenario"]["duration"] = 260.0
    data["sweep"] = {"plots": False, "parameters": {"mu13": {"values": [0.45, 0.55]},
                                                    "mu20": {"values": [0.6]}}}
    spec = spec_from_dict(data, file=str(ROOT / "design" / "three_tank.toml"))
    ctx = sw.context(spec)
    plants = [sw._perturbed(spec, ctx.plan, i)[0] for i in range(len(ctx.plan.values))]
    return ctx, plants


def test_batched_runs_equal_the_per_point_runs(tank_chunk):
    ctx, plants = tank_chunk
    batched = detection_runs(ctx, plants, ctx.fixed)
    assert len(batched) == 2
    for plant, b in zip(plants, batched):
        ref = ctx._simulate(plant, ctx.designs, ctx.fixed)
        assert not isinstance(b, str) and not isinstance(ref, str)
        for name, ev in ref.evaluations.items():
            eb = b.evaluations[name]
            assert (eb.threshold, eb.false_alarm, eb.detection_time) == \
                (ev.threshold, ev.false_alarm, ev.detection_time)
            s_ref, s_b = ref.signals[name][0], b.signals[name][0]
            scale = np.max(np.abs(s_ref))
            assert scale > 0 and np.max(np.abs(s_b - s_ref)) <= 1e-12 * scale
        assert np.max(np.abs(b.trace.x - ref.trace.x)) <= 1e-12 * np.max(np.abs(ref.trace.x))
    # the records of the chunk, batched or not, say the same
    one = sw.evaluate_chunk(ctx, [1], batched=True)[0]
    ref = sw.evaluate_chunk(ctx, [1], batched=False)[0]
    for name, o in ref["observers"].items():
        assert one["observers"][name]["detection"] == o["detection"]


def _same(a, b, path=()):
    """Two records agree: equal keys, strings, flags; numbers (and each list of numbers)
    within 1e-12 of the list's scale."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], path + (k,))
    elif isinstance(a, (list, tuple)) and a and all(
            isinstance(v, (int, float, complex)) and not isinstance(v, bool) for v in a):
        x, y = np.asarray(a, dtype=complex), np.asarray(b, dtype=complex)
        assert x.shape == y.shape and np.max(np.abs(x - y)) <= 1e-12 * np.max(np.abs(y)), path
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (u, v) in enumerate(zip(a, b)):
            _same(u, v, path + (i,))
    elif isinstance(a, float) and not isinstance(a, bool):
        assert abs(a - b) <= 1e-12 * abs(b), (path, a, b)
    else:
        assert a == b, (path, a, b)


@pytest.mark.parametrize("name, sweep", [
    ("wheelchair.toml", {"Jw": {"values": [0.2, 0.4]}, "Kcs": {"values": [2.5, 10.0]}}),
    ("three_tank.toml", {"mu13": {"values": [0.4, 0.6]}, "mu32": {"values": [0.45]}})])
def test_batched_records_equal_the_per_point_records(name, sweep):
    """Linearization (vmapped JAX Jacobians), closed-loop Newton (the wheelchair, under
    its LQR), error poles (stacked) and biases (one factorization) of a chunk."""
    from symfdi.spec import spec_from_dict

    data = _data(name)
    data["sweep"] = {"plots": False, "detection": False, "parameters": sweep}
    if name == "wheelchair.toml":      # its LMI twin adds design time, not coverage
        del data["observers"]["smo_lmi"], data["scenario"]["observer"]["smo_lmi"]
    spec = spec_from_dict(data, file=str(ROOT / "design" / name))
    ctx = sw.context(spec)
    idx = range(len(ctx.plan.values))
    batched = sw.evaluate_chunk(ctx, idx, batched=True)
    ref = sw.evaluate_chunk(ctx, idx, batched=False)
    assert any(r["observers"][d.name].get("bias") for r in ref for d in ctx.designs)
    for b, r in zip(batched, ref):
        _same(b, r)


def test_batched_poles_are_the_per_matrix_eigenvalues():
    rng = np.random.default_rng(0)
    mats = [rng.normal(size=(3, 3)), rng.normal(size=(2, 2)), rng.normal(size=(3, 3))]
    out = batched_poles(mats)
    for M, z in zip(mats, out):
        ref = sorted(np.linalg.eigvals(M), key=lambda v: (v.real, v.imag))
        assert np.allclose(z, ref, rtol=1e-12, atol=1e-14)
