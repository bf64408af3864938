"""``symfdi analyze``: the fault-diagnosis analysis of a plant and its observers.

One :class:`Analysis` holds, per model (the linear model, and its sampled
model when discrete observers are present), the two cases of
:mod:`symfdi.diagnosis.structure` (the unknown inputs decoupled, and not),
the signatures of the designed observers (:mod:`symfdi.diagnosis.signatures`)
and a proposed bank per case (:mod:`symfdi.diagnosis.bank`).
:meth:`Analysis.document` is the JSON document ``analysis.json``
(schema ``symfdi.analysis/1``, docs/diagnosis.md); :meth:`Analysis.text` the
printed report.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

from symfdi.diagnosis.bank import fragment, propose_bank
from symfdi.diagnosis.check import check_bank
from symfdi.diagnosis.signatures import SIGNALS, design_signature
from symfdi.diagnosis.structure import CaseResult, analyze_case
from symfdi.errors import SpecError

__all__ = ["Analysis", "analyze_models", "SCHEMA"]

SCHEMA = "symfdi.analysis/1"
CASES = ("decoupled", "not_decoupled")


@dataclass(frozen=True)
class ModelAnalysis:
    """The analysis of one model (``time`` continuous or discrete)."""

    model: Any
    cases: dict                      # "decoupled" / "not_decoupled" -> CaseResult
    banks: dict = field(default_factory=dict)   # case -> propose_bank() dict


@dataclass(frozen=True)
class Analysis:
    """The analysis of a plant (and its designs): see the module docstring."""

    plant: str
    models: dict                     # "continuous" / "discrete" -> ModelAnalysis
    observers: dict                  # observer name -> {signal, time, signatures, ...}
    failed: dict                     # observer name -> message of its failed design

    def document(self) -> dict:
        return _clean({"schema": SCHEMA, "plant": self.plant,
                       "models": {t: _model_doc(m) for t, m in self.models.items()},
                       "observers": self.observers, "failed_designs": self.failed,
                       "structure_matrix": self.structure_matrix()})

    def json_bytes(self) -> bytes:
        return (json.dumps(self.document(), indent=2, ensure_ascii=False) + "\n").encode()

    def structure_matrix(self) -> dict:
        """fault → observer → 1/0: whether its evaluated signal responds."""
        faults = next(iter(self.models.values())).model.faults
        return {f: {n: int(o["evaluated"]["channels"][f]["seen"])
                    for n, o in self.observers.items() if "evaluated" in o}
                for f in faults}

    def text(self) -> str:
        return report_text(self)


def _clean(v):
    """JSON-ready: tuples as lists, non-finite floats as null."""
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):
        return _clean(v.item())
    return v


def _case_doc(c: CaseResult, bank: dict | None) -> dict:
    out = {"decoupled": list(c.decoupled),
           "detectable": {f: c.detectable[f].holds for f in c.faults},
           "detectability": {f: {**c.detectable[f].as_dict(),
                                 "reason": c.reasons.get(f)} for f in c.faults},
           "strongly_detectable": {f: c.strong[f].holds for f in c.faults},
           "strong_detectability": {f: c.strong[f].as_dict() for f in c.faults},
           "isolability": {"faults": list(c.faults), "matrix": c.isolability_matrix(),
                           "tests": {f"{i}|{j}": t.as_dict() for (i, j), t in c.isolable.items()}},
           "groups": [{"faults": list(g), "reason": r} for g, r in c.groups],
           "sensors": c.sensors}
    if bank is not None:
        out["bank"] = {k: v for k, v in bank.items() if k != "designs"}
    return out


def _model_doc(m: ModelAnalysis) -> dict:
    return {"time": m.model.time, "sample_time": m.model.sample_time,
            "faults": list(m.model.faults), "unknown_inputs": list(m.model.unknown_inputs),
            "cases": {k: _case_doc(c, m.banks.get(k)) for k, c in m.cases.items()}}


def _analyze_model(model, bank: bool, scenario=None, check: bool = True) -> ModelAnalysis:
    cases = {"decoupled": analyze_case(model, True)}
    if model.unknown_inputs:
        cases["not_decoupled"] = analyze_case(model, False)
    banks = {}
    if bank:
        for k, c in cases.items():
            m = model if k == "decoupled" else _without_d(model)
            b = propose_bank(m, c)
            if check:
                b["check"] = check_bank(m, b, scenario)
            b["fragment"] = fragment(m, b)
            banks[k] = b
    return ModelAnalysis(model, cases, banks)


def _without_d(model):
    """The model with its unknown inputs dropped (the bank that does not decouple them)."""
    import dataclasses

    import numpy as np

    return dataclasses.replace(model, E_d=np.zeros((model.n, 0)), unknown_inputs=())


def _observer_doc(design, signal: str, faults) -> dict:
    doc: dict = {"kind": design.kind, "time": design.time, "signal": signal, "signals": {}}
    for s in SIGNALS:
        try:
            sig = design_signature(design, s)
        except SpecError as exc:
            if s == signal:
                doc["error"] = str(exc)
            continue
        doc["signals"][s] = sig.as_dict(faults)
    if signal in doc["signals"]:
        doc["evaluated"] = doc["signals"][signal]
    return doc


def analyze_models(plant, sampled, designs=(), signals=None, failed=None, *,
                   bank: bool = True, scenario=None, check: bool = True) -> Analysis:
    """The :class:`Analysis` of a linear model, its sampled model (analysed when a
    design is discrete) and ``designs`` (evaluated on ``signals[name]``, default
    ``"output"``); with ``check`` each proposed bank is simulated under the faults
    of ``scenario`` (the keys of a ``[scenario]`` table; None: unit steps),
    :mod:`symfdi.diagnosis.check`."""
    models = {plant.time: _analyze_model(plant, bank, scenario, check)}
    if sampled is not None and any(d.time == "discrete" for d in designs):
        models["discrete"] = _analyze_model(sampled, bank, scenario, check)
    signals = signals or {}
    observers = {d.name: _observer_doc(d, signals.get(d.name, "output"), plant.faults)
                 for d in designs}
    return Analysis(plant.name, models, observers, dict(failed or {}))


# -- the printed report -----------------------------------------------------------------
def _yn(b) -> str:
    return "-" if b is None else ("yes" if b else "no")


def _table(rows, header) -> list[str]:
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()  # noqa
    return [line(header), line(["-" * w for w in widths])] + [line(r) for r in rows]


def _case_text(name: str, c: CaseResult, bank: dict | None) -> list[str]:
    what = (f"unknown inputs {', '.join(c.decoupled)} decoupled" if c.decoupled
            else "unknown inputs not decoupled" if name != "decoupled" else "no unknown inputs")
    out = [f"  {what}:"]
    rows = []
    for f in c.faults:
        t, s = c.detectable[f], c.strong[f]
        rows.append([f, _yn(t.holds), f"{t.rank_with} vs {t.rank_without}",
                     f"{t.sigma:.2g} (tol {t.tol:.1g})", _yn(s.holds),
                     f"{s.sigma:.2g} (tol {s.tol:.1g})", c.reasons.get(f, "")])
    out += ["    " + r for r in _table(rows, ["fault", "detectable", "normrank",
                                                "sigma", "strong", "sigma at " +
                                                next(iter(c.strong.values())).at, "why not"])]
    out.append("    isolable (row from column):")
    mat = [[f] + [_yn(b) for b in row] for f, row in zip(c.faults, c.isolability_matrix())]
    out += ["      " + r for r in _table(mat, [""] + list(c.faults))]
    for g, reason in c.groups:
        out.append(f"    not isolable from each other: {', '.join(g)}: {reason}")
    for f, s in c.sensors.items():
        fix = (f"measure {' or '.join(s['fixes'])}" if s["fixes"] else s.get("note", ""))
        out.append(f"    sensor for {f} ({', '.join(s['needs'])}): {fix}")
    if bank is not None:
        out.append(f"    proposed bank ({bank['scheme']} observer scheme):")
        for n, r in bank["observers"].items():
            state = f"not possible: {r['fails']}" if "fails" in r else (
                f"{r['kind']}, decouples {', '.join(r['decouples']) or 'nothing'}, outputs "
                f"{', '.join(r['outputs'])}")
            out.append(f"      {n}: {state}")
        out += _check_text(bank.get("check"))
    return out


def _check_text(chk: dict | None) -> list[str]:
    """The lines of the bank's simulation check (:mod:`symfdi.diagnosis.check`)."""
    if not chk:
        return []
    if not chk.get("done"):
        return [f"    simulated: not done: {chk.get('note', '')}"]
    seeds = (f"noise seeds {chk['seed'] + 1}–{chk['seed'] + chk['runs_fault_free']}"
             if chk["noise"] else "no noise")
    out = [f"    simulated ({chk['duration']:g} s at {chk['sample_time']:g} s; thresholds "
           f"{chk['margin']:g} × the peak of {chk['runs_fault_free']} fault-free runs, {seeds};"
           f"{' residual filter %.3g s;' % chk['filter'] if chk.get('filter') else ''}"
           f" window {chk['window']:.3g} s):"]
    for f, r in chk["faults"].items():
        what = (f"isolated as {r['matched']}" if r["isolated"] else
                f"matched {r['matched']}, expected {r['expected']}" if r["matched"] else
                "not isolated" if r["expected"] else "not detectable, as found above"
                if not r["fired"] else "no hypothesis of the bank")
        fa = f"; false alarms: {', '.join(r['false_alarms'])}" if r["false_alarms"] else ""
        out.append(f"      {f} ({r['source']}, {r['size']:.3g} at {r['start']:g} s): fired "
                   f"{', '.join(r['fired']) or 'none'}: {what}{fa}")
        if r.get("why") and r["expected"]:
            out.append(f"        why: {r['why']}")
    out.append(f"      every isolable group isolated: {_yn(chk['all_isolated'])}")
    return out


def report_text(a: Analysis) -> str:
    out = [f"plant {a.plant}: fault diagnosis analysis"]
    for t, m in a.models.items():
        out += ["", f"{t} model:"]
        for k, c in m.cases.items():
            out += _case_text(k, c, m.banks.get(k))
    if a.observers:
        out += ["", "observer signatures (1: the evaluated signal responds to the fault):"]
        sm = a.structure_matrix()
        names = list(a.observers)
        rows = [[f] + [str(sm[f].get(n, "-")) for n in names] for f in sm]
        out += ["  " + r for r in _table(rows, ["fault"] + [f"{n} ({a.observers[n]['signal']})"
                                                              for n in names])]
        for n, o in a.observers.items():
            note = o.get("evaluated", {}).get("note") or o.get("error")
            if note:
                out.append(f"  {n}: {note}")
    for n, msg in a.failed.items():
        out.append(f"  {n}: not designed: {msg}")
    for t, m in a.models.items():
        for k, b in m.banks.items():
            out += ["", f"spec fragment ({t} model, {k.replace('_', ' ')}):", b["fragment"]]
    return "\n".join(out).rstrip() + "\n"
