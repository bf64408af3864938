"""``symfdi schedule``: the spec's observers designed at every grid point of its
``[schedule]``, assembled into scheduled observers, and (with a scenario) the
fixed-vs-scheduled comparison on the nonlinear plant moving across the grid
(docs/scheduling.md).

The comparison runs two fault-free simulations of the spec's nonlinear plant
(:func:`symfdi.simulate`, the scenario's noise):

1. the **threshold run** — the scenario itself without its faults, at the
   spec's operating point, as long as the moving run: each observer's
   threshold is set from it as the scenario sets it: the fixed value, ``margin``
   × the peak of ‖s‖ from ``evaluate_from`` on, or (``monte_carlo``) the
   quantile of the peaks over ``runs`` noise realizations of it; s is the
   output residual r, low-pass filtered when the scenario's ``filter`` says so
   (any other ``signal`` is refused, exit 2);
2. the **moving run** — the inputs step through the equilibrium inputs of the
   grid points, from the first to the last (each held ``dwell`` seconds, then
   ramped to the next over ``ramp`` seconds), from the first point's
   equilibrium: the plant moves through the grid.

On both, the fixed design (the spec's observer designed at its own operating
point) and the scheduled observer run on the same sampled u and y
(:mod:`symfdi.simulation.scheduled`), and every alarm of the moving run is a
false alarm.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from symfdi.errors import SpecError
from symfdi.scheduling.observer import CAVEAT, ScheduledObserver, assemble
from symfdi.scheduling.points import design_at, operating_points, point_label, point_spec
from symfdi.scheduling.table import SchedulePlan, parse_schedule

__all__ = ["ScheduleResult", "run_schedule"]


@dataclass(frozen=True, eq=False)
class ScheduleResult:
    """The scheduled observers of a spec (``observers``, by name), the ``fixed``
    designs (at the spec's operating point), the ``points`` (full operating point
    per grid value) and the ``comparison`` (per observer, None without one)."""

    file: str
    plan: SchedulePlan
    points: tuple[Mapping[str, float], ...]
    observers: Mapping[str, ScheduledObserver]
    fixed: Mapping[str, Any]
    comparison: Mapping[str, Any] | None

    def files(self, formats=("json",)) -> dict[str, bytes]:
        """Every scheduled observer in every format, as ``{file name: bytes}``."""
        from symfdi.export.scheduled import scheduled_files

        out: dict[str, bytes] = {}
        for obs in self.observers.values():
            out.update(scheduled_files(obs, formats))
        return out

    def write(self, out_dir, formats=("json",)) -> list[Path]:
        """Write :meth:`files` into ``out_dir``, all or nothing (:mod:`symfdi._files`)."""
        from symfdi._files import write_files

        return write_files(self.files(formats), out_dir, file=self.file)

    def summary(self) -> str:
        """The lines ``symfdi schedule`` prints."""
        p = self.plan
        head = (f"schedule over {p.variable} ({p.role}): {len(p.grid)} points "
                f"{', '.join(f'{g:.6g}' for g in p.grid)}"
                + (f"; solved for {', '.join(p.solve)}" if p.solve else ""))
        lines = [head]
        for name, obs in self.observers.items():
            st = obs.stability
            worst = max(st, key=lambda r: max(z.real for z in r["poles"]))
            lines.append(f"  {name} ({obs.kind}, {obs.time}): {obs.rule} rule; frozen "
                         f"observers stable at {sum(r['stable'] for r in st)}/{len(st)} "
                         f"checked values (slowest pole {max(z.real for z in worst['poles']):.4g}"
                         f" at {point_label(p.variable, worst['sigma'])})")
        lines.append("caveat: " + CAVEAT)
        if self.comparison:
            c0 = next(iter(self.comparison.values()))
            lines += ["", f"fixed vs scheduled, fault-free run moving across the grid "
                      f"({c0['duration']:g} s, {c0['samples']} samples; thresholds: "
                      + "; ".join(dict.fromkeys(c.get("threshold_source", "?") for c in
                                                self.comparison.values())) + "):",
                      _table(self.comparison)]
        return "\n".join(lines)


def _table(comparison: Mapping[str, Any]) -> str:
    head = ["observer", "design", "threshold", "peak |r|", "false alarms", "alarm samples"]
    rows = [[name, which, f"{c['threshold'][which]:.4g}", f"{c['peak'][which]:.4g}",
             str(c["false_alarms"][which]), str(c["alarm_samples"][which])]
            for name, c in comparison.items() for which in ("fixed", "scheduled")]
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    fmt = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa: E731
    return "\n".join([fmt(head), fmt(["-" * w for w in widths])] + [fmt(r) for r in rows])


def run_schedule(spec, table: Mapping[str, Any] | None = None) -> ScheduleResult:
    """Design, assemble and compare (module docstring); ``table`` replaces the
    spec's ``[schedule]``."""
    from symfdi.pipeline import design_one

    raw = spec.schedule if table is None else table
    if raw is None:
        raise SpecError("the spec has no [schedule] table (docs/scheduling.md)",
                        key="schedule", file=spec.file)
    plan = parse_schedule(raw, spec)
    if plan.compare:                  # refused before anything is designed
        from symfdi.simulation.scenario import parse_scenario

        check_settings(parse_scenario(spec.scenario, spec, file=spec.file), plan.observers)
    chosen = [o for o in spec.observers if o.name in plan.observers]
    fixed = {o.name: design_one(spec, o) for o in chosen}
    points = operating_points(spec.symbolic, plan)
    per_obs: dict[str, list] = {o.name: [] for o in chosen}
    for value, pt in zip(plan.grid, points):
        spec_j = point_spec(spec, spec.symbolic, pt)
        label = point_label(plan.variable, float(value))
        for o in chosen:
            per_obs[o.name].append(design_at(spec_j, o, label))
    scheduled = {n: assemble(n, plan.variable, plan.role, plan.grid, ds)
                 for n, ds in per_obs.items()}
    comparison = None
    if plan.compare:
        comparison = _compare(spec, plan, points, scheduled, fixed)
        scheduled = {n: dataclasses.replace(s, comparison=comparison[n])
                     for n, s in scheduled.items()}
    return ScheduleResult(spec.file, plan, tuple(points), scheduled, fixed, comparison)


# -- the comparison ------------------------------------------------------------------
def _moving_inputs(spec, plan: SchedulePlan, points, dwell: float, ramp: float):
    """Piecewise signals through the grid points' equilibrium inputs, and the duration."""
    times, idx = [], []
    t = 0.0
    for j in range(len(points)):
        times += [t, t + dwell]
        idx += [j, j]
        t += dwell + ramp
    if ramp == 0.0:       # steps: hold each value from the start of its dwell
        times, idx = times[::2], idx[::2]
    inputs = {u: {"type": "piecewise", "times": times,
                  "values": [float(points[j][u]) for j in idx],
                  "interpolation": "linear" if ramp > 0 else "hold"}
              for u in spec.symbolic.inputs}
    return inputs, t - ramp


def _fault_free(sc: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario without faults, thresholds fixed (set here, not by the run)."""
    out = copy.deepcopy(dict(sc))
    for k in ("faults", "threshold", "isolation"):
        out.pop(k, None)
    out["threshold"] = {"value": 1.0}
    return out


def _simulate(spec, designs, sc, reuse=None):
    from symfdi.api import simulate

    return simulate(spec.symbolic, list(designs), sc, base_dir=Path(spec.file).parent,
                    reuse=reuse)


def _compare(spec, plan, points, scheduled, fixed) -> dict[str, Any]:
    from symfdi.simulation.scenario import parse_scenario
    from symfdi.simulation.scheduled import alarm_count

    parsed = parse_scenario(spec.scenario, spec, file=spec.file)
    check_settings(parsed, scheduled)
    ts = parsed.sample_time
    start = int(np.ceil(parsed.evaluate_from / ts - 1e-9))
    dwell = plan.dwell if plan.dwell is not None else float(ts * (parsed.samples - 1))
    ramp = plan.ramp if plan.ramp is not None else dwell
    inputs, duration = _moving_inputs(spec, plan, points, dwell, ramp)
    moving = _fault_free(spec.scenario)
    moving.pop("samples", None)
    moving.update(inputs=inputs, duration=duration,
                  initial_state={s: float(points[0][s]) for s in spec.symbolic.states})
    moving.pop("observers", None)
    base = _fault_free(spec.scenario)     # as long as the moving run: one simulator for both
    base.pop("samples", None)
    base.update(duration=duration)
    base.pop("observers", None)
    nominal = float(spec.plant.operating_point[plan.variable])
    runners = {n: {"fixed": assemble(n, plan.variable, plan.role, [nominal], [fixed[n]],
                                     check=False),
                   "scheduled": scheduled[n]} for n in scheduled}
    idx = (spec.symbolic.states if plan.role == "state" else spec.symbolic.inputs
           ).index(plan.variable)
    run = _Runner(parsed, runners, (plan.role, idx))
    first = _simulate(spec, fixed.values(), base)
    thr, source = _thresholds(parsed, run, first, start)
    tr = _simulate(spec, fixed.values(), moving, first).trace
    norms = run(tr)
    out = {}
    for n in runners:
        peak, fa, samples = {}, {}, {}
        for w in ("fixed", "scheduled"):
            samples[w], fa[w] = alarm_count(norms[n][w], thr[n][w], start=start,
                                            confirm=parsed.confirm)
            peak[w] = float(np.max(norms[n][w][start:], initial=0.0))
        st = parsed.setting(n)
        out[n] = {"threshold": thr[n], "threshold_source": source[n], "peak": peak,
                  "false_alarms": fa, "alarm_samples": samples, "samples": int(tr.u.shape[0]),
                  "duration": duration, "dwell": dwell, "ramp": ramp, "signal": st.signal,
                  "filter": float(st.filter)}
    return out


class _Runner:
    """‖s‖ of every fixed and scheduled observer on a run's sampled u and y: the output
    residual, low-pass filtered as the scenario's ``filter`` says
    (:func:`symfdi.simulation.residuals.lowpass`)."""

    def __init__(self, parsed, runners, sigma):
        self.parsed, self.runners, self.sigma = parsed, runners, sigma

    def __call__(self, tr) -> dict[str, dict[str, np.ndarray]]:
        from symfdi.simulation.residuals import lowpass
        from symfdi.simulation.scheduled import run_scheduled

        ts = self.parsed.sample_time
        out = {}
        for n, pair in self.runners.items():
            tau = self.parsed.setting(n).filter
            out[n] = {}
            for w, o in pair.items():
                r = run_scheduled(o, tr.u, tr.y, ts, sigma=self.sigma, x0=tr.x[0])["r"]
                if tau > 0:
                    r = lowpass(r, float(np.exp(-ts / tau)))
                out[n][w] = np.linalg.norm(r, axis=1)
        return out


def check_settings(parsed, scheduled) -> None:
    """The comparison evaluates the output residual r (filtered or not): a scenario
    signal built on a sliding-mode observer's injection is refused (exit 2)."""
    for n in scheduled:
        sig = parsed.setting(n).signal
        if sig != "output":
            raise SpecError(f"the fixed-vs-scheduled comparison evaluates the output "
                            f"residual only, got signal {sig!r} for {n!r}; set signal = "
                            "'output' or schedule.compare = false",
                            key=f"scenario.observer.{n}.signal", file=parsed.file)


def _thresholds(parsed, run, first, start):
    """Per observer and design the threshold as the scenario sets it, and its source:
    the observer's or the scenario's fixed value; ``margin`` × the peak of ‖s‖ on the
    threshold run (+ the floor of :mod:`symfdi.simulation.run`); or the
    (1 − false_alarm_rate) quantile of the per-run peaks over ``runs`` fault-free
    noise realizations of the threshold run
    (:func:`~symfdi.simulation.residuals.threshold_for_rate`)."""
    from symfdi.simulation.residuals import threshold_for_rate

    spec = parsed.threshold
    ref = run(first.trace) if spec.mode == "fault_free" else None
    peaks = _monte_carlo(run, first, spec, start) if spec.mode == "monte_carlo" else None
    thr, source = {}, {}
    for n, pair in run.runners.items():
        st = parsed.setting(n)
        if st.threshold is not None or spec.mode == "fixed":
            v = float(st.threshold if st.threshold is not None else spec.value)
            thr[n] = {w: v for w in pair}
            source[n] = "fixed (observer)" if st.threshold is not None else "fixed"
        elif spec.mode == "fault_free":
            thr[n] = {w: _margin_peak(spec.margin, ref[n][w], start) for w in pair}
            source[n] = f"{spec.margin:g} x fault-free peak"
        else:
            thr[n] = {w: threshold_for_rate(peaks[n][w], spec.false_alarm_rate) for w in pair}
            source[n] = (f"Monte-Carlo: per-run false-alarm rate {spec.false_alarm_rate:g} "
                         f"over {spec.runs} fault-free runs")
    return thr, source


def _margin_peak(margin: float, norm: np.ndarray, start: int) -> float:
    peak = float(np.max(norm[start:], initial=0.0))
    scale = float(np.max(norm, initial=0.0))
    return margin * peak + 1e-9 * max(1.0, scale) + 1e-12


def _monte_carlo(run, first, spec, start):
    """Per observer and design the per-run peaks of ‖s‖ from ``start`` over ``spec.runs``
    noise realizations of the threshold run (the realizations ``symfdi simulate``
    draws for its Monte-Carlo thresholds: seed noise_seed + 1)."""
    setup = first.setup
    bs = setup.batch(faults=False)
    peaks = {n: {w: [] for w in pair} for n, pair in run.runners.items()}
    for v, w_, dn in bs.noise(setup.scenario.noise_seed + 1, range(spec.runs)):
        ex = bs.base.replace(v=v, w=w_, d=bs.base.d + dn)
        norms = run(setup.engine.run(setup.x0, setup.xhat0, ex))
        for n, pair in norms.items():
            for w, nm in pair.items():
                peaks[n][w].append(float(np.max(nm[start:], initial=0.0)))
    return {n: {w: np.array(p) for w, p in pair.items()} for n, pair in peaks.items()}
