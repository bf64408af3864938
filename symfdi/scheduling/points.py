"""The operating points along a schedule's grid and the designs made at each.

At every grid value σ_j the plant is rebuilt from its equations at the
equilibrium F(x, u, d, 0) = 0 with σ held: a state σ is fixed and the other
states plus the inputs named in ``solve`` are the unknowns (square by
construction, :mod:`symfdi.scheduling.table`); an input σ is set and the
states are solved for.  The equations are solved by the plant's damped
Gauss–Newton iteration (:meth:`SymbolicPlant._newton
<symfdi.models.symbolic.SymbolicPlant._newton>`) on the augmented unknowns,
by continuation: outward from the spec's own operating point, each grid
point starting from the solution at its neighbour.  The rebuilt plant is then
linearized there (which checks the equilibrium residual), and every observer
is designed on it as ``symfdi design`` designs it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from symfdi.analysis.conditions import Condition
from symfdi.errors import ConditionError, SpecError

__all__ = ["operating_points", "point_spec", "design_at", "point_label"]


def point_label(variable: str, value: float) -> str:
    """``h1 = 0.3`` (the way every message names a grid point)."""
    return f"{variable} = {value:.6g}"


def _fail(what: str, detail: str):
    return ConditionError("schedule", [Condition(what, False, detail)])


def operating_points(plant, plan) -> list[dict[str, float]]:
    """The full operating point (states, inputs, unknown inputs) at every grid value
    of ``plan``, in grid order; a point without an equilibrium raises
    :class:`ConditionError` (exit 3) naming it."""
    nominal = plant.equilibrium()
    grid = plan.grid
    start = int(np.argmin(np.abs(grid - nominal[plan.variable])))
    out: list[dict[str, float] | None] = [None] * len(grid)
    for order in (range(start, len(grid)), range(start - 1, -1, -1)):
        prev = nominal
        for j in order:
            out[j] = prev = _solve(plant, plan, float(grid[j]), prev)
    return out  # type: ignore[return-value]


def _solve(plant, plan, sigma: float, guess: dict[str, float]) -> dict[str, float]:
    n, names = len(plant.states), plant.states + plant.inputs
    fixed = {**{k: float(v) for k, v in plant.operating_point.items()}, plan.variable: sigma}
    d = {k: fixed.get(k, 0.0) for k in plant.unknown_inputs}
    free = [i for i, s in enumerate(plant.states) if s not in fixed] + \
           [n + plant.inputs.index(u) for u in plan.solve]
    v = np.array([fixed.get(k, guess.get(k, 0.0)) if i not in free else guess.get(k, 0.0)
                  for i, k in enumerate(names)])
    for i in free:
        fixed.pop(names[i], None)

    def residual(vec):
        pt = {**d, **dict(zip(names, map(float, vec)))}
        F, _ = plant.evaluate(pt)
        J = plant.jacobians(pt)
        return F, np.hstack([J["A"], J["B"]]), None

    from symfdi.models.symbolic import SymbolicPlant

    vec, F, iters = SymbolicPlant._newton(v.copy(), free, v[free], residual)
    point = {**d, **dict(zip(names, map(float, vec)))}
    what = f"equilibrium at {point_label(plan.variable, sigma)}"
    if not np.all(np.isfinite(vec)):
        raise _fail(what, f"Newton diverged after {iters} iterations; use a grid closer to "
                    "the spec's operating point or finer steps")
    try:
        plant.with_values(operating_point=point).linearize()
    except SpecError as exc:
        worst = float(np.max(np.abs(F))) if np.all(np.isfinite(F)) else float("inf")
        raise _fail(what, f"none found (max |dx/dt| = {worst:.3g} after {iters} Newton "
                    f"iterations, solving for "
                    f"{', '.join(names[i] for i in free) or 'nothing'}): {exc.message}; "
                    "narrow the grid or change schedule.solve") from None
    return point


def point_spec(spec, plant, point: dict[str, float]):
    """``spec`` with its plant rebuilt at ``point`` (linear model, sampled model,
    symbolic plant), as the spec reader builds them."""
    sym = plant.with_values(operating_point=point)
    lin = sym.linearize()
    sampled = None
    if not lin.is_discrete and lin.sample_time is not None:
        sampled = lin.discretize(lin.sample_time)
    return dataclasses.replace(spec, plant=lin, sampled=sampled, symbolic=sym)


def design_at(spec_j, obs, label: str):
    """The design of ``obs`` on the point's spec; any refusal there is exit 3 naming the
    point (the spec itself was designed at nominal, so the point is what fails)."""
    from symfdi.pipeline import design_one

    try:
        return design_one(spec_j, obs)
    except ConditionError as exc:
        raise ConditionError(f"{obs.name} at {label}", exc.failed, exc.report) from None
    except SpecError as exc:
        raise _fail(f"design of {obs.name} at {label}", exc.message) from None
