"""The ``[sweep]`` table (docs/sweep.md): which parameters and operating-point values
vary, over which grid or distribution, and the points it gives.

Grid axes (``range`` with ``points``, or ``values``) form a Cartesian product;
distributions (``uniform``, ``normal``, ``lognormal``) are drawn ``points``
times jointly with ``numpy.random.default_rng(seed)``, one variable after the
other in the order of the table; every grid point is combined with every draw.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from symfdi._validate import boolean, check_keys, integer, linear_grid, located, number, table
from symfdi.errors import SpecError

__all__ = ["SweepPlan", "parse_sweep", "MAX_POINTS"]

#: The most points one sweep may have (each point linearizes, and may simulate, the plant).
MAX_POINTS = 1_000_000
_KEYS = ("points", "seed", "redesign", "detection", "plots", "parameters", "operating_point")
_AXIS_KEYS = ("range", "points", "values", "distribution", "low", "high", "mean", "std",
              "median", "sigma")
_DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"),
                  "lognormal": ("median", "sigma")}


@dataclass(frozen=True)
class SweepPlan:
    """The checked ``[sweep]`` table: ``names`` (``("parameters", name)`` or
    ``("operating_point", name)``) and ``values`` (points × variables)."""

    names: tuple[tuple[str, str], ...]
    values: np.ndarray
    redesign: bool
    detection: bool
    plots: bool
    table: Mapping[str, Any]

    def point(self, i: int) -> tuple[dict[str, float], dict[str, float]]:
        """(parameters, operating-point values) of point ``i``."""
        out: dict[str, dict[str, float]] = {"parameters": {}, "operating_point": {}}
        for (group, name), v in zip(self.names, self.values[i]):
            out[group][name] = float(v)
        return out["parameters"], out["operating_point"]


def parse_sweep(raw: Any, plant, *, has_scenario: bool, file: str | None = None) -> SweepPlan:
    """Check the raw ``[sweep]`` table against ``plant`` (a SymbolicPlant) and make its
    points; a bad key raises :class:`SpecError` naming ``sweep.KEY``."""
    with located("sweep", file=file):
        return _parse(table(raw), plant, has_scenario)


def _parse(t: dict[str, Any], plant, has_scenario: bool) -> SweepPlan:
    check_keys(t, _KEYS)
    if plant is None:
        raise SpecError("a sweep needs a plant given as equations or a built-in model (the "
                        "parameters and the operating point are those of its equations)",
                        key="parameters")
    known = {"parameters": tuple(plant.parameters),
             "operating_point": plant.states + plant.inputs + plant.unknown_inputs}
    grid, draws, names = [], [], []
    seed = integer(t.get("seed", 0), "seed", maximum=2**32 - 1)
    for group in ("parameters", "operating_point"):
        for name, spec in table(t.get(group, {}), group).items():
            key = f"{group}.{name}"
            if name not in known[group]:
                raise SpecError(f"{name!r} is not one of the plant's {group.replace('_', ' ')} "
                                f"names ({', '.join(known[group]) or 'none'})", key=key)
            with located(key):
                axis = _axis(table(spec))
            names.append((group, name))
            (grid if isinstance(axis, np.ndarray) else draws).append((len(names) - 1, axis))
    if not names:
        raise SpecError("the sweep varies nothing: give [sweep.parameters] or "
                        "[sweep.operating_point] entries", key="parameters")
    if draws and "points" not in t:
        raise SpecError("is required with a distribution: the number of random draws",
                        key="points")
    n_draws = integer(t["points"], "points", minimum=1, maximum=MAX_POINTS) if draws else 1
    if not draws and "points" in t:
        raise SpecError("counts random draws, but no variable has a distribution; give "
                        "points inside a grid variable's table", key="points")
    total = n_draws * int(np.prod([len(a) for _, a in grid] or [1], dtype=float))
    if total > MAX_POINTS:
        raise SpecError(f"the sweep has {total:.6g} points, over the limit of {MAX_POINTS}; "
                        "use fewer grid points or draws", key="points")
    rng = np.random.default_rng(seed)
    drawn = [(i, d(rng, n_draws)) for i, d in draws]
    rows = []
    for combo in itertools.product(*(a for _, a in grid)):
        for k in range(n_draws):
            row = np.empty(len(names))
            for (i, _), v in zip(grid, combo):
                row[i] = v
            for i, col in drawn:
                row[i] = col[k]
            rows.append(row)
    detection = boolean(t.get("detection", has_scenario), "detection")
    if detection and not has_scenario:
        raise SpecError("needs a [scenario] table to simulate the faults at every point",
                        key="detection")
    return SweepPlan(names=tuple(names), values=np.array(rows),
                     redesign=boolean(t.get("redesign", False), "redesign"),
                     detection=detection, plots=boolean(t.get("plots", True), "plots"),
                     table=t)


def _axis(a: dict[str, Any]):
    """A grid axis (its values) or a distribution (a function rng, n → n draws)."""
    check_keys(a, _AXIS_KEYS)
    kinds = [k for k in ("range", "values", "distribution") if k in a]
    if len(kinds) != 1:
        raise SpecError("give exactly one of range (with points), values, or distribution",
                        key=kinds[1] if kinds else None)
    kind = kinds[0]
    dist = a.get("distribution")
    if kind == "distribution" and (not isinstance(dist, str) or dist not in _DISTRIBUTIONS):
        raise SpecError(f"unknown distribution {dist!r}; expected one of "
                        f"{', '.join(_DISTRIBUTIONS)}", key="distribution")
    allowed = {"range": ("range", "points"), "values": ("values",),
               "distribution": ("distribution",) + _DISTRIBUTIONS.get(dist, ())}[kind]
    check_keys(a, allowed, where=f" with {kind}")
    if kind == "values":
        vals = a["values"]
        if not isinstance(vals, list) or not vals:
            raise SpecError(f"must be a non-empty list of numbers, got {vals!r:.60}",
                            key="values")
        return np.array([number(v, f"values[{i}]") for i, v in enumerate(vals)])
    if kind == "range":
        return linear_grid(a, MAX_POINTS)
    for k in _DISTRIBUTIONS[dist]:
        if k not in a:
            raise SpecError(f"is required for distribution = {dist!r}", key=k)
    if dist == "uniform":
        lo, hi = number(a["low"], "low"), number(a["high"], "high")
        if not lo < hi:
            raise SpecError(f"must be above low = {lo:g}, got {hi:g}", key="high")
        return lambda rng, n: rng.uniform(lo, hi, n)
    if dist == "normal":
        mean, std = number(a["mean"], "mean"), number(a["std"], "std", nonneg=True)
        return lambda rng, n: mean + std * rng.standard_normal(n)
    median = number(a["median"], "median", positive=True)
    sigma = number(a["sigma"], "sigma", nonneg=True, bound=10.0)
    return lambda rng, n: median * np.exp(sigma * rng.standard_normal(n))
