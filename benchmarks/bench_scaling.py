"""Section 6: design time against n for every observer kind, log–log slope,
plotted in benchmarks/scaling.png.

Plant: random, stable, p = n/4 outputs (≥ 2), one input, one unknown input
E_d and one actuator fault E_f.  Options per kind are fixed across n
(``OPTIONS``).  The LMI kinds are taken from the LMI section when it ran
(Clarabel), else measured here on the sizes that fit the time budget.

Threads: every kind at n = ``THREADS_N`` designed through the public
``symfdi.design`` (the pipeline: pre-solve checks, then the design) once with
the machine's default BLAS threads (``_common.DEFAULT_BLAS_THREADS`` per call,
lifted from the run's one-thread limit) and once with one thread, alternately,
best of ``THREADS_REPEAT`` each.
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks import _common
from benchmarks._common import (Section, best_time, fmt, loglog_slope, random_stable_plant,
                                table)

NS = (5, 10, 20, 40, 80, 160, 320)
OPTIONS = {
    "luenberger": {"kind": "luenberger", "speedup": 2},
    "kalman": {"kind": "kalman"},
    "uio": {"kind": "uio", "speedup": 2},
    "smo-utkin": {"kind": "smo-utkin"},
    "smo-edwards-spurgeon": {"kind": "smo-edwards-spurgeon"},
    "smo-walcott-zak": {"kind": "smo-walcott-zak", "speedup": 1},
    "smo-tan-edwards": {"kind": "smo-tan-edwards"},
}
LMI_KINDS = ("smo-walcott-zak", "smo-tan-edwards")
CAP_S = 20.0
THREADS_N = 100
THREADS_REPEAT = 7
#: An LMI kind gets the thread comparison at the first of these orders (all at least
#: ``symfdi._numerics.SINGLE_THREAD_MIN_N``, where the pipeline pins one thread) whose
#: time, predicted from its largest n at slope 3, is below the cap (one call each way).
#: Clarabel links no BLAS of its own; its BLAS work is cvxpy's and the checks'.
THREADS_LMI_N = (100, 80, 60, 48)
THREADS_LMI_CAP_S = 15.0


def plant(n: int, seed: int = 0):
    return random_stable_plant(n, seed, name=f"scale{n}", unknown_input=True)


def run(lmi_rows=None, deadline: float | None = None) -> Section:
    sec = Section("Scaling of the design time with n")
    from symfdi.observers import kind_module, kinds as registered

    kinds = [k for k in OPTIONS if k in registered()]
    missing = [k for k in OPTIONS if k not in registered()]
    res = {k: [] for k in kinds}
    notes = {}
    cond_share = {}
    from_lmi = set()
    if lmi_rows:
        for k in LMI_KINDS:
            pts = [(r["n"], r["time"], r.get("error")) for r in lmi_rows
                   if r["kind"] == k and r["solver"] == "CLARABEL" and "time" in r]
            if pts and k in res:
                res[k] = [(n, t, e) for n, t, e in pts]
                from_lmi.add(k)
    for k in kinds:
        if k in from_lmi:
            continue
        try:
            mod = kind_module(k)
        except Exception as exc:   # noqa: BLE001
            notes[k] = f"not measured: module missing ({exc})"
            continue
        for n in NS:
            if deadline is not None and time.perf_counter() > deadline:
                notes[k] = "stopped: time budget of the benchmark run spent"
                break
            if res[k]:
                n0, t0, _ = res[k][-1]
                if t0 * (n / n0) ** 3 > CAP_S:
                    notes[k] = f"n ≥ {n} not run (predicted > {CAP_S:.0f} s at slope 3)"
                    break
            pl = plant(n)

            def design():
                try:
                    mod.design(pl, "x", dict(OPTIONS[k]))
                    return None
                except Exception as exc:   # noqa: BLE001 - a refusal is a result too
                    return f"{type(exc).__name__}: {exc}"
            t, err = best_time(design, repeat=3, budget=2.0)
            res[k].append((n, t, err))
        if res[k] and hasattr(mod, "conditions") and res[k][-1][1] < 60.0:
            n, t_all, _ = res[k][-1]
            pl = plant(n)

            def checks():
                try:
                    mod.conditions(pl, dict(OPTIONS[k]))
                except Exception:      # noqa: BLE001 - a failing condition still took the time
                    pass
            t_c, _ = best_time(checks, repeat=3, budget=2.0)
            cond_share[k] = (n, t_c, t_all)
        print(f"  scaling {k}: " + ", ".join(f"n={n} {t:.3g}s" for n, t, _ in res[k]), flush=True)
    cols = sorted(set(NS) | {n for v in res.values() for n, _, _ in v})
    rows, slopes, tail = [], {}, {}
    for k in kinds:
        ok = [(n, t) for n, t, e in res[k] if not e]
        slopes[k] = loglog_slope(*zip(*ok)) if len(ok) >= 2 else float("nan")
        # the slope between the two largest sizes: the growth once fixed costs are small
        tail[k] = loglog_slope(*zip(*ok[-2:])) if len(ok) >= 2 else float("nan")
        cells = {n: (fmt(t) + ("" if not e else " (refused)")) for n, t, e in res[k]}
        rows.append([k] + [cells.get(n, "–") for n in cols] +
                    [fmt(slopes[k], ".2f"), fmt(tail[k], ".2f"), ("LMI section, Clarabel; n = " +
                                             ", ".join(str(n) for n, _, _ in res[k])
                                             if k in from_lmi else notes.get(k, ""))])
    sec.data = {"times": {k: [(n, t, e) for n, t, e in v] for k, v in res.items()},
                "slopes": slopes, "tail_slopes": tail, "missing": missing,
                "conditions": cond_share}
    cond_rows = [[k, n, fmt(tc), fmt(ta), fmt(tc / ta, ".0%") if ta > 0 else "–"]
                 for k, (n, tc, ta) in cond_share.items()]
    refused = {k: [(n, e) for n, _, e in v if e] for k, v in res.items()}
    ref_lines = [f"- {k}, n = {n}: {e[:160]}" for k, v in refused.items() for n, e in v]
    sec.text = "\n".join([
        "Design time (best of up to 3) of one observer on a random stable plant "
        "(p = n/4 ≥ 2 outputs, one input, one unknown input, one actuator fault), "
        "options fixed across n: " + "; ".join(f"{k}: `{ {kk: vv for kk, vv in o.items() if kk != 'kind'} }`"
                                               for k, o in OPTIONS.items()) + ".",
        "",
        table(["kind"] + [f"n = {n} [s]" for n in cols]
              + ["log–log slope (all n)", "slope (two largest n)", "note"], rows),
        "",
        "Where the time goes at the largest n of each kind measured here: the existence "
        "checks alone (`conditions()`, timed like the design: best of up to 3) against the "
        "whole design (a share above 100 % is load noise between the two measurements):",
        "",
        table(["kind", "n", "conditions [s]", "design [s]", "share"], cond_rows),
        "",
        ("Missing kinds: " + ", ".join(missing)) if missing else "",
        "Refusals (time of the refusal shown; not used for the slope):" if ref_lines else "",
        *ref_lines,
    ])
    thr = _threads(kinds, res, deadline)
    sec.data["threads"] = thr
    sec.text += "\n\n" + _threads_text(thr)
    _plot(res)
    return sec


def _threads(kinds, res, deadline) -> dict:
    """Per kind at ``THREADS_N``: best time with the default BLAS threads and with one."""
    import warnings

    import symfdi

    out = {}
    for k in kinds:
        rep, n_k = THREADS_REPEAT, THREADS_N
        if k in LMI_KINDS:      # the largest n from SINGLE_THREAD_MIN_N on that fits the cap
            ok = [(n, t) for n, t, e in res[k] if not e]
            fits = [m for m in THREADS_LMI_N if ok and
                    ok[-1][1] * (m / ok[-1][0]) ** 3 < THREADS_LMI_CAP_S]
            if not fits:
                out[k] = {"note": f"not run (predicted over {THREADS_LMI_CAP_S:.0f} s per "
                                  f"design at n = {THREADS_LMI_N[-1]})"}
                continue
            rep, n_k = 1, fits[0]
        pl = plant(n_k)
        if deadline is not None and time.perf_counter() > deadline:
            out[k] = {"note": "not run: time budget"}
            continue
        opts = {kk: v for kk, v in OPTIONS[k].items() if kk != "kind"}

        def design():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                try:
                    symfdi.design(pl, k, "x", **opts)
                except Exception as exc:   # noqa: BLE001 - a refusal takes its time too
                    return f"{type(exc).__name__}: {exc}"[:120]
        t_def = t_one = np.inf
        err = design() if k not in LMI_KINDS else None    # warm: imports, caches
        for _ in range(rep):
            with _common.blas_threads(_common.DEFAULT_BLAS_THREADS):
                t0 = time.perf_counter()
                err = design()
                t_def = min(t_def, time.perf_counter() - t0)
            with _common.blas_threads(1):
                t0 = time.perf_counter()
                design()
                t_one = min(t_one, time.perf_counter() - t0)
        out[k] = {"n": n_k, "default": t_def, "one": t_one, "ratio": t_def / t_one,
                  "error": err}
        print(f"  threads {k} n={n_k}: default {t_def:.3g}s, one {t_one:.3g}s", flush=True)
    return out


def _threads_text(thr: dict) -> str:
    rows = [[k, str(d.get("n", "–")), fmt(d.get("default")), fmt(d.get("one")),
             fmt(d["ratio"], ".2f") if "ratio" in d else "–",
             ("✅" if d["ratio"] <= 1.1 else "❌") if "ratio" in d else "",
             d.get("note") or (f"refused: {d['error']}" if d.get("error") else "")]
            for k, d in thr.items()]
    return "\n".join([
        f"Default BLAS threads ({_common.DEFAULT_BLAS_THREADS} per call, as the libraries "
        f"start) against one, at n = {THREADS_N}: `symfdi.design` (pre-solve checks + "
        f"design), alternately, best of {THREADS_REPEAT} each (LMI kinds: one each, at the "
        f"largest n of {', '.join(map(str, THREADS_LMI_N))} predicted under "
        f"{THREADS_LMI_CAP_S:.0f} s). The pipeline runs every kind on one thread from n = "
        "`symfdi._numerics.SINGLE_THREAD_MIN_N` on, so the two should agree:",
        "",
        table(["kind", "n", "default threads [s]", "one thread [s]", "default / one",
               "≤ 1.10", "note"], rows),
    ])


def _plot(res):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    for k, pts in res.items():
        ok = [(n, t) for n, t, e in pts if not e]
        if ok:
            ns, ts = zip(*ok)
            ax.loglog(ns, ts, "o-", label=f"{k} (slope {loglog_slope(ns, ts):.2f})")
    ax.set_xlabel("n (states)")
    ax.set_ylabel("design time [s]")
    ax.set_title("symfdi design time against n")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(_common.OUT_DIR / "scaling.png", dpi=110)
    plt.close(fig)
