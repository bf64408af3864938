"""The ``[schedule]`` table (docs/scheduling.md): the scheduling variable, its grid,
the inputs solved for, the observers scheduled and the moving run.

The scheduling variable σ is a state (held at each grid value; the other
states and the inputs named in ``solve`` are solved for an equilibrium) or an
input (set to each grid value; the states are solved for).  The grid is
``values`` (strictly increasing) or ``range`` with ``points``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from symfdi._validate import (boolean, check_keys, linear_grid, located, number,
                              positive, table)
from symfdi.errors import SpecError

__all__ = ["SchedulePlan", "parse_schedule", "MAX_POINTS"]

#: The most grid points of one schedule (each is a full design of every observer).
MAX_POINTS = 1000
_KEYS = ("variable", "values", "range", "points", "solve", "observers", "compare", "run")
_RUN_KEYS = ("dwell", "ramp")


@dataclass(frozen=True)
class SchedulePlan:
    """The checked ``[schedule]`` table.

    ``role`` is ``"state"`` or ``"input"``; ``grid`` the increasing values of σ;
    ``solve`` the inputs solved for with a state held; ``observers`` the names
    scheduled; ``compare`` whether the fixed-vs-scheduled run is made;
    ``dwell`` and ``ramp`` [s] of that run (None: the scenario's duration)."""

    variable: str
    role: str
    grid: np.ndarray
    solve: tuple[str, ...]
    observers: tuple[str, ...]
    compare: bool
    dwell: float | None
    ramp: float | None


def parse_schedule(raw: Any, spec) -> SchedulePlan:
    """Check the raw ``[schedule]`` table against ``spec``; a bad key raises
    :class:`SpecError` naming ``schedule.KEY`` in the spec file."""
    with located("schedule", file=spec.file):
        return _parse(table(raw), spec)


def _parse(t: dict[str, Any], spec) -> SchedulePlan:
    check_keys(t, _KEYS)
    plant = spec.symbolic
    if plant is None:
        raise SpecError("a schedule needs a plant given as equations or a built-in model (its "
                        "operating points are equilibria of the equations)", key="variable")
    if "variable" not in t:
        raise SpecError("is required: a state or an input of the plant", key="variable")
    var = t["variable"]
    names = plant.states + plant.inputs
    if not isinstance(var, str) or var not in names:
        raise SpecError(f"must be a state or an input of the plant ({', '.join(names)}), "
                        f"got {var!r:.40}", key="variable")
    role = "state" if var in plant.states else "input"
    grid = _grid(t)
    solve = _solve(t, plant, var, role)
    known = [o.name for o in spec.observers]
    obs = t.get("observers", known)
    if (not isinstance(obs, list) or not obs
            or not all(isinstance(o, str) and o in known for o in obs)):
        raise SpecError(f"must be a non-empty list of the spec's observers "
                        f"({', '.join(known) or 'none'}), got {obs!r:.60}", key="observers")
    compare = boolean(t.get("compare", spec.scenario is not None), "compare")
    if compare and spec.scenario is None:
        raise SpecError("needs a [scenario] table (its noise and thresholds) for the "
                        "fixed-vs-scheduled run", key="compare")
    run = table(t.get("run", {}), "run")
    check_keys(run, _RUN_KEYS)
    dwell = positive(run["dwell"], "run.dwell") if "dwell" in run else None
    ramp = number(run["ramp"], "run.ramp", nonneg=True) if "ramp" in run else None
    return SchedulePlan(var, role, grid, solve, tuple(dict.fromkeys(obs)), compare, dwell,
                        ramp)


def _grid(t: dict[str, Any]) -> np.ndarray:
    if ("values" in t) == ("range" in t):
        raise SpecError("give exactly one of values = [...] or range = [low, high] with "
                        "points", key="values")
    if "values" in t:
        if "points" in t:
            raise SpecError("goes with range, not with values", key="points")
        vals = t["values"]
        if not isinstance(vals, list) or not 2 <= len(vals) <= MAX_POINTS:
            raise SpecError(f"must be a list of 2 to {MAX_POINTS} numbers, got {vals!r:.60}",
                            key="values")
        grid = np.array([number(v, f"values[{i}]") for i, v in enumerate(vals)])
        if not np.all(np.diff(grid) > 0):
            i = int(np.flatnonzero(np.diff(grid) <= 0)[0])
            raise SpecError(f"must be strictly increasing, got {grid[i]:g} then "
                            f"{grid[i + 1]:g} (values[{i}], values[{i + 1}])", key="values")
        return grid
    return linear_grid(t, MAX_POINTS)


def _solve(t: dict[str, Any], plant, var: str, role: str) -> tuple[str, ...]:
    """The inputs solved for: as many as the states held (σ and any state the plant's
    operating point gives), so that the equilibrium equations are square."""
    held = [s for s in plant.states if s in plant.operating_point or s == var]
    solve = t.get("solve", [])
    if (not isinstance(solve, list) or not all(isinstance(s, str) for s in solve)
            or len(set(solve)) != len(solve)):
        raise SpecError(f"must be a list of distinct input names, got {solve!r:.60}",
                        key="solve")
    bad = [s for s in solve if s not in plant.inputs or s == var]
    if bad:
        raise SpecError(f"{bad[0]!r} is not an input of the plant other than the scheduling "
                        f"variable (inputs: {', '.join(plant.inputs) or 'none'})", key="solve")
    if len(solve) != len(held):
        what = (f"{len(held)} state(s) are held ({', '.join(held)})" if held else
                "no state is held")
        hint = (f"; name {len(held)} input(s) to solve for, e.g. solve = "
                f"[{', '.join(repr(u) for u in plant.inputs[:len(held)])}]"
                if len(held) > len(solve) and plant.inputs else "")
        raise SpecError(f"{what}, so the equilibrium needs as many inputs solved for; got "
                        f"{len(solve)}{hint}", key="solve")
    return tuple(solve)
