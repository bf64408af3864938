"""Section 5: Monte-Carlo residual simulation of the DC motor with all its
observers (design/dc_motor.toml): realizations × steps per second.

* JAX: ``symfdi.simulation.batch.BatchSimulator.run`` (jit + vmap + scan),
  first call (compilation included) and a second call (compiled);
* numpy: ``BatchSimulator.run_numpy`` — the same realizations by a plain
  per-realization loop over ``Engine.run`` (a subset, rate extrapolated);
* python-control: ``control.forced_response`` of the joint discrete system
  plant + Luenberger observer per realization (linear observers only: the
  sliding-mode injections are not linear), the residual norm computed from
  its output — what a user would write with python-control (a subset too).

Then the whole ``symfdi simulate design/dc_motor.toml`` process (200
Monte-Carlo runs, plots) twice with a fresh user cache folder
(``SYMFDI_CACHE_DIR``, :mod:`symfdi._cache`): the first run designs and
compiles, the second finds the designs and the Monte-Carlo thresholds in the
cache (it imports neither the solvers nor JAX).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from benchmarks._common import Section, fmt, table

RUNS, STEPS = 1000, 1000
NUMPY_RUNS = 2
CONTROL_RUNS = 50
ROOT = Path(__file__).resolve().parents[1]


def setup():
    from symfdi.pipeline import design_all
    from symfdi.simulation import parse_scenario
    from symfdi.simulation.batch import BatchSimulator
    from symfdi.simulation.run import _signals, prepare
    from symfdi.spec import load_spec

    spec = load_spec(ROOT / "design" / "dc_motor.toml")
    designs = design_all(spec)
    raw = {"samples": STEPS, "model": "linear",
           "unknown_inputs": {"ML": {"type": "noise", "mean": 0.1, "std": 0.05}},
           "noise": {"measurement": [0.01, 0.1], "process": {"IA": 0.0131}},
           "threshold": {"value": 1.0}}
    sc = parse_scenario(raw, spec, observers=[d.name for d in designs])
    st = prepare(sc, designs)
    bs = BatchSimulator(st.engine, st.clean, st.noise_model, st.x0, st.xhat0, _signals(st))
    return spec, designs, sc, bs


def _control_loop(spec, designs, sc, runs: int):
    """python-control: joint sampled plant + Luenberger observer, one
    forced_response per realization (fresh numpy noise of the same sizes)."""
    import control
    import scipy.linalg as sla

    lo = next(d for d in designs if d.kind == "luenberger")
    P = lo.plant
    A, B, C, Ed = P.A, P.B, P.C, P.E_d
    L = np.asarray(lo.matrices["L"])
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    Ts = sc.sample_time
    # joint continuous system, inputs [u, d, w, v]: x' = A x + B u + E_d d + w,
    # x̂' = A x̂ + B u + L (C x + v − C x̂); output r = C x + v − C x̂
    AJ = np.block([[A, np.zeros((n, n))], [L @ C, A - L @ C]])
    BJ = np.block([[B, Ed, np.eye(n), np.zeros((n, p))],
                   [B, np.zeros((n, Ed.shape[1])), np.zeros((n, n)), L]])
    CJ = np.hstack([C, -C])
    DJ = np.hstack([np.zeros((p, m + Ed.shape[1] + n)), np.eye(p)])
    sysd = control.c2d(control.ss(AJ, BJ, CJ, DJ), Ts, method="zoh")
    K = STEPS
    T = np.arange(K) * Ts
    rng = np.random.default_rng(0)
    u = np.full((m, K), 12.0)
    t0 = time.perf_counter()
    for _ in range(runs):
        d = 0.1 + 0.05 * rng.standard_normal((Ed.shape[1], K))
        w = np.zeros((n, K))
        w[0] = 0.0131 * rng.standard_normal(K)
        v = np.array([[0.01], [0.1]]) * rng.standard_normal((p, K))
        resp = control.forced_response(sysd, T, np.vstack([u, d, w, v]))
        np.linalg.norm(resp.outputs, axis=0)
    _ = sla  # keep the import explicit for readers: c2d uses scipy's expm
    return time.perf_counter() - t0


def simulate_runs(runs: int = 2) -> list[dict]:
    """Wall time of ``symfdi simulate design/dc_motor.toml`` run ``runs`` times in a
    row as fresh processes sharing one new cache folder (bytecode compiled beforehand,
    as installed)."""
    import os
    import shutil
    import subprocess
    import sys
    import tempfile

    work = Path(tempfile.mkdtemp(prefix="symfdi_bench_sim_"))
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env.update(PYTHONPYCACHEPREFIX=str(work / "pycache"), SYMFDI_CACHE_DIR=str(work / "cache"))
    exe = Path(sys.executable).with_name("symfdi")
    cli = [str(exe)] if exe.exists() else [sys.executable, "-m", "symfdi.cli"]
    out = []
    try:
        subprocess.run(cli + ["--version"], env={**env, "SYMFDI_CACHE_DIR": "off"},
                       capture_output=True)
        subprocess.run([sys.executable, "-c", "import symfdi.simulation.run, "
                        "symfdi.simulation.batch, symfdi.observers.smo_walcott_zak"],
                       env={**env, "SYMFDI_CACHE_DIR": "off"}, capture_output=True)
        for i in range(runs):
            t0 = time.perf_counter()
            p = subprocess.run(cli + ["simulate", str(ROOT / "design" / "dc_motor.toml"),
                                      "--out", str(work / f"sim{i}")],
                               env=env, capture_output=True, text=True)
            out.append({"run": i + 1, "time": time.perf_counter() - t0, "rc": p.returncode,
                        "error": p.stderr[-200:] if p.returncode else ""})
            print(f"  simulate run {i + 1}: {out[-1]['time']:.3g}s (exit {p.returncode})",
                  flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out


def _simulate_text(sim: list[dict]) -> list[str]:
    rows = [[f"{'first' if d['run'] == 1 else 'second'} run", fmt(d["time"]), str(d["rc"])]
            for d in sim]
    second = sim[1]["time"] if len(sim) > 1 else float("nan")
    ok = len(sim) > 1 and second <= 5.0 and all(d["rc"] == 0 for d in sim)
    return ["", "`symfdi simulate design/dc_motor.toml` (200 Monte-Carlo runs × 1001 "
            "samples, all five observers, plots), whole process, twice with one fresh "
            "cache folder: the first designs and compiles, the second reads the designs "
            "(keyed by the spec's content) and the Monte-Carlo thresholds (keyed by what "
            "the fault-free runs depend on) from the cache:", "",
            table(["", "time [s]", "exit"], rows), "",
            f"- {'✅' if ok else '❌'} second run {second:.3g} s (target ≤ 5 s); first run "
            f"{sim[0]['time']:.3g} s."]


def run(deadline: float | None = None) -> Section:
    sec = Section("Monte-Carlo residual simulation (DC motor, all observers)")
    try:
        import symfdi.simulation.batch  # noqa: F401
        from symfdi.simulation import parse_scenario  # noqa: F401
    except Exception as exc:   # noqa: BLE001
        sec.text = f"not measured: module missing ({exc})"
        return sec
    t0 = time.perf_counter()
    spec, designs, sc, bs = setup()
    t_setup = time.perf_counter() - t0
    kinds = [f"{d.name} ({d.kind})" for d in designs]
    t0 = time.perf_counter()
    out = bs.run(RUNS, seed=1, chunk=RUNS, progress=False)
    t_first = time.perf_counter() - t0
    second = deadline is None or time.perf_counter() + 1.2 * t_first < deadline
    if second:   # the compiled function again, on other noise
        t0 = time.perf_counter()
        out2 = bs.run(RUNS, seed=2, chunk=RUNS, progress=False)
        t_jax = time.perf_counter() - t0
    else:
        out2, t_jax = out, t_first
    ok = all(np.all(np.isfinite(v)) and v.shape == (RUNS, STEPS) for v in out2.values())
    late = deadline is not None and time.perf_counter() + 3 * t_first > deadline
    sim = [] if late else simulate_runs()
    t0 = time.perf_counter()
    ref = bs.run_numpy(list(range(NUMPY_RUNS)), seed=1)
    t_np = time.perf_counter() - t0
    agree = max(float(np.max(np.abs(out[nm][:NUMPY_RUNS] - ref[nm])
                             / np.maximum(1e-12, np.abs(ref[nm]))))
                for nm in ref)
    try:
        t_ctrl = _control_loop(spec, designs, sc, CONTROL_RUNS)
    except Exception as exc:   # noqa: BLE001
        t_ctrl = None
        ctrl_err = f"{type(exc).__name__}: {exc}"
    rs = RUNS * STEPS
    rate_first = rs / t_first
    rate_jax = rs / t_jax
    rate_np = NUMPY_RUNS * STEPS / t_np
    rate_ctrl = CONTROL_RUNS * STEPS / t_ctrl if t_ctrl else None
    sec.data = {"observers": kinds, "setup_s": t_setup, "jax_first_s": t_first,
                "jax_s": t_jax, "numpy_runs": NUMPY_RUNS, "numpy_s": t_np,
                "control_runs": CONTROL_RUNS, "control_s": t_ctrl,
                "rates": {"jax_first": rate_first, "jax": rate_jax, "numpy": rate_np,
                          "control_luenberger_only": rate_ctrl},
                "jax_vs_numpy_max_rel_diff": agree, "simulate_cli": sim}
    rows = [
        ["JAX BatchSimulator.run, first call (compile + run)", f"{RUNS} × {STEPS}",
         fmt(t_first), fmt(rate_first, ".3g"), fmt(rate_first / rate_np, ".1f")],
        ["JAX BatchSimulator.run, compiled" + ("" if second else
                                                " (not run: time budget; = first call)"),
         f"{RUNS} × {STEPS}", fmt(t_jax), fmt(rate_jax, ".3g"), fmt(rate_jax / rate_np, ".1f")],
        ["numpy loop (BatchSimulator.run_numpy)", f"{NUMPY_RUNS} × {STEPS}", fmt(t_np),
         fmt(rate_np, ".3g"), "1"],
        ["python-control forced_response, Luenberger only", f"{CONTROL_RUNS} × {STEPS}",
         fmt(t_ctrl) if t_ctrl else ctrl_err[:60], fmt(rate_ctrl, ".3g"),
         fmt(rate_ctrl / rate_np, ".2f") if rate_ctrl else "–"],
    ]
    target = rate_jax / rate_np >= 20
    sec.text = "\n".join([
        f"Observers simulated together: {', '.join(kinds)}; linear plant model, "
        f"measurement, process and load-torque noise redrawn per realization; output: "
        f"the residual norm of every observer at every step. Setup (spec, designs, "
        f"engine) {t_setup:.2f} s, not counted. The engine integrates the continuous "
        f"observers with {bs.engine.substeps} substeps per sample (sliding-mode "
        f"injections), so one realization is {STEPS} × {bs.engine.substeps} substeps.",
        "",
        table(["method", "realizations × steps", "time [s]", "realization·steps / s",
               "× numpy loop"], rows),
        "",
        f"- {'✅' if target else '❌'} JAX ≥ 20× the numpy loop at {RUNS} × {STEPS} "
        f"(compiled: {rate_jax / rate_np:.0f}×, first call incl. compilation: "
        f"{rate_first / rate_np:.0f}×); JAX vs numpy on the same noise: max relative "
        f"difference {agree:.1e}; all outputs finite: {ok}.",
        "- python-control covers the Luenberger observer only (one linear observer); "
        "its rate is per observer, the others are for all observers at once.",
        *(_simulate_text(sim) if sim else
          ["", "- `symfdi simulate` first / second run: not run (time budget)."]),
    ])
    return sec
