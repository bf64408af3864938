"""``symfdi check`` refuses whatever ``symfdi design`` refuses before solving, with the
same exit code and the same message (docs/cli.md): every option key of every kind
with values of the wrong type, out of range and out of the bounds the plant sets,
and every failing existence condition, walked through both commands.

The list of bad values is built from the registry (every key of every kind ×
wrong types), then the ranges and the plant-derived bounds of each kind.
"""

from __future__ import annotations

import pytest

from symfdi.observers.registry import get_kind, kinds
from tests._cli import run, write

#: n = 3, p = 2: E_d = e2 (C E_d = [0; 1]); the faults f_a = e1, f_b = e2 are actuator
#: faults with rank(C E_f) = 2 and one invariant zero of (A, E_f, C) at -3 (r = 1, so
#: the Edwards–Spurgeon sliding motion has n - p - r = 0 free poles); f_s is a sensor fault.
PLANT = """
[plant]
name = "parity"
A = [[-1.0, 1.0, 0.0], [0.0, -2.0, 1.0], [0.0, 0.0, -3.0]]
B = [[0.0], [0.0], [1.0]]
C = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
E_d = [[0.0], [1.0], [0.0]]
faults = ["f_a", "f_b", "f_s"]
E_f = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]
D_f = [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]
"""

BUILTIN = ("luenberger", "kalman", "uio", "smo-utkin", "smo-walcott-zak",
           "smo-edwards-spurgeon", "smo-tan-edwards", "fdo-hinf")

#: A wrong type for every key: a string, a boolean, a table.
WRONG_TYPES = ("x", True, {"a": 1.0})
#: Keys whose value is one number: a list is a wrong type too (delta = [1, 2]).
NUMBER_KEYS = {"speedup", "rho", "eta", "bound", "delta", "alpha", "linear_speedup",
               "radius", "energy", "amplitude"}

#: Out of range, per key (any kind that has the key).
OUT_OF_RANGE = {
    "poles": [[1.0, -2.0], [], [[-1.0, 1.0]], [-1.0] * 9],
    "sliding_poles": [[1.0], [-1.0, -2.0]],
    "speedup": [0.0, -1.0, 1e300],
    "rho": [0.0, -1.0],
    "eta": [0.0, -1.0],
    "bound": [-1.0],
    "delta": [-1.0],
    "alpha": [-1.0],
    "M": [0.0, -1.0, [1.0, 2.0, 3.0], [1.0, -1.0]],
    "Q": [[[1.0, 2.0], [3.0, 4.0]], [1.0, 2.0]],
    "R": [[[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]], [[1.0, 2.0], [0.0, 1.0]]],
    "G": [[[1.0, 2.0]], [1.0, 2.0]],
    "steady": [False],                       # the recursive filter on a continuous plant
    "P0": [1.0, [[1.0, 0.0], [0.0, 1.0]]],   # without steady = false
    "E": ["E_x"],
    "linear_poles": [[1.0, -2.0, -3.0], [], [-1.0]],     # smo-utkin: A - G_l C has 3 poles
    "linear_speedup": [0.0, -1.0, 1e300],
    "sensor_estimate": [1.0],                            # a number is not a boolean
    "faults": [[], ["f_nope"], ["f_a", "f_a"], ["f_s"], [1, 2]],
    "outputs": [[], ["y_nope"], [1, 2]],
    "decouple": [[], ["f_nope"], ["f_a", "f_a"], ["f_s"]],   # f_s enters an output
    "band": [[1.0], [2.0, 1.0], [-1.0, 1.0], [0.0, 1e300]],
    "radius": [0.0, -1.0, 1e300],
    "iterations": [-1, 101, 1.5],
    "noise": [[1.0], [[1.0, 2.0, 3.0]]],
    "energy": [0.0, -1.0],
    "amplitude": [0.0, -1.0],
    "method": ["fast", 1, ""],                 # smo-walcott-zak / smo-tan-edwards: "lmi" or "canonical"
}

#: Values of OUT_OF_RANGE that a kind accepts: fdo-hinf takes sensor faults.
ACCEPTED = {("fdo-hinf", "faults"): [["f_s"]]}

#: Refusals that need the plant (kind, options): bounds it sets, options that clash.
PLANT_BOUNDS = [
    ("smo-tan-edwards", {"alpha": 3.5}),                 # above the zero's decay rate 3
    ("smo-tan-edwards", {"alpha": 1e300}),               # above ‖A‖/ε
    ("smo-walcott-zak", {"poles": [-5.0, -6.0, -7.0]}),  # region excludes the zero -3
    ("smo-walcott-zak", {"rho": 1.0, "bound": 2.0}),     # rho below bound + eta
    ("smo-walcott-zak", {"poles": [-5.0], "speedup": 2.0}),
    ("smo-walcott-zak", {"E": "E_d", "faults": ["f_a"]}),
    ("smo-edwards-spurgeon", {"sliding_poles": [-1.0]}),  # 0 free sliding poles
    ("smo-edwards-spurgeon", {"poles": [-1.0, -2.0, -3.0]}),  # A22s is p × p = 2 × 2
    ("smo-utkin", {"poles": [-1.0, -2.0]}),              # n - p = 1 assignable
    ("luenberger", {"poles": [-1.0, -2.0]}),             # 3 assignable
    ("luenberger", {"poles": [-1.0, -2.0, -3.0], "speedup": 2.0}),
    ("uio", {"poles": [-1.0]}),
    ("kalman", {"Q": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]}),
    ("fdo-hinf", {"alpha": 5.0, "radius": 4.0}),         # an empty pole region
    ("fdo-hinf", {"alpha": 1e300}),                      # above ‖A‖/ε
    ("fdo-hinf", {"energy": 1.0, "amplitude": 1.0}),     # one threshold norm
]


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)


def observer(kind: str, options: dict, name: str = "o") -> str:
    body = "".join(f"{k} = {toml_value(v)}\n" for k, v in options.items())
    return f'\n[observers.{name}]\nkind = "{kind}"\n{body}'


def bad_options():
    """(kind, options) for every key of every built-in kind × every bad value."""
    cases = []
    for kind in BUILTIN:
        for key in get_kind(kind).options:
            values = [v for v in WRONG_TYPES
                      if not (key in ("steady", "sensor_estimate") and v is True)]
            values += [[1.0, 2.0]] if key in NUMBER_KEYS else []
            values += [v for v in OUT_OF_RANGE.get(key, [])
                       if v not in ACCEPTED.get((kind, key), [])]
            cases += [(kind, {key: v}) for v in values]
    return cases


def errors(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("symfdi: error: ")]


def both(tmp_path, capsys, text: str):
    spec = write(tmp_path, text)
    check = run(["check", spec], capsys)
    design = run(["design", spec, "--out", tmp_path / "out"], capsys)
    assert not (tmp_path / "out").exists()
    return spec, check, design


def test_every_kind_and_key_is_walked():
    assert set(BUILTIN) <= set(kinds())
    keys = {k for kind in BUILTIN for k in get_kind(kind).options}
    assert keys <= set(OUT_OF_RANGE) | NUMBER_KEYS
    assert {k for k, _ in PLANT_BOUNDS} == set(BUILTIN)


@pytest.mark.parametrize("kind, options", bad_options() + PLANT_BOUNDS,
                         ids=lambda x: x if isinstance(x, str) else toml_value(x))
def test_check_refuses_every_bad_option_as_design_does(tmp_path, capsys, kind, options):
    spec, (c_code, _, c_err), (d_code, _, d_err) = both(
        tmp_path, capsys, PLANT + observer(kind, options))
    assert d_code == 2, d_err
    assert c_code == 2, c_err
    (line,) = errors(d_err)
    assert errors(c_err) == [line]
    assert line.startswith(f"symfdi: error: {spec}: observers.o."), line


# -- failing existence conditions: exit 3, the same line from both -----------------

#: (a plant, the kind, its options, a needle of the failing condition)
FAILING = [
    # (A, C) not detectable: x2 = 2 is unstable and unmeasured
    ("[plant]\nA = [[-1.0, 0.0], [0.0, 2.0]]\nB = [[1.0], [1.0]]\nC = [[1.0, 0.0]]\n",
     "luenberger", {}, "(A, C) detectable fails"),
    ("[plant]\nA = [[-1.0, 0.0], [0.0, 2.0]]\nB = [[1.0], [1.0]]\nC = [[1.0, 0.0]]\n",
     "kalman", {}, "(A, C) detectable fails"),
    ("[plant]\nA = [[-1.0, 0.0], [0.0, 2.0]]\nB = [[1.0], [1.0]]\nC = [[1.0, 0.0]]\n",
     "smo-utkin", {}, "(A, C) detectable fails"),
    (PLANT, "kalman", {"R": 0.0}, "R > 0 fails"),
    (PLANT, "kalman", {"Q": -1.0}, "Q ≥ 0 fails"),
    # an integrator that no process noise excites
    ("[plant]\nA = [[0.0, 0.0], [0.0, -1.0]]\nB = [[1.0], [1.0]]\nC = [[1.0, 1.0]]\n",
     "kalman", {"Q": [0.0, 1.0]}, "uncontrollable mode on the imaginary axis fails"),
    # E_d in ker C
    (PLANT.replace("E_d = [[0.0], [1.0], [0.0]]", "E_d = [[0.0], [0.0], [1.0]]"),
     "uio", {}, "rank(C E_d) = rank(E_d) fails"),
    # an unstable invariant zero of (A, E_d, C) at +3
    (PLANT.replace("[0.0, 0.0, -3.0]]", "[0.0, 0.0, 3.0]]"), "uio", {},
     "(C, A1) detectable fails"),
    (PLANT.replace("C = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]",
                   "C = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]"),
     "smo-utkin", {}, "rank(C) = p fails"),
    # the unstable zero +3 of (A, E_f, C), for every sliding-mode kind
    *[(PLANT.replace("[0.0, 0.0, -3.0]]", "[0.0, 0.0, 3.0]]"), k, {},
       "invariant zeros of (A, E_f, C) in the open LHP fails")
      for k in ("smo-walcott-zak", "smo-edwards-spurgeon", "smo-tan-edwards")],
    # a fault in ker C: relative degree 2
    *[(PLANT.replace("E_f = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]",
                     "E_f = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]"), k, {},
       "rank(C E_f) = rank(E_f) = q fails")
      for k in ("smo-walcott-zak", "smo-edwards-spurgeon", "smo-tan-edwards")],
]


@pytest.mark.parametrize("plant, kind, options, needle", FAILING,
                         ids=[f"{k}-{n.split(' fails')[0]}" for _, k, _, n in FAILING])
def test_check_and_design_give_the_same_failing_condition(tmp_path, capsys, plant, kind,
                                                           options, needle):
    _, (c_code, c_out, c_err), (d_code, _, d_err) = both(
        tmp_path, capsys, plant + observer(kind, options))
    assert (c_code, d_code) == (3, 3), (c_err, d_err)
    (line,) = errors(d_err)
    assert errors(c_err) == [line] and needle in line, line
    assert "FAILS" in c_out
