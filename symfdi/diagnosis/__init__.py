"""Fault diagnosis analysis: detectability, isolability, observer signatures, a proposed bank.

``symfdi analyze SPEC`` (docs/diagnosis.md, docs/cli.md) and :func:`symfdi.analyze`.
A workflow above the observers, the simulation and the export: it designs the
spec's observers (:mod:`symfdi.pipeline`) and proposes new ones
(:func:`symfdi.design`).

* :mod:`symfdi.diagnosis.ranks` — normal-rank tests on the system pencil;
* :mod:`symfdi.diagnosis.structure` — detectability, isolability, groups, sensors;
* :mod:`symfdi.diagnosis.signatures` — the structure matrix of designed observers;
* :mod:`symfdi.diagnosis.bank` — the proposed observer bank and its spec fragment;
* :mod:`symfdi.diagnosis.check` — the bank simulated under each fault;
* :mod:`symfdi.diagnosis.analysis` — the :class:`Analysis`, its JSON and report.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["analyze_spec", "write_analysis"]


def _signals(spec) -> dict:
    """observer name → the scenario's evaluated signal (``observer.NAME.signal``)."""
    table = (spec.scenario or {}).get("observer") or {}
    return {n: str(t.get("signal", "output")) for n, t in table.items() if isinstance(t, dict)}


def analyze_spec(spec, *, bank: bool = True):
    """The :class:`~symfdi.diagnosis.analysis.Analysis` of a loaded spec: every
    observer is designed (a failing one is reported, not raised)."""
    from symfdi.diagnosis.analysis import analyze_models
    from symfdi.pipeline import design_each

    designs, errors = design_each(spec)
    failed = {}
    for e in errors:
        key = str(getattr(e, "key", "") or "")
        name = key.split(".")[1] if key.startswith("observers.") else key
        failed[name or "?"] = str(e)
    return analyze_models(spec.plant, spec.sampled, designs, _signals(spec), failed, bank=bank,
                          scenario=spec.scenario)


def write_analysis(analysis, out_dir, *, file: str | None = None) -> list[Path]:
    """Write ``analysis.json`` into ``out_dir`` (all or nothing, :mod:`symfdi._files`)."""
    from symfdi._files import write_files

    return write_files({"analysis.json": analysis.json_bytes()}, out_dir, file=file)
