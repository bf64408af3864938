"""The proposed bank checked by simulation: does it isolate each fault?

For one case's bank (:mod:`symfdi.diagnosis.bank`) on its linear model,
:func:`check_bank` runs :func:`symfdi.simulate` (exact zero-order hold):

* **faults**: each fault of the spec's scenario as the scenario gives it
  (``source = "scenario"``); each fault of a bank hypothesis that the scenario
  does not list, and every fault channel when the spec has no scenario, as a
  unit step (``source = "unit step"``, at the scenario's first fault onset,
  else at a third of the run);
* **noise**: the scenario's ``[scenario.noise]`` (measurement and process
  noise), seeded with its ``seed``; none without a scenario;
* **residual filter**: the low-pass ``filter`` the spec's scenario gives its
  observers evaluated on the residual (the largest; :func:`residual_filter`),
  applied to every bank residual: the user's own answer to the measurement
  noise, which reaches r = y − ŷ with gain 1;
* **thresholds**: from :data:`FREE_RUNS` fault-free runs independent of the
  fault runs (seeds seed + 1, …): :data:`MARGIN` × the largest peak ‖r‖ of
  each observer, at least :data:`FLOOR` (a run without noise);
* **decision**: the bank's ``[scenario.isolation.signatures]`` (one row per
  hypothesis) applied in a window after the first detection
  (:func:`window`); a fault is *isolated* when the matching hypothesis is the
  one that contains it.

Per fault and observer the record gives the **fault response** — ‖r‖ of the
fault run minus that of the fault-free run with the same noise (the model is
linear), its peak after the onset and its final value — beside the
threshold, and for an observer that should fire and does not, the fault size
it would detect (size × threshold / peak): the detectability-vs-noise
verdict (``why``).

Inputs and unknown inputs stay at the operating point (the residuals of
these linear observers do not depend on the inputs).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ["check_bank", "window", "residual_filter", "FREE_RUNS", "MARGIN", "FLOOR"]

#: Fault-free runs that set the thresholds, their margin, and the lowest threshold.
FREE_RUNS, MARGIN, FLOOR = 3, 1.25, 1e-9


def window(designs, ts: float, duration: float) -> float:
    """The isolation window [s]: 5 × the slowest observer time constant, at least
    two samples, at most a quarter of the run."""
    tau = 0.0
    for d in designs:
        z = np.asarray(d.observer_poles, dtype=complex)
        rate = (-np.log(np.maximum(np.abs(z), 1e-300)) / ts if d.time == "discrete"
                else -z.real)
        rate = rate[rate > 0]
        if rate.size:
            tau = max(tau, 1.0 / float(rate.min()))
    return float(min(max(5.0 * tau, 2.0 * ts), max(duration / 4.0, 2.0 * ts)))


def residual_filter(raw: Mapping[str, Any] | None) -> float:
    """The largest ``[scenario.observer.NAME] filter`` [s] of the observers evaluated on
    the residual (``signal = "output"``, the default); 0 when none is given."""
    table = (raw or {}).get("observer") or {}
    return max([float(t.get("filter", 0.0)) for t in table.values()
                if isinstance(t, Mapping) and t.get("signal", "output") == "output"] or [0.0])


def _base(model, raw: Mapping[str, Any] | None) -> tuple[dict, float, int]:
    """(scenario keys kept: grid and noise; first fault onset [s]; seed)."""
    raw = dict(raw or {})
    out = {"model": "linear"}
    for k in ("duration", "samples", "sample_time"):
        if k in raw:
            out[k] = raw[k]
    if "sample_time" not in out and model.sample_time is not None:
        out["sample_time"] = model.sample_time
    if "duration" not in out and "samples" not in out:
        ts = float(out.get("sample_time", 0.01))
        out["duration"] = 600.0 * ts
    noise = dict(raw.get("noise") or {})
    seed = int(noise.pop("seed", 0))
    if noise:
        out["noise"] = noise
    ts = float(out.get("sample_time", 0.01))
    starts = [float(f["start"]) if "start" in f else ts * int(f["start_sample"])
              for f in raw.get("faults") or [] if "start" in f or "start_sample" in f]
    return out, (min(starts) if starts else None), seed


def _faults(model, raw, hyps, onset):
    """[(fault, source, scenario fault entry)] in the plant's fault order."""
    given = {f["channel"]: f for f in (raw or {}).get("faults") or [] if "channel" in f}
    wanted = set(given) | {f for h in hyps for f in h}
    if not raw:
        wanted = set(model.faults)
    step = lambda f: {"channel": f, "kind": "abrupt", "size": 1.0, "start": onset}  # noqa
    return [(f, "scenario", dict(given[f])) if f in given else (f, "unit step", step(f))
            for f in model.faults if f in wanted]


def _response(res, ref: dict, start: int, size: float, rows, expected, thresholds) -> dict:
    """Per observer: the fault response ‖s − s_ref‖ (peak after the onset sample, final
    value), the threshold, the 0/1 the signature row expects, whether it fired, and for
    a silent observer that should fire, the fault size it would detect."""
    out = {}
    for n, (s, _) in res.signals.items():
        d = np.linalg.norm(s - ref[n], axis=1)[start:]
        peak, t = float(d.max()) if d.size else 0.0, thresholds[n]
        row = {"expected": rows.get(expected, {}).get(n), "threshold": t, "peak": peak,
               "final": float(d[-1]) if d.size else 0.0,
               "fired": res.evaluations[n].detection_time is not None,
               "detection_time": res.evaluations[n].detection_time,
               "ratio": peak / t}
        if row["expected"] == 1 and peak < t:
            row["detected_size"] = size * t / peak if peak > 0 else None
        out[n] = row
    return out


def _why(r: dict) -> str:
    """Why a fault was not isolated, in words with the numbers (empty if it was)."""
    if r["isolated"]:
        return ""
    parts = []
    for n, o in r["observers"].items():
        if o["expected"] == 1 and o["peak"] < o["threshold"]:
            need = (f"; detected from size {o['detected_size']:.3g}"
                    if o.get("detected_size") else "")
            noise = f" (fired at {o['detection_time']:.4g} s on noise)" if o["fired"] else ""
            parts.append(f"{n}{noise}: fault response peak {o['peak']:.3g} (final "
                         f"{o['final']:.3g}) below its threshold {o['threshold']:.3g} "
                         f"(× {1 / max(o['ratio'], 1e-300):.3g}){need}")
        elif o["expected"] == 0 and o["fired"]:
            parts.append(f"{n} fired although its signature is 0: fault response peak "
                         f"{o['peak']:.3g} vs threshold {o['threshold']:.3g}")
    if not parts and r["expected"]:
        times = {n: o["detection_time"] for n, o in r["observers"].items() if o["fired"]}
        first = min(times.values())
        late = [f"{n} at {t:.4g} s" for n, t in times.items() if t > first + r["window"]]
        parts.append(f"the observers fire as the signature says, but {', '.join(late)}: "
                     f"after the decision window [{first:.4g}, {first + r['window']:.4g}] s "
                     "from the first detection")
    return "; ".join(parts)


def check_bank(model, bank: dict, raw: Mapping[str, Any] | None) -> dict:
    """Simulate ``bank`` (its ``designs``, ``signatures``, ``hypotheses``) on ``model``
    under each fault (module docstring); the record of ``analysis.json``."""
    import symfdi

    designs = list(bank["designs"].values())
    rows = {h: {n: b for n, b in bank["signatures"][fs[0]].items()}
            for h, fs in bank["hypotheses"].items() if bank["signatures"].get(fs[0])}
    if not designs or not rows:
        return {"done": False, "note": "no observer of the bank was designed"}
    base, onset, seed = _base(model, raw)
    tau = residual_filter(raw)
    filt = {d.name: {"filter": tau} for d in designs} if tau > 0 else {}
    free, peaks = None, {d.name: 0.0 for d in designs}
    for k in range(FREE_RUNS + 1):          # the last: the fault runs' own noise
        sc = dict(base, threshold={"value": 1.0}, observer=filt)
        if "noise" in sc:
            sc["noise"] = dict(sc["noise"], seed=seed + 1 + k if k < FREE_RUNS else seed)
        free = symfdi.simulate(model, designs, sc, reuse=free)
        for n, (s, _) in free.signals.items():
            if k < FREE_RUNS:
                peaks[n] = max(peaks[n], float(np.max(np.linalg.norm(s, axis=1))))
    ref = {n: np.array(s) for n, (s, _) in free.signals.items()}
    ts = free.scenario.sample_time
    duration = (free.scenario.samples - 1) * ts
    win = bank.get("window") or window(designs, ts, duration)
    onset = onset if onset is not None else duration / 3.0
    thresholds = {n: max(MARGIN * p, FLOOR) for n, p in peaks.items()}
    obs = {n: dict(filt.get(n, {}), threshold=t) for n, t in thresholds.items()}
    member = {f: h for h, fs in bank["hypotheses"].items() for f in fs}
    faults, res = {}, free
    for f, source, entry in _faults(model, raw, bank["hypotheses"].values(), onset):
        sc = dict(base, faults=[entry], observer=obs,
                  isolation={"window": win, "signatures": rows})
        if "noise" in sc:
            sc["noise"] = dict(sc["noise"], seed=seed)
        res = symfdi.simulate(model, designs, sc, reuse=res)
        iso = res.isolation
        start = res.scenario.onset_sample()
        size = float(entry.get("size", 1.0))
        r = {"source": source, "size": size, "start": start * ts,
             "fired": sorted(n for n, ev in res.evaluations.items()
                             if ev.detection_time is not None),
             "pattern": dict(iso.pattern) if iso and iso.window else {},
             "matched": iso.hypothesis if iso else None, "expected": member.get(f),
             "isolated": bool(iso and iso.hypothesis is not None
                              and iso.hypothesis == member.get(f)),
             "false_alarms": sorted(n for n, ev in res.evaluations.items() if ev.false_alarm),
             "observers": _response(res, ref, start, size, rows, member.get(f), thresholds)}
        r["why"] = _why(dict(r, window=win))
        faults[f] = r
    groups = {h: all(faults[f]["isolated"] for f in fs if f in faults)
              for h, fs in bank["hypotheses"].items() if h in rows}
    return {"done": True, "runs_fault_free": FREE_RUNS, "margin": MARGIN,
            "seed": seed, "noise": "noise" in base, "filter": tau, "window": win,
            "sample_time": ts, "duration": duration, "thresholds": thresholds,
            "faults": faults, "groups_isolated": groups,
            "all_isolated": bool(groups) and all(groups.values())}
