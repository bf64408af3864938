"""``symfdi sweep``: the spec's designs, held fixed at nominal (and, with
``redesign = true``, re-designed), evaluated at every point of its ``[sweep]``
(docs/sweep.md; the quantities are those of :mod:`symfdi.uncertainty.point`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from symfdi.errors import SpecError, SymfdiError
from symfdi.uncertainty import point as pt
from symfdi.uncertainty.table import SweepPlan, parse_sweep

__all__ = ["SweepResult", "run_sweep", "signals_of", "context", "evaluate_chunk", "CHUNK"]


@dataclass(frozen=True)
class SweepResult:
    """The records of a sweep: ``nominal`` (the spec's own point) and ``points``
    (one dict per point, as in sweep.json); ``plan`` the checked table."""

    plant: str
    file: str
    plan: SweepPlan
    observers: tuple[str, ...]
    nominal: Mapping[str, Any]
    points: tuple[Mapping[str, Any], ...]

    def document(self) -> dict[str, Any]:
        """The content of sweep.json."""
        from symfdi.uncertainty.output import document

        return document(self)

    def summary(self) -> str:
        """The few lines ``symfdi sweep`` prints."""
        from symfdi.uncertainty.output import summary

        return summary(self)

    def files(self) -> dict[str, bytes]:
        """sweep.json, sweep.csv and (unless ``plots = false``) the PNG figures."""
        from symfdi.uncertainty.output import files

        return files(self)

    def write(self, out_dir) -> list[Path]:
        """Write :meth:`files` into ``out_dir``, all or nothing (:mod:`symfdi._files`)."""
        from symfdi._files import write_files

        return write_files(self.files(), out_dir, file=self.file)


#: Points per chunk, whatever the number of workers (in-process or on Dask), so that a
#: sweep gives the same records wherever it runs.
CHUNK = 64


def run_sweep(spec, table: Mapping[str, Any] | None = None,
              scheduler: str | None = None) -> SweepResult:
    """Run ``table`` (default: the spec's ``[sweep]``) on ``spec``'s designs, in chunks
    of :data:`CHUNK` points: in this process, or with ``scheduler`` (an address) on an
    existing Dask distributed cluster (:mod:`symfdi.uncertainty.distributed`)."""
    ctx = context(spec, table)
    nominal = ctx.evaluate(spec.symbolic, {}, {}, nominal=True)
    chunks = [range(i, min(i + CHUNK, len(ctx.plan.values)))
              for i in range(0, len(ctx.plan.values), CHUNK)]
    if scheduler is None:
        parts = [evaluate_chunk(ctx, c) for c in chunks]
    else:
        from symfdi.uncertainty.distributed import map_chunks

        parts = map_chunks(scheduler, spec, table, chunks)
    return SweepResult(plant=spec.plant.name, file=spec.file, plan=ctx.plan,
                       observers=tuple(d.name for d in ctx.designs), nominal=nominal,
                       points=tuple(r for part in parts for r in part))


def context(spec, table: Mapping[str, Any] | None = None) -> "_Context":
    """The checked plan and the nominal designs every point shares."""
    from symfdi.pipeline import design_all

    raw = spec.sweep if table is None else table
    if raw is None:
        raise SpecError("the spec has no [sweep] table (docs/sweep.md)", key="sweep",
                        file=spec.file)
    plan = parse_sweep(raw, spec.symbolic, has_scenario=spec.scenario is not None,
                       file=spec.file)
    return _Context(spec, plan, design_all(spec))


def evaluate_chunk(ctx: "_Context", indices, batched: bool = True) -> list[dict[str, Any]]:
    """The records of the points ``indices`` (one chunk): linearizations, steady states,
    error poles, biases and scenario runs computed for the whole chunk at once
    (:mod:`symfdi.uncertainty.batched`), or with ``batched`` false point by point (the
    reference the batched chunk is checked against)."""
    points = [(i, *_perturbed(ctx.spec, ctx.plan, i)) for i in indices]
    runs: list[Any] = [None] * len(points)
    parts: list[Any] = [None] * len(points)
    if batched:
        from symfdi.uncertainty.batched import chunk_parts, detection_runs

        parts = chunk_parts(ctx, [p[1] for p in points])
        if ctx.plan.detection:
            runs = detection_runs(ctx, [p[1] for p in points], ctx.fixed)
    return [ctx.evaluate(plant, params, op, index=i, run=run, parts=part)
            for (i, plant, params, op), run, part in zip(points, runs, parts)]


def signals_of(spec, designs) -> dict[str, str]:
    """Each design's evaluated signal: the scenario's ``signal``, ``"output"`` without."""
    sc = dict(spec.scenario or {})
    return {d.name: dict((sc.get("observer") or {}).get(d.name) or {}).get("signal", "output")
            for d in designs}


def _perturbed(spec, plan: SweepPlan, i: int):
    params, op = plan.point(i)
    plant = spec.symbolic.with_values(parameters=params or None,
                                      operating_point=op or None, file=spec.file)
    return plant, params, op


class _Context:
    """What every point shares: the nominal designs, the scenario's controller K and
    signals, the nominal thresholds."""

    def __init__(self, spec, plan: SweepPlan, designs):
        self.spec, self.plan, self.designs = spec, plan, designs
        # the nominal equilibrium (given and solved states) the controller regulates to
        self.x_op = dict(designs[0].plant.operating_point if designs else
                         spec.plant.operating_point)
        self.signals = signals_of(spec, designs)
        self.K = pt.controller_gain(spec)
        self.nominal_run = None
        if plan.detection:
            self.nominal_run = self._simulate(spec.symbolic, designs, dict(spec.scenario))
            self.fixed = self._fixed_scenario(self.nominal_run)

    # -- one point ------------------------------------------------------------------
    def evaluate(self, plant, params, op, *, index: int | None = None,
                 nominal: bool = False, run=None, parts=None) -> dict[str, Any]:
        """The record of one point; ``run`` its scenario run when simulated already,
        ``parts`` its batched quantities (:class:`symfdi.uncertainty.batched.PointParts`)."""
        rec: dict[str, Any] = {"index": index, "parameters": params, "operating_point": op}
        try:
            lin = plant.linearize() if parts is None else parts.linear()
        except SymfdiError as exc:
            rec["plant"] = {"poles": None, "equilibrium": None,
                            "note": "no linearization: " + pt.failure_note(exc)}
            rec["observers"] = {d.name: {"note": "not defined: the plant has no "
                                         "linearization at this point"} for d in self.designs}
            return rec
        rec["plant"] = pt.plant_record(plant, lin, plant.operating_point,
                                       None if parts is None else parts.poles)
        u, y, how = pt.steady_state(plant, lin, self.K, self.x_op) if parts is None else \
            parts.steady
        rec["plant"]["steady_state"] = how
        if nominal:
            run = self.nominal_run
        elif run is None and self.plan.detection:
            run = self._simulate(plant, self.designs, self.fixed)
        rec["observers"] = {d.name: self._observer(d, lin, u, y, how, run, parts)
                            for d in self.designs}
        if self.plan.redesign and not nominal:
            rec["redesigned"] = self._redesigned(plant, lin, u, y, how)
        return rec

    def _observer(self, d, lin, u, y, how, run, parts=None) -> dict[str, Any]:
        out: dict[str, Any] = {"error_poles": pt.error_poles(d, pt.model_for(d, lin))
                               if parts is None else parts.error_poles[d.name]}
        if u is None:
            out.update(note=how)
        else:
            out.update(pt.bias(d, u, y, self.signals[d.name]) if parts is None else
                       parts.bias[d.name])
        if run is not None:
            out["detection"] = _detection(run, d.name)
        return out

    def _redesigned(self, plant, lin, u, y, how) -> dict[str, Any]:
        from symfdi.api import design

        out, designs = {}, []
        for obs in self.spec.observers:
            try:
                d = design(plant, obs.kind, obs.name,
                           **{k: v for k, v in obs.options.items() if k != "kind"})
            except SymfdiError as exc:
                out[obs.name] = {"note": "not re-designed: " + pt.failure_note(exc)}
                continue
            designs.append(d)
            out[obs.name] = {"error_poles": pt.error_poles(d, d.plant)}
            out[obs.name].update({"note": how} if u is None else
                                 pt.bias(d, u, y, self.signals[d.name]))
        if self.plan.detection and designs:
            run = self._simulate(plant, designs, dict(self.spec.scenario))
            for d in designs:
                out[d.name]["detection"] = _detection(run, d.name)
        return out

    # -- the scenario -----------------------------------------------------------------
    def _simulate(self, plant, designs, scenario):
        """The scenario's run at this point, or the one-line reason it did not finish."""
        from symfdi.api import simulate

        sc = copy.deepcopy(scenario)
        names = sc.get("observers")
        if names is not None:
            designs = [d for d in designs if d.name in names]
        try:
            return simulate(plant, designs, sc, base_dir=Path(self.spec.file).parent)
        except SymfdiError as exc:
            if isinstance(exc, SpecError) and plant is self.spec.symbolic:
                raise
            return pt.failure_note(exc)

    def _fixed_scenario(self, run) -> dict[str, Any]:
        """The scenario with the nominal run's thresholds and controller gain held fixed."""
        sc = copy.deepcopy(dict(self.spec.scenario))
        sc.pop("threshold", None)
        obs = {k: dict(v) for k, v in (sc.get("observer") or {}).items()}
        if not isinstance(run, str):
            for name, ev in run.evaluations.items():
                obs.setdefault(name, {})["threshold"] = float(ev.threshold)
        sc["observer"] = obs
        if self.K is not None:
            sc["controller"] = {"kind": "gain", "K": self.K.tolist()}
        return sc


def _detection(run, name: str) -> dict[str, Any]:
    """Detection outcome of observer ``name`` in ``run`` (a result, or a failure note)."""
    if isinstance(run, str):
        return {"note": "the run did not finish: " + run}
    ev = run.evaluations.get(name)
    if ev is None:
        return {"note": "not simulated (scenario.observers)"}
    faults = bool(run.scenario.faults)
    detected = ev.detection_time is not None if faults else None
    return {"threshold": float(ev.threshold), "false_alarm": bool(ev.false_alarm),
            "detected": detected, "delay": ev.delay,
            "ok": (not ev.false_alarm) and (detected is not False)}
