"""The registry of observer kinds (symfdi.observers.registry): a kind defined
here alone, registered with ``symfdi.register_kind``, goes through every path
of the package — checked, designed, simulated, exported to JSON (and loaded
back), C (compiled) and python-control — with no edit of the package."""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import jsonschema
import numpy as np
import pytest

import symfdi
from symfdi.analysis.conditions import Condition, require
from symfdi.errors import ConditionError, SpecError
from symfdi.observers import ObserverKind, Option, get_kind, kinds, make_design
from symfdi.observers.form import ObserverForm
from symfdi.observers.registry import unregister_kind

ROOT = Path(__file__).resolve().parents[1]


class StaticGain(ObserverKind):
    """x̂' = A x̂ + B u + L (y − C x̂ − D u) with the fixed gain L = k Cᵀ."""

    name = "static-gain"
    options = {"k": Option("number > 0", 1.0, "the gain: L = k Cᵀ")}
    continuous_only = False
    linear = True
    equations = "xhat' = A xhat + B u + L (y - C xhat - D u),  L = k C^T;  z = xhat"

    def _gain(self, plant, options: Mapping[str, Any]) -> np.ndarray:
        unknown = sorted(set(options) - {"kind", "time", "k"})
        if unknown:
            raise SpecError(f"unknown key(s) {', '.join(unknown)}; allowed: k", key=unknown[0])
        k = options.get("k", 1.0)
        if isinstance(k, bool) or not isinstance(k, (int, float)) or not k > 0:
            raise SpecError(f"must be a number > 0, got {k!r}", key="k")
        return float(k) * plant.C.T

    def conditions(self, plant, options):
        eig = np.linalg.eigvals(plant.A - self._gain(plant, options) @ plant.C)
        worst = np.max(np.abs(eig)) if plant.is_discrete else np.max(eig.real)
        holds = bool(worst < (1.0 if plant.is_discrete else 0.0))
        return (Condition("A − k Cᵀ C stable", holds, f"worst eigenvalue {worst:.6g}"),)

    def design(self, plant, name, options):
        L = self._gain(plant, options)
        conds = require(name, self.conditions(plant, options))
        return make_design(name, self.name, plant, {"L": L},
                           scalars={"k": float(options.get("k", 1.0))},
                           observer_poles=np.linalg.eigvals(plant.A - L @ plant.C),
                           conditions=conds, report={"gain": "L = k C^T"})

    def form(self, design):
        pl, L = design.plant, np.asarray(design.matrices["L"])
        n, p = pl.n, pl.p
        return ObserverForm(design.kind, design.time, design.sample_time, pl.A - L @ pl.C,
                            pl.B - L @ pl.D, L.copy(), np.eye(n), np.zeros((n, pl.m)),
                            np.zeros((n, p)), None, "x̂, the state estimate")


@pytest.fixture
def static_gain():
    kind = symfdi.register_kind(StaticGain())
    try:
        yield kind
    finally:
        unregister_kind(kind.name)


def motor_spec(observers: dict, tmp_path: Path):
    """design/dc_motor.toml with ``observers`` and a short linear scenario."""
    from symfdi.spec import spec_from_dict

    with open(ROOT / "design" / "dc_motor.toml", "rb") as fh:
        data = tomllib.load(fh)
    data["observers"] = copy.deepcopy(observers)
    sc = data["scenario"]
    sc.update(duration=0.2, model="linear", threshold={"mode": "fault_free"},
              observer={name: {"filter": 0.01} for name in observers})
    sc["faults"][0]["start_sample"] = 100
    return spec_from_dict(data, file=str(tmp_path / "spec.toml"))


def test_a_kind_defined_in_a_test_goes_through_every_path(static_gain, tmp_path):
    from symfdi.export import load_design, write_designs
    from symfdi.pipeline import check_all, design_all
    from symfdi.simulation import simulate_spec

    assert "static-gain" in kinds() and get_kind("static-gain") is static_gain
    spec = motor_spec({"sg": {"kind": "static-gain", "k": 50.0},
                       "sgd": {"kind": "static-gain", "k": 0.5, "time": "discrete"}}, tmp_path)
    # checked
    (c, cd) = check_all(spec)
    assert c.kind == "static-gain" and c.holds and cd.holds
    # designed (the discrete one on the ZOH model)
    sg, sgd = design_all(spec)
    C = spec.plant.C
    assert np.array_equal(sg.matrices["L"], 50.0 * C.T) and sg.time == "continuous"
    assert sgd.time == "discrete" and sgd.plant.is_discrete
    # simulated: the estimate converges to the plant before the fault
    res = simulate_spec(spec, [sg, sgd], tmp_path / "sim")
    assert (tmp_path / "sim" / "sg.csv").is_file() and (tmp_path / "sim" / "sgd.csv").is_file()
    r = res.residual("sg")
    assert np.all(np.isfinite(r)) and r.shape == (201, 2)
    # exported: JSON (valid against the schema, loaded back), C, python-control
    paths = write_designs([sg, sgd], tmp_path / "out", "json,c")
    assert {p.name for p in paths} >= {"sg.json", "sg.c", "sg.h", "sg_main.c", "sgd.json"}
    doc = json.loads((tmp_path / "out" / "sg.json").read_text())
    schema = json.loads(resources.files("symfdi.export").joinpath("design.schema.json")
                        .read_text())
    jsonschema.Draft202012Validator(schema).validate(doc)
    back = load_design(tmp_path / "out" / "sg.json")
    assert back.kind == "static-gain" and np.array_equal(back.matrices["L"], sg.matrices["L"])
    assert "L = k C^T" in (tmp_path / "out" / "sg.c").read_text()   # its equations text
    sys_ = symfdi.to_control(back)
    np.testing.assert_allclose(sys_.A, spec.plant.A - 50.0 * C.T @ C, rtol=1e-15)
    assert symfdi.to_control(sgd).dt == spec.plant.sample_time


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_the_toy_kinds_c_code_compiles_without_warnings(static_gain, tmp_path):
    from symfdi.export import write_designs
    from symfdi.pipeline import design_all

    (sg,) = design_all(motor_spec({"sg": {"kind": "static-gain", "k": 50.0}}, tmp_path))
    write_designs([sg], tmp_path, "c")
    for src in ("sg.c", "sg_main.c"):
        r = subprocess.run(["cc", "-Wall", "-Wextra", "-Werror", "-std=c99", "-c", src],
                           cwd=tmp_path, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr


def test_the_toy_kind_refuses_its_failing_condition_and_bad_options(static_gain, tmp_path):
    from symfdi.pipeline import check_all, design_all

    # on the ZOH model A_d ≈ I + A Ts: eig(A_d − k I) ≈ 1 − k, inside the unit circle for
    # k = 0.5, outside for k = 5
    spec = motor_spec({"sg": {"kind": "static-gain", "k": 0.5, "time": "discrete"}}, tmp_path)
    (c,) = check_all(spec)
    assert c.holds
    bad = motor_spec({"sg": {"kind": "static-gain", "k": 5.0, "time": "discrete"}}, tmp_path)
    assert not check_all(bad)[0].holds
    with pytest.raises(ConditionError):
        design_all(bad)
    with pytest.raises(SpecError, match=r"observers\.sg\.k: must be a number > 0"):
        design_all(motor_spec({"sg": {"kind": "static-gain", "k": -1}}, tmp_path))


def test_registering_a_name_twice_is_refused(static_gain):
    with pytest.raises(ValueError, match="observer kind 'static-gain' is already registered"):
        symfdi.register_kind(StaticGain())
    with pytest.raises(ValueError, match="observer kind 'luenberger' is already registered"):
        symfdi.register_kind(type("Again", (StaticGain,), {"name": "luenberger"})())
    with pytest.raises(TypeError, match="takes an ObserverKind instance"):
        symfdi.register_kind(StaticGain)
    with pytest.raises(ValueError, match="is built in and cannot be unregistered"):
        unregister_kind("luenberger")


def test_unregistered_kind_is_unknown_again(tmp_path):
    kind = symfdi.register_kind(StaticGain())
    unregister_kind(kind.name)
    assert "static-gain" not in kinds()
    with pytest.raises(SpecError, match="unknown kind 'static-gain'; known kinds: luenberger"):
        motor_spec({"sg": {"kind": "static-gain"}}, tmp_path)


def test_a_continuous_only_kind_is_refused_in_discrete_time(tmp_path):
    cont = type("ContinuousGain", (StaticGain,), {"name": "cont-gain", "continuous_only": True})
    symfdi.register_kind(cont())
    try:
        with pytest.raises(SpecError, match="kind 'cont-gain' is designed in continuous time"):
            motor_spec({"c": {"kind": "cont-gain", "time": "discrete"}}, tmp_path)
    finally:
        unregister_kind("cont-gain")


def test_a_nonlinear_kind_has_no_state_space_form(tmp_path):
    from symfdi.pipeline import design_all

    nl = type("Nonlinear", (StaticGain,), {"name": "nl-gain", "linear": False})
    symfdi.register_kind(nl())
    try:
        (d,) = design_all(motor_spec({"x": {"kind": "nl-gain"}}, tmp_path))
        with pytest.raises(SpecError, match="is nonlinear .* the linear kinds luenberger, "
                                            "kalman, uio, fdo-hinf\\. Use"):
            symfdi.to_control(d)
    finally:
        unregister_kind("nl-gain")


def test_builtin_records_match_their_modules():
    """The option keys and defaults the registry states are those each module reads."""
    from symfdi.observers import _gain, kind_module, smo_edwards_spurgeon, smo_utkin
    from symfdi.observers import smo_walcott_zak

    for name in kinds():
        assert set(get_kind(name).options) == set(kind_module(name).KEYS), name
    assert get_kind("luenberger").options["speedup"].default == _gain.DEFAULT_SPEEDUP
    assert get_kind("smo-utkin").options["M"].default == smo_utkin.DEFAULT_M
    es = get_kind("smo-edwards-spurgeon").options
    assert (es["rho"].default, es["delta"].default) == (smo_edwards_spurgeon.DEFAULT_RHO,
                                                        smo_edwards_spurgeon.DEFAULT_DELTA)
    wz = get_kind("smo-walcott-zak").options
    assert (wz["eta"].default, wz["rho"].default) == (smo_walcott_zak.DEFAULT_ETA,
                                                      smo_walcott_zak.DEFAULT_RHO)
    assert [k for k in kinds() if get_kind(k).continuous_only] == [
        "smo-utkin", "smo-walcott-zak", "smo-edwards-spurgeon", "smo-tan-edwards", "fdo-hinf"]
    assert [k for k in kinds() if get_kind(k).linear] == ["luenberger", "kalman", "uio",
                                                          "fdo-hinf"]


def test_importing_the_registry_does_not_import_the_kinds():
    code = ("import sys, symfdi.observers, symfdi.observers.registry as r; "
            "r.get_kind('luenberger').equations; "
            "print(sorted(m for m in sys.modules if m.startswith('symfdi.observers.')"
            " and m.rsplit('.', 1)[1] in ('luenberger', 'kalman', 'uio', 'smo_tan_edwards',"
            " 'smo_walcott_zak', '_lmi')), 'cvxpy' in sys.modules)")
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["[]", "False"]
