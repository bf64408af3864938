"""The structural construction of the LMI kinds' Lyapunov matrix and gain.

Shared by :mod:`~symfdi.observers.smo_walcott_zak` and
:mod:`~symfdi.observers.smo_tan_edwards` with ``method = "canonical"``
(``method = "lmi"`` solves their convex programs, :mod:`~symfdi.observers._lmi`).
It builds, in O(n³) dense linear algebra, a pair (P, G) with

    P > 0,   (A − G C)ᵀ P + P (A − G C) + 2 α P < 0,   P E = Cᵀ Fᵀ,

together with the canonical-form transformation T of
:mod:`~symfdi.observers.canonical`, following the synthesis of a
Walcott–Żak observer from the canonical form ([Edwards1994]; [Edwards1998] §6)
with the structure [Tan2001] imposes on its LMI.  The parametrization is
complete: in the coordinates of steps 1–2 (``C = [0 T0]``, ``E = [0; [0; D0]]``)
``P E ∈ range Cᵀ`` says exactly that the last q columns of P12 vanish, so
every admissible P is ``P = Tᵀ diag(P1, P2) T`` with ``T = [[I, L], [0, T0]] T2``
(:func:`~symfdi.observers.canonical.l_transform`), ``L = P11⁻¹ P12 = [L° 0]``.
In ``x̃ = T x`` (``C̃ = [0 I_p]``, ``Ã = [[A_s, A12], [A21, A22]]``,
``A_s = A11 + L° A211``) the elimination lemma leaves one condition on (L°, P1),
``He(P1 A_s) + 2 α P1 < 0`` (the sliding motion), and G completes it:

1. The sliding motion: L° and P1 from the filter Riccati equation of the
   shifted pair (A11 + β I, A211), ``R = ν I``,

       (A11 + β I) X + X (A11 + β I)ᵀ − X A211ᵀ R⁻¹ A211 X + I = 0,
       L° = −X A211ᵀ R⁻¹,   P1 = X⁻¹,

   so ``He(P1 (A_s + β I)) = −P1² − A211ᵀ R⁻¹ A211 < 0``; its stabilizing
   solution exists exactly when every invariant zero (an unobservable mode of
   (A11, A211), [Edwards1998] §6) has Re z < −β.  For p = q (no A211)
   it is the Lyapunov equation of A11 + β I.
2. ``P̃ = diag(c P1, I_p)`` and, with ``α' = (α + β)/2`` and
   ``Q = He(P̃ Ã) + 2 α' P̃``, the gain ``G = T⁻¹ P̃⁻¹ Ỹ`` with
   ``Ỹ = [θ Q12; Y2]``, ``2 sym(Y2) = Σ₊``,
   ``Σ = Q22 − (1 − θ)² Q12ᵀ Q11⁻¹ Q12`` (Σ₊ its positive semidefinite part;
   θ = 0: ``G = P⁻¹ Cᵀ Y2``, the least-effort Finsler gain; θ = 1: the
   off-diagonal block cancelled).  Then
   ``He(P̃ (Ã − G̃ C̃)) + 2 α' P̃ = [[Q11, (1 − θ) Q12], [·, Q22 − Σ₊]]``, whose
   Schur complement is ``Σ − Σ₊ ≼ 0``: the decay-rate inequality holds at α
   with the margin ``2 (α' − α) P̃``, and ``P = Tᵀ P̃ T`` gives
   ``P E = Tᵀ P̃ [0; C E] = Cᵀ (C E)`` exactly (``Cᵀ = Tᵀ [0; I_p]``,
   ``F = (C E)ᵀ``).  The gain is zero where the plant already meets the
   decay rate with that P, so ‖G‖ is bounded by
   ``‖T⁻¹‖ (|θ| ‖P̃⁻¹ Q12‖ + ‖Σ₊‖/2)``.
3. The free scalars (β on a grid below the slowest zero, ν, θ ∈ {0, 1} and
   the scale c by a grid and golden-section search on log c) minimize the
   LMI's own objective ([Tan2001]; :func:`symfdi.observers._lmi.gain_objective`)
   evaluated on the candidate, ``κ(P) + ‖P G‖_F / (λmin(P) max(‖A‖₂, 1))``,
   which is ``t + ‖Y‖_F/‖A‖`` at ``I ≼ P ≼ t I``; a pole radius, when asked,
   is a constraint on the candidates (``max |eig(A − G C)| < r``).

Every identity is re-verified from the returned matrices by the kinds
(:func:`symfdi.observers._lmi.margins`); this module only constructs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from symfdi._numerics import single_blas_thread
from symfdi.observers import canonical as cn

__all__ = ["Construction", "construct", "betas", "summary"]

#: β = α + f · min(Δ, z − α) for these f (Δ = max(α, a_min), z the slowest zero's decay)
BETA_FRACTIONS = (0.1, 0.3, 0.6)
#: ν = ν₀ · these, ν₀ = ‖A211‖² / max(‖A11‖, β, a_min) (balances the Riccati's two terms)
NU_FACTORS = (0.1, 1.0, 10.0)
#: the log10-decades of c searched either side of tr(M2)/tr(M1), and the grid points
C_DECADES, C_GRID, C_GOLDEN = 5.0, 11, 14
#: the weights θ of the off-diagonal block tried (step 2)
THETAS = (0.0, 0.5, 1.0)
#: how many of the best grid points are refined by the golden-section search
REFINE = 3


@dataclass(frozen=True, eq=False)
class Construction:
    """The result of :func:`construct` (original coordinates unless said).

    ``P`` (n × n), ``G`` (n × p), ``T``/``Tinv`` (the canonical transformation),
    ``L`` ((n − p) × p), ``P1`` (the sliding block ``c P1`` of ``T⁻ᵀ P T⁻¹``),
    ``beta``, ``nu``, ``theta``, ``c``, ``objective`` (step 3), ``candidates``
    (how many were feasible) and ``form`` (steps 1–2 of the canonical form).
    """

    P: np.ndarray
    G: np.ndarray
    T: np.ndarray
    Tinv: np.ndarray
    L: np.ndarray
    P1: np.ndarray
    beta: float
    nu: float
    theta: float
    c: float
    objective: float
    candidates: int
    form: cn.OutputForm


def betas(A: np.ndarray, alpha: float, zeros: np.ndarray) -> tuple[float, ...]:
    """The sliding-motion decay rates tried: ``α + f min(Δ, z − α)``, f in
    :data:`BETA_FRACTIONS` (all strictly between α and the slowest zero's decay z)."""
    zeros = np.asarray(zeros, dtype=complex)
    delta = max(alpha, cn.plant_rates(A)[0])
    zdecay = float(-np.max(zeros.real)) if zeros.size else np.inf
    return tuple(alpha + f * min(delta, zdecay - alpha) for f in BETA_FRACTIONS)


def _sliding(form: cn.OutputForm, beta: float, nu: float, alpha_p: float):
    """``(L°, [P1 candidates])`` of step 1 (module docstring): ``X⁻¹`` and the
    Lyapunov matrix of the closed loop, ``He(P1 (A_s + α' I)) = −I``.  Without
    A211 (p = q, or every mode of A11 an invariant zero) L° = 0 and X solves the
    Lyapunov equation of A11 + β I."""
    A11, H = form.A11, form.A211
    k = A11.shape[0]
    Ab = A11 + beta * np.eye(k)
    if H.shape[0] == 0 or form.r == k:
        X = sla.solve_continuous_lyapunov(Ab, -np.eye(k))
        Lo = np.zeros((k, H.shape[0]))
    else:
        X = sla.solve_continuous_are(Ab.T, H.T, np.eye(k), nu * np.eye(H.shape[0]))
        Lo = -X @ H.T / nu
    X = (X + X.T) / 2
    if not np.all(np.isfinite(X)) or np.min(np.linalg.eigvalsh(X)) <= 0:
        raise np.linalg.LinAlgError(f"the sliding Riccati at beta = {beta:.6g} has no "
                                    "positive definite solution")
    As = A11 + Lo @ H + alpha_p * np.eye(k)
    out = [np.linalg.inv(X), sla.solve_continuous_lyapunov(As.T, -np.eye(k))]
    return Lo, [(P + P.T) / 2 for P in out]


@dataclass(frozen=True, eq=False)
class _Blocks:
    """One (β, ν) candidate's canonical coordinates (step 2's fixed data)."""

    T: np.ndarray
    Tinv: np.ndarray
    L: np.ndarray
    P1: np.ndarray
    Q11: np.ndarray      # He(P1 A_s) + 2 α' P1 (< 0)
    A12: np.ndarray
    A21: np.ndarray
    Q22: np.ndarray      # He(A22) + 2 α' I
    M1: np.ndarray       # T[:k]ᵀ P1 T[:k]
    M2: np.ndarray       # T[k:]ᵀ T[k:]


def _blocks(A, form, L, P1, alpha_p: float) -> _Blocks:
    k = form.n - form.p
    T, Tinv = cn.l_transform(form, L)
    At = T @ A @ Tinv
    H1 = P1 @ At[:k, :k]
    A22 = At[k:, k:]
    return _Blocks(T, Tinv, L, P1, H1 + H1.T + 2 * alpha_p * P1, At[:k, k:], At[k:, :k],
                   A22 + A22.T + 2 * alpha_p * np.eye(form.p),
                   T[:k].T @ P1 @ T[:k], T[k:].T @ T[k:])


def _psd_part(S: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh((S + S.T) / 2)
    return (V * np.maximum(w, 0.0)) @ V.T


def _candidate(b: _Blocks, c: float, theta: float, scale: float):
    """``(objective, P, G)`` of step 2 at the scale c and θ."""
    k = b.P1.shape[0]
    Q12 = c * b.P1 @ b.A12 + b.A21.T
    if k:
        S = Q12.T @ np.linalg.solve(c * b.Q11, Q12)
        Sigma = b.Q22 - (1.0 - theta) ** 2 * S
    else:
        Sigma = b.Q22
    Y2 = _psd_part(Sigma) / 2
    Yt = np.vstack([theta * Q12, Y2])
    Gt = np.vstack([theta * (b.A12 + np.linalg.solve(c * b.P1, b.A21.T)), Y2]) if k else Y2
    G = b.Tinv @ Gt
    P = c * b.M1 + b.M2
    P = (P + P.T) / 2
    w = np.linalg.eigvalsh(P)
    if w[0] <= 0:
        return np.inf, P, G
    obj = w[-1] / w[0] + float(np.linalg.norm(b.T.T @ Yt)) / (w[0] * scale)
    return obj, P, G


def _objective(b: _Blocks, theta: float, scale: float, radius: float | None, A, C,
               bound: list | None = None):
    """``x ↦ (objective, P, G)`` at ``c = 10^x``, infinite where the pole radius
    is missed.  With ``bound`` (a one-element list, the best checked value so far,
    updated) the radius is checked only below it: the coarse grid's values above it
    may miss the radius, which the refinement (without ``bound``) then finds."""
    def f(x):
        obj, P, G = _candidate(b, 10.0 ** x, theta, scale)
        if radius is not None and obj < (bound[0] if bound else np.inf):
            if np.max(np.abs(np.linalg.eigvals(A - G @ C))) >= radius:
                obj = np.inf
        if bound and obj < bound[0]:
            bound[0] = obj
        return obj, P, G
    return f


def _grid(b: _Blocks, f):
    """``(best value, its log10 c, grid step)`` of f on the coarse grid of log c."""
    if b.P1.shape[0] == 0:
        return f(0.0)[0], 0.0, 0.0
    mid = np.log10(max(np.trace(b.M2), 1e-300) / max(np.trace(b.M1), 1e-300))
    grid = np.linspace(mid - C_DECADES, mid + C_DECADES, C_GRID)
    vals = [f(x)[0] for x in grid]
    i = int(np.argmin(vals))
    return vals[i], float(grid[i]), float(grid[1] - grid[0])


def _refine(f, x0: float, f0: float, step: float) -> tuple[float, float]:
    """Golden-section search of f on ``[x0 − step, x0 + step]``: ``(value, x)``."""
    if step == 0.0:
        return f0, x0
    lo, hi = x0 - step, x0 + step
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, bb = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = f(a)[0], f(bb)[0]
    for _ in range(C_GOLDEN):
        if fa <= fb:
            hi, bb, fb = bb, a, fa
            a = hi - g * (hi - lo)
            fa = f(a)[0]
        else:
            lo, a, fa = a, bb, fb
            bb = lo + g * (hi - lo)
            fb = f(bb)[0]
    return min((fa, a), (fb, bb), (f0, x0))


def construct(A: np.ndarray, E: np.ndarray, C: np.ndarray, alpha: float, *,
              radius: float | None = None) -> Construction:
    """Steps 1–3 of the module docstring for ``(A, E, C)`` and the decay rate α.

    Requires the existence conditions (rank C = p, rank(C E) = q, the zeros
    with Re z < −α); raises :class:`numpy.linalg.LinAlgError` or ValueError
    when no candidate exists (every Riccati breaks down, or no candidate meets
    the radius; the callers then solve the LMI).
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    with single_blas_thread(A.shape[0]):
        return _construct(A, E, C, alpha, radius)


def summary(con: Construction) -> dict:
    """The report entries of a construction (``report["canonical"]`` of the kinds)."""
    return {"beta": con.beta, "nu": con.nu, "theta": con.theta, "c": con.c,
            "objective": con.objective, "candidates": con.candidates,
            "T_cond": float(np.linalg.cond(con.T))}


def _construct(A, E, C, alpha: float, radius: float | None) -> Construction:
    form = cn.output_form(A, E, C)
    n, p, q = form.n, form.p, form.q
    k = n - p
    scale = max(float(np.linalg.norm(A, 2)), 1.0)
    a_min = cn.plant_rates(A)[0]
    found, why, bound = [], "no sliding Riccati had a solution", [np.inf]
    single = not k or p == q or form.r == k
    for beta in betas(A, alpha, form.zeros):
        alpha_p = (alpha + beta) / 2
        nu0 = (float(np.linalg.norm(form.A211, 2)) ** 2
               / max(float(np.linalg.norm(form.A11, 2)), beta, a_min, 1e-300))
        for nu in ([1.0] if single else [nu0 * f for f in NU_FACTORS]):
            L = np.zeros((k, p))
            P1s = [np.zeros((0, 0))]
            if k:
                try:
                    Lo, P1s = _sliding(form, beta, nu, alpha_p)
                except (np.linalg.LinAlgError, ValueError) as exc:
                    why = str(exc)
                    continue
                L[:, :p - q] = Lo
            for P1 in P1s:
                blk = _blocks(A, form, L, P1, alpha_p)
                for theta in THETAS:
                    f = _objective(blk, theta, scale, radius, A, C, bound)
                    v, x, step = _grid(blk, f)
                    if np.isfinite(v):
                        found.append((v, x, step, blk, theta, beta, nu))
                    else:
                        why = "no candidate met the pole radius"
    if not found:
        raise np.linalg.LinAlgError(why)
    found.sort(key=lambda t: t[0])
    best, tried = None, 0
    for _, x0, step, blk, theta, beta, nu in found:
        if tried >= REFINE and best is not None:
            break
        f = _objective(blk, theta, scale, radius, A, C)
        obj, x = _refine(f, x0, f(x0)[0], step)
        tried += 1
        if np.isfinite(obj) and obj < (best[0] if best else np.inf):
            best = (obj, x, blk, theta, beta, nu)
    if best is None:
        raise np.linalg.LinAlgError("no candidate met the pole radius")
    obj, x, b, theta, beta, nu = best
    _, P, G = _objective(b, theta, scale, radius, A, C)(x)
    c = 10.0 ** x
    return Construction(P, G, b.T, b.Tinv, b.L, c * b.P1, beta, nu, theta, c, obj,
                        len(found), form)
