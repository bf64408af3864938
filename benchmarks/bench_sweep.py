"""§7 sweep throughput: points per second of a wheelchair sweep in this process
(``symfdi sweep``'s per-point work: linearization, equilibrium, the closed-loop
steady state, three designs' error poles and biases), without and with the
scenario's detection run per point.

* Without detection: the whole 10,000-point sweep (``run_sweep``: the nominal designs,
  the compilation of the batched functions and the chunks of
  ``symfdi.uncertainty.sweep.CHUNK`` points batched with JAX), best of
  ``REPEAT``; the per-point code (``evaluate_chunk(..., batched=False)``, the
  reference the batched chunk is checked against) on ``N_REF`` points of the same
  sweep, and the batched chunks once compiled on ``N_WARM`` points, in the same
  process.
* With detection: the chunks of the same 10,000-point table, evaluated one after
  the other until ``DETECT_S`` seconds have passed, extrapolated to 10,000 points
  (the first chunk includes the compilation of the batched scan; the nominal
  designs and run, made once per sweep, are not counted); the per-point runs on
  ``N_REF_DETECT`` points.

    python benchmarks/bench_sweep.py
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._common import Section, table  # noqa: E402

N_TARGET = 10_000
N_REF = 200
N_WARM = 640
N_REF_DETECT = 2
DETECT_S = 60.0
REPEAT = 2


def _table(n: int, detection: bool) -> dict:
    return {"points": n, "seed": 1, "detection": detection, "plots": False,
            "parameters": {k: {"distribution": "uniform", "low": lo, "high": hi}
                           for k, lo, hi in (("Jw", 0.2, 0.4), ("R", 0.3, 1.0),
                                             ("Kcf", 0.5, 2.0), ("Kcs", 2.5, 10.0))}}


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _fast(spec) -> tuple[float, float, float]:
    """Points/s of the batched 10,000-point sweep, of its chunks once compiled
    (``N_WARM`` points), and of the per-point code (``N_REF`` points)."""
    from symfdi.uncertainty import sweep as sw

    best = min(_timed(lambda: sw.run_sweep(spec, _table(N_TARGET, False)))
               for _ in range(REPEAT))
    ctx = sw.context(spec, _table(N_TARGET, False))
    sw.evaluate_chunk(ctx, range(sw.CHUNK))                 # compiles
    chunks = [range(i, i + sw.CHUNK) for i in range(0, N_WARM, sw.CHUNK)]
    warm = min(_timed(lambda: [sw.evaluate_chunk(ctx, c) for c in chunks])
               for _ in range(REPEAT))
    ref = min(_timed(lambda: sw.evaluate_chunk(ctx, range(N_REF), batched=False))
              for _ in range(REPEAT))
    return N_TARGET / best, N_WARM / warm, N_REF / ref


def _detect(spec, budget: float) -> tuple[float, int, float]:
    """(points/s of the batched chunks with detection, points run, of the per-point runs)."""
    from symfdi.uncertainty import sweep as sw

    ctx = sw.context(spec, _table(N_TARGET, True))
    done, spent = 0, 0.0
    while spent < budget and done < N_TARGET:
        spent += _timed(lambda: sw.evaluate_chunk(ctx, range(done, done + sw.CHUNK)))
        done += sw.CHUNK
    ref = _timed(lambda: sw.evaluate_chunk(ctx, range(N_REF_DETECT), batched=False))
    return done / spent, done, N_REF_DETECT / ref


def run(deadline: float | None = None) -> Section:
    from symfdi.spec import load_spec

    warnings.simplefilter("ignore")
    spec = load_spec(ROOT / "design" / "wheelchair.toml")
    fast, warm, fast_ref = _fast(spec)
    rows = [[f"{N_TARGET} points, no detection, batched chunks (designs and compilation "
             "included)", f"{fast:.0f}", f"{N_TARGET / fast:.0f} s (measured)"],
            [f"{N_WARM} points, no detection, batched chunks once compiled", f"{warm:.0f}",
             f"{N_TARGET / warm:.0f} s (extrapolated)"],
            [f"{N_REF} points, no detection, per point", f"{fast_ref:.0f}",
             f"{N_TARGET / fast_ref:.0f} s (extrapolated)"]]
    slow = None
    if deadline is None or time.perf_counter() < deadline - 2 * DETECT_S:
        slow, n, slow_ref = _detect(spec, DETECT_S)
        rows += [[f"{n} points, detection, batched chunks (one 15 s scenario run per "
                  "point)", f"{slow:.2f}", f"{N_TARGET / slow / 60:.0f} min (extrapolated)"],
                 [f"{N_REF_DETECT} points, detection, per point", f"{slow_ref:.2f}",
                  f"{N_TARGET / slow_ref / 3600:.1f} h (extrapolated)"]]
    text = ("Wheelchair (design/wheelchair.toml, its three observers), the four estimated "
            "parameters drawn uniformly over the [sweep] ranges, in this process; best of "
            f"{REPEAT} without detection, one pass with.\n\n"
            + table(["run", "points / s", f"{N_TARGET} points"], rows))
    return Section("Sweep throughput", text,
                   {"points_per_s": fast, "points_per_s_compiled": warm,
                    "points_per_s_per_point_code": fast_ref,
                    "points_per_s_detection": slow,
                    "extrapolated_10000_s": N_TARGET / fast})


if __name__ == "__main__":
    sec = run()
    print(sec.text)
