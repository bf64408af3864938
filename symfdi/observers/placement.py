"""MIMO pole placement with a report of what was achieved.

``place(A, B, poles)`` returns K with eig(A − B K) = poles; observers call it
on the dual pair (Aᵀ, Cᵀ) and take L = Kᵀ ([Thesis] Eqs 4.20–4.21).  The result
records the requested and achieved poles, the relative pole error and the
condition number of the closed-loop eigenvector matrix X, so that a caller
sees how good the gain is, not only the gain.

Names: A (n × n), B (n × m), K (m × n) the gain, Λ the requested poles, X the
closed-loop eigenvector matrix, S_j the admissible eigenvector subspace of
pole λ_j, as in [Kautsky1985] (KNV below).

Method (``method="knv0-yt"``)
-----------------------------
The robust eigenstructure assignment of KNV, with the complex-pair update of
[Tits1996], computed so that one sweep costs O(n³) instead of the
O(n⁴)–O(n⁵) of a textbook implementation:

1. B = U Σ Vᵀ (SVD), r = rank B, U = [U0 U1].  A closed-loop eigenvector
   x_j of λ_j lies in S_j = ker U1ᵀ(A − λ_j I), an r-dimensional subspace
   (KNV Eq 2.9, Step A).  One real Schur form U1ᵀ A U1 = Z T Zᵀ serves every
   pole: in the coordinates Q = [U0, U1 Z] (orthogonal; X is kept in them,
   κ(X) is unchanged) x = (a, b) ∈ S_j ⇔ Â10 a + (T − λ_j I) b = 0 with
   Â10 = Zᵀ U1ᵀ A U0, so S_j = range [I; W_j], (T − λ_j I) W_j = −Â10: one
   triangular solve per pole on the complex triangular form T = Z2 T_c Z2ᴴ
   (``rsf2csf``; O(n² r) per pole instead of a dense LU), then one batched QR.
   A pole whose solve is singular or fails a residual probe (λ_j at or next
   to an eigenvalue of U1ᵀ A U1) gets its basis from the SVD of
   [Â10, T − λ_j I] instead.  (Where λ_j is not an eigenvalue of A,
   S_j = range (A − λ_j I)⁻¹ B: the subspaces of the Sylvester-equation
   parametrization A X − X Λ = B G, K = G X⁻¹ ([Varga2000]); this basis does
   not invert A − λ_j I, so poles at or near open-loop poles are no special
   case.)
2. X starts from random (seeded, hence reproducible) unit vectors x_j ∈ S_j;
   a complex pair λ, λ̄ occupies two real columns u, v with x = u + i v
   (the real Schur-like form; κ of the real and of the complex X agree).
3. Sweeps (KNV "method 0"): each real column x_j is replaced by the unit
   vector of S_j closest to the normal of the other n − 1 columns — the row j
   of X⁻¹ — which maximises |det X| over x_j.  Each complex pair (u, v) is
   replaced by the maximiser of |det X| over x ∈ S_j, the dominant
   eigenvector of a 2 × 2 problem ([Tits1996], §6.2, reduced from
   r × r to 2 × 2, solved in closed form).  X⁻¹ is kept current by
   Sherman–Morrison–Woodbury rank-one / rank-two updates (O(n²) per column,
   BLAS ``dger`` / ``dgemm`` in place) and recomputed after each sweep.  The sweeps stop when the Frobenius condition number
   ‖X‖_F ‖X⁻¹‖_F has not decreased by 1 % in ``stall`` sweeps; the best X
   seen is kept.
4. K = V Σ⁻¹ U0ᵀ (A − X Λ X⁻¹) (KNV Eq 2.11), Λ real block diagonal; with X
   in the coordinates Q, U0ᵀ X is the first r rows of X.
5. The achieved poles are the eigenvalues of A − B K, compared with the
   requested ones (:func:`symfdi._numerics.relative_error`).
6. The conditioning floor max_j κ_j ε ‖A − B K‖₂ / max(1, |λ_j|) (κ_j the
   condition number of pole j, from X and X⁻¹) bounds, to first order, the
   error that the rounding of the verifying ``eigvals`` alone causes, for any
   gain.  While the error is above the floor the gain is corrected from
   eig(A − B K): a Newton step on each simple pole, the invariant-subspace
   block correction on a repeated one (``_correction``), each step verified
   and kept only if the error decreased.  Only an error above both ``tol``
   and ``FLOOR_FACTOR`` × floor (n ≤ ``FALLBACK_MAX_N``) makes scipy's
   ``place_poles`` (Yang–Tits, corrected the same way) be tried too; the more
   accurate gain is returned and its ``method`` says so.  (An absolute
   ``tol`` alone sent few-input problems with κ(X) ≈ 1e5–1e7, whose error
   ≈ 1e-8 is the rounding of eig itself, to the fallback.)  The error, the
   floor and κ(X) are always reported, never hidden: the caller decides
   whether they are good enough.

Steps 1–5 run with one BLAS thread (:func:`symfdi._numerics.single_blas_thread`,
restored afterwards): every operation is small (matrix–vector products and
rank-one updates), and on a loaded 2-core machine BLAS threads made the
sweeps 5–10 times slower (benchmarks/RESULTS.md, section 1).

A repeated pole (multiplicity ≤ rank B) gets linearly independent
eigenvectors from the same S_j, so the closed loop is non-defective.  For a
single input (r = 1) every S_j is one-dimensional, X is fixed and no sweep
runs; single-input placement is ill-conditioned beyond a few states for any
method, and the reported pole error and κ show it.

References
----------
J. Kautsky, N. K. Nichols, P. Van Dooren, "Robust pole assignment in linear
state feedback", Int. J. Control 41(5):1129–1155, 1985.
A. L. Tits, Y. Yang, "Globally convergent algorithms for robust pole
assignment by state feedback", IEEE Trans. Autom. Control 41(10):1432–1452,
1996.
A. Varga, "Robust pole assignment via Sylvester equation based state
feedback parametrization", Proc. IEEE CACSD 2000, pp. 13–18.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symfdi._numerics import EPS, rank_tol, relative_error, single_blas_thread
from symfdi.errors import SpecError

__all__ = ["Placement", "place", "IllConditionedPlacement", "DEFAULT_TOL", "FALLBACK_MAX_N",
           "FLOOR_FACTOR"]

#: Relative pole error above which scipy's Yang–Tits is tried as well.
DEFAULT_TOL = 1e-8

#: Largest n for which the scipy fallback runs (it costs O(n⁵) per sweep).
FALLBACK_MAX_N = 40

_J2 = np.array([[0.0, 1.0], [-1.0, 0.0]]) / 2j   # z^H J z = Im(conj(z1) z2)


class IllConditionedPlacement(SpecError):
    """No eigenvector matrix X for the requested poles is invertible to working
    precision: κ(X) ≥ ``limit`` = 1/eps (``kappa``).  Either (A, B) is
    uncontrollable at a requested pole, or (for an observer, on the dual
    (Aᵀ, Cᵀ)) the problem is ill-conditioned, e.g. many poles through one
    input, where X is fixed by the poles (a Vandermonde-like matrix).  A
    SpecError for the callers that treat every refusal of ``place`` as one;
    the observers that know the pair is observable turn it into a
    SolverError (:mod:`symfdi.observers._gain`)."""

    def __init__(self, kappa: float, limit: float):
        self.kappa, self.limit = float(kappa), float(limit)
        super().__init__(f"no eigenvector matrix for these poles is invertible (kappa(X) = "
                         f"{kappa:.3g} >= 1/eps): the placement is ill-conditioned, or the "
                         f"pair is not controllable at some requested pole", key="poles")


@dataclass(frozen=True, eq=False)
class Placement:
    """Gain ``K`` and the quality of the placement."""

    K: np.ndarray
    requested: np.ndarray
    achieved: np.ndarray
    pole_error: float   # max relative distance, requested vs achieved (matched)
    kappa: float        # 2-norm condition number of the eigenvector matrix of A − B K
    method: str
    sweeps: int = 0     # KNV sweeps run (0: X was fixed, or another method)
    floor: float = float("nan")   # conditioning floor of pole_error (module Step 6)
    refined: int = 0    # correction steps of Step 6 that were kept


# ----------------------------------------------------------------------------
# input checks


def _check(A, B, poles):
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise SpecError(f"A must be a square matrix, got shape {A.shape}", key="A")
    n = A.shape[0]
    if B.ndim == 1 and n:
        B = B.reshape(n, -1)
    if B.ndim != 2 or B.shape[0] != n:
        raise SpecError(f"B must have {n} rows (as A), got shape {B.shape}", key="B")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise SpecError("A and B must contain finite numbers only", key="A")
    p = np.atleast_1d(np.asarray(poles, dtype=complex)).ravel()
    if p.size != n:
        raise SpecError(f"{p.size} pole(s) given for a system of order {n}; give exactly {n}",
                        key="poles")
    if not np.all(np.isfinite(p)):
        raise SpecError("poles must be finite", key="poles")
    real, pairs = _split_conjugates(p)
    return A, B, p, real, pairs


def _split_conjugates(p: np.ndarray):
    """Real poles and the upper members of the conjugate pairs.

    A pole counts as real when |Im| ≤ 4 eps max(1, |λ|).  Each remaining pole
    must have its conjugate in the list (to 1e-10 relative); the pair is then
    made exactly conjugate.
    """
    scale = np.maximum(1.0, np.abs(p))
    is_real = np.abs(p.imag) <= 4 * EPS * scale
    real = np.sort(p[is_real].real)
    up = sorted(p[~is_real & (p.imag > 0)], key=lambda z: (z.real, z.imag))
    lo = list(p[~is_real & (p.imag < 0)])
    for z in up:
        if not lo:
            break
        d = [abs(np.conj(w) - z) for w in lo]
        k = int(np.argmin(d))
        if d[k] <= 1e-10 * max(1.0, abs(z)):
            lo.pop(k)
        else:
            raise SpecError(f"complex pole {z:.6g} has no conjugate in the list; the poles "
                            f"must be closed under conjugation for a real gain", key="poles")
    if lo or len(up) * 2 != int(np.sum(~is_real)):
        z = lo[0] if lo else up[-1]
        raise SpecError(f"complex pole {z:.6g} has no conjugate in the list; the poles "
                        f"must be closed under conjugation for a real gain", key="poles")
    return real, np.array(up, dtype=complex)


def _check_multiplicity(real, pairs, r):
    for vals in (real, pairs):
        if vals.size:
            u, c = np.unique(vals, return_counts=True)
            k = int(np.argmax(c))
            if c[k] > r:
                raise SpecError(f"pole {u[k]:.6g} is repeated {c[k]} times but rank(B) = {r}: "
                                f"a repeated pole needs one independent input direction per "
                                f"copy; use at most {r} copies", key="poles")


# ----------------------------------------------------------------------------
# Step 1: bases of the admissible subspaces S_j


@dataclass(frozen=True, eq=False)
class _Frame:
    """Coordinates Q = [U0, U1 Z] of module Step 1 and what the bases need:
    the real Schur form U1ᵀ A U1 = Z T Zᵀ, its complex triangular form
    T = Z2 T_c Z2ᴴ (``scipy.linalg.rsf2csf``; Z2 is block diagonal, one Givens
    rotation per 2 × 2 block) and Â10 = Zᵀ U1ᵀ A U0."""

    Q: np.ndarray
    T: np.ndarray
    Tc: np.ndarray
    Z2: np.ndarray
    A10: np.ndarray


def _frame(A, U, r):
    import scipy.linalg

    n = A.shape[0]
    if r == n:
        return _Frame(U, *(np.zeros((0, 0)),) * 3, np.zeros((0, r)))
    U0, U1 = U[:, :r], U[:, r:]
    T, Z = scipy.linalg.schur(U1.T @ A @ U1, output="real")
    Tc, Zc = scipy.linalg.rsf2csf(T, Z)
    Q = np.concatenate([U0, U1 @ Z], axis=1)
    return _Frame(Q, T, Tc, Z.T @ Zc, Q[:, r:].T @ A @ U0)


def _bases(F: _Frame, lams, dtype):
    """Orthonormal bases (k, n, r), in the coordinates Q, of S_j (module Step 1).

    In these coordinates x ∈ S_j ⇔ Â10 a + (T − λ_j I) b = 0 for x = (a, b), so
    S_j = range [I; W_j] with (T − λ_j I) W_j = −Â10, solved as the triangular
    system (T_c − λ_j I) Z2ᴴ W_j = −Z2ᴴ Â10 (``ztrtrs``, O(n² r) per pole instead
    of a dense LU).  A pole whose solve is singular or fails the residual
    probe gets its basis from the SVD of [Â10, T − λ_j I] instead."""
    from scipy.linalg.lapack import ztrtrs

    m, r = F.A10.shape
    n, k = m + r, lams.size
    if k == 0:
        return np.zeros((0, n, r), dtype)
    if m == 0:
        return np.broadcast_to(np.eye(r, dtype=dtype), (k, r, r)).copy()
    C = F.Z2.conj().T @ (-F.A10)
    W = np.empty((k, m, r), complex)
    ok = np.ones(k, dtype=bool)
    d = np.diag_indices(m)
    Tc = F.Tc.copy()
    with np.errstate(all="ignore"):
        for j, lam in enumerate(lams):
            Tc[d] = F.Tc[d] - lam
            W[j], info = ztrtrs(Tc, C)
            ok[j] = info == 0
        W = F.Z2[None] @ W
        if dtype is float:
            W = W.real
        M = np.concatenate([np.broadcast_to(np.eye(r, dtype=W.dtype), (k, r, r)), W], axis=1)
        M[~(ok & np.all(np.isfinite(M), axis=(1, 2)))] = 0.0
        S = np.linalg.qr(M)[0]
        # residual probe ‖Â10 a + (T − λ I) b‖ for (a, b) = S_j g, one random g
        g = np.random.default_rng(0).standard_normal(r)
        x = S @ g
        res = np.abs(x[:, :r] @ F.A10.T + x[:, r:] @ F.T.T - lams[:, None] * x[:, r:])
        res = np.linalg.norm(res, axis=1) / np.linalg.norm(x, axis=1)
    level = 1e3 * n * EPS * (np.linalg.norm(F.T) + np.linalg.norm(F.A10) + np.abs(lams))
    for j in np.flatnonzero(~(ok & (res <= level))):
        S[j] = _svd_basis(F, lams[j])
    return S


def _svd_basis(F: _Frame, lam):
    """Orthonormal basis of ker [Â10, T − λ I] from its SVD (the dense fallback)."""
    m = F.T.shape[0]
    return np.linalg.svd(np.concatenate([F.A10, F.T - lam * np.eye(m)], axis=1))[2][m:].conj().T


# ----------------------------------------------------------------------------
# Steps 2-3: KNV method 0 / Tits-Yang complex pair sweeps


def _pair_vector(R, Sv, S):
    """The unit x = u + i v ∈ range S maximising |det X| over the pair (u, v)
    ([Tits1996] §6.2), with the rows R (2 × n) of X⁻¹ spanning the complement
    of the other columns; ``None`` where that complement is degenerate.
    ``Sv`` is S viewed as a real n × 2r array (for one real product).

    With y1, y2 an orthonormal basis of span R (Gram–Schmidt) and
    w_k = y_kᵀ S, the determinant is Im(conj(z1) z2) for z = W a, x = S a: the
    dominant eigenvector z of the 2 × 2 matrix J (W Wᴴ), J = [[0, 1], [−1, 0]]/2i,
    in closed form (real eigenvalues: J and W Wᴴ are Hermitian, W Wᴴ ⪰ 0).
    """
    (pp, pq), (_, qq) = (R @ R.T).tolist()
    P = (R @ Sv).view(complex)                  # rows pᵀS, qᵀS
    if not pp > 0:
        return None
    n_p = pp ** 0.5
    t = pq / n_p                                # y1ᵀ q
    n_q2 = qq - t * t
    if not n_q2 > 1e-30 * qq:
        return None
    n_q = n_q2 ** 0.5
    w1 = P[0] / n_p
    w2 = (P[1] - t * w1) / n_q
    m11, m22 = float(np.vdot(w1, w1).real), float(np.vdot(w2, w2).real)
    m12 = complex(np.vdot(w2, w1))
    # J M = [[m21, m22], [−m11, −m12]] / 2i: trace −Im m12, det −(m11 m22 − |m12|²)/4
    half = -m12.imag / 2
    root = (half * half + max(m11 * m22 - abs(m12) ** 2, 0.0) / 4) ** 0.5
    lam = half + root if half >= 0 else half - root
    g11, g12, g21, g22 = m12.conjugate() / 2j, m22 / 2j, -m11 / 2j, -m12 / 2j
    z1, z2 = g12, lam - g11
    if abs(lam - g22) ** 2 + abs(g21) ** 2 > abs(z1) ** 2 + abs(z2) ** 2:
        z1, z2 = lam - g22, g21
    x = S @ (w1.conj() * z1 + w2.conj() * z2)
    nx = np.linalg.norm(x)
    return x / nx if nx > 0 else None


def _sweeps(X, cols, max_sweeps, stall):
    """Improve X in place (module Step 3); return (best X, sweeps run)."""
    from scipy.linalg.blas import dgemm, dger

    try:
        Xi = np.asfortranarray(np.linalg.inv(X))
    except np.linalg.LinAlgError:
        return X, 0
    best_k, best_X, since = np.linalg.norm(X) * np.linalg.norm(Xi), X.copy(), 0
    done = 0
    for done in range(1, max_sweeps + 1):
        for c, is_pair, S in cols:
            if not is_pair:
                # the normal of the other columns is row c of X⁻¹ (KNV method 0)
                x = S @ (S.T @ Xi[c])
                nx = np.linalg.norm(x)
                if not nx > 0:
                    continue
                x /= nx
                w = Xi @ (x - X[:, c])
                den = 1.0 + w[c]
                if not abs(den) > 1e-300:
                    continue
                Xi = dger(-1.0 / den, w, Xi[c], a=Xi, overwrite_a=True)   # rank-one, in place
                X[:, c] = x
            else:
                # complement of the other n − 2 columns: span of rows c, c+1 of X⁻¹
                x = _pair_vector(Xi[c:c + 2], S.view(float), S)
                if x is None:
                    continue
                uv = x.view(float).reshape(-1, 2)            # columns u, v
                W2 = Xi @ (uv - X[:, c:c + 2])
                (a, b), (e, d) = W2[c:c + 2].tolist()
                a, d = a + 1.0, d + 1.0
                det = a * d - b * e
                if not abs(det) > 1e-300:
                    continue
                Xi = dgemm(-1.0 / det, W2, np.array([[d, -b], [-e, a]]) @ Xi[c:c + 2],
                           beta=1.0, c=Xi, overwrite_c=True)                # rank-two
                X[:, c:c + 2] = uv
        try:
            Xi = np.asfortranarray(np.linalg.inv(X))
        except np.linalg.LinAlgError:
            break
        kf = np.linalg.norm(X) * np.linalg.norm(Xi)
        if not np.isfinite(kf):
            break
        if kf < best_k * (1 - 1e-2):
            since = 0
        else:
            since += 1
        if kf < best_k:
            best_k, best_X = kf, X.copy()
        if since >= stall:
            break
    return best_X, done


def _knv(A, B, real, pairs, *, max_sweeps, stall, seed):
    n, m = B.shape
    U, s, Vt = np.linalg.svd(B)
    r = int(np.sum(s > rank_tol(B)))
    if r == 0:
        raise SpecError("B is zero: no pole can be moved", key="B")
    _check_multiplicity(real, pairs, r)
    # one basis per distinct pole; X in the coordinates Q of Step 1 (κ is unchanged)
    F = _frame(A, U, r)
    ur, ir = np.unique(real, return_inverse=True)
    uc, ic = np.unique(pairs, return_inverse=True)
    Sr = _bases(F, ur, float)
    Sc = _bases(F, uc, complex)
    rng = np.random.default_rng(seed)
    X = np.empty((n, n))
    Lam = np.zeros((n, n))
    cols = []
    c = 0
    for j, lam in enumerate(real):
        S = Sr[ir[j]]
        x = S @ rng.standard_normal(r)
        X[:, c] = x / np.linalg.norm(x)
        Lam[c, c] = lam
        cols.append((c, False, S))
        c += 1
    for j, lam in enumerate(pairs):
        S = Sc[ic[j]]
        x = S @ (rng.standard_normal(r) + 1j * rng.standard_normal(r))
        x /= np.linalg.norm(x)
        X[:, c], X[:, c + 1] = x.real, x.imag
        Lam[c:c + 2, c:c + 2] = [[lam.real, lam.imag], [-lam.imag, lam.real]]
        cols.append((c, True, S))
        c += 2
    done = 0
    if r > 1:
        X, done = _sweeps(X, cols, max_sweeps, stall)
    # κ of X with unit-norm complex columns x = u + i v (= κ of the complex X)
    Xn = X.copy()
    for c, is_pair, _ in cols:
        w = slice(c, c + 2) if is_pair else slice(c, c + 1)
        Xn[:, w] /= np.linalg.norm(X[:, w])
    kappa = float(np.linalg.cond(Xn))
    if not kappa < 1 / EPS:
        raise IllConditionedPlacement(kappa, 1 / EPS)
    # Step 4: K = V Σ⁻¹ U0ᵀ (A − X Λ X⁻¹), with U0ᵀ X = X[:r] in the coordinates Q
    XLXi = np.linalg.solve(X.T, (X[:r] @ Lam).T).T @ F.Q.T
    K = Vt[:r].T @ ((U[:, :r].T @ A - XLXi) / s[:r, None])
    return K, kappa, done, _column_conditions(Xn, cols), _column_poles(Lam, cols)


def _column_poles(Lam, cols):
    """|λ| of the pole at each column of X (a pair's two columns: |λ| twice)."""
    out = np.abs(np.diag(Lam)).astype(float)
    for c, is_pair, _ in cols:
        if is_pair:
            out[c:c + 2] = np.hypot(Lam[c, c], Lam[c, c + 1])
    return out


def _column_conditions(Xn, cols):
    """Eigenvalue condition numbers ‖x_j‖‖y_j‖/|y_jᴴ x_j| of the poles, from the
    unit-column X: ‖row j of X⁻¹‖ for a real column; for a pair (u, v) with
    rows p, q of X⁻¹ the complex vectors are x = u + i v, yᴴ = (p − i q)/2,
    so ‖x‖‖y‖ = ‖(p; q)‖_F / 2."""
    rows = np.linalg.norm(np.linalg.inv(Xn), axis=1)
    out = rows.copy()
    for c, is_pair, _ in cols:
        if is_pair:
            out[c:c + 2] = np.hypot(rows[c], rows[c + 1]) / 2
    return out


# ----------------------------------------------------------------------------
# Step 6: the conditioning floor and the correction of the gain

#: A placement whose pole error is at most this times its floor is accurate to
#: working precision; above it, Step 6 corrects the gain (and then the fallback).
FLOOR_FACTOR = 10.0


def _floor(cond, lam_abs, Acl, err=0.0):
    """max_j κ_j ε ‖A − B K‖₂ / max(1, |λ_j|): the first-order bound of the pole
    error that rounding alone causes in ``eigvals(A − B K)`` (the verification),
    whatever the gain (Bauer–Fike for the simple eigenvalue λ_j with condition
    number κ_j; [Kautsky1985] §2).  ‖·‖₂ is computed only when ``err`` is above
    the floor with the lower bound ‖·‖_F/√n."""
    scale = float(np.max(cond / np.maximum(1.0, lam_abs))) * EPS if cond.size else 0.0
    nF = np.linalg.norm(Acl)
    if err <= scale * nF / np.sqrt(max(Acl.shape[0], 1)):
        return scale * nF / np.sqrt(max(Acl.shape[0], 1))
    return scale * float(np.linalg.norm(Acl, 2))


def _match(w, p):
    """Index array ``idx`` with ``w[idx]`` matched to ``p`` (nearest distinct value
    of p for each w when that respects the multiplicities, else a linear
    assignment)."""
    vals, inv, counts = np.unique(p, return_inverse=True, return_counts=True)
    near = np.argmin(np.abs(w[:, None] - vals[None, :]), axis=1)
    if np.array_equal(np.bincount(near, minlength=vals.size), counts):
        idx = np.empty(p.size, dtype=int)
        for g in range(vals.size):
            idx[inv == g] = np.flatnonzero(near == g)
        return idx
    from scipy.optimize import linear_sum_assignment

    i, j = linear_sum_assignment(np.abs(w[:, None] - p[None, :]))
    idx = np.empty(p.size, dtype=int)
    idx[j] = i
    return idx


def _correction(Acl, B, K, p):
    """One correction step of the gain and the eigenvalue condition numbers.

    With A_cl X = X W (``numpy.linalg.eig``, columns matched to ``p``) and
    Y = X⁻¹, the change K → K + ΔK moves the diagonal block of a pole λ to
    first order by −Y_J B ΔK X_J.  For a simple pole (J = {j}) that is the
    Newton step of the eigenvalue: y_jᵀ B ΔK x_j = w_j − λ_j, solved with the
    least-norm h_j = ΔK x_j.  A pole of multiplicity k ≤ rank B (semisimple,
    module Step 1) has an eigenvalue cluster whose individual eigenvectors are
    not determined; its k columns are replaced by an orthonormal basis Q_J of
    the invariant subspace and the whole k × k block T_J = Y_J A_cl Q_J is
    moved to λ I: (Y_J B) H_J = T_J − λ I, least-norm H_J = ΔK Q_J.  Then
    ΔK = H Y, real because the conjugate poles give conjugate columns.
    """
    w, V = np.linalg.eig(Acl)
    idx = _match(w, p)
    w, Z = w[idx], V[:, idx]
    _, inv, counts = np.unique(p, return_inverse=True, return_counts=True)
    clusters = [np.flatnonzero(inv == g) for g in np.flatnonzero(counts > 1)]
    for J in clusters:
        Z[:, J] = np.linalg.qr(Z[:, J])[0]
    Y = np.linalg.inv(Z)
    G = Y @ B
    g2 = np.sum(np.abs(G) ** 2, axis=1)
    H = (G.conj() * ((w - p) / np.where(g2 > 0, g2, np.inf))[:, None]).T
    cond = np.linalg.norm(Y, axis=1) * np.linalg.norm(Z, axis=0)
    for J in clusters:
        T = Y[J] @ (Acl @ Z[:, J])
        H[:, J] = np.linalg.lstsq(G[J], T - p[J[0]] * np.eye(J.size), rcond=None)[0]
        cond[J] = np.linalg.norm(Y[J], 2)
    return K + np.real(H @ Y), cond


def _refine(A, B, K, p, achieved, err, fl, steps):
    """Correct K (``_correction``) while its pole error is above the floor, each
    step verified by ``eigvals`` and kept only if the error decreased; returns
    (K, achieved, error, floor, steps kept)."""
    kept = 0
    for _ in range(steps):
        if err <= fl:
            break
        Acl = A - B @ K
        try:
            K1, cond = _correction(Acl, B, K, p)
        except (np.linalg.LinAlgError, ValueError):
            break
        if np.all(np.isfinite(cond)):
            fl = _floor(cond, np.abs(p), Acl, err)      # the floor of the current K
        if err <= fl or not np.all(np.isfinite(K1)):
            break
        ach1 = np.linalg.eigvals(A - B @ K1)
        err1 = relative_error(ach1, p)
        if not err1 < err:
            break
        K, achieved, err, kept = K1, ach1, err1, kept + 1
    return K, achieved, err, fl, kept


def _scipy_yt(A, B, poles):
    import warnings

    import scipy.signal

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = scipy.signal.place_poles(A, B, poles, method="YT")
    return np.real(res.gain_matrix), float(np.linalg.cond(res.X))


def place(A: np.ndarray, B: np.ndarray, poles, *, tol: float = DEFAULT_TOL,
          max_sweeps: int = 50, stall: int = 3, seed: int = 0,
          fallback: bool = True, refine: int = 5) -> Placement:
    """Place the eigenvalues of A − B K at ``poles`` (closed under conjugation).

    Parameters
    ----------
    A, B : (n, n), (n, m) arrays
        (A, B) must be controllable (callers check and reduce first); B may
        be rank deficient, K is then the minimum-norm gain.
    poles : n complex numbers
        Closed under conjugation; a pole may be repeated up to rank(B) times.
    tol : float
        Relative pole error above which scipy's Yang–Tits is tried as well
        (n ≤ ``FALLBACK_MAX_N``, ``fallback=True``) and the better gain kept.
    max_sweeps, stall, seed : int
        KNV sweeps at most; stop after ``stall`` sweeps without 1 %
        improvement of ‖X‖_F‖X⁻¹‖_F; seed of the starting vectors.
    refine : int
        Correction steps at most while the pole error is above its
        conditioning floor (module Step 6); 0 turns the correction off.

    Returns
    -------
    Placement
        ``K`` and the quality: achieved poles (eig(A − B K)), relative pole
        error, κ₂(X) with unit-norm eigenvectors, method, sweeps, the
        conditioning floor of the error and the correction steps kept.

    Raises
    ------
    SpecError
        Wrong shapes, non-finite entries, a pole count other than n, poles
        not closed under conjugation, a multiplicity above rank(B), B = 0;
        :class:`IllConditionedPlacement` (a SpecError) when κ(X) ≥ 1/eps.

    Notes
    -----
    Algorithm in the module docstring: KNV [Kautsky1985] method 0 with the
    [Tits1996] complex-pair update and O(n²) inverse updates.
    """
    A, B, p, real, pairs = _check(A, B, poles)
    n, m = B.shape
    if n == 0:
        return Placement(np.zeros((m, 0)), p, p, 0.0, 1.0, "none", floor=0.0)
    target = np.concatenate([real, pairs, pairs.conj()])    # exactly conjugate
    with single_blas_thread():
        K, kappa, done, cond, lam_abs = _knv(A, B, real, pairs, max_sweeps=max_sweeps,
                                             stall=stall, seed=seed)
        Acl = A - B @ K
        achieved = np.linalg.eigvals(Acl)
        err = relative_error(achieved, p)
        fl = _floor(cond, lam_abs, Acl, err)
        K, achieved, err, fl, kept = _refine(A, B, K, target, achieved, err, fl, refine)
    own = Placement(K, p, achieved, err, kappa, "knv0-yt", done, fl, kept)
    if err <= tol or err <= FLOOR_FACTOR * fl or not fallback or n > FALLBACK_MAX_N or m < 2:
        return own
    try:
        alt = _fallback(A, B, p, target, refine)
    except (ValueError, np.linalg.LinAlgError):
        return own
    return alt if alt.pole_error < err else own


def _fallback(A, B, p, target, refine):
    """scipy's Yang–Tits on the same problem, corrected by Step 6 as well."""
    K, kappa = _scipy_yt(A, B, p)
    Acl = A - B @ K
    w, V = np.linalg.eig(Acl)
    cond = np.linalg.norm(np.linalg.inv(V), axis=1) * np.linalg.norm(V, axis=0)
    achieved = np.linalg.eigvals(Acl)
    err = relative_error(achieved, p)
    fl = _floor(cond, np.abs(w), Acl, err)
    K, achieved, err, fl, kept = _refine(A, B, K, target, achieved, err, fl, refine)
    return Placement(K, p, achieved, err, kappa, "scipy-YT (fallback)", 0, fl, kept)
