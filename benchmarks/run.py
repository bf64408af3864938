"""Run every benchmark section and write benchmarks/RESULTS.md (+ PNG plots).

    python benchmarks/run.py            # what `make bench` calls
    python benchmarks/run.py placement riccati   # only some: written to benchmarks/out/

Sections (in this order; each tolerates a missing module and writes
"not measured: module missing"):

1. placement   — MIMO pole placement vs scipy place_poles (YT) and slycot sb01bd
3. riccati     — CARE / DARE vs scipy, slycot; Newton correction; Kalman design
2. cli         — whole-process `symfdi design` vs a plain scipy script; import time
4. lmi         — Walcott–Żak / Tan–Edwards with Clarabel vs SCS; canonicalization
5. montecarlo  — JAX batch vs numpy loop vs python-control forced_response
6. scaling     — design time against n for every kind (scaling.png)

All numbers are measured in this one process (the CLI section times fresh
subprocesses from here), on this machine, whose description heads the file.
BLAS runs on one thread per call for the whole run (``ONE_BLAS_THREAD``): on a
2-core machine OpenBLAS's default of one thread per core made scipy's
``place_poles`` at n = 100 take 140–183 s instead of 16 s and its CARE solve
at n = 100 0.15 s instead of 0.055 s, so the default would flatter every
ratio against scipy.  ``ONE_BLAS_THREAD = False`` keeps the default.
The run is sized to finish in under 15 minutes on 2 cores: scipy's
place_poles at n = 100 (minutes) is called once, and sections after it skip
optional parts when the deadline (``TOTAL_BUDGET_S``) comes near.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:          # `python benchmarks/run.py` from anywhere
    sys.path.insert(0, str(ROOT))

from benchmarks import _common  # noqa: E402
from benchmarks._common import Section, machine, table  # noqa: E402

TOTAL_BUDGET_S = 12.5 * 60
#: The acceptance limit of the whole run, and what the sections after §4 need of it.
RUN_LIMIT_S = 15 * 60
AFTER_LMI_S = 60
#: One BLAS thread per call for the whole run (``_common.blas_threads(1)``, as
#: symfdi._numerics.single_blas_thread sets it); False keeps the libraries' default.
ONE_BLAS_THREAD = True
ORDER = ("placement", "riccati", "cli", "lmi", "montecarlo", "scaling", "sweep")
NUMBER = {"placement": 1, "cli": 2, "riccati": 3, "lmi": 4, "montecarlo": 5, "scaling": 6,
          "sweep": 7}


def _section(name: str, start: float, lmi_rows):
    deadline = start + TOTAL_BUDGET_S
    if name == "placement":
        from benchmarks import bench_placement as m
        return m.run()
    if name == "riccati":
        from benchmarks import bench_riccati as m
        return m.run(deadline=deadline)
    if name == "cli":
        from benchmarks import bench_cli as m
        return m.run()
    if name == "lmi":
        from benchmarks import bench_lmi as m
        # leave room for the Monte-Carlo and scaling sections
        return m.run(deadline=deadline - 150, hard_deadline=start + RUN_LIMIT_S - AFTER_LMI_S)
    if name == "montecarlo":
        from benchmarks import bench_montecarlo as m
        return m.run(deadline=max(deadline - 60, start + RUN_LIMIT_S - AFTER_LMI_S + 10))
    if name == "sweep":
        from benchmarks import bench_sweep as m
        return m.run(deadline=start + RUN_LIMIT_S)
    if name == "scaling":
        from benchmarks import bench_scaling as m
        return m.run(lmi_rows=lmi_rows,
                     deadline=max(deadline, start + RUN_LIMIT_S - AFTER_LMI_S + 40))
    raise ValueError(name)


def _cpu_env() -> str:
    """The cores this process may use and the BLAS threads per call, as the
    section starts."""
    cores = sorted(os.sched_getaffinity(0))
    try:
        from threadpoolctl import threadpool_info
        threads = sorted({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
    except ImportError:
        threads = []
    blas = ("BLAS " + "/".join(map(str, threads)) + " thread(s) per call") if threads else ""
    return f"cores {','.join(map(str, cores))}" + (f", {blas}" if blas else "")


def _mark(ok) -> str:
    return "✅" if ok else "❌"


def _summary(sections: dict[str, Section], total: float | None = None) -> str:
    """One row per target of the performance issue: met (✅) or not (❌), with the
    measured number; a section that was not run gives no row."""
    rows = []
    pl = sections.get("placement")
    if pl and pl.data.get("observer_problem"):
        for what, ok in pl.data.get("criteria", []):
            rows.append(["1 placement", what, _mark(ok)])
    cli = sections.get("cli")
    if cli and cli.data.get("latency"):
        for d in cli.data["latency"]:
            tgt = 1.5 if d["n"] == 10 else 0.5
            rows.append(["2 CLI", f"symfdi / scipy script at n = {d['n']}: {d['ratio']:.2f} "
                         f"(target ≤ {tgt})", _mark(d["ratio"] <= tgt and d["rc"] == 0)])
    eq = cli.data.get("equations", {}) if cli else {}
    if "ratio" in eq:
        rows.append(["2 CLI", f"`symfdi design` from equations (Luenberger + discrete Kalman) "
                     f"/ Octave script: {eq['ratio']:.2f} (target ≤ 2.5; Python + numpy + "
                     f"scipy.linalg + CasADi imports alone: {eq['floor_ratio']:.2f})",
                     _mark(eq["ratio"] <= 2.5 and eq["symfdi"]["rc"] == 0)])
    ric = sections.get("riccati")
    if ric and ric.data.get("rows"):
        worst = max(r["scipy"]["residual"] for r in ric.data["rows"])
        rows.append(["3 Riccati", f"worst scipy relative residual {worst:.1e} (target ≤ 1e-12)",
                     _mark(worst <= 1e-12)])
        wd = ric.data.get("worst_design_residual")
        if wd is not None:
            rows.append(["3 Riccati", f"worst kalman.design relative residual {wd:.1e} "
                         "(target ≤ 1e-12)", _mark(wd <= 1e-12)])
        got, of = ric.data.get("design_reported", (0, 0))
        rows.append(["3 Riccati", f"residual and condition estimate reported: {got} of {of} "
                     "designs (n = 10 … 400)", _mark(of and got == of)])
        ratios = ric.data.get("design_ratio", [])
        if ratios:
            lo, hi = min(x for *_, x in ratios), max(x for *_, x in ratios)
            big = [x for _, n, x in ratios if n == max(m for _, m, _ in ratios)]
            rows.append(["3 Riccati", f"kalman.design (checks + report) / scipy solve: "
                         f"{lo:.2f} … {hi:.2f}, {max(big):.2f} at the largest n (target ≤ 1; "
                         "gap explained in §3)", _mark(hi <= 1.0)])
    lmi = sections.get("lmi")
    if lmi and lmi.data.get("rows"):
        res = lmi.data["rows"]
        done = [r for r in res if "time" in r]
        ok = [r for r in done if not r["error"]]
        skipped = [r for r in res if "skipped" in r]
        rows.append(["4 LMI", f"{len(res)} (n, kind, solver) points n = 5 … 60: {len(ok)} solved "
                     f"and checked, {len(done) - len(ok)} refused (SCS inaccurate), "
                     f"{len(skipped)} not run (predicted over the cap, §4)",
                     _mark(not skipped)])
        big = [r for r in done if r["time"] > 1.0]
        dom = [r for r in big if r["compile"] + r["build_and_checks"] > r["solver_time"]]
        rows.append(["4 LMI", f"canonicalization + building dominate {len(dom)} of {len(big)} "
                     "designs over 1 s (a re-solved cached problem: 1–2 ms)", _mark(not dom)])
    mc = sections.get("montecarlo")
    if mc and mc.data.get("rates"):
        r = mc.data["rates"]
        x = r["jax"] / r["numpy"]
        rows.append(["5 Monte-Carlo", f"JAX / numpy loop at 1000 × 1000: {x:.0f}× "
                     "(target ≥ 20×)", _mark(x >= 20)])
        sim = mc.data.get("simulate_cli") or []
        if len(sim) > 1:
            rows.append(["5 Monte-Carlo", f"`symfdi simulate design/dc_motor.toml`: second run "
                         f"{sim[1]['time']:.2f} s, first {sim[0]['time']:.2f} s (target ≤ 5 s)",
                         _mark(sim[1]["time"] <= 5.0 and all(d["rc"] == 0 for d in sim))])
    sc = sections.get("scaling")
    if sc and sc.data.get("times"):
        slopes = {k: x for k, x in sc.data.get("slopes", {}).items() if x == x}   # not NaN
        missing = list(sc.data.get("missing", [])) + [
            k for k in sc.data.get("slopes", {}) if k not in slopes]
        rows.append(["6 scaling", f"{len(slopes)} kinds with a log–log slope, plotted "
                     f"(missing: {', '.join(missing) or 'none'})", _mark(not missing)])
        thr = {k: d for k, d in sc.data.get("threads", {}).items() if "ratio" in d}
        if thr:
            k, d = max(thr.items(), key=lambda kd: kd[1]["ratio"])
            left = [k2 for k2, d2 in sc.data["threads"].items() if "ratio" not in d2]
            rows.append(["6 scaling", f"design() at n = 100 (LMI kinds: § 6), default BLAS "
                         f"threads / one: worst "
                         f"{d['ratio']:.2f} ({k}; target ≤ 1.10; {len(thr)} kinds"
                         + (f", not run: {', '.join(left)}" if left else "") + ")",
                         _mark(d["ratio"] <= 1.10 and not left)])
    if total is not None:
        rows.append(["run", f"whole run {total:.0f} s on {os.cpu_count()} cores "
                     "(target < 900 s)", _mark(total < 900)])
    if not rows:
        return ""
    return table(["target", "criterion", "met"], rows)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    names = [n for n in ORDER if n in argv] or list(ORDER)
    if len(names) < len(ORDER):
        _common.OUT_DIR = HERE / "out"
        _common.OUT_DIR.mkdir(exist_ok=True)
    start = time.perf_counter()
    info = machine()
    sections: dict[str, Section] = {}
    # threadpoolctl's limit, not single_blas_thread: a section may lift it (§6 compares
    # the default threads), and symfdi's own single_blas_thread inside still pins
    with _common.blas_threads(1) if ONE_BLAS_THREAD else contextlib.nullcontext():
        _run_sections(names, start, sections)
    total = time.perf_counter() - start
    write(sections, info, total, names)
    print(f"wrote {_common.OUT_DIR / 'RESULTS.md'} in {total:.0f} s")
    return 0


def _run_sections(names, start, sections) -> None:
    """Run the sections in order into ``sections`` (§6 gets §4's rows)."""
    lmi_rows = None
    for name in names:
        t0 = time.perf_counter()
        env = _cpu_env()
        print(f"[{t0 - start:6.1f}s] {name} ({env}) ...", flush=True)
        try:
            sec = _section(name, start, lmi_rows)
        except ModuleNotFoundError as exc:
            sec = Section(name, f"not measured: module missing ({exc.name})")
        except Exception as exc:   # noqa: BLE001 - a broken section must not lose the others
            sec = Section(name, f"not measured: {type(exc).__name__}: {exc}\n\n```\n"
                                f"{traceback.format_exc()[-2000:]}\n```")
        sec.seconds = time.perf_counter() - t0
        sec.env = env
        sections[name] = sec
        if name == "lmi":
            lmi_rows = sec.data.get("rows")
        print(f"[{time.perf_counter() - start:6.1f}s] {name} done in {sec.seconds:.1f}s",
              flush=True)


def write(sections, info, total, names):
    md = ["# symfdi benchmarks", "",
          "Generated by `python benchmarks/run.py` (`make bench`) on "
          f"{datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}; total run time "
          f"{total:.0f} s. Every number below was measured in this one run, in one process "
          "(the CLI section times fresh subprocesses from it), on the machine described here, "
          "so the ratios compare like with like. Absolute times depend on the machine and "
          "its load; the ratios are what the targets are about. "
          + ("BLAS (numpy's, scipy's and slycot's OpenBLAS) ran on one thread per call for "
             "every solver: with the default of one thread per core, scipy's place_poles and "
             "Riccati solvers were 3–12× slower on this 2-core machine (benchmarks/run.py "
             "docstring), which would flatter every ratio against them."
             if ONE_BLAS_THREAD else ""), "",
          "## Machine", "",
          table(["", ""], [[k, v] for k, v in info.items()]), ""]
    summ = _summary(sections, total if len(names) == len(ORDER) else None)
    if summ:
        md += ["## Summary", "", summ, ""]
    for name in sorted(names, key=NUMBER.get):
        sec = sections[name]
        md += [f"## {NUMBER[name]}. {sec.title}", "",
               f"*(section time {sec.seconds:.0f} s{'; ' + sec.env if sec.env else ''})*", "",
               sec.text, ""]
    out = _common.OUT_DIR
    plots = [(f, alt) for f, alt in (("placement.png", "placement time and accuracy"),
                                     ("scaling.png", "design time against n"))
             if (out / f).exists()]
    if plots:
        md += ["## Plots", ""] + [line for f, alt in plots for line in (f"![{alt}]({f})", "")]
    (out / "RESULTS.md").write_text("\n".join(md))
    data = {"machine": info, "total_s": total,
            "sections": {k: {"title": s.title, "seconds": s.seconds, "data": s.data}
                         for k, s in sections.items()}}
    (out / "results.json").write_text(json.dumps(data, indent=1, default=_jsonable))


def _jsonable(x):
    try:
        import numpy as np
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
    except ImportError:
        pass
    if isinstance(x, complex):
        return [x.real, x.imag]
    return str(x)


if __name__ == "__main__":
    raise SystemExit(main())
