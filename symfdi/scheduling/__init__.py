"""Gain-scheduled observers (docs/scheduling.md): ``symfdi schedule`` designs every
observer of a spec at each point of a grid of operating points over one
scheduling variable (its ``[schedule]``), assembles each into one scheduled
observer — Luenberger and Kalman gains and operating points interpolated
linearly, UIO and sliding-mode designs switched to the nearest grid point —
checks the frozen observers along the grid, and compares it with the fixed
design on the nonlinear plant moving across the grid.

A workflow above the observers, the simulation and the export, below the CLI:
:func:`schedule_spec` runs it, :class:`ScheduleResult` holds the scheduled
observers and writes them (:mod:`symfdi.export.scheduled`), :func:`load_scheduled`
reads one back.
"""

from __future__ import annotations

from symfdi.scheduling.load import load_scheduled
from symfdi.scheduling.observer import CAVEAT, ScheduledObserver, assemble, frozen_stability
from symfdi.scheduling.run import ScheduleResult, run_schedule
from symfdi.scheduling.table import SchedulePlan, parse_schedule

__all__ = ["CAVEAT", "ScheduledObserver", "ScheduleResult", "SchedulePlan", "assemble",
           "frozen_stability", "load_scheduled", "parse_schedule", "run_schedule", "schedule_spec"]


def schedule_spec(spec, table=None) -> ScheduleResult:
    """Run the schedule of ``spec`` (a Spec; ``table`` replaces its ``[schedule]``)."""
    return run_schedule(spec, table)
