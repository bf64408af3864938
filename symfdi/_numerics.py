"""Shared numerical tolerances and small linear-algebra helpers.

Ranks are decided against a tolerance derived from the singular values and the
matrix norm (``max(shape) * eps * sigma_max``, the rule of numpy.linalg.matrix_rank
and LAPACK), never a fixed constant.  Tolerances used in several modules live
here so that they are stated once.
"""

from __future__ import annotations

import contextlib
import functools
import math

import numpy as np
import scipy.linalg as sla

__all__ = [
    "EPS",
    "norm2",
    "rank_tol",
    "rank",
    "null_space",
    "orth",
    "as_matrix",
    "relative_error",
    "freeze",
    "real_schur",
    "single_blas_thread",
]

EPS = float(np.finfo(float).eps)


def norm2(M: np.ndarray) -> float:
    """Spectral norm ‖M‖₂ (largest singular value; 0 for an empty matrix):
    numpy's ``norm(M, 2)`` without its axis handling, half the time on the
    small matrices of the conditions."""
    M = np.asarray(M)
    return float(np.linalg.svd(M, compute_uv=False)[0]) if M.size else 0.0


def rank_tol(M: np.ndarray, scale: float | None = None) -> float:
    """Rank tolerance for ``M``: ``max(m, n) * eps * max(sigma_max(M), scale)``.

    ``scale`` lets a test on a sub-block use the norm of the whole problem
    (e.g. the PBH pencil ``[A - lambda I; C]`` uses ``‖[A; C]‖``).
    """
    M = np.asarray(M)
    if M.size == 0:
        return 0.0
    s0 = norm2(M)
    if scale is not None:
        s0 = max(s0, scale)
    return max(M.shape) * EPS * s0


def rank(M: np.ndarray, scale: float | None = None) -> int:
    """Numerical rank of ``M`` with :func:`rank_tol`."""
    M = np.asarray(M)
    if M.size == 0:
        return 0
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > rank_tol(M, scale)))


def null_space(M: np.ndarray, scale: float | None = None) -> np.ndarray:
    """Orthonormal basis of ker M (columns), rank decided by :func:`rank_tol`."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.size == 0:
        return np.eye(M.shape[1])
    tol = rank_tol(M, scale)
    return sla.null_space(M, rcond=tol / max(np.linalg.norm(M, 2), 1e-300))


def orth(M: np.ndarray) -> np.ndarray:
    """Orthonormal basis of range M (columns)."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    if M.size == 0:
        return np.zeros((M.shape[0], 0))
    tol = rank_tol(M)
    return sla.orth(M, rcond=tol / max(np.linalg.norm(M, 2), 1e-300))


def as_matrix(M, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    """A float64 2-D copy of ``M``; shape checked by the caller."""
    a = np.array(M, dtype=float, copy=True)
    if a.ndim == 1 and rows is not None and cols is None:
        a = a.reshape(rows, -1)
    if a.ndim == 0:
        a = a.reshape(1, 1)
    return a


def relative_error(achieved, requested) -> float:
    """max_i |achieved_i - requested_i| / max(1, |requested_i|) after matching.

    Both are multisets of (complex) numbers; they are matched by a linear
    assignment on |a - r| (least total distance) so that order does not
    matter.  When every achieved value's nearest requested value is a
    different one, that matching is the assignment (its total is the sum of
    the row minima, a lower bound of every matching), and scipy.optimize's
    ``linear_sum_assignment`` (a 0.1–0.3 s import) is called only otherwise
    (repeated or clustered values).
    """
    a = np.asarray(achieved, dtype=complex).ravel()
    r = np.asarray(requested, dtype=complex).ravel()
    if a.size != r.size:
        raise ValueError(f"cannot compare {a.size} values with {r.size}")
    if a.size == 0:
        return 0.0
    cost = np.abs(a[:, None] - r[None, :])
    i, j = np.arange(a.size), np.argmin(cost, axis=1)
    if np.unique(j).size < j.size:
        from scipy.optimize import linear_sum_assignment

        i, j = linear_sum_assignment(cost)
    return float(np.max(cost[i, j] / np.maximum(1.0, np.abs(r[j]))))


def freeze(a: np.ndarray) -> np.ndarray:
    """A read-only float copy of ``a`` (designs and models are immutable)."""
    out = np.array(a, copy=True)
    out.setflags(write=False)
    return out


def real_schur(A: np.ndarray):
    """Real Schur form ``A = Z T Zᵀ`` and the eigenvalue at each diagonal
    position (a 2x2 block gives a conjugate pair, + imaginary part first).

    LAPACK ``dgees`` called directly, with the optimal workspace as
    ``scipy.linalg.schur`` queries it (the same T and Z, without its
    argument handling: half the time for the small matrices of a design).
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    if n == 0 or A.ndim != 2 or A.shape[1] != n:
        T, Z = sla.schur(A, output="real")
    else:
        if not np.all(np.isfinite(A)):
            raise ValueError("array must not contain infs or NaNs")
        lwork = int(_dgees(_no_sort, A, lwork=-1)[-2][0])
        T, _, _, _, Z, _, info = _dgees(_no_sort, A, lwork=lwork)
        if info < 0:
            raise ValueError(f"illegal value in {-info}-th argument of internal gees")
        if info > 0:
            raise np.linalg.LinAlgError("Schur form not found. Possibly ill-conditioned.")
    diag, sub, sup = (np.diagonal(T, k).tolist() for k in (0, -1, 1))
    w = [complex(x) for x in diag]
    for i, c in enumerate(sub):                     # 2x2 blocks: a conjugate pair
        if c != 0.0:
            a, b, d = diag[i], sup[i], diag[i + 1]
            re = (a + d) / 2
            im = math.sqrt(max(-(b * c) - ((a - d) / 2) ** 2, 0.0))
            w[i], w[i + 1] = complex(re, im), complex(re, -im)
    w = np.array(w, dtype=complex)
    return T, Z, w


_dgees = sla.lapack.dgees


def _no_sort(*_):
    return None


@functools.cache
def _blas_controller():
    """threadpoolctl's controller of the BLAS libraries loaded so far: built
    once, after importing slycot, so that its OpenBLAS (loaded by a design's
    first SLICOT call otherwise) is among them beside numpy's and scipy's."""
    try:
        import slycot  # noqa: F401 - load its BLAS before the controller takes stock
        from threadpoolctl import ThreadpoolController
    except ImportError:            # pragma: no cover - core dependencies
        return None
    return ThreadpoolController()


#: Below this order no limit is set: for the Kalman design at n = 10, 20 and 40
#: it gained nothing measurable and cost 30–70 µs.
SINGLE_THREAD_MIN_N = 48


class _OneThread:
    """The process-wide one-thread BLAS limit, shared by nested and concurrent
    users: the first to enter sets it (threadpoolctl), the last to leave
    restores the previous limits, and the ones in between cost a counter
    (a design inside a pipeline that already holds it, a Dask worker thread
    beside another: the limit is per process, not per thread)."""

    def __init__(self):
        import threading

        self._lock, self._depth, self._limit = threading.Lock(), 0, None

    def __enter__(self):
        with self._lock:
            if self._depth == 0:
                self._limit = _blas_controller().limit(limits=1, user_api="blas")
            self._depth += 1
        return self

    def __exit__(self, *exc):
        with self._lock:
            self._depth -= 1
            if self._depth == 0:
                self._limit.restore_original_limits()
                self._limit = None
        return False


@functools.cache
def _one_thread() -> _OneThread:
    return _OneThread()


def single_blas_thread(n: int | None = None):
    """A context in which every BLAS loaded in the process runs on one thread.

    numpy, scipy and slycot each ship their own OpenBLAS, with its own pool
    of threads; a pool spins for a while after each call, so a design that
    alternates between the libraries (a SLICOT solve, numpy products, a
    scipy Schur form) has the pools competing for the same cores.  For the
    dense problems of observer design (n up to a few hundred) one thread per
    call is faster than that competition: at n = 100 the Kalman solve with its
    Newton step and report took 0.14 s with the default two threads per pool
    and 0.034 s with one, on a 2-core machine (scipy's own solve also gains:
    5.6 s against 6.2 s at n = 400); a whole Luenberger design with its
    existence checks (``symfdi.design``) took 0.76 s against 0.18 s.  The
    previous limits are restored when the outermost such context exits
    (nested ones cost nothing more).  With the problem order ``n`` below
    ``SINGLE_THREAD_MIN_N`` nothing is changed; without ``n`` the limit is
    always set (pole placement, whose sweeps are all small operations).
    """
    if (n is not None and n < SINGLE_THREAD_MIN_N) or _blas_controller() is None:
        return contextlib.nullcontext()
    return _one_thread()
