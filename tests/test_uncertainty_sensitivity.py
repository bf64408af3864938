"""Sensitivities by automatic differentiation (symfdi.uncertainty.sensitivity): every
derivative against central finite differences of the sweep's own per-point computations
(CasADi linearization, Newton equilibrium, numpy error poles and bias) on the wheelchair
and the three-tank, within 1e-6 relative plus 1e-9 absolute."""

from __future__ import annotations

import json

import numpy as np
import pytest

from symfdi.errors import ConditionError
from symfdi.pipeline import design_all
from symfdi.spec import load_spec
from symfdi.uncertainty import point as pt
from symfdi.uncertainty.sensitivity import (_phi, eigenvalue_derivatives, fault_gain,
                                            frequency_gain, sensitivities)
from symfdi.uncertainty.sweep import signals_of
from tests.test_sweep import ROOT

pytestmark = pytest.mark.filterwarnings("ignore::symfdi.errors.SymfdiWarning")
RTOL, ATOL = 1e-6, 1e-9


def _quantities(spec, designs, plant, K, x_op, faults, sines=()):
    """Every quantity at ``plant`` as the sweep computes it: name → value (``sines``:
    (input, frequency [Hz]) of the scenario's sine inputs)."""
    lin = plant.linearize()
    out = {f"plant pole {i + 1}": z for i, z in enumerate(pt.plant_record(plant, lin, {})["poles"])}
    u, y, _ = pt.steady_state(plant, lin, K, x_op)
    sig = signals_of(spec, designs)
    for d in designs:
        out.update({f"{d.name} error pole {i + 1}": z
                    for i, z in enumerate(pt.error_poles(d, pt.model_for(d, lin)))})
        b = pt.bias(d, u, y, sig[d.name])["bias"]
        out.update({f"{d.name} {sig[d.name]}[{i}] bias": v for i, v in enumerate(b)})
        G = fault_gain(lin, _phi(d, sig[d.name]), K, faults)
        out.update({f"{d.name} {sig[d.name]}[{i}] per unit {plant.faults[j]}": G[i, c]
                    for i in range(G.shape[0]) for c, j in enumerate(faults)})
        for inp, hz in sines:
            s = 2j * np.pi * hz
            G = frequency_gain(lin, _phi(d, sig[d.name], s), K, s, plant.inputs.index(inp),
                               faults)
            src = [inp] + [plant.faults[j] for j in faults]
            out.update({f"{d.name} {sig[d.name]}[{i}] per unit {f} at {hz:g} Hz": G[i, c]
                        for i in range(G.shape[0]) for c, f in enumerate(src)})
    return out


@pytest.fixture(scope="module")
def computed():
    """Each plant's spec, nominal designs and sensitivities, computed once."""
    out = {}
    for name in ("wheelchair.toml", "three_tank.toml"):
        spec = load_spec(ROOT / "design" / name)
        designs = design_all(spec)
        out[name] = spec, designs, sensitivities(spec, designs)
    return out


@pytest.mark.parametrize("name, faults, sines", [("wheelchair.toml", [0], [("v", 0.1)]),
                                                 ("three_tank.toml", [0], [])])
def test_derivatives_match_central_differences(computed, name, faults, sines):
    spec, designs, res = computed[name]
    K = pt.controller_gain(spec)
    x_op = dict(designs[0].plant.operating_point)
    rows = {r["quantity"]: r for r in res.rows}
    assert len(res.swept) >= 3
    checked = 0
    for k in res.swept:                                   # the uncertain parameters
        p0 = spec.symbolic.parameters[k]
        h = 1e-3 * abs(p0)          # fourth-order central stencil: O(h^4) and rounding/h
        q = [_quantities(spec, designs, spec.symbolic.with_values(parameters={k: p0 + s * h}),
                         K, x_op, faults, sines) for s in (1, -1, 2, -2)]
        for label, r in rows.items():
            if r["derivative"] is None:
                continue
            v = [complex(qi[label]) for qi in q]
            fd = (8 * (v[0] - v[1]) - (v[2] - v[3])) / (12 * h)
            ad = complex(r["derivative"][k])
            assert abs(ad - fd) <= RTOL * abs(fd) + ATOL, (label, k, ad, fd)
            checked += 1
    assert checked >= 20 * len(res.swept) // 2
    assert all(any(f"at {hz:g} Hz" in label for label in rows) for _, hz in sines)


def test_nominal_values_are_the_sweeps(computed):
    """The traced error dynamics are the numpy ones (poles at nominal), the SMO's
    fault estimate is exact at nominal, and the wheelchair's steady states stay at
    rest (bias derivative 0 in every parameter); at the scenario's input frequency
    the fault estimate is exact at nominal (input gain 0, fault gain 1) but moves
    with the parameters, R most."""
    spec, designs, res = computed["wheelchair.toml"]
    lin = spec.symbolic.linearize()
    rows = {r["quantity"]: r for r in res.rows}
    for d in designs:
        for i, z in enumerate(pt.error_poles(d, lin)):
            assert complex(rows[f"{d.name} error pole {i + 1}"]["value"]) == \
                pytest.approx(z, rel=1e-9, abs=1e-9)
    assert rows["smo fault[0] per unit f_v"]["value"] == pytest.approx(1.0, rel=1e-9)
    assert all(v == 0 for v in rows["smo fault[0] bias"]["derivative"].values())
    rank = dict(res.ranking())
    assert [k for k, _ in rank["smo error poles"]][:2] == ["Jw", "Kcf"]
    assert abs(complex(rows["smo fault[0] per unit v at 0.1 Hz"]["value"])) < 1e-9
    assert complex(rows["smo fault[0] per unit f_v at 0.1 Hz"]["value"]) == \
        pytest.approx(1.0, abs=1e-9)
    gain = dict(rank["smo input gain at 0.1 Hz"])
    assert max(gain, key=gain.get) == "R" and min(gain.values()) > 1e-5
    doc = res.document()
    assert doc["schema"] == "symfdi.sensitivity/1" and json.dumps(doc)
    head = res.csv_bytes().decode().splitlines()[0]
    assert head.startswith("group,quantity,value,parameter")
    assert "smo error poles: Jw" in res.table()


def test_repeated_eigenvalue_is_flagged():
    M0 = np.diag([-5.0, -5.0, -1.0])
    dM = np.zeros((3, 3, 1))
    dM[2, 2, 0] = 2.0
    out = eigenvalue_derivatives(M0, dM)
    assert [d is None for _, d in out] == [True, True, False]
    assert out[2][1][0] == pytest.approx(2.0)


def test_singular_equilibrium_jacobian_is_refused():
    """A free integrator solved for (the wheelchair's wheel angle left out of the
    operating point) has no isolated equilibrium: refused, one line, exit 3."""
    spec = load_spec(ROOT / "design" / "wheelchair.toml")
    op = {k: v for k, v in spec.symbolic.operating_point.items() if k != "theta"}
    plant = spec.symbolic.with_values(operating_point=op, replace_operating_point=True)
    import dataclasses

    with pytest.raises(ConditionError, match=r"isolated equilibrium.*theta.*singular") as exc:
        sensitivities(dataclasses.replace(spec, symbolic=plant), designs=())
    assert exc.value.exit_code == 3 and "\n" not in str(exc.value)
