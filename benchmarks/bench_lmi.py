"""Section 4: LMI-based sliding-mode observers (Walcott–Żak constrained
Lyapunov problem, Tan–Edwards LMI): design time against n with Clarabel and
with SCS on the same cvxpy problem, the achieved margins, and how the time
splits into building the problem, cvxpy's canonicalization and the solver.

The solver is chosen per design with the ``solver`` argument of the LMI
kinds' ``design`` (the design code is not changed).  ``cvxpy.Problem.solve`` is
wrapped to record ``problem.compilation_time`` (canonicalization) and
``solver_stats.solve_time`` of every call.  Plant: random, stable, p = n/4
outputs (at least 2), one actuator fault channel E_f (rank C E_f = 1, no
invariant zeros generically).

:func:`benchmark_problem` is one timed design on a random plant of
:func:`benchmarks._common.random_lmi_plant` (stable invariant zeros), for
quick measurements and the test suite (tests/test_lmi.py).
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks._common import (Section, fmt, loglog_slope, random_lmi_plant,
                                random_stable_plant, table)

NS = (5, 10, 20, 30, 40, 60)
CAP_S = 120.0     # a (kind, solver) predicted slower than this at the next n is not run ...
# ... unless it would still end before run()'s hard_deadline when predicted at this slope:
# Clarabel factors a dense KKT block of the largest PSD cone's svec size, ∝ n², in O(size³),
# so O(n⁶) bounds the growth (Walcott–Żak 40 → 60: 47.5 s → 405 s, slope 5.3, while the
# slope 30 → 40 was 3.5 and predicted 194 s)
HARD_SLOPE = 6.0
KINDS = (("smo-walcott-zak", {"kind": "smo-walcott-zak", "speedup": 1}),
         ("smo-tan-edwards", {"kind": "smo-tan-edwards"}))
SOLVERS = ("CLARABEL", "SCS")
SCS_TIME_LIMIT_S = 120.0  # SCS's own time limit (default max_iters = 100 000 can take minutes)


def plant(n: int, seed: int = 0):
    return random_stable_plant(n, seed, name=f"lmi{n}")


class _Recorder:
    """Wrap cvxpy.Problem.solve to record compilation and solver times."""

    def __init__(self):
        import cvxpy as cp
        self.cp = cp
        self.orig = cp.Problem.solve
        self.calls = []

    def __enter__(self):
        rec = self

        def solve(problem, *a, **kw):
            if str(kw.get("solver", "")).upper() == "SCS":
                kw.setdefault("time_limit_secs", SCS_TIME_LIMIT_S)
            t0 = time.perf_counter()
            try:
                return rec.orig(problem, *a, **kw)
            finally:
                st = problem.solver_stats
                rec.calls.append({"wall": time.perf_counter() - t0,
                                  "compile": getattr(problem, "compilation_time", None),
                                  "solve": getattr(st, "solve_time", None) if st else None,
                                  "status": str(problem.status),
                                  "size": _size(problem)})
        self.cp.Problem.solve = solve
        return self

    def __exit__(self, *exc):
        self.cp.Problem.solve = self.orig


def _size(problem):
    try:
        return {"variables": int(sum(v.size for v in problem.variables())),
                "constraints": len(problem.constraints)}
    except Exception:          # noqa: BLE001
        return {}


def _one(mod, opts, pl, solver):
    with _Recorder() as rec:
        t0 = time.perf_counter()
        try:
            d = mod.design(pl, "smo", dict(opts), solver=solver)
            err = None
        except Exception as exc:   # noqa: BLE001 - solver failures are results here
            d, err = None, f"{type(exc).__name__}: {exc}"
        wall = time.perf_counter() - t0
    comp = sum(c["compile"] or 0.0 for c in rec.calls)
    solv = sum(c["solve"] or 0.0 for c in rec.calls)
    inside = sum(c["wall"] for c in rec.calls)
    out = {"time": wall, "compile": comp, "solver_time": solv, "build_and_checks": wall - inside,
           "solve_calls": len(rec.calls), "statuses": [c["status"] for c in rec.calls],
           "size": rec.calls[0]["size"] if rec.calls else {}, "error": err}
    if d is not None:
        mg = d.report.get("margins", {})
        out.update({"lyapunov_max_eig": mg.get("lyapunov_max_eig"),
                    "decay_rate": mg.get("decay_rate"), "P_cond": mg.get("P_cond"),
                    "P_min_eig": mg.get("P_min_eig")})
    return out


def benchmark_problem(n: int, p: int, q: int, seed: int = 0, solver: str = "CLARABEL", *,
                      kind: str = "smo-walcott-zak", options: dict | None = None,
                      cache: bool = True, plant=None) -> dict:
    """One timed LMI design on :func:`~benchmarks._common.random_lmi_plant`
    ``(n, p, q, seed)`` (or ``plant``).

    ``kind``: ``"smo-walcott-zak"`` or ``"smo-tan-edwards"``; ``solver``:
    ``"CLARABEL"`` or ``"SCS"`` (passed to the design); ``options``: the kind's
    options (default ``{}``); ``cache=False`` empties the problem cache first,
    so the problem is built afresh.  A second call with the same shape
    re-solves the cached problem (n ≤ ``_lmi.CACHE_MAX_N``).

    Returns a dict: ``ok``, ``error`` (the message of a SymfdiError, else
    None), ``total_s`` (the design call), ``build_s``, ``compile_s``,
    ``solve_s``, ``cached``, ``status``, ``attempts``, ``eps`` (the LMI margin)
    and the achieved ``margins`` (``_lmi.margins``), plus the inputs; the
    timings are None when the design failed before solving.
    """
    from symfdi.errors import SymfdiError
    from symfdi.observers import _lmi, smo_tan_edwards, smo_walcott_zak

    mods = {"smo-walcott-zak": smo_walcott_zak, "smo-tan-edwards": smo_tan_edwards}
    if kind not in mods:
        raise ValueError(f"kind must be one of {', '.join(mods)}, got {kind!r}")
    _lmi.margin_eps(np.zeros((1, 1)), solver)          # an unknown solver: ValueError
    pl = plant if plant is not None else random_lmi_plant(n, p, q, seed)
    if not cache:
        _lmi.clear_cache()
    out = {"n": pl.n, "p": pl.p, "q": q, "seed": seed, "kind": kind, "solver": solver.upper(),
           "ok": False, "error": None, "total_s": None, "build_s": None, "compile_s": None,
           "solve_s": None, "cached": None, "status": None, "attempts": None, "eps": None,
           "margins": None}
    t0 = time.perf_counter()
    try:
        d = mods[kind].design(pl, "bench", dict(options or {}), solver=solver)
    except SymfdiError as exc:
        return {**out, "total_s": time.perf_counter() - t0, "error": str(exc)}
    rep = d.report
    out.update(ok=True, total_s=time.perf_counter() - t0, build_s=rep["build_time_s"],
               compile_s=rep["compile_time_s"], solve_s=rep["solve_time_s"],
               cached=rep["cached_problem"], status=rep["status"],
               attempts=rep["solver_attempts"], margins=dict(rep["margins"]),
               eps=float(rep["region"]["eps"]) if "region" in rep else float(rep["eps"]))
    return out


def _wz_data(n: int):
    """The Walcott–Żak data of :func:`plant` ``(n)`` as the design builds its
    program: ``A, C, E_f``, the region (``speedup = 1``), ``N_c`` and the margin."""
    from symfdi.observers import canonical as cn
    from symfdi.observers import smo_walcott_zak as wz

    pl = plant(n)
    A, C, E = pl.A, pl.C, pl.E_f
    alpha, radius, _ = wz.region(A, np.zeros(0), {"speedup": 1})
    Nc = cn.output_coordinates(C)[1][:, :n - C.shape[0]]
    eps = 1e-6 * max(1.0, float(np.linalg.norm(A, 2)))
    return A, C, E, alpha, radius, Nc, eps


DENSE, EQUALITY, NO_DISK = ("dense basis (the first version)", "symmetric Variable + equality",
                            "symmetric Variable + equality, no disk LMI")
#: The Walcott–Żak program variants measured, and at which n: the two
#: parametrizations of P (n = 10, 20), and the disk LMI's share (n = 20, 30).
WZ_VARIANTS = ((10, DENSE), (10, EQUALITY), (20, DENSE), (20, EQUALITY), (20, NO_DISK),
               (30, EQUALITY), (30, NO_DISK))


def _wz_variant(n: int, how: str) -> dict:
    """The Walcott–Żak program of :func:`plant` ``(n)``, data as constants,
    solved by Clarabel, built as ``how``: P in the dense Frobenius-orthonormal
    basis of {N_cᵀ P E = 0} (``DENSE``, the first version of the design), or
    P a symmetric cvxpy Variable with N_cᵀ P E = 0 as a constraint
    (``EQUALITY``, as ``_lmi.program`` builds it now), the latter also without
    its 2n × 2n disk LMI (``NO_DISK``): the disk is the largest PSD cone, and
    Clarabel's KKT system carries a dense block of its svec size, n(2n + 1),
    coupled to every variable.  Same objective and LMIs otherwise (``_lmi``
    helpers).  Returns build, canonicalization and solver times, iterations
    and status."""
    import cvxpy as cp

    from symfdi.observers import _lmi

    A, C, E, alpha, radius, Nc, eps = _wz_data(n)
    t0 = time.perf_counter()
    Y, t = cp.Variable((n, C.shape[0])), cp.Variable()
    if how == DENSE:
        basis = _lmi.symmetric_basis(n, [(Nc.T, E)])
        P = _lmi.affine_symmetric(cp.Variable(basis.shape[0]), basis)
        extra = []
    else:
        P = cp.Variable((n, n), symmetric=True)
        extra = [Nc.T @ P @ E == 0]
    cons = [P >> np.eye(n), P << t * np.eye(n)] + extra
    cons += _lmi.region_constraints(P, Y, A, C, alpha=alpha,
                                    radius=None if how == NO_DISK else radius, eps=eps)
    prob = cp.Problem(_lmi.gain_objective(t, Y, A), cons)
    t_build = time.perf_counter() - t0
    try:
        prob.solve(solver="CLARABEL")
        status = str(prob.status)
    except cp.error.SolverError:
        status = "solver_error"
    st = prob.solver_stats
    return {"build": t_build, "compile": prob.compilation_time,
            "solver": getattr(st, "solve_time", None),
            "iterations": getattr(st, "num_iters", None), "status": status}


def _scs_settings() -> str:
    """The SCS attempts of ``_lmi.SOLVER_SETTINGS`` as text (if the module has them)."""
    from symfdi.observers import _lmi

    st = getattr(_lmi, "SOLVER_SETTINGS", {}).get("SCS")
    if not st:
        return " (SCS defaults)"
    att = "; ".join(f"{label}: `{kw}`" for label, kw in st.get("attempts", ()))
    return f" (`_lmi.SOLVER_SETTINGS['SCS']`: margin {st.get('margin')}, {att})"


def _outcome(err: str | None) -> str:
    """A short classification of a design's failure message."""
    if not err:
        return "ok"
    if "invalid keyword" in err:
        return ("first attempt not optimal; the retry passes Clarabel-only settings, "
                "which SCS refuses (TypeError)")
    if "recovered matrices fail the checks" in err:
        return "solver 'optimal', but the recovered matrices fail the strict checks"
    for key, text in (("optimal_inaccurate", "optimal_inaccurate"),
                      ("infeasible", "infeasible"), ("solver_error", "solver error"),
                      ("unbounded", "unbounded")):
        if key in err:
            return text
    return err[:80]


def run(deadline: float | None = None, hard_deadline: float | None = None) -> Section:
    """The section.  ``deadline``: after it, no new point and no optional table;
    ``hard_deadline``: a point predicted over ``CAP_S`` still runs when even
    its ``HARD_SLOPE`` prediction ends before it (run.py: 60 s before the
    run's 15 minutes, leaving the Monte-Carlo and scaling sections their time)."""
    sec = Section("LMI designs (Walcott–Żak, Tan–Edwards): Clarabel vs SCS")
    try:
        from symfdi.observers import smo_tan_edwards, smo_walcott_zak
        import cvxpy  # noqa: F401
    except Exception as exc:   # noqa: BLE001
        sec.text = f"not measured: module missing ({exc})"
        return sec
    mods = {"smo-walcott-zak": smo_walcott_zak, "smo-tan-edwards": smo_tan_edwards}
    _one(smo_tan_edwards, KINDS[1][1], plant(5), "CLARABEL")   # warm-up: imports, first calls
    cmp_rows = compare(deadline)
    sec.data["compare"] = cmp_rows
    # the smaller tables first: the last point of the main loop may use the run's remaining time
    variants = {}
    for n, how in WZ_VARIANTS:
        if deadline is not None and time.perf_counter() > deadline:
            break
        variants[(n, how)] = _wz_variant(n, how)
    sec.data["wz_variants"] = [{"n": n, "how": how, **v} for (n, how), v in variants.items()]
    disk_rows = []
    for n in sorted({n for n, how in variants if how == NO_DISK}):
        w, wo = variants.get((n, EQUALITY)), variants[(n, NO_DISK)]
        if w is None:
            continue
        per = [x["solver"] / x["iterations"] if x["solver"] and x["iterations"] else None
               for x in (w, wo)]
        disk_rows.append([n, fmt(w["solver"]), w["iterations"], fmt(per[0]), fmt(wo["solver"]),
                          wo["iterations"], fmt(per[1]), f"{w['status']} / {wo['status']}",
                          n * (2 * n + 1), n * (n + 1) // 2])
    repeat_rows = []
    for n in (5, 10, 20):
        if deadline is not None and time.perf_counter() > deadline:
            break
        pl = plant(n, seed=1)
        for kind, opts in KINDS:
            from symfdi.observers import _lmi
            if hasattr(_lmi, "clear_cache"):
                _lmi.clear_cache()
            a = _one(mods[kind], opts, pl, "CLARABEL")
            b = _one(mods[kind], opts, pl, "CLARABEL")
            repeat_rows.append([n, kind, fmt(a["time"]), fmt(a["compile"]), fmt(b["time"]),
                                fmt(b["compile"]), _outcome(b["error"])])
    sec.data["repeat_rows"] = repeat_rows
    res = []
    stopped = {}
    last: dict[tuple, float] = {}
    for n in NS:
        pl = plant(n)
        # cheapest first (by the time at the previous n), so that a point that needs the
        # run's remaining time comes last
        pairs = sorted(((kind, opts, solver) for kind, opts in KINDS for solver in SOLVERS),
                       key=lambda x: last.get((x[0], x[2]), 0.0))
        for kind, opts, solver in pairs:
            key = (kind, solver)
            if key in stopped:
                res.append({"n": n, "kind": kind, "solver": solver, "skipped": stopped[key]})
                continue
            if deadline is not None and time.perf_counter() > deadline:
                stopped[key] = "time budget of the benchmark run spent"
                res.append({"n": n, "kind": kind, "solver": solver, "skipped": stopped[key]})
                continue
            done = [q for q in res if (q["kind"], q["solver"]) == key and "time" in q]
            pts = [(q["n"], q["time"]) for q in done]
            if solver == "SCS" and len(done) >= 2 and all(q["error"] for q in done[-2:]):
                # SCS time is bounded by its time limit, not by a power of n: stop after
                # two failed sizes instead of extrapolating
                stopped[key] = (f"failed at n = {done[-2]['n']} and {done[-1]['n']} "
                                "(see above)")
                res.append({"n": n, "kind": kind, "solver": solver, "skipped": stopped[key]})
                continue
            if pts and solver != "SCS":
                slope = max(3.0, loglog_slope(*zip(*pts[-2:])) if len(pts) > 1 else 3.0)
                guess = pts[-1][1] * (n / pts[-1][0]) ** slope
                worst = pts[-1][1] * (n / pts[-1][0]) ** max(slope, HARD_SLOPE)
                fits = hard_deadline is not None and \
                    time.perf_counter() + worst <= hard_deadline
                if guess > CAP_S and not fits:
                    stopped[key] = (f"predicted {guess:.0f} s from {pts[-1][1]:.1f} s at "
                                    f"n = {pts[-1][0]} (slope {slope:.1f}; over the cap of "
                                    f"{CAP_S:.0f} s, and at slope {HARD_SLOPE:g} "
                                    f"({worst:.0f} s) it would end past the run's "
                                    "15 minutes)")
                    res.append({"n": n, "kind": kind, "solver": solver,
                                "skipped": stopped[key]})
                    continue
            r = {"n": n, "kind": kind, "solver": solver, **_one(mods[kind], opts, pl, solver)}
            if pts and solver != "SCS" and guess > CAP_S:
                r["predicted"] = guess
            last[key] = r["time"]
            res.append(r)
            print(f"  lmi {kind} {solver} n={n}: {r['time']:.3g}s "
                  f"{'ok' if not r['error'] else r['error'][:60]}", flush=True)
    order = {(k, sv): i for i, (k, sv) in enumerate((k, sv) for k, _ in KINDS for sv in SOLVERS)}
    res.sort(key=lambda r: (r["n"], order[(r["kind"], r["solver"])]))
    sec.data["rows"] = res
    rows = []
    for r in res:
        if "skipped" in r:
            rows.append([r["n"], r["kind"], r["solver"], f"not run: {r['skipped']}"] + [""] * 8)
            continue
        ok = _outcome(r["error"]) + (f" (predicted {r['predicted']:.0f} s: over the cap, run "
                                     "in the run's remaining time)" if r.get("predicted") else "")
        rows.append([r["n"], r["kind"], r["solver"], fmt(r["time"]), fmt(r["build_and_checks"]),
                     fmt(r["compile"]), fmt(r["solver_time"]), ok,
                     fmt(r.get("lyapunov_max_eig"), ".2e"), fmt(r.get("decay_rate"), ".3g"),
                     fmt(r.get("P_cond"), ".3g"), str(r["size"].get("variables", ""))])
    slopes = []
    for kind, _ in KINDS:
        for solver in SOLVERS:
            pts = [(r["n"], r["time"]) for r in res if r["kind"] == kind
                   and r["solver"] == solver and "time" in r and not r["error"]]
            if len(pts) >= 2:
                slopes.append([kind, solver, fmt(loglog_slope(*zip(*pts)), ".2f"),
                               ", ".join(str(n) for n, _ in pts)])
    share = [r["compile"] / r["time"] for r in res if "time" in r and r["time"] > 0]
    big = [r for r in res if "time" in r and r["time"] > 1.0]
    dom = [r for r in big if r["compile"] + r["build_and_checks"] > r["solver_time"]]
    sec.data["slopes"] = slopes
    var_rows = [[n, how, fmt(v["build"]), fmt(v["compile"]), fmt(v["solver"]), v["status"]]
                for (n, how), v in variants.items() if how != NO_DISK and (n, DENSE) in variants]
    sec.text = "\n".join([
        "Random stable plants, p = n/4 outputs (≥ 2), one actuator fault channel. SCS runs "
        f"with the design code's own settings{_scs_settings()} plus "
        f"`time_limit_secs = {SCS_TIME_LIMIT_S:g}`. "
        "Walcott–Żak with `speedup = 1`, Tan–Edwards with its defaults. Columns: total design "
        "time; time outside `Problem.solve` (parametrizing P, building the expressions, "
        "existence checks, recovering and checking the matrices); cvxpy canonicalization "
        "(`compilation_time`, summed over the attempts); the solver's own time; the "
        "outcome; the achieved margins recomputed from the recovered matrices "
        "(λmax(A₀ᵀP + PA₀) < 0 required, decay rate −max Re eig(A₀), κ(P)); the number of "
        "scalar variables of the first attempt.",
        "",
        table(["n", "kind", "solver", "time [s]", "build + checks [s]", "canonicalization [s]",
               "solver [s]", "outcome", "λmax(A₀ᵀP+PA₀)", "decay rate", "κ(P)", "variables"],
              rows),
        "",
        "log–log slope of the design time (successful designs):",
        "",
        table(["kind", "solver", "slope", "n"], slopes),
        "",
        (f"Canonicalization share of the design time: median {np.median(share):.0%}, "
         f"max {np.max(share):.0%}; designs over 1 s where building + canonicalization "
         f"exceed the solver time: {len(dom)} of {len(big)}." if share else
         "No design ran (time budget of the benchmark run spent)."),
        "",
        "The Walcott–Żak program built two ways (same LMIs and objective, Clarabel, data as "
        "constants): P in the dense orthonormal basis of {N_cᵀ P E = 0}, as the first "
        "version of `smo_walcott_zak` did (every LMI entry depends on every coordinate), "
        "and P a symmetric `cp.Variable` with N_cᵀ P E = 0 as an equality constraint, as "
        "`_lmi.program` builds it now:",
        "",
        table(["n", "P parametrization", "build [s]", "canonicalization [s]", "solver [s]",
               "status"], var_rows),
        "",
        "Where Walcott–Żak's Clarabel time goes: the same program with and without its "
        "2n × 2n disk LMI (Clarabel, data as constants). The disk is the largest PSD cone "
        "(svec size n(2n + 1) against n(n + 1)/2 for each of the other three), and "
        "Clarabel's KKT system holds a dense block of that size coupled to every variable, "
        "factored at each iteration; this makes n = 60 the run's longest point:",
        "",
        table(["n", "with disk: solver [s]", "iterations", "s / iteration",
               "without: solver [s]", "iterations", "s / iteration", "status",
               "disk svec size", "other cones' svec size"], disk_rows),
        "",
        "A second design of the same shape (n, p, q) re-uses the cached DPP problem of "
        "`_lmi.program` (n ≤ `_lmi.CACHE_MAX_N`): one plant designed twice, Clarabel, "
        "after `_lmi.clear_cache()` (the first call builds and compiles):",
        "",
        table(["n", "kind", "first [s]", "canonicalization [s]", "second [s]",
               "canonicalization [s]", "outcome"], repeat_rows),
        "",
        "The LMI (`method = \"lmi\"`, Clarabel) against the structural construction "
        "(`method = \"canonical\"`, `symfdi.observers._structural`), same plants and "
        "options, one process; the LMI is not run where its time predicted at slope 4 "
        f"from the previous n exceeds {COMPARE_LMI_CAP_S:g} s. Margins, κ(P) and ‖G‖₂ "
        "recomputed from the returned matrices (the decay-rate LMI at the design's α "
        "relative to ‖P‖: < 0 required):",
        "",
        compare_table(cmp_rows),
    ])
    return sec


#: the LMI against the structural construction (``method = "canonical"``): these n, the
#: construction alone at COMPARE_CANONICAL_ONLY, and the LMI only where it is predicted
#: (slope ≥ 4 from the previous n) under COMPARE_LMI_CAP_S
COMPARE_NS, COMPARE_CANONICAL_ONLY, COMPARE_LMI_CAP_S = (10, 20, 40, 60), (100,), 60.0


def compare(deadline: float | None = None) -> list[dict]:
    """One process: each kind on :func:`plant` ``(n)`` with ``method = "lmi"`` and
    ``"canonical"``: time, outcome (construction used, fallback), the margins recomputed
    from the returned matrices (λmax of the decay-rate LMI relative to ‖P‖), κ(P), ‖G‖."""
    from symfdi.observers import smo_tan_edwards, smo_walcott_zak

    mods = {"smo-walcott-zak": smo_walcott_zak, "smo-tan-edwards": smo_tan_edwards}
    rows, last = [], {}
    for n in COMPARE_NS + COMPARE_CANONICAL_ONLY:
        pl = plant(n)
        for kind, opts in KINDS:
            for method in ("lmi", "canonical"):
                key = (kind, method)
                if method == "lmi":
                    prev = last.get(key)
                    guess = prev[1] * (n / prev[0]) ** 4 if prev else 0.0
                    if n in COMPARE_CANONICAL_ONLY or guess > COMPARE_LMI_CAP_S or (
                            deadline is not None and time.perf_counter() > deadline):
                        rows.append({"n": n, "kind": kind, "method": method,
                                     "skipped": f"predicted {guess:.0f} s" if guess else
                                     "not asked"})
                        continue
                if kind == "smo-tan-edwards":     # the default alpha = 10 a_min is infeasible
                    from symfdi.observers import canonical as cn   # here: alpha = a_min
                    opts = {**opts, "alpha": cn.plant_rates(pl.A)[0]}
                t0 = time.perf_counter()
                try:
                    d = mods[kind].design(pl, "cmp", {**opts, "method": method})
                    err = None
                except Exception as exc:      # noqa: BLE001 - failures are results here
                    d, err = None, f"{type(exc).__name__}: {exc}"
                dt = time.perf_counter() - t0
                if method == "lmi":
                    last[key] = (n, dt)
                r = {"n": n, "kind": kind, "method": method, "time": dt, "error": err}
                if d is not None:
                    mg, rep = d.report["margins"], d.report
                    P = d.matrices["P"] if "P" in d.matrices else np.array(rep["P"])
                    r.update(used=rep["construction"], fallback=rep["fallback"],
                             P_cond=mg["P_cond"], gain=rep["gain_norm"],
                             decay_rel=mg["decay_lmi_max_eig"] / np.linalg.norm(P, 2),
                             decay_rate=mg["decay_rate"])
                rows.append(r)
                print(f"  lmi-compare {kind} {method} n={n}: {dt:.3g}s "
                      f"{'ok' if not err else err[:60]}", flush=True)
    return rows


def compare_table(rows: list[dict]) -> str:
    out = []
    for r in rows:
        if "skipped" in r:
            out.append([r["n"], r["kind"], r["method"], f"not run ({r['skipped']})"] + [""] * 5)
            continue
        ok = _outcome(r["error"]) if r["error"] else (
            r["used"] + (f" (fallback: {r['fallback']})" if r.get("fallback") else ""))
        out.append([r["n"], r["kind"], r["method"], fmt(r["time"]), ok,
                    fmt(r.get("decay_rel"), ".2e"), fmt(r.get("decay_rate"), ".3g"),
                    fmt(r.get("P_cond"), ".3g"), fmt(r.get("gain"), ".3g")])
    return table(["n", "kind", "method", "time [s]", "outcome", "λmax(decay LMI)/‖P‖",
                  "decay rate", "κ(P)", "‖G‖₂"], out)
