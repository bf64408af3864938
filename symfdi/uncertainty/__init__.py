"""Designs under uncertainty (issue 18 §1): ``symfdi sweep`` evaluates the spec's
designs, fixed at nominal (and optionally re-designed), at every point of its
``[sweep]`` over parameters and operating-point values (docs/sweep.md).

A workflow above the observers, the simulation and the export, below the CLI:
:func:`sweep_spec` runs it, :class:`SweepResult` holds one record per point and
writes sweep.json, sweep.csv and the figures.
"""

from __future__ import annotations

from symfdi.uncertainty.sweep import SweepResult, run_sweep
from symfdi.uncertainty.table import SweepPlan, parse_sweep

__all__ = ["SweepResult", "SweepPlan", "parse_sweep", "run_sweep", "sweep_spec",
           "sensitivities"]


def sweep_spec(spec, table=None, scheduler=None) -> SweepResult:
    """Run the sweep of ``spec`` (a Spec; ``table`` replaces its ``[sweep]``), on the
    Dask cluster at ``scheduler`` if given."""
    return run_sweep(spec, table, scheduler)


def sensitivities(spec, designs=None):
    """The nominal point's sensitivities (:mod:`symfdi.uncertainty.sensitivity`)."""
    from symfdi.uncertainty.sensitivity import sensitivities as run

    return run(spec, designs)
