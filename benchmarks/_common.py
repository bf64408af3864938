"""Shared helpers of the benchmarks: machine description, timers, problems.

Every number in RESULTS.md is measured in the one process that
``python benchmarks/run.py`` starts (the CLI section starts subprocesses and
times them from that process), so ratios compare like with like.
"""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

__all__ = ["machine", "best_time", "observer_problem", "riccati_problem", "Section",
           "fmt", "table", "loglog_slope", "random_stable_plant", "random_lmi_plant",
           "DEFAULT_BLAS_THREADS", "blas_threads"]


def _default_blas_threads() -> int:
    """numpy's BLAS threads per call as the process starts (before any limit)."""
    try:
        from threadpoolctl import threadpool_info
        return max([i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
                   or [1])
    except ImportError:
        return 1


#: The libraries' default BLAS threads per call on this machine (taken when this
#: module is imported, before run.py limits them to one).
DEFAULT_BLAS_THREADS = _default_blas_threads()


def blas_threads(k: int):
    """A context with ``k`` BLAS threads per call in every BLAS loaded (numpy's,
    scipy's, slycot's), whatever limit is set around it; restored on exit."""
    from symfdi._numerics import _blas_controller
    return _blas_controller().limit(limits=k, user_api="blas")


#: Where RESULTS.md, results.json and the plots go: benchmarks/ for the whole
#: run; ``run.py`` points it at benchmarks/out/ (git-ignored) when only some
#: sections run, so a partial run cannot replace the committed results.
OUT_DIR = Path(__file__).resolve().parent


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(mod: str) -> str:
    try:
        from importlib.metadata import version
        return version(mod)
    except Exception:          # noqa: BLE001 - any failure means "not installed"
        return "not installed"


def _blas() -> str:
    try:
        cfg = np.show_config(mode="dicts")
        b = cfg["Build Dependencies"]["blas"]
        return f"{b.get('name')} {b.get('version')}"
    except Exception:          # noqa: BLE001
        return "unknown"


def machine() -> dict[str, str]:
    """CPU model, cores, load, Python and library versions, BLAS."""
    try:
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "unknown"
    return {
        "CPU": _cpu_model(),
        "cores (os.cpu_count)": str(os.cpu_count()),
        "cores usable (sched_getaffinity)": str(len(os.sched_getaffinity(0)))
        if hasattr(os, "sched_getaffinity") else "unknown",
        "load average at start (1, 5, 15 min)": load,
        "OS": platform.platform(),
        "Python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": _version("scipy"),
        "slycot": _version("slycot"),
        "control": _version("control"),
        "jax": _version("jax"),
        "cvxpy": _version("cvxpy"),
        "clarabel": _version("clarabel"),
        "scs": _version("scs"),
        "BLAS/LAPACK (numpy)": _blas(),
        "OPENBLAS_NUM_THREADS / OMP_NUM_THREADS": f"{os.environ.get('OPENBLAS_NUM_THREADS', '-')}"
                                                  f" / {os.environ.get('OMP_NUM_THREADS', '-')}",
    }


def best_time(fn: Callable[[], Any], *, repeat: int = 5, budget: float = 2.0,
              min_repeat: int = 1) -> tuple[float, Any]:
    """Smallest wall time of ``fn()`` over up to ``repeat`` calls (stopping
    early once ``budget`` seconds are spent, after ``min_repeat`` calls);
    returns (seconds, last result).  The minimum is the least disturbed
    measurement on a shared machine."""
    best, out, spent, k = np.inf, None, 0.0, 0
    while k < repeat and (k < min_repeat or spent < budget):
        t0 = time.perf_counter()
        out = fn()
        dt = time.perf_counter() - t0
        best, spent, k = min(best, dt), spent + dt, k + 1
    return best, out


def observer_problem(n: int, seed: int = 0):
    """The placement benchmark problem (the issue's planning problem).

    A random n × n scaled by 1/√n, p = max(1, n/4) random outputs; the
    requested observer poles are the open-loop poles mirrored into the left
    half plane and moved 1 further left: −|Re λᵢ| − 1 + j Im λᵢ.  Placement
    is done on the dual pair (Aᵀ, Cᵀ).
    """
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    p = max(1, n // 4)
    C = rng.standard_normal((p, n))
    lam = np.linalg.eigvals(A)
    poles = -np.abs(lam.real) - 1 + 1j * lam.imag
    return A, C, poles


def riccati_problem(n: int, seed: int = 0, discrete: bool = False):
    """Well-conditioned observer Riccati data (dual form): A random/√n
    (discrete: scaled to spectral radius 0.95), C with n/4 rows, W = I, R = I."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    if discrete:
        A *= 0.95 / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-12)
    p = max(1, n // 4)
    C = rng.standard_normal((p, n))
    return A, C, np.eye(n), np.eye(p)


def loglog_slope(ns, ts) -> float:
    """Least-squares slope of log t against log n (NaNs left out)."""
    ns, ts = np.asarray(ns, float), np.asarray(ts, float)
    ok = np.isfinite(ts) & (ts > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(ns[ok]), np.log(ts[ok]), 1)[0])


def fmt(x, spec: str = ".3g") -> str:
    if x is None:
        return "–"
    if isinstance(x, str):
        return x
    try:
        if not np.isfinite(x):
            return "–"
    except TypeError:
        return str(x)
    return format(x, spec)


def table(header: list[str], rows: list[list[Any]]) -> str:
    """A GitHub markdown table."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(fmt(c) if not isinstance(c, str) else c for c in r) + " |")
    return "\n".join(out)


@dataclass
class Section:
    """One RESULTS.md section: markdown text, data for results.json, timing."""

    title: str
    text: str = ""
    data: dict = field(default_factory=dict)
    seconds: float = 0.0
    env: str = ""          # cores and BLAS threads as the section started (run.py)


def random_stable_plant(n: int, seed: int = 0, *, name: str, unknown_input: bool = False):
    """The LMI and scaling sections' plant: A random/√n with its eigenvalues
    moved to −|Re λ| − 0.5 + j Im λ, p = max(2, n/4) random outputs, one random
    input, one actuator fault channel and, with ``unknown_input``, one unknown input."""
    from symfdi.models.linear import LinearModel

    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    w, V = np.linalg.eig(A)
    w = -np.abs(w.real) - 0.5 + 1j * w.imag
    A = np.real(V @ np.diag(w) @ np.linalg.inv(V))
    p = max(2, n // 4)
    C = rng.standard_normal((p, n))
    B = rng.standard_normal((n, 1))
    extra = {"E_d": rng.standard_normal((n, 1))} if unknown_input else {}
    return LinearModel.from_matrices(A, B, C, E_f=rng.standard_normal((n, 1)), name=name,
                                     **extra)


def random_lmi_plant(n: int, p: int, q: int, seed: int = 0):
    """A random continuous plant for the LMI kinds: ``LinearModel`` with ``q``
    actuator-fault columns E_f, rank(C E_f) = q and stable invariant zeros.

    Built in the canonical coordinates of Edwards, Spurgeon & Patton 2000
    (``C = [0 I_p]``, ``E_f = [0; [0; D0]]``, zeros = eig of an r × r block,
    ``r = n − p`` when p = q, else ``min(2, n − p)``, in [−3, −0.5]), an
    output-error block shifted to be unstable in open loop, then hidden by a
    random similarity of condition ≤ 4.  Requires ``1 ≤ q ≤ p < n``.
    """
    from symfdi.models.linear import LinearModel

    if not 1 <= q <= p < n:
        raise ValueError(f"need 1 <= q <= p < n, got n = {n}, p = {p}, q = {q}")
    rng = np.random.default_rng(seed)
    k = n - p
    r = k if p == q else min(2, k)
    A = rng.standard_normal((n, n)) / np.sqrt(n)
    A[:k, :k] = 0.0
    V = rng.standard_normal((r, r)) + 2.0 * np.eye(r)
    A[:r, :r] = V @ np.diag(-rng.uniform(0.5, 3.0, r)) @ np.linalg.inv(V)
    A[r:k, r:k] = rng.standard_normal((k - r, k - r)) / np.sqrt(max(k - r, 1))
    A[:r, r:k] = rng.standard_normal((r, k - r))
    A[k:k + p - q, :r] = 0.0
    A[k:, k:] += 0.5 * np.eye(p)
    C = np.hstack([np.zeros((p, k)), np.eye(p)])
    E = np.zeros((n, q))
    E[n - q:] = rng.standard_normal((q, q)) + 2.0 * np.eye(q)
    Q1, _ = np.linalg.qr(rng.standard_normal((n, n)))
    Q2, _ = np.linalg.qr(rng.standard_normal((n, n)))
    S = Q1 @ np.diag(rng.uniform(0.5, 2.0, n)) @ Q2
    Si = np.linalg.inv(S)
    return LinearModel.from_matrices(S @ A @ Si, np.zeros((n, 1)), C @ Si, E_f=S @ E)
