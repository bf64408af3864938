"""Observability, detectability, controllability and the conditions built on them.

Notation: ``(A, C)`` a state matrix and an output matrix, ``(A, B)`` a state
matrix and an input matrix (for the Kalman filter ``B = G Q^½``, the noise
input); ``discrete`` selects the stability region (|z| < 1 instead of
Re < 0).

Tests
-----
*PBH (Popov–Belevitch–Hautus)*: an eigenvalue ``lambda`` of A is unobservable
iff ``rank [A − lambda I; C] < n``.  The test runs at every computed
eigenvalue (refined by Rayleigh quotients of the pencil's singular vector)
and, for clusters of nearly equal eigenvalues (a defective eigenvalue comes
out of QR scattered by about eps^(1/k) for a Jordan block of size k), also
at the cluster mean, which is accurate to O(eps).  Rank is decided with
n × :func:`symfdi._numerics.rank_tol` of the pencil, scaled by ‖[A; C]‖₂: a
mode is unobservable when the smallest singular value of the pencil is below
``n · (n + p) · eps · ‖[A; C]‖₂`` (the factor n covers the backward error of
the computed eigenvalue).

Above ``SCREEN_MIN_N`` states (at every n in the conditions that report
only the decision: detectable, controllable, stabilizable, no uncontrollable
boundary mode) the n SVDs of the test (O(n⁴) in all) are screened first:
one eigendecomposition gives a certified lower bound on σ_min at every
eigenvalue (:func:`eigenvector_bounds`), and an eigenvalue whose bound
exceeds ``SCREEN_FACTOR`` times the tolerance is observable without its SVD.
Only close, defective or weakly observable eigenvalues are tested, so the
decision is the SVD test's and a well-separated spectrum costs O(n³)
(detectability at n = 400: 0.29 s, against 15 s with one SVD per mode).
When C has full column rank (p ≥ n, e.g. the Kalman noise input
``G Q^½ = I`` in the dual test) σ_n(C) bounds every pencil from below and
no SVD of a pencil is needed.

*Decomposition*: :func:`observable_decomposition` gives an orthogonal Q
(up to the diagonal balancing D below, ``Q = D Q̃``; D = I for well-scaled
data) with

    Q⁻¹ A Q = [[A_o, 0], [A_uo, A_u]],   C Q = [C_o, 0],

(A_o, C_o) observable, eig(A_u) the unobservable (fixed) modes; either
from the PBH modes and a reordered real Schur form, or from the orthogonal
controllability staircase of the dual pair (Aᵀ, Cᵀ) ([VanDooren1981]; the
algorithm of SLICOT TB01UD / MATLAB ``obsvf``).

A mode counts as stable only when it is inside the stability region by more
than ``100 · n · eps · max(1, ‖A‖₂)`` (a computed eigenvalue of an exact
integrator can come out as −1e-17); modes on the boundary within that margin
count as on the boundary.  ``A`` there is the balanced matrix below.

*Scaling*: every decision is made on the pair ``(D⁻¹ A D, S C D)``
(:func:`balance_pair`), with D and S diagonal matrices of powers of two
(exact in floating point).  Observability, the eigenvalues and the
unobservable subspace (mapped by D) are invariant under this change of state
and output coordinates, but the normwise tolerances above are not: with
``A = [[0, 1e150], [−1e-150, −3]]`` the tolerance ``eps · ‖A‖₂ ≈ 2e134``
would swamp the eigenvalues −2.618 and −0.382 themselves, and with
``C = [1e150, 0]`` every σ_min of the pencil (at most about ‖A‖) would fall
below a tolerance taken from ‖C‖.  D balances A, then the compound matrix
``[[A, 0], [C, 0]]``, by the Parlett–Reinsch iteration (LAPACK ``dgebal``,
no permutation; [Parlett1969]), which minimises the norm over
diagonal similarities and so makes the tolerance as small as the data allow
(the error of a computed eigenvalue is about eps · ‖D⁻¹ A D‖ times its
condition number: [Wilkinson1965], balancing is what ``eig`` does itself);
S scales each row of C to ‖D⁻¹ A D‖₂ (the PBH rank of ``[A − λ I; C]`` does
not depend on the row scale of C, its tolerance does).  Either is applied
only when it changes the norm it fixes by more than ``SCALE_GAIN`` = 2^10:
below that the tolerances move by less than three digits, which no decision
on well-scaled data depends on, and such data are tested exactly as given.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
import scipy.linalg as sla

from symfdi._format import fmt_complex, fmt_list  # re-exported: the one formatter
from symfdi._numerics import EPS, norm2, rank, rank_tol, real_schur
from symfdi.analysis.conditions import Condition

__all__ = [
    "PBHResult",
    "Scaling",
    "SCALE_GAIN",
    "balance_pair",
    "pbh",
    "unobservable_modes",
    "uncontrollable_modes",
    "ObservableDecomposition",
    "observable_decomposition",
    "controllable_staircase",
    "is_stable",
    "on_boundary",
    "stability_margin",
    "observable",
    "detectable",
    "controllable",
    "stabilizable",
    "no_uncontrollable_boundary_modes",
    "rank_condition",
    "positive_definite",
    "positive_semidefinite",
    "fmt_complex",
    "fmt_list",
]


# ---------------------------------------------------------------------------
# stability region with a margin
def stability_margin(A: np.ndarray) -> float:
    """The margin by which a computed eigenvalue must clear the stability
    boundary to count as stable: ``100 · n · eps · max(1, ‖A‖₂)``."""
    A = np.asarray(A)
    if A.size == 0:
        return 0.0
    return 100.0 * A.shape[0] * EPS * max(1.0, norm2(A))


def is_stable(z, discrete: bool, margin: float = 0.0) -> np.ndarray:
    """Element-wise: inside the stability region by more than ``margin``."""
    z = np.asarray(z, dtype=complex)
    return np.abs(z) < 1.0 - margin if discrete else z.real < -margin


def on_boundary(z, discrete: bool, margin: float = 0.0) -> np.ndarray:
    """Element-wise: on the imaginary axis / the unit circle within ``margin``."""
    z = np.asarray(z, dtype=complex)
    return np.abs(np.abs(z) - 1.0) <= margin if discrete else np.abs(z.real) <= margin


#: A scaling (balancing of A, of [[A, 0], [C, 0]], or of a row of C) is
#: applied only when it changes the norm it fixes by more than this factor.
SCALE_GAIN = 2.0 ** 10


class Scaling(NamedTuple):
    """The balanced pair of :func:`balance_pair`: ``A = D⁻¹ A₀ D`` and
    ``C = S C₀ D`` with ``D = diag(d)``, ``S = diag(s)`` (powers of two)."""

    d: np.ndarray
    s: np.ndarray
    A: np.ndarray
    C: np.ndarray

    @property
    def identity(self) -> bool:
        return bool(np.all(self.d == 1.0) and np.all(self.s == 1.0))

    @property
    def spread(self) -> float:
        """Ratio of the largest to the smallest of the factors ``d`` and
        ``1/s`` (how far apart the scales of the states and outputs were)."""
        f = np.concatenate([self.d, 1.0 / self.s])
        return float(np.max(f) / np.min(f)) if f.size else 1.0


def _pow2(x):
    return np.exp2(np.round(np.log2(x)))


#: Margin on the certificates that a scaling cannot gain ``SCALE_GAIN``
#: (:func:`_balancing`, :func:`_row_scale`): covers the rounding of the norms.
_CERT_MARGIN = 1e-9


def _similarity_floor(M: np.ndarray) -> float:
    """A lower bound on ‖D⁻¹ M D‖₁ over every positive diagonal D:
    ``max_ij sqrt(|m_ij| |m_ji|)`` (the product of the entries (i, j) and
    (j, i), the diagonal included, is unchanged by the similarity, so one of
    them keeps at least its square root; no entry exceeds the norm)."""
    R = np.sqrt(np.abs(M))
    return float(np.max(R * R.T))


def _cannot_gain(M: np.ndarray, floor: float, norm1: float | None = None) -> bool:
    """No diagonal similarity lowers ‖M‖₁ (``norm1`` when given) by more than
    ``SCALE_GAIN``: ‖M‖₁ is within that factor of :func:`_similarity_floor`."""
    if norm1 is None:
        norm1 = float(np.abs(M).sum(0).max())
    return floor > 1e-290 and norm1 <= SCALE_GAIN * floor * (1.0 - _CERT_MARGIN)


def _balancing(M: np.ndarray) -> np.ndarray:
    """Diagonal d (powers of two) of the Parlett–Reinsch balancing of M
    (``dgebal``, scaling only), or ones when it lowers ‖M‖₁ by at most
    ``SCALE_GAIN``.  ``dgebal`` is skipped when :func:`_similarity_floor`
    shows that no diagonal similarity can lower ‖M‖₁ by more (the same
    answer, ones, without the iteration)."""
    if M.shape[0] < 2 or not np.all(np.isfinite(M)):
        return np.ones(M.shape[0])
    if _cannot_gain(M, _similarity_floor(M)):
        return np.ones(M.shape[0])
    with np.errstate(invalid="ignore"):   # scipy casts the (unused) scale factors to int
        Mb, (d, _) = sla.matrix_balance(M, permute=False, separate=True)
    if np.abs(Mb).sum(0).max() * SCALE_GAIN < np.abs(M).sum(0).max():
        return np.asarray(d, dtype=float)
    return np.ones(M.shape[0])


def _row_scale(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Row factors s (powers of two) bringing each row of C to ‖A‖₂ where it
    is off by more than ``SCALE_GAIN`` (ones for A = 0: nothing to compare).
    ‖A‖₂ (an SVD) is computed only when the bounds ``‖A‖_F / sqrt(rank) ≤
    ‖A‖₂ ≤ ‖A‖_F`` leave a row's decision open."""
    s = np.ones(C.shape[0])
    r = np.linalg.norm(C, axis=1) if C.size else np.zeros(C.shape[0])
    F = float(np.linalg.norm(A))
    lo, hi = F / np.sqrt(max(1, min(A.shape))), F
    if np.all((r == 0) | ((r <= SCALE_GAIN * lo * (1.0 - _CERT_MARGIN))
                          & (r * SCALE_GAIN >= hi * (1.0 + _CERT_MARGIN)))):
        return s
    nA = norm2(A)
    off = (r > 0) & ((r > SCALE_GAIN * nA) | (r * SCALE_GAIN < nA)) & (nA > 0)
    s[off] = _pow2(nA / r[off])
    return s


def balance_pair(A, C) -> Scaling:
    """``(D⁻¹ A D, S C D)`` with D, S diagonal powers of two (module
    docstring, *Scaling*): A balanced, the rows of C brought to ‖D⁻¹ A D‖₂,
    then ``[[A, 0], [C, 0]]`` balanced (so that a state seen by C only
    weakly is scaled up as well) and the rows of C brought to ‖A‖₂ again.
    Each step only when it gains more than ``SCALE_GAIN``; data that need
    none come back unchanged (``identity``)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    C = _rows(C, n)
    p = C.shape[0]
    if n and p and np.all(np.isfinite(A)) and np.all(np.isfinite(C)):
        # the usual case first: no step can gain (the floor of [[A, 0], [C, 0]] is A's)
        floor, absA = _similarity_floor(A), np.abs(A).sum(0)
        if (_cannot_gain(A, floor, float(absA.max())) and not np.any(_row_scale(A, C) != 1.0)
                and _cannot_gain(A, floor, float((absA + np.abs(C).sum(0)).max()))):
            return Scaling(np.ones(n), np.ones(p), A.copy(), C.copy())
    d = _balancing(A) if n else np.ones(0)
    s = np.ones(p)
    if p and n:
        s = _row_scale(A / d[:, None] * d, C * d)
        M = np.zeros((n + p, n + p))
        M[:n, :n] = A / d[:, None] * d
        M[n:, :n] = s[:, None] * C * d
        e = _balancing(M)
        if np.any(e != 1.0) or np.any(s != 1.0):   # else the same rows as above: ones
            d, s = d * e[:n], s / e[n:]
            s = s * _row_scale(A / d[:, None] * d, s[:, None] * C * d)
    At = A / d[:, None] * d
    Ct = s[:, None] * C * d if C.size else C.copy()
    return Scaling(d, s, At, Ct)


def _rows(C, n: int) -> np.ndarray:
    """C as a 2-D array with n columns (a flat C is one row)."""
    C = np.asarray(C, dtype=float)
    if C.ndim == 2:
        return C
    return C.reshape(-1, n) if n else C.reshape(0, 0)


def _region(discrete: bool) -> str:
    return "|z| < 1" if discrete else "Re < 0"


def _boundary(discrete: bool) -> str:
    return "on the unit circle" if discrete else "on the imaginary axis"


# ---------------------------------------------------------------------------
# PBH test
class PBHResult(NamedTuple):
    """Outcome of :func:`pbh` on ``(A, C)``.

    ``eigenvalues``: the eigenvalues of A (with multiplicity); ``sigma_min``:
    per eigenvalue, the smallest singular value of ``[A − lambda I; C]``
    (the smaller of the test at the value and at its cluster mean);
    ``unobservable``: boolean mask; ``tol``: the rank tolerance;
    ``test_points``: where the decisive test was made (the eigenvalue itself
    or its cluster mean); ``lower_bound``: where ``sigma_min`` is a certified
    lower bound (:func:`eigenvector_bounds`, above ``SCREEN_FACTOR · tol``)
    rather than a computed singular value; ``scaling``: the balanced pair
    the test was made on (:func:`balance_pair`): ``sigma_min`` and ``tol``
    are those of its pencil.
    """

    eigenvalues: np.ndarray
    sigma_min: np.ndarray
    unobservable: np.ndarray
    tol: float
    test_points: np.ndarray
    lower_bound: np.ndarray | None = None
    scaling: "Scaling | None" = None

    @property
    def norm_A(self) -> float:
        """‖A‖₂ of the matrix tested (the balanced one)."""
        return norm2(self.scaling.A) if self.scaling is not None else 0.0

    @property
    def screened(self) -> int:
        """How many eigenvalues were certified observable by the bound alone."""
        return 0 if self.lower_bound is None else int(np.sum(self.lower_bound))

    @property
    def modes(self) -> np.ndarray:
        """The unobservable eigenvalues (with multiplicity as computed)."""
        return self.test_points[self.unobservable]


def _clusters(w: np.ndarray, scale: float) -> list[np.ndarray]:
    """Index groups of eigenvalues within ``eps^(1/6) · scale`` of each other
    (transitively): the scatter of a computed defective eigenvalue with a
    Jordan block of size up to 6."""
    n = w.size
    rad = EPS ** (1.0 / 6.0) * max(1.0, scale)
    parent = list(range(n))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    close = np.abs(w[:, None] - w[None, :]) <= rad
    pairs = np.nonzero(np.triu(close, 1))
    if not pairs[0].size:
        return [np.array([i]) for i in range(n)]
    for i, j in zip(*pairs):
        parent[find(int(i))] = find(int(j))
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(find(i), []).append(i)
    return [np.array(g) for g in groups.values()]


#: Orders above which :func:`pbh` screens the eigenvalues with certified lower
#: bounds before running the SVD test (below it every test is an SVD: cheap).
SCREEN_MIN_N = 40
#: A mode is certified observable without an SVD when its lower bound exceeds
#: the rank tolerance by this factor.
SCREEN_FACTOR = 1e3


def eigenvector_bounds(A: np.ndarray, C: np.ndarray):
    """Eigenvalues μ_j of A, lower bounds β_j ≤ σ_min([A − μ_j I; C]), and a
    function giving lower bounds at any other points.

    From one eigendecomposition ``A V = V diag(μ) + E`` (unit columns,
    ``E`` the computed residual): for a unit w = V y with s = ‖y_{−j}‖,
    ‖(A − μ_j I) w‖ ≥ a s − e with a = σ_min(V) g_j (g_j the distance to the
    nearest other eigenvalue) and e = ‖E‖ / σ_min(V), and
    ‖C w‖ ≥ b − c s with b = ‖C v_j‖, c = ‖V‖ b + ‖C V‖ (|y_j| ≥ 1 − ‖V‖ s
    and ‖C V_{−j} y_{−j}‖ ≤ ‖C V‖ s); the larger of the
    two lower bounds is smallest at their crossing, so
    β_j = (a b − c e) / (a + c).  The bound is weak (or negative) for close
    or defective eigenvalues and ill-conditioned V; it only ever lets a
    test be skipped, never decides that a mode is unobservable.  O(n³).

    At a point λ that is not an eigenvalue (a cluster mean), ``away(λ)``
    bounds σ_min([A − λ I; C]) ≥ σ_min(A − λ I) ≥ (σ_min(V) d(λ) − ‖E‖) / ‖V‖
    with d(λ) the distance to the nearest μ_k (A − λ I = (V (Λ − λ I) + E) V⁻¹;
    a Bauer–Fike argument), and by β_j − |λ − μ_j| (σ_min is 1-Lipschitz in λ).
    """
    n = A.shape[0]
    mu, V = np.linalg.eig(A)
    sv = np.linalg.svd(V, compute_uv=False)
    nV, sV = float(sv[0]), float(sv[-1])
    if not sV > 0.0 or n < 2:
        return mu, np.full(n, -np.inf), lambda lam: np.full(np.shape(lam), -np.inf)
    E = A @ V - V * mu
    # the rounding of E itself: |fl(A V − V Λ) − (A V − V Λ)| ≤ γ_n (|A||V| + |V||Λ|)
    slack = 2.0 * n * EPS * np.sqrt(n) * (np.linalg.norm(A) + float(np.max(np.abs(mu))))
    nE = float(np.linalg.norm(E)) + slack
    e = nE / sV
    D = np.abs(mu[:, None] - mu[None, :])
    np.fill_diagonal(D, np.inf)
    a = sV * D.min(axis=1)
    CV = C @ V
    b = np.linalg.norm(CV, axis=0) if C.size else np.zeros(n)
    nCV = float(np.linalg.svd(CV, compute_uv=False)[0]) if C.size else 0.0
    c = nV * b + nCV
    with np.errstate(invalid="ignore", divide="ignore"):
        beta = (a * b - c * e) / (a + c)
    beta = np.where(np.isfinite(beta), beta, -np.inf)

    def away(lam):
        dist = np.abs(np.atleast_1d(lam)[:, None] - mu[None, :])
        return np.maximum((sV * dist.min(axis=1) - nE) / nV, np.max(beta[None, :] - dist, axis=1))

    return mu, beta, away


def _pbh(A, C, tol, screen=None):
    """:func:`pbh` on the balanced pair; also the real Schur form (T, Z) of
    the balanced A when it was computed."""
    sc = balance_pair(A, C)
    res, T, Z = _pbh_tested(sc.A, sc.C, tol, screen)
    return res._replace(scaling=sc), T, Z


def _pbh_tested(A, C, tol, screen=None):
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    screen = n > SCREEN_MIN_N if screen is None else bool(screen)
    C = _rows(C, n)
    if n == 0:
        e = np.zeros(0, dtype=complex)
        return (PBHResult(e, np.zeros(0), np.zeros(0, dtype=bool), 0.0, e,
                          np.zeros(0, dtype=bool)), None, None)
    AC = np.vstack([A, C])
    scale = norm2(AC)
    m = n + C.shape[0]

    def tol_hi(lam):
        # an upper bound on the tolerance at lambda (‖[A − lambda I; C]‖₂ ≤ scale + |lambda|)
        return tol if tol is not None else n * m * EPS * (scale + np.abs(lam))

    if screen and C.shape[0] >= n:
        # C of full column rank: σ_min([A − lambda I; C]) ≥ σ_n(C) at every lambda
        s_C = float(np.linalg.svd(C, compute_uv=False)[n - 1])
        t_hi = float(tol_hi(np.max(np.abs(A).sum(1))))   # the row-sum norm bounds every |lambda|
        if s_C > SCREEN_FACTOR * t_hi:
            w = _sorted(np.linalg.eigvals(A))
            return (PBHResult(w, np.full(n, s_C), np.zeros(n, dtype=bool), t_hi, w,
                              np.ones(n, dtype=bool)), None, None)
    norm_A = norm2(A)

    def certified(w, lower, clusters):
        """Per cluster: the bound clears the tolerance at every member and at
        the cluster mean (where the SVD test would also be made)."""
        ok = lower > SCREEN_FACTOR * tol_hi(w)
        for g in clusters:
            if g.size > 1:
                fine = bool(np.all(ok[g]))
                if fine:
                    mean = np.mean(w[g])
                    fine = bool(away(mean)[0] > SCREEN_FACTOR * tol_hi(mean))
                ok[g] = fine
        return ok

    if screen:
        mu, beta, away = eigenvector_bounds(A, C)
        if np.all(certified(mu, beta, _clusters(mu, norm_A))):   # no Schur form needed
            order = np.lexsort((mu.imag, mu.real))
            mu, beta = mu[order], beta[order]
            return (PBHResult(mu, beta, np.zeros(n, dtype=bool), float(np.max(tol_hi(mu))), mu,
                              np.ones(n, dtype=bool)), None, None)
    T, Z, w = real_schur(A)
    eye = np.eye(n)
    Cc = C.astype(complex)

    rad = EPS ** (1.0 / 6.0) * max(1.0, norm_A)

    def tol_at(sigma_max):
        # n · rank_tol([A − lambda I; C], scale=‖[A; C]‖) from the pencil's largest singular value
        return tol if tol is not None else n * m * EPS * max(sigma_max, scale)

    def test(lam):
        """Smallest singular value of [A − lambda I; C] near ``lam``: the
        test at the computed eigenvalue, refined by up to two Rayleigh
        quotients lambda ← vᴴ A v of the right singular vector (a computed
        eigenvalue that is ill-conditioned can be off by more than the
        tolerance; at an unobservable mode v is its eigenvector).  The
        refinement stays within ``rad`` of the eigenvalue and σ_min is
        1-Lipschitz in lambda, so it is skipped when σ_min exceeds
        ``rad + 2 t``: it could not change the decision."""
        M = np.vstack([A - lam * eye, Cc]) if lam.imag else np.vstack([A - lam.real * eye, C])
        sv = np.linalg.svd(M, compute_uv=False)
        t = tol_at(float(sv[0]))
        best = (float(sv[-1]), t, lam)
        if sv[-1] <= t or sv[-1] > rad + 2.0 * t:
            return best
        lam0 = lam
        for _ in range(3):
            M = np.vstack([A - lam * eye, Cc])
            _, sv, Vh = np.linalg.svd(M, full_matrices=False)
            t = tol_at(float(sv[0]))
            if sv[-1] * best[1] < best[0] * t:    # sv/t smaller, without dividing by t = 0
                best = (float(sv[-1]), t, lam)
            if sv[-1] <= t:
                break
            v = Vh[-1].conj()
            lam2 = complex(np.vdot(v, A @ v))
            if abs(lam2 - lam0) > rad:
                break
            lam = lam2
        return best

    # certified lower bounds at the Schur form's eigenvalues
    lower = away(w) if screen else np.full(n, -np.inf)

    smin = np.empty(n)
    points = w.copy()
    bad = np.zeros(n, dtype=bool)
    bound = np.zeros(n, dtype=bool)
    tol_used = 0.0
    cache: dict[complex, tuple[float, float, complex]] = {}

    def cached(lam):
        # a real matrix has the same PBH singular values at lambda and conj(lambda)
        key = complex(lam.real, abs(lam.imag))
        if key not in cache:
            cache[key] = test(key)
        sv, t, at = cache[key]
        return sv, t, (at if lam.imag >= 0 else np.conj(at))

    clusters = _clusters(w, norm_A)
    sure = certified(w, lower, clusters) if screen else np.zeros(n, dtype=bool)
    for g in clusters:
        mean = complex(np.mean(w[g]))
        if abs(mean.imag) <= EPS * max(1.0, abs(mean)):
            mean = complex(mean.real, 0.0)
        if sure[g[0]]:
            smin[g], bound[g] = lower[g], True
            tol_used = max(tol_used, float(np.max(tol_hi(w[g]))))
            continue
        s_mean, t_mean, at_mean = cached(mean) if g.size > 1 else (np.inf, 1.0, mean)
        for i in g:
            s_i, t_i, at_i = cached(w[i])
            tol_used = max(tol_used, t_i)
            if s_mean * t_i < s_i * t_mean:      # s/t smaller, without dividing by t = 0
                smin[i], bad[i] = s_mean, s_mean <= t_mean
                points[i] = at_mean if bad[i] else w[i]
            else:
                smin[i], bad[i] = s_i, s_i <= t_i
                points[i] = at_i if bad[i] else w[i]
    return (PBHResult(w, smin, bad, tol if tol is not None else tol_used, points, bound),
            T, Z)


def pbh(A, C, *, tol: float | None = None, screen: bool | None = None) -> PBHResult:
    """PBH observability test of ``(A, C)`` at every eigenvalue of A.

    Parameters
    ----------
    A : (n, n) array
    C : (p, n) array
    tol : float, optional
        Rank tolerance for the pencil; default
        ``n · rank_tol([A − lambda I; C], scale=‖[A; C]‖₂)``: the computed
        eigenvalue carries a backward error of about ``n · eps · ‖A‖``
        (LAPACK's bound for the QR algorithm), so at an exactly unobservable
        mode the pencil's smallest singular value is of that size.
    screen : bool, optional
        Certify eigenvalues by :func:`eigenvector_bounds` (and a C of full
        column rank by σ_n(C)) before any SVD.  Default: above
        ``SCREEN_MIN_N`` states.  The decision is the same either way;
        only ``sigma_min`` differs, a lower bound where ``lower_bound`` is
        set.  The conditions that report only the decision (detectable,
        controllable, stabilizable, no uncontrollable boundary mode) screen
        at every n; :func:`observable`, which prints σ_min, keeps exact
        values for small systems.

    Notes
    -----
    [Hautus1969]: lambda is an unobservable mode iff
    ``rank [A − lambda I; C] < n``.  The test is made on the balanced pair
    ``(D⁻¹ A D, S C D)`` (:func:`balance_pair`, module docstring), which has
    the same unobservable modes; ``tol`` is compared with the σ_min of its
    pencil.  The eigenvalues are those of the real Schur form of the
    balanced A (the order of its diagonal).
    """
    return _pbh(A, C, tol, screen)[0]


def unobservable_modes(A, C, *, tol: float | None = None) -> np.ndarray:
    """Eigenvalues of A that fail the PBH observability test of ``(A, C)``."""
    return pbh(A, C, tol=tol).modes


def uncontrollable_modes(A, B, *, tol: float | None = None) -> np.ndarray:
    """Eigenvalues of A that fail the PBH controllability test of ``(A, B)``
    (the unobservable modes of the dual ``(Aᵀ, Bᵀ)``)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    return pbh(A.T, B.T, tol=tol).modes


# ---------------------------------------------------------------------------
# staircase decomposition
def controllable_staircase(A, B, *, tol: float | None = None):
    """Orthogonal controllability staircase of ``(A, B)``.

    Returns ``(Z, n_c, At, Bt)`` with ``At = Zᵀ A Z = [[A_c, *], [0, A_uc]]``,
    ``Bt = Zᵀ B = [B_c; 0]``, ``(A_c, B_c)`` controllable of order ``n_c``.
    Each step compresses the current input block by an SVD and moves the
    rank-deficient part down ([VanDooren1981]).  Rank is decided against
    ``n · rank_tol([A, B])`` unless ``tol`` is given: rounding accumulates
    over up to n steps (SLICOT TB01UD's default is of the same N·N·EPS
    order).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    if tol is None:
        AB = np.hstack([A, B])
        tol = n * rank_tol(AB, scale=float(np.linalg.norm(AB))) if n else 0.0
    Z = np.eye(n)
    At, Bt = A.copy(), B.copy()
    k = 0
    cur = Bt
    while k < n and cur.size:
        U, s, _ = np.linalg.svd(cur)
        r = int(np.sum(s > tol))
        if r == 0:
            break
        T = np.eye(n)
        T[k:, k:] = U
        At = T.T @ At @ T
        Bt = T.T @ Bt
        Z = Z @ T
        cur = At[k + r:, k:k + r]
        k += r
    # the staircase structure exactly: what the rank decisions declared zero
    At[k:, :k] = 0.0
    Bt[k:] = 0.0
    return Z, k, At, Bt


class ObservableDecomposition(NamedTuple):
    """Orthogonal observable/unobservable decomposition of ``(A, C)``.

    With ``x = Q [x_o; x_u]``: ``Q⁻¹ A Q = [[A_o, 0], [A_uo, A_u]]`` and
    ``C Q = [C_o, 0]``; Q is orthogonal (Q⁻¹ = Qᵀ) unless the pair had to be
    balanced (:func:`observable_decomposition`).  ``Q_o = Q[:, :n_o]`` spans the observable part, the
    last ``n - n_o`` columns the unobservable subspace (A-invariant, in
    ker C); ``fixed_modes = eig(A_u)``, the modes no output injection moves.
    """

    Q: np.ndarray
    n_o: int
    A_o: np.ndarray
    C_o: np.ndarray
    A_u: np.ndarray
    A_uo: np.ndarray
    fixed_modes: np.ndarray

    @property
    def Q_o(self) -> np.ndarray:
        return self.Q[:, :self.n_o]


def observable_decomposition(A, C, *, tol: float | None = None,
                             method: str = "auto") -> ObservableDecomposition:
    """The observable subsystem and the fixed (unobservable) modes of ``(A, C)``.

    Parameters
    ----------
    method : {"auto", "schur", "staircase"}
        ``"staircase"``: the controllability staircase of the dual
        ``(Aᵀ, Cᵀ)`` (:func:`controllable_staircase`; ``tol`` its rank
        tolerance).  ``"schur"``: the modes that fail the PBH test
        (:func:`pbh`, ``tol`` its tolerance) are moved to the leading block
        of the real Schur form of A (LAPACK ``dtrsen``); their Schur vectors
        span an A-invariant subspace, accepted as the unobservable subspace
        when ``‖C Z_1‖₂ ≤ sqrt(eps) · ‖[A; C]‖₂``.  ``"auto"`` (default) tries
        ``"schur"`` and falls back to the staircase when that check fails
        (an eigenvalue that is only partly unobservable, e.g. a Jordan block
        seen by C through its top).  The Schur route is the more robust one
        for weakly observable systems, where the staircase's last blocks are
        dominated by rounding; it also agrees with the PBH conditions by
        construction.

    Both routes run on the balanced pair ``(D⁻¹ A D, S C D)`` of
    :func:`balance_pair` (module docstring, *Scaling*), so ``tol`` refers to
    its norm, and the result is mapped back: ``Q = D Q̃`` with Q̃ orthogonal,
    ``Q⁻¹ A Q = [[A_o, 0], [A_uo, A_u]]``, ``C Q = [C_o, 0]``.  For data that
    need no balancing (D = I, the usual case) Q is orthogonal; otherwise
    ``Q_o`` still spans a complement of the unobservable subspace, and an
    output injection ``L = Q_o L_o`` gives ``eig(A − L C) = eig(A_o − L_o C_o)
    ∪ fixed_modes``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    C = _rows(C, n)
    if method not in ("auto", "schur", "staircase"):
        raise ValueError(f"method must be 'auto', 'schur' or 'staircase', got {method!r}")
    sc = balance_pair(A, C)
    dec = _decompose(sc.A, sc.C, tol, method)
    if sc.identity:
        return dec
    return dec._replace(Q=sc.d[:, None] * dec.Q, C_o=dec.C_o / sc.s[:, None])


def _decompose(A, C, tol, method) -> ObservableDecomposition:
    """:func:`observable_decomposition` of an already balanced pair."""
    n = A.shape[0]
    if method != "staircase" and n:
        res, T, Z = _pbh_tested(A, C, tol)
        mask = res.unobservable.copy()
        if not mask.any():
            return ObservableDecomposition(np.eye(n), n, A.copy(), C.copy(), np.zeros((0, 0)),
                                           np.zeros((0, n)), np.zeros(0, dtype=complex))
        # both members of a conjugate pair
        for i in range(n - 1):
            if T[i + 1, i] != 0.0:
                mask[i] = mask[i + 1] = mask[i] or mask[i + 1]
        Ts, Zs, _, _, m, _, _, info = sla.lapack.dtrsen(mask.astype(np.int32), T, Z, job="N")
        ok = info == 0 and m == int(mask.sum())
        if ok:
            Z1, Z2 = Zs[:, :m], Zs[:, m:]
            ok = np.linalg.norm(C @ Z1, 2) <= np.sqrt(EPS) * np.linalg.norm(np.vstack([A, C]), 2)
        if ok:
            Q = np.hstack([Z2, Z1])
            A_o, A_uo, A_u = Ts[m:, m:], Ts[:m, m:], Ts[:m, :m]
            fixed = np.linalg.eigvals(A_u)
            return ObservableDecomposition(Q, n - m, A_o, C @ Z2, A_u, A_uo, _sorted(fixed))
        if method == "schur":
            raise ValueError("the PBH-unobservable modes do not span an invariant subspace "
                             "in ker C; use method='staircase'")
        tol = None
    st_tol = tol
    Z, n_o, At, Bt = controllable_staircase(A.T, C.T, tol=st_tol)
    Aq = At.T          # = Zᵀ A Z = [[A_o, 0], [A_uo, A_u]]
    Cq = Bt.T          # = C Z   = [C_o, 0]
    A_o, A_u = Aq[:n_o, :n_o], Aq[n_o:, n_o:]
    A_uo = Aq[n_o:, :n_o]
    fixed = np.linalg.eigvals(A_u) if A_u.size else np.zeros(0, dtype=complex)
    return ObservableDecomposition(Z, n_o, A_o, Cq[:, :n_o], A_u, A_uo, _sorted(fixed))


def _sorted(z) -> np.ndarray:
    z = np.asarray(z, dtype=complex)
    return np.array(sorted(z, key=lambda w: (w.real, w.imag)), dtype=complex)


# ---------------------------------------------------------------------------
# conditions
def _pair(names: Sequence[str]) -> str:
    return f"({names[0]}, {names[1]})"


def _balanced_note(res: PBHResult, names: Sequence[str]) -> str:
    """What the detail adds when the test ran on a rescaled pair."""
    sc = res.scaling
    if sc is None or sc.identity:
        return ""
    return (f"; {_pair(names)} as given is badly scaled (scale factors spanning {sc.spread:.2g}): "
            f"tested on the balanced pair D^-1 {names[0]} D, S {names[1]} D (D, S diagonal), "
            f"which has the same modes")


def observable(A, C, *, names: Sequence[str] = ("A", "C"), name: str | None = None,
               tol: float | None = None) -> Condition:
    """Condition ``(A, C) observable`` by the PBH test at every eigenvalue.

    ``data``: ``unobservable_modes``, ``sigma_min`` (smallest PBH singular
    value over all eigenvalues), ``tol``.
    """
    res = pbh(A, C, tol=tol)
    nm = name or f"{_pair(names)} observable"
    n = res.eigenvalues.size
    modes = res.modes
    smin = float(np.min(res.sigma_min)) if n else np.inf
    if modes.size == 0 and res.screened:
        detail = (f"all {n} modes observable (PBH: min over eigenvalues of "
                  f"sigma_min[{names[0]} - lambda I; {names[1]}] >= {smin:.3g} > tol "
                  f"{res.tol:.2g}; {res.screened} of {n} by a certified lower bound)")
    elif modes.size == 0:
        detail = (f"all {n} modes observable (PBH: min over eigenvalues of "
                  f"sigma_min[{names[0]} - lambda I; {names[1]}] = {smin:.3g} > tol {res.tol:.2g})")
    else:
        detail = (f"unobservable mode(s) {fmt_list(_sorted(modes))} "
                  f"(PBH: rank[{names[0]} - lambda I; {names[1]}] < {n})")
    detail += _balanced_note(res, names)
    return Condition(nm, modes.size == 0, detail,
                     {"unobservable_modes": _sorted(modes), "sigma_min": smin, "tol": res.tol})


def detectable(A, C, discrete: bool = False, *, names: Sequence[str] = ("A", "C"),
               name: str | None = None, tol: float | None = None) -> Condition:
    """Condition ``(A, C) detectable``: every unobservable mode (PBH) stable.

    ``data``: ``unobservable_modes``, ``unstable_modes`` (the offending ones),
    ``sigma_min``, ``tol``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    res = pbh(A, C, tol=tol, screen=True)
    nm = name or f"{_pair(names)} detectable"
    modes = _sorted(res.modes)
    bad = (modes[~is_stable(modes, discrete, stability_margin(res.scaling.A))]
           if modes.size else modes)
    region = _region(discrete)
    if modes.size == 0:
        detail = f"{_pair(names)} observable: all {res.eigenvalues.size} modes observable"
    elif bad.size == 0:
        detail = (f"unobservable mode(s) {fmt_list(modes)} all stable ({region}); "
                  f"they are fixed")
    else:
        detail = (f"unobservable mode(s) {fmt_list(bad)} not stable ({region} fails)"
                  + (f"; all unobservable: {fmt_list(modes)}" if modes.size > bad.size else ""))
    detail += _balanced_note(res, names)
    smin = float(np.min(res.sigma_min)) if res.sigma_min.size else np.inf
    return Condition(nm, bad.size == 0, detail,
                     {"unobservable_modes": modes, "unstable_modes": bad,
                      "sigma_min": smin, "tol": res.tol})


def controllable(A, B, *, names: Sequence[str] = ("A", "B"), name: str | None = None,
                 tol: float | None = None) -> Condition:
    """Condition ``(A, B) controllable`` (PBH on the dual)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    res = pbh(A.T, B.T, tol=tol, screen=True)
    modes = _sorted(res.modes)
    nm = name or f"{_pair(names)} controllable"
    if modes.size == 0:
        detail = f"all {res.eigenvalues.size} modes controllable"
    else:
        detail = (f"uncontrollable mode(s) {fmt_list(modes)} "
                  f"(PBH: rank[{names[0]} - lambda I, {names[1]}] < {A.shape[0]})")
    return Condition(nm, modes.size == 0, detail, {"uncontrollable_modes": modes,
                                                   "tol": res.tol})


def stabilizable(A, B, discrete: bool = False, *, names: Sequence[str] = ("A", "B"),
                 name: str | None = None, tol: float | None = None) -> Condition:
    """Condition ``(A, B) stabilizable``: every uncontrollable mode stable."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    c = detectable(A.T, B.T, discrete, tol=tol)
    modes, bad = c.data["unobservable_modes"], c.data["unstable_modes"]
    nm = name or f"{_pair(names)} stabilizable"
    region = _region(discrete)
    if modes.size == 0:
        detail = f"all {A.shape[0]} modes controllable"
    elif bad.size == 0:
        detail = f"uncontrollable mode(s) {fmt_list(modes)} all stable ({region})"
    else:
        detail = f"uncontrollable mode(s) {fmt_list(bad)} not stable ({region} fails)"
    return Condition(nm, bad.size == 0, detail,
                     {"uncontrollable_modes": modes, "unstable_modes": bad, "tol": c.data["tol"]})


def no_uncontrollable_boundary_modes(A, B, discrete: bool = False, *,
                                     names: Sequence[str] = ("A", "B"),
                                     name: str | None = None,
                                     tol: float | None = None) -> Condition:
    """Condition: ``(A, B)`` has no uncontrollable mode on the imaginary axis
    (continuous) or the unit circle (discrete).

    With ``B = G Q^½`` this is the condition under which the filter Riccati
    equation has a stabilizing solution once ``(A, C)`` is detectable
    ([Kucera1972]; [Anderson1979] §4.4).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    res = pbh(A.T, B.T, tol=tol, screen=True)
    modes = _sorted(res.modes)
    bad = (modes[on_boundary(modes, discrete, stability_margin(res.scaling.A))]
           if modes.size else modes)
    where = _boundary(discrete)
    nm = name or f"{_pair(names)} has no uncontrollable mode {where}"
    if modes.size == 0:
        detail = f"all {A.shape[0]} modes controllable"
    elif bad.size == 0:
        detail = f"uncontrollable mode(s) {fmt_list(modes)}, none {where}"
    else:
        detail = f"uncontrollable mode(s) {fmt_list(bad)} {where}"
    return Condition(nm, bad.size == 0, detail,
                     {"uncontrollable_modes": modes, "boundary_modes": bad, "tol": res.tol})


def _rank_of(item) -> tuple[str, int]:
    label, M = item[0], item[1]
    scale = item[2] if len(item) > 2 else None
    if isinstance(M, (int, np.integer)):
        return label, int(M)
    return label, rank(np.atleast_2d(np.asarray(M, dtype=float)), scale)


def rank_condition(name: str, left, right) -> Condition:
    """Condition that two ranks are equal, e.g. ``rank(C E_d) = rank(E_d)``.

    ``left`` and ``right`` are ``(label, matrix)`` or ``(label, matrix,
    scale)`` (``scale`` is passed to :func:`symfdi._numerics.rank`: for a
    product such as ``C E_d`` give ``‖C‖ ‖E_d‖`` so that a product that is
    zero up to rounding has rank 0), or ``(label, integer)`` for a fixed
    number.  The detail reads ``rank(C E_d) = 1, rank(E_d) = 2``; ``data``
    holds both ranks under their labels.
    """
    (l1, r1), (l2, r2) = _rank_of(left), _rank_of(right)
    detail = f"{l1} = {r1}, {l2} = {r2}"
    return Condition(name, r1 == r2, detail, {l1: r1, l2: r2})


def _sym_eigs(M) -> np.ndarray:
    M = np.atleast_2d(np.asarray(M, dtype=float))
    return np.linalg.eigvalsh((M + M.T) / 2) if M.size else np.zeros(0)


def _sym_rank_tol(M, w) -> float:
    """:func:`symfdi._numerics.rank_tol` of a symmetric M from its
    eigenvalues w (‖M‖₂ = max |w|), without a second decomposition."""
    return max(np.shape(np.atleast_2d(M))) * EPS * float(np.max(np.abs(w))) if w.size else 0.0


def positive_definite(M, label: str, *, name: str | None = None) -> Condition:
    """Condition ``label > 0``: symmetric with every eigenvalue above
    ``rank_tol(M)`` (so a numerically singular matrix fails)."""
    w = _sym_eigs(M)
    tol = _sym_rank_tol(M, w)
    ok = bool(w.size == 0 or w[0] > tol)
    detail = f"eigenvalues of {label}: {fmt_list(w, 4)}"
    if not ok:
        detail += f"; smallest {w[0]:.3g} is not > 0"
    return Condition(name or f"{label} > 0", ok, detail, {"eigenvalues": w, "tol": tol})


def positive_semidefinite(M, label: str, *, name: str | None = None) -> Condition:
    """Condition ``label ≥ 0``: no eigenvalue below ``-rank_tol(M)``."""
    w = _sym_eigs(M)
    tol = _sym_rank_tol(M, w)
    ok = bool(w.size == 0 or w[0] >= -tol)
    detail = f"eigenvalues of {label}: {fmt_list(w, 4)}"
    if not ok:
        detail += f"; smallest {w[0]:.3g} is negative"
    return Condition(name or f"{label} ≥ 0", ok, detail, {"eigenvalues": w, "tol": tol})
