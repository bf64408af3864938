"""The design-spec file (docs/spec.md): reading, checking, and building the plant.

A spec is a TOML file with one ``[plant]`` table, given in one of three forms:

(a) equations — ``states``, ``inputs``, ``unknown_inputs``, ``faults``,
    ``outputs``, ``[plant.parameters]``, optional ``[plant.definitions]``
    (named intermediate expressions, evaluated in order), ``[plant.dynamics]``
    (dx/dt of every state), ``[plant.output_map]`` (y of every output),
    ``[plant.operating_point]`` (inputs and optionally states; missing states
    are solved for an equilibrium) and optional ``[plant.initial_guess]``
    (starting values of that solve);
(b) a built-in symbolic plant, ``model = "dc_motor"`` or ``"wheelchair"``,
    with ``parameters``, ``operating_point`` and ``sample_time`` overridable;
(c) matrices ``A``, ``B``, ``C`` and optionally ``D``, ``E_d``, ``E_f``,
    ``D_f`` (rows as lists), continuous unless ``time = "discrete"``.

plus any number of ``[observers.NAME]`` tables with a ``kind`` and a raw
``[scenario]`` table for the simulation (and a raw ``[sweep]`` table, read by
:mod:`symfdi.uncertainty`).  :func:`load_spec` checks everything
— TOML syntax, names, expressions (through the whitelist parser of
:mod:`symfdi.models.expr`), dimensions, finiteness of every number, the
observer kinds and times — before anything is designed, and raises
:class:`~symfdi.errors.SpecError` with the file and the dotted key of the
problem.  Observer options (poles, gains) are checked by the kind modules at
design time.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

from symfdi import observers as _observers
from symfdi._io import MAX_INPUT_BYTES, read_input
from symfdi._validate import (check_keys, choice, located, number_array, sample_time, string,
                              table)
from symfdi.errors import NotAvailableError, SpecError
from symfdi.models import expr as _expr
from symfdi.models.linear import LinearModel

__all__ = ["ObserverSpec", "Spec", "load_spec", "spec_from_dict", "TIMES"]

TIMES = ("continuous", "discrete")

_TOP_KEYS = ("plant", "observers", "scenario", "sweep", "schedule")
_COMMON_PLANT_KEYS = ("name", "sample_time", "time")
_EQUATION_KEYS = _COMMON_PLANT_KEYS + ("states", "inputs", "unknown_inputs", "faults",
                                       "outputs", "parameters", "definitions", "dynamics",
                                       "output_map", "operating_point", "initial_guess")
_BUILTIN_KEYS = _COMMON_PLANT_KEYS + ("model", "parameters", "operating_point")
_MATRIX_NAMES = ("A", "B", "C", "D", "E_d", "E_f", "D_f")
_MATRIX_KEYS = _COMMON_PLANT_KEYS + _MATRIX_NAMES + ("states", "inputs", "unknown_inputs",
                                                    "faults", "outputs")
#: Keys of the equations form that hold a table (name = value).
_TABLE_KEYS = ("parameters", "definitions", "dynamics", "output_map", "operating_point",
               "initial_guess")
_TIME_CHOICE = 'must be "continuous" or "discrete"'
_OBSERVER_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]*\Z")


@dataclass(frozen=True)
class ObserverSpec:
    """One ``[observers.NAME]`` table: its name, kind, time and the raw table."""

    name: str
    kind: str
    time: str
    options: Mapping[str, Any]


@dataclass(frozen=True, eq=False)
class Spec:
    """A checked design spec.

    ``plant`` is the continuous linear model (or the given discrete one);
    ``sampled`` its exact ZOH discretization when a continuous plant has a
    ``sample_time`` (else ``None``); ``symbolic`` the nonlinear plant of the
    equations and built-in forms (``None`` for matrices).
    """

    file: str
    plant: LinearModel
    sampled: LinearModel | None
    symbolic: Any  # SymbolicPlant | None (imported lazily: casadi is heavy)
    observers: tuple[ObserverSpec, ...]
    scenario: Mapping[str, Any] | None
    #: the raw ``[sweep]`` table (docs/sweep.md), read by :mod:`symfdi.uncertainty`
    sweep: Mapping[str, Any] | None = None
    #: the raw ``[schedule]`` table (docs/scheduling.md), read by :mod:`symfdi.scheduling`
    schedule: Mapping[str, Any] | None = None

    @property
    def sample_time(self) -> float | None:
        """The plant's sample time, if any."""
        return self.plant.sample_time

    def observer(self, name: str) -> ObserverSpec:
        """The observer called ``name``."""
        for obs in self.observers:
            if obs.name == name:
                return obs
        raise KeyError(name)

    def model_for(self, obs: ObserverSpec | str) -> LinearModel:
        """The model an observer is designed on: the sampled one for ``time = "discrete"``
        (the given one when the plant itself is discrete), else the continuous one."""
        if isinstance(obs, str):
            obs = self.observer(obs)
        if self.plant.is_discrete:
            return self.plant
        if obs.time == "discrete":
            if self.sampled is None:  # excluded by the loader; guards hand-built specs
                raise SpecError("a discrete observer needs plant.sample_time",
                                key=f"observers.{obs.name}.time", file=self.file)
            return self.sampled
        return self.plant


# -- entry points -----------------------------------------------------------
def load_spec(path: str | Path) -> Spec:
    """Read and check the spec file at ``path`` and build its plant.

    The file must be a regular file of at most 16 MiB
    (:func:`symfdi._io.read_input`: a FIFO, a device or a folder is refused
    before it is opened in a blocking way).

    Raises
    ------
    SpecError
        With ``file`` = ``path`` and ``key`` the dotted key of the problem
        (e.g. ``plant.dynamics.omega``); NotAvailableError (a SpecError) for an
        observer kind this version does not provide yet.
    """
    file = str(path)
    raw = read_input(path, what="spec file", file=file, limit=MAX_INPUT_BYTES)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(f"the spec file is not UTF-8 text ({exc.reason} at byte {exc.start})",
                        file=file) from None
    try:
        data = tomllib.loads(text)
    except ValueError as exc:  # TOMLDecodeError, or an integer of over 4300 digits
        raise SpecError(f"invalid TOML: {exc}", file=file) from None
    except RecursionError:
        raise SpecError("invalid TOML: arrays or tables nested too deeply", file=file) from None
    return spec_from_dict(data, file=file)


def spec_from_dict(data: Mapping[str, Any], file: str = "<dict>") -> Spec:
    """Check a spec given as a dict (as :mod:`tomllib` returns it) and build its plant."""
    with located(file=file):
        return _build(data, file)


# -- the checks -------------------------------------------------------------
def _build(data: Any, file: str) -> Spec:
    if not isinstance(data, Mapping):
        raise SpecError(f"a spec must be a table, got {type(data).__name__}")
    check_keys(data, _TOP_KEYS, what="top-level table or key")
    _check_finite(data, "")
    if "plant" not in data:
        raise SpecError("the spec has no [plant] table", key="plant")
    with located("plant"):
        plant, symbolic = _plant(table(data["plant"]), file)
        sampled = None
        if not plant.is_discrete and plant.sample_time is not None:
            sampled = plant.discretize(plant.sample_time)
    observers = _observer_specs(data.get("observers", {}), plant)
    scenario = data.get("scenario")
    if scenario is not None:
        scenario = MappingProxyType(copy.deepcopy(table(scenario, "scenario")))
    sweep = data.get("sweep")
    if sweep is not None:
        sweep = MappingProxyType(copy.deepcopy(table(sweep, "sweep")))
    schedule = data.get("schedule")
    if schedule is not None:
        schedule = MappingProxyType(copy.deepcopy(table(schedule, "schedule")))
    return Spec(file=file, plant=plant, sampled=sampled, symbolic=symbolic,
                observers=observers, scenario=scenario, sweep=sweep, schedule=schedule)


def _check_finite(value: Any, key: str) -> None:
    """Refuse NaN and inf anywhere (TOML has nan and inf literals), and integers
    too large for a float (TOML integers are unbounded)."""
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SpecError(f"must be a finite number, got {value!r} (nan and inf are not "
                            "allowed)", key=key or None)
    elif isinstance(value, int) and not isinstance(value, bool):
        try:
            float(value)
        except OverflowError:
            digits = int(value.bit_length() * math.log10(2)) + 1
            raise SpecError(f"must be a finite number, got an integer of about {digits} "
                            "digits, too large for a float (at most about 1.8e308)",
                            key=key or None) from None
    elif isinstance(value, Mapping):
        for k, v in value.items():
            _check_finite(v, f"{key}.{k}" if key else str(k))
    elif isinstance(value, (list, tuple)):
        for v in value:
            _check_finite(v, key)


def _plant(t: dict[str, Any], file: str):
    forms = [f for f, present in (("model", "model" in t),
                                  ("matrices", any(k in t for k in _MATRIX_NAMES)),
                                  ("equations", "dynamics" in t or "output_map" in t))
             if present]
    if not forms and "states" in t:
        forms = ["equations"]  # then dynamics and output_map are missing: say so below
    if len(forms) > 1:
        raise SpecError(f"gives the plant in more than one way ({' and '.join(forms)}); use "
                        "exactly one of: equations (dynamics, output_map), model = \"...\", "
                        "or matrices (A, B, C)")
    if not forms:
        raise SpecError("gives no plant: expected equations ([plant.dynamics] and "
                        "[plant.output_map]), a built-in model = \"...\", or matrices A, B, C")
    form = forms[0]
    allowed = {"model": _BUILTIN_KEYS, "matrices": _MATRIX_KEYS,
               "equations": _EQUATION_KEYS}[form]
    check_keys(t, allowed, where=f" for a plant given as {form}")
    time = choice(t.get("time", "continuous"), "time", TIMES, _TIME_CHOICE)
    if time == "discrete" and form != "matrices":
        raise SpecError("time = \"discrete\" is only for plants given as matrices (equations "
                        "are dx/dt; use sample_time to have them sampled)", key="time")
    name = string(t.get("name", t.get("model", "plant")), "name")

    if form == "matrices":
        return _matrix_plant(t, time, name), None

    if form == "model":
        from symfdi.models.plants import builtin

        for key in ("parameters", "operating_point"):
            if key in t:
                table(t[key], key)
        if "sample_time" in t:
            sample_time(t["sample_time"])
        symbolic = builtin(t["model"], parameters=t.get("parameters"),
                           operating_point=t.get("operating_point"),
                           sample_time=t.get("sample_time"), name=name)
    else:
        from symfdi.models.symbolic import SymbolicPlant

        for key in ("states", "outputs", "dynamics", "output_map"):
            if key not in t:
                raise SpecError("is required for a plant given as equations", key=key)
        for key in _TABLE_KEYS:        # "" or false is not an absent table
            if key in t:
                table(t[key], key)
        if "sample_time" in t:
            sample_time(t["sample_time"])
        symbolic = SymbolicPlant.from_strings(
            name=name, states=t["states"], inputs=t.get("inputs", ()),
            unknown_inputs=t.get("unknown_inputs", ()), faults=t.get("faults", ()),
            outputs=t["outputs"], parameters=t.get("parameters"),
            definitions=t.get("definitions"), dynamics=t["dynamics"],
            output_map=t["output_map"], operating_point=t.get("operating_point"),
            sample_time=t.get("sample_time"), initial_guess=t.get("initial_guess"))
    return symbolic.linearize(), symbolic


def _matrix_plant(t: dict[str, Any], time: str, name: str) -> LinearModel:
    if "A" not in t:
        raise SpecError("is required for a plant given as matrices", key="A")
    if "C" not in t:
        raise SpecError("is required for a plant given as matrices", key="C")
    mats = {k: _matrix(t[k], k) for k in _MATRIX_NAMES if k in t}
    names = {}
    owner: dict[str, str] = {}
    for key in ("states", "inputs", "unknown_inputs", "faults", "outputs"):
        if key not in t:
            continue
        value = t[key]
        if isinstance(value, str) or not isinstance(value, (list, tuple)):
            raise SpecError(f"must be a list of names, got {value!r}", key=key)
        for v in value:
            _expr.check_identifier(v, key=key, what=f"name in {key}")
            if key == "outputs":
                continue
            if v in owner and owner[v] != key:
                raise SpecError(f"name {v!r} is declared in {owner[v]} and in {key}; names "
                                "must be unique", key=key)
            owner[v] = key
        names[key] = value
    ts = t.get("sample_time")
    if ts is not None:
        ts = sample_time(ts)
    if time == "discrete" and ts is None:
        raise SpecError("a plant with time = \"discrete\" needs sample_time", key="sample_time")
    return LinearModel.from_matrices(**mats, **names, name=name, time=time, sample_time=ts)


def _matrix(value: Any, key: str) -> list[list[float]]:
    """A matrix as rows of plain numbers (strings and booleans refused,
    :func:`symfdi._validate.number_array`)."""
    if not isinstance(value, (list, tuple)) or not all(isinstance(r, (list, tuple))
                                                       for r in value):
        raise SpecError(f"must be a matrix given as a list of rows, got {value!r:.60}",
                        key=key)
    widths = {len(r) for r in value}
    if len(widths) > 1:
        raise SpecError(f"rows have different lengths {sorted(widths)}; every row needs the "
                        "same number of entries", key=key)
    if any(isinstance(v, (list, tuple)) for r in value for v in r):
        raise SpecError("must be a matrix given as a list of rows of numbers (found a "
                        "nested list inside a row)", key=key)
    return number_array(value, key).reshape(len(value), -1 if value else 0).tolist()


def _observer_specs(table: Any, plant: LinearModel) -> tuple[ObserverSpec, ...]:
    if not isinstance(table, Mapping):
        raise SpecError(f"must be a table of [observers.NAME] tables, got {table!r}",
                        key="observers")
    out = []
    for name, obs in table.items():
        key = f"observers.{name}"
        if not _OBSERVER_NAME.match(name):
            raise SpecError(f"observer name {name!r} is not valid (letters, digits, _ and -)",
                            key=key)
        if not isinstance(obs, Mapping):
            raise SpecError(f"must be a table with a kind, got {obs!r}", key=key)
        if "kind" not in obs:
            raise SpecError(f"needs a kind; known kinds: {', '.join(_observers.kinds())}",
                            key=f"{key}.kind")
        kind = obs["kind"]
        if not isinstance(kind, str) or kind not in _observers.kinds():
            raise SpecError(f"unknown kind {kind!r}; known kinds: "
                            f"{', '.join(_observers.kinds())}", key=f"{key}.kind")
        default = "discrete" if plant.is_discrete else "continuous"
        time = obs.get("time", default)
        if time not in TIMES:
            raise SpecError(f"must be \"continuous\" or \"discrete\", got {time!r}",
                            key=f"{key}.time")
        if plant.is_discrete and time == "continuous":
            raise SpecError("the plant is given as discrete matrices, so every observer is "
                            "discrete; remove time = \"continuous\"", key=f"{key}.time")
        if time == "discrete" and _observers.get_kind(kind).continuous_only:
            raise SpecError(f"kind {kind!r} is designed in continuous time only; use time = "
                            "\"continuous\"" + (" (the plant here is discrete)"
                                                if plant.is_discrete else ""),
                            key=f"{key}.time")
        if time == "discrete" and plant.sample_time is None:
            raise SpecError("a discrete observer needs plant.sample_time", key=f"{key}.time")
        if not _observers.get_kind(kind).available():
            raise NotAvailableError(f"observer kind {kind!r} is not available yet",
                                    key=f"{key}.kind")
        out.append(ObserverSpec(name=name, kind=kind, time=time,
                                options=MappingProxyType(copy.deepcopy(dict(obs)))))
    return tuple(out)
