"""A bank of observers proposed for isolation: one per fault hypothesis.

The hypotheses are the detectable faults, those no residual tells apart taken
together as one group.  Two schemes ([ChenPatton1999] §2.5 and §3.4, the
dedicated and the generalized observer scheme; [Frank1990]):

* **dedicated**: observer g is insensitive to every other hypothesis and to the
  unknown inputs, sensitive to g — possible iff
  normrank [G_d G_others G_g] > normrank [G_d G_others] for every g;
* **generalized** (when the dedicated one is not possible): observer g is
  insensitive to g and the unknown inputs, sensitive to every other
  hypothesis — possible iff each other hypothesis is isolable from g.

Each observer is a UIO ([ChenPatton1999] ch. 3) of the plant with the
options of :mod:`symfdi.observers._subsets`: the channels it must not see
are added to E_d when they enter the state (actuator / process faults,
``decouple``), and the outputs they enter are left out when they are sensor
faults (an observer driven by an output subset, ``outputs``); with nothing
to decouple it is a Luenberger observer.  It is designed with
:func:`symfdi.design` on the plant itself, so its existence conditions are
the kind's own (where one fails, the proposal names it) and the spec
fragment of :func:`fragment` is the same observer as ``[observers.NAME]``
tables.
"""

from __future__ import annotations

import numpy as np

from symfdi.diagnosis.ranks import channels, rank_test
from symfdi.diagnosis.signatures import design_signature
from symfdi.errors import ConditionError, SpecError

__all__ = ["propose_bank", "fragment"]


def _hypotheses(case) -> list[tuple[str, ...]]:
    grouped = {f for g, _ in case.groups for f in g}
    hyps = [tuple(g) for g, _ in case.groups]
    hyps += [(f,) for f in case.faults if case.detectable[f].holds and f not in grouped]
    order = {f: i for i, f in enumerate(case.faults)}
    return sorted(hyps, key=lambda h: order[h[0]])


def _scheme(model, hyps, base):
    """('dedicated' | 'generalized', {hypothesis: RankTest of its observer})."""
    ch = channels(model)
    others = lambda h: [f for g in hyps if g != h for f in g]  # noqa: E731
    dos = {h: rank_test(ch, list(base) + others(h), list(h)) for h in hyps}
    if all(t.holds for t in dos.values()) or len(hyps) < 2:
        return "dedicated", dos
    gos = {h: min((rank_test(ch, list(base) + list(h), list(g)) for g in hyps if g != h),
                  key=lambda t: t.holds) for h in hyps}
    if sum(t.holds for t in gos.values()) > sum(t.holds for t in dos.values()):
        return "generalized", gos
    return "dedicated", dos


def _split(model, nuisance):
    """(actuator faults → E_d, outputs kept, refusal or None)."""
    act, drop = [], set()
    for f in nuisance:
        j = model.faults.index(f)
        e, d = np.any(model.E_f[:, j] != 0), np.any(model.D_f[:, j] != 0)
        if e and d:
            return act, [], (f"{f} enters both the state (E_f) and the outputs (D_f): "
                             "neither added to E_d nor removed with its outputs")
        if e:
            act.append(f)
        else:
            drop |= set(np.flatnonzero(model.D_f[:, j]).tolist())
    keep = [i for i in range(model.p) if i not in drop]
    if not keep:
        return act, keep, "every output carries a fault the observer must not see"
    return act, keep, None


#: The bank's observer poles: SPEEDUP × the plant's.  A residual generator, not a state
#: estimator: with poles k × the plant's, a constant sensor bias reaches the residual of
#: a one-output Luenberger observer with the DC gain det(A)/det(A − L C) = 1/k^n (0.01
#: for the kinds' default k = 10, n = 2), below the measurement noise, which reaches
#: r = y − ŷ with gain 1 at every k.
SPEEDUP = 3.0


def _poles(plant) -> list[float]:
    """Explicit real poles, SPEEDUP × faster than the plant's fastest pole but at most
    1/(5 Ts) for a plant with a sample time (so that the sampled observer stays
    close to the continuous one), one per mode the observer can place (the
    invariant zeros of (A, E_d, C) are fixed modes of a UIO)."""
    from symfdi.analysis.zeros import invariant_zeros

    fixed = invariant_zeros(plant.A, plant.E_d, plant.C).size if plant.E_d.shape[1] else 0
    k = plant.n - fixed
    ev = np.abs(np.linalg.eigvals(plant.continuous.A if plant.continuous is not None
                                  else plant.A))
    if plant.is_discrete and plant.continuous is None:
        ev = np.abs(np.log(np.maximum(ev, 1e-12))) / plant.sample_time
    rate = SPEEDUP * max(float(ev.max()) if ev.size else 0.0, 1.0)
    if plant.sample_time:
        rate = min(rate, 0.2 / plant.sample_time)
    s = -rate * np.linspace(1.0, 2.0, k) if k > 1 else np.array([-rate] * k)
    return (np.exp(s * plant.sample_time) if plant.is_discrete else s).tolist()


def _design(model, name, nuisance):
    """Design the hypothesis observer on ``model`` with the options ``decouple`` and
    ``outputs`` (:mod:`symfdi.observers._subsets`); (design or None, record)."""
    import symfdi
    from symfdi.observers._subsets import part

    act, keep, refusal = _split(model, nuisance)
    rec = {"decouples": list(model.unknown_inputs) + act,
           "outputs": [model.outputs[i] for i in keep], "kind": None, "options": {}}
    if refusal:
        rec["fails"] = refusal
        return None, rec
    kind = "uio" if model.E_d.shape[1] or act else "luenberger"
    opts = {"decouple": act} if act else {}
    opts["speedup"] = SPEEDUP
    if len(keep) < model.p:
        opts["outputs"] = rec["outputs"]
    rec["kind"] = kind
    try:
        try:
            d = symfdi.design(model, kind, name, **opts)
        except SpecError:   # e.g. a plant pole at 0: the default speedup gives no poles
            del opts["speedup"]
            opts["poles"] = _poles(part(model, keep, [model.faults.index(f) for f in act]))
            d = symfdi.design(model, kind, name, **opts)
    except (ConditionError, SpecError) as exc:
        rec["fails"] = str(exc)
        return None, rec
    rec["options"] = opts
    rec["conditions"] = [{"name": c.name, "holds": c.holds, "detail": c.detail}
                         for c in d.conditions]
    return d, rec


def propose_bank(model, case) -> dict:
    """The proposed bank for ``model`` given its decoupled case (a CaseResult)."""
    hyps = _hypotheses(case)
    scheme, tests = _scheme(model, hyps, case.decoupled)
    out = {"scheme": scheme, "observers": {}, "signatures": {}, "designs": {},
           "hypotheses": {"_".join(h): list(h) for h in hyps}}
    E_w = model.E_f
    for h in hyps:
        name = "bank_" + "_".join(h)
        nuisance = [f for g in hyps if g != h for f in g] if scheme == "dedicated" else list(h)
        rec = {"hypothesis": list(h), "rank_test": tests[h].as_dict()}
        if not tests[h].holds:
            rec["fails"] = (f"no observer of this scheme exists: normrank with "
                            f"{', '.join(h)} = {tests[h].rank_with} = normrank without")
            out["observers"][name] = rec
            continue
        d, more = _design(model, name, nuisance)
        rec.update(more)
        if d is not None:
            sig = design_signature(d, "output", E_w=E_w, D_w=model.D_f,
                                   names=tuple(model.faults))
            rec["seen"] = {f: s for f, s in zip(sig.channels, sig.seen)}
            out["designs"][name] = d
        out["observers"][name] = rec
    for h in hyps:
        for f in h:
            out["signatures"][f] = {n: int(f not in r["hypothesis"]) if scheme == "generalized"
                                    else int(f in r["hypothesis"])
                                    for n, r in out["observers"].items() if "fails" not in r}
    # the designs' own structure (signatures.py) against the table the scheme implies
    out["mismatches"] = [f"{n} under {f}: implied {b}, computed {int(out['observers'][n]['seen'][f])}"
                         for f, row in out["signatures"].items() for n, b in row.items()
                         if int(out["observers"][n]["seen"][f]) != b]
    return out


def _toml(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return f'"{v}"' if isinstance(v, str) else f"{float(v):.8g}"


def fragment(model, bank: dict) -> str:
    """The proposed observers as ``[observers.NAME]`` tables and the
    ``[scenario.isolation.signatures]`` table they imply, as TOML to paste into
    the spec (the options ``decouple`` and ``outputs`` of docs/design-file.md).
    A bank that does not decouple the unknown inputs is written for a plant
    without them (a ``uio`` of the spec's plant decouples them as well)."""
    lines = [f"# symfdi analyze: proposed bank for {model.name} ({bank['scheme']} "
             "observer scheme)"]
    for name, rec in bank["observers"].items():
        if "fails" in rec:
            lines.append(f"# {name}: not possible: {rec['fails']}")
            continue
        lines += ["", f"[observers.{name}]", f'kind = "{rec["kind"]}"']
        if model.is_discrete:
            lines.append('time = "discrete"')
        lines += [f"{k} = {_toml(v)}" for k, v in rec["options"].items()]
    tau = (bank.get("check") or {}).get("filter")
    if tau:
        for name, rec in bank["observers"].items():
            if "fails" not in rec:
                lines += ["", f"[scenario.observer.{name}]",
                          f"filter = {tau:.6g}                 # [s] (the scenario's residual "
                          "filter)"]
    rows = {h: bank["signatures"].get(fs[0]) for h, fs in bank["hypotheses"].items()}
    if any(rows.values()):
        lines += ["", "[scenario.isolation]"]
        win = (bank.get("check") or {}).get("window")
        if win is not None:
            lines.append(f"window = {win:.6g}                 # [s] (5 × the slowest observer "
                         "time constant)")
        lines += ["", "[scenario.isolation.signatures]  # one row per fault hypothesis"]
        for h, row in rows.items():
            if row:
                cells = ", ".join(f"{n} = {b}" for n, b in row.items())
                lines.append(f"{h} = {{ {cells} }}")
    return "\n".join(lines) + "\n"
