"""Section 1: MIMO pole placement — symfdi vs scipy (Yang–Tits) vs slycot (sb01bd).

Problem: :func:`benchmarks._common.observer_problem` (placement on (Aᵀ, Cᵀ)).
Every method's gain is judged the same way: the achieved poles are
``eigvals(Aᵀ − Cᵀ K)``, the pole error is ``symfdi._numerics.relative_error``
against the requested poles, κ(X) is the 2-norm condition number of the
unit-column eigenvector matrix of the closed loop from ``numpy.linalg.eig``
(method-independent; the poles are distinct), ‖K‖ the 2-norm, and the
conditioning floor max_j κ_j ε ‖A − B K‖₂ / max(1, |λ_j|) from the same eig
(the error that the rounding of the verifying eig alone causes).
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from benchmarks import _common
from benchmarks._common import Section, best_time, fmt, observer_problem, table

NS = (10, 20, 40, 100, 200)
SCIPY_MAX_N = 100          # scipy at n = 200 would take hours (O(n⁵) per sweep)
SCIPY_ONCE_FROM = 100      # measured once (no repeats) from this n on
SCIPY_CAP_S = 240.0        # wall-clock cap of the single scipy call at n = 100
# scipy time(n=100) / time(n=40): 15.7 s / 1.06 s with one BLAS thread per call (the run's
# setting); 140 s / 2.5 s with OpenBLAS's default two threads on a 2-core machine
GROWTH_40_100 = 15.0


def _judge(A, B, K, poles):
    from symfdi._numerics import relative_error

    Acl = A - B @ K
    w, V = np.linalg.eig(Acl)
    return {"pole_error": relative_error(w, poles), "kappa": float(np.linalg.cond(V)),
            "K_norm": float(np.linalg.norm(K, 2)), "floor": _floor(Acl, w, V)}


def _floor(Acl, w, V):
    """Conditioning floor max_j κ_j ε ‖A − B K‖₂ / max(1, |λ_j|) of a gain, κ_j the
    eigenvalue condition numbers from ``numpy.linalg.eig`` (method-independent)."""
    cond = np.linalg.norm(np.linalg.inv(V), axis=1) * np.linalg.norm(V, axis=0)
    return float(np.max(cond / np.maximum(1.0, np.abs(w)))
                 * np.finfo(float).eps * np.linalg.norm(Acl, 2))


def _design_vs_sb01bd(n: int = 100, repeat: int = 7):
    """The whole Luenberger design (``symfdi.design(..., "luenberger")`` with its
    checks) against SB01BD's bare placement on the same (Aᵀ, Cᵀ), best of
    ``repeat`` each, interleaved in this process."""
    import symfdi
    from symfdi.models.linear import LinearModel

    A, C, poles = observer_problem(n)
    plant = LinearModel.from_matrices(A, np.zeros((n, 1)), C, name=f"placement{n}")
    spec = [float(z.real) if z.imag == 0 else [float(z.real), float(z.imag)] for z in poles]
    td, ts, tp = [], [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for _ in range(repeat):
            td.append(best_time(lambda: symfdi.design(plant, "luenberger", poles=spec),
                                repeat=1)[0])
            ts.append(best_time(lambda: _slycot(A.T, C.T, poles), repeat=1)[0])
            tp.append(best_time(lambda: _symfdi(A.T, C.T, poles), repeat=1)[0])
    return {"design": min(td), "place": min(tp), "sb01bd": min(ts)}


def _symfdi(A, B, poles):
    from symfdi.observers.placement import place
    return place(A, B, poles)


def _scipy(A, B, poles):
    import scipy.signal
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return scipy.signal.place_poles(A, B, poles)


def _slycot(A, B, poles):
    import control
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(control.place_varga(A, B, poles))


def _scipy_child(conn, A, B, poles):
    import time as _t
    t0 = _t.perf_counter()
    r = _scipy(A, B, poles)
    conn.send((_t.perf_counter() - t0, np.real(r.gain_matrix), np.asarray(r.X)))
    conn.close()


def _scipy_capped(A, B, poles, cap, predicted):
    """scipy place_poles in a forked copy of this process, stopped after ``cap`` s.

    The copy has the same interpreter state and libraries; this process
    waits meanwhile.  A stopped run gives a lower bound on scipy's time.
    ``predicted`` (from the n = 40 time) is reported beside it.
    """
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_scipy_child, args=(child, A, B, poles))
    t0 = time.perf_counter()
    proc.start()
    child.close()
    got = parent.poll(cap)
    wall = time.perf_counter() - t0
    if got:
        t, K, X = parent.recv()
        proc.join()
        return {"time": t, **_judge(A, B, K, poles), "kappa_own": float(np.linalg.cond(X)),
                "repeats": 1, "note": f"one call in a forked copy of this process (cap {cap:.0f} s; "
                                      f"{predicted:.0f} s predicted from n = 40)"}
    proc.terminate()
    proc.join()
    return {"time": wall, "lower_bound": True, "pole_error": np.nan, "kappa": np.nan,
            "K_norm": np.nan, "floor": np.nan, "note": f"one call in a forked copy of this process, stopped at "
                                      f"the cap of {cap:.0f} s ({predicted:.0f} s predicted "
                                      f"from n = 40 at this machine's load): a lower bound"}


def _robustness(cases: int = 40):
    """Harder random systems (tests/strategies: few inputs, repeated poles)."""
    import scipy.signal

    from symfdi._numerics import relative_error
    from symfdi.observers.placement import place
    from tests.strategies import random_system, stable_poles

    rows = {"symfdi": [], "scipy": [], "slycot": []}
    kap, miss_kappa, vs_yt = [], [], []
    for seed in range(cases):
        rng = np.random.default_rng(10_000 + seed)
        n = int(rng.integers(4, 16))
        m = int(rng.integers(2, 5))
        A, B, *_ = random_system(10_000 + seed, n, m, 1)
        poles = np.array(stable_poles(rng, n, repeated=True, max_multiplicity=min(m, 3)))
        pl = place(A, B, poles)
        rows["symfdi"].append(pl.pole_error)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = scipy.signal.place_poles(A, B, poles)
        rows["scipy"].append(relative_error(np.linalg.eigvals(A - B @ r.gain_matrix), poles))
        kap.append(pl.kappa / np.linalg.cond(r.X))
        own, yt = _judge(A, B, pl.K, poles), _judge(A, B, np.real(r.gain_matrix), poles)
        # no worse than Yang–Tits up to its floor; within 10× its own floor
        vs_yt.append((own["pole_error"] <= max(yt["pole_error"], yt["floor"]),
                      own["pole_error"] <= 10 * own["floor"], own["pole_error"] / own["floor"]))
        if pl.pole_error > 1e-8:
            miss_kappa.append((pl.kappa, float(np.linalg.cond(r.X))))
        try:
            Kv = _slycot(A, B, poles)
            rows["slycot"].append(relative_error(np.linalg.eigvals(A - B @ Kv), poles))
        except Exception:      # noqa: BLE001 - slycot refuses some repeated-pole cases
            rows["slycot"].append(np.inf)
    return rows, np.array(kap), miss_kappa, vs_yt


def run() -> Section:
    sec = Section("MIMO pole placement")
    results = []
    for n in NS:
        A, C, poles = observer_problem(n)
        At, Bt = A.T, C.T
        row = {"n": n, "p": Bt.shape[1]}
        t, pl = best_time(lambda: _symfdi(At, Bt, poles), repeat=7, budget=3.0, min_repeat=3)
        row["symfdi"] = {"time": t, **_judge(At, Bt, pl.K, poles), "kappa_own": pl.kappa,
                         "method": pl.method, "sweeps": pl.sweeps, "floor_own": pl.floor}
        if n <= SCIPY_MAX_N:
            once = n >= SCIPY_ONCE_FROM
            t40 = next((q["scipy"]["time"] for q in results if q["n"] == 40), None)
            if once:
                # minutes: in a forked copy of this process with a wall-clock cap, so
                # that a loaded machine cannot push the run past its time limit
                pred = t40 * GROWTH_40_100 if t40 is not None else float("nan")
                row["scipy"] = _scipy_capped(At, Bt, poles, SCIPY_CAP_S, pred)
            else:
                t, r = best_time(lambda: _scipy(At, Bt, poles), repeat=1 if once else 3,
                                 budget=0.0 if once else 10.0)
                row["scipy"] = {"time": t, **_judge(At, Bt, np.real(r.gain_matrix), poles),
                                "kappa_own": float(np.linalg.cond(r.X)),
                                "repeats": 1 if once else 3}
        try:
            t, K = best_time(lambda: _slycot(At, Bt, poles), repeat=5, budget=3.0)
            row["slycot"] = {"time": t, **_judge(At, Bt, K, poles)}
        except Exception as exc:   # noqa: BLE001
            row["slycot"] = {"error": f"{type(exc).__name__}: {exc}"}
        results.append(row)
        print(f"  placement n={n}: symfdi {row['symfdi']['time']:.3g}s "
              f"err {row['symfdi']['pole_error']:.1e}"
              + (f", scipy {row['scipy']['time']:.3g}s err {row['scipy']['pole_error']:.1e}"
                 if "scipy" in row else ""), flush=True)
    sec.data["observer_problem"] = results

    hdr = ["n", "p", "method", "time [s]", "pole error", "floor (eig)", "≤ scipy's up to its "
           "floor", "κ(X) (eig)", "κ(X) (own X)", "‖K‖₂", "speed-up vs scipy"]
    rows = []
    for r in results:
        ts = r.get("scipy", {}).get("time")
        for name in ("symfdi", "scipy", "slycot"):
            d = r.get(name)
            if d is None:
                rows.append([r["n"], r["p"], name, "not run (hours: O(n⁵) per sweep)",
                             *[""] * 7])
                continue
            if "error" in d:
                rows.append([r["n"], r["p"], name, d["error"][:60], *[""] * 7])
                continue
            yt = r.get("scipy", {})
            if name == "scipy" or not np.isfinite(yt.get("pole_error", np.nan)):
                up_to = ""
            else:
                up_to = "yes" if d["pole_error"] <= max(yt["pole_error"], yt["floor"]) else "no"
            su = ts / d["time"] if ts else None
            lb = r.get("scipy", {}).get("lower_bound")
            tcell = ("> " if d.get("lower_bound") else "") + fmt(d["time"])
            sucell = ("> " if lb and name != "scipy" else "") + fmt(su, ".3g")
            rows.append([r["n"], r["p"], name, tcell, fmt(d["pole_error"], ".1e"),
                         fmt(d.get("floor"), ".1e"), up_to,
                         fmt(d["kappa"], ".2e"), fmt(d.get("kappa_own"), ".2e"),
                         fmt(d["K_norm"], ".3g"), sucell if name != "scipy" else "1"])
    r100 = next(r for r in results if r["n"] == 100)
    ratio100 = r100["scipy"]["time"] / r100["symfdi"]["time"]
    lb100 = "> " if r100["scipy"].get("lower_bound") else ""
    kap_ratio = [r["symfdi"]["kappa"] / r["scipy"]["kappa"] for r in results
                 if "scipy" in r and np.isfinite(r["scipy"]["kappa"])]
    crit = [
        ("pole error ≤ 1e-8 for n ≤ 100",
         all(r["symfdi"]["pole_error"] <= 1e-8 for r in results if r["n"] <= 100)),
        ("pole error ≤ 1e-6 at n = 200",
         all(r["symfdi"]["pole_error"] <= 1e-6 for r in results if r["n"] == 200)),
        (f"≥ 50× faster than scipy at n = 100 (measured {lb100}{ratio100:.0f}×)", ratio100 >= 50),
    ]
    sec.data["ratio_n100"] = ratio100
    dv = _design_vs_sb01bd(100)
    sec.data["design_vs_sb01bd_n100"] = dv
    crit += [
        (f"placement ≤ 2× SB01BD at n = 100 (best of 7, same process: {dv['place'] * 1e3:.1f} ms "
         f"vs {dv['sb01bd'] * 1e3:.1f} ms, {dv['place'] / dv['sb01bd']:.2f}×)",
         dv["place"] <= 2 * dv["sb01bd"]),
        (f"whole Luenberger design with its checks ≤ 3× SB01BD at n = 100 "
         f"({dv['design'] * 1e3:.1f} ms, {dv['design'] / dv['sb01bd']:.2f}×)",
         dv["design"] <= 3 * dv["sb01bd"]),
        ("κ(X) no worse than scipy's Yang–Tits on the benchmark problems (n ≤ 100)",
         all(r["symfdi"]["kappa"] <= r["scipy"]["kappa"] for r in results
             if np.isfinite(r.get("scipy", {}).get("kappa", np.nan)))),
    ]

    t0 = time.perf_counter()
    rob, kap, miss_kappa, vs_yt = _robustness()
    t_rob = time.perf_counter() - t0
    rob_rows = [[name, f"{np.mean(np.asarray(v) <= 1e-8) * 100:.0f} %",
                 fmt(np.median(v), ".1e"), fmt(np.max(v), ".1e")] for name, v in rob.items()]
    sec.data["robustness"] = {k: list(map(float, v)) for k, v in rob.items()}
    sec.data["robustness_kappa_ratio"] = list(map(float, kap))

    sec.text = "\n".join([
        "Problem: A random n×n scaled by 1/√n, p = n/4 random outputs, observer poles "
        "−|Re λᵢ| − 1 + j Im λᵢ of A's eigenvalues, placed on (Aᵀ, Cᵀ). Every gain is "
        "judged the same way: pole error = max relative distance of eig(Aᵀ − Cᵀ K) to the "
        "requested poles; κ(X) (eig) = condition number of the unit-column eigenvector "
        "matrix of the closed loop from `numpy.linalg.eig`; κ(X) (own X) = the method's "
        "own eigenvector matrix (symfdi `Placement.kappa`, scipy `result.X`). Times are "
        "the best of several calls; scipy at n = 100 is called once, with default "
        "settings (maxiter = 30) as a user would, in a forked copy of this process "
        f"capped at {SCIPY_CAP_S:.0f} s (about 16 s with one BLAS thread per call, as in "
        "this run; 140–183 s in earlier runs with OpenBLAS's default of two threads per "
        "call on this 2-core machine).",
        "",
        table(hdr, rows),
        "",
        *[f"- scipy at n = {r['n']}: {r['scipy']['note']}" for r in results
          if "note" in r.get("scipy", {})],
        "",
        "Acceptance:",
        *[f"- {'✅' if ok else '❌'} {what}" for what, ok in crit],
        "- κ(X) symfdi / scipy on the benchmark problems: "
        + ", ".join(f"{x:.2f}" for x in kap_ratio) + " (≈ 1: speed not bought with a worse X)",
        "",
        f"Harder random systems ({len(kap)} draws, n = 4…15, m = 2…4, real/complex and "
        f"repeated poles from tests/strategies; {t_rob:.0f} s): share of gains with pole "
        "error ≤ 1e-8, median and worst error."
        + (f" symfdi's misses are ill-conditioned draws: κ(X) "
           f"{min(k for k, _ in miss_kappa):.1e} … {max(k for k, _ in miss_kappa):.1e} "
           f"(scipy's on the same draws {min(k for _, k in miss_kappa):.1e} … "
           f"{max(k for _, k in miss_kappa):.1e}); the error is reported in the Placement."
           if miss_kappa else ""),
        "",
        table(["method", "≤ 1e-8", "median error", "worst error"], rob_rows),
        "",
        f"κ(X) symfdi / scipy on these draws: median {np.median(kap):.2f}, "
        f"max {np.max(kap):.2f}; κ(X) ≤ scipy's on {int(np.sum(kap <= 1))} of {len(kap)}.",
        f"Pole error no worse than scipy's up to scipy's floor on "
        f"{sum(a for a, _, _ in vs_yt)} of {len(vs_yt)} draws; within 10× its own floor "
        f"(from eig) on {sum(b for _, b, _ in vs_yt)} of {len(vs_yt)} (error / floor at most "
        f"{max(c for _, _, c in vs_yt):.2g}).",
    ])
    sec.data["criteria"] = [(w, bool(ok)) for w, ok in crit]
    _plot(results)
    return sec


def _plot(results):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for name, mk in (("symfdi", "o-"), ("scipy", "s-"), ("slycot", "^-")):
        pts = [r for r in results if name in r and "time" in r[name]]
        ok = [r for r in pts if not r[name].get("lower_bound")]
        line = ax[0].loglog([r["n"] for r in ok], [r[name]["time"] for r in ok], mk, label=name)
        for r in pts:
            if r[name].get("lower_bound"):
                ax[0].loglog([r["n"]], [r[name]["time"]], "^", mfc="none",
                             color=line[0].get_color(), ms=10)
                ax[0].annotate(f"> {r[name]['time']:.0f} s (stopped)", (r["n"], r[name]["time"]),
                               textcoords="offset points", xytext=(-90, 6), fontsize=8)
        ax[1].loglog([r["n"] for r in ok], [max(r[name]["pole_error"], 1e-17) for r in ok],
                     mk, label=name)
    ax[0].set_xlabel("n")
    ax[0].set_ylabel("time [s]")
    ax[0].set_title("placement time")
    ax[1].set_xlabel("n")
    ax[1].set_ylabel("relative pole error")
    ax[1].set_title("placement accuracy")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend()
    fig.tight_layout()
    fig.savefig(_common.OUT_DIR / "placement.png", dpi=110)
    plt.close(fig)
