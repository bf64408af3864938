"""H−/H∞ fault-detection observer (kind ``fdo-hinf``).

The residual generator ([ChenPatton1999] ch. 7; [Ding2008] ch. 7)

    x̂' = A x̂ + B u + L (y − C x̂ − D u),     r = V (y − C x̂ − D u)

on the plant x' = A x + B u + E_d d + E_f f, y = C x + D u + D_f f + D_n n
(``D_n`` the option ``noise``: measurement noise declared as a disturbance;
0 by default).  With e = x − x̂ and the disturbance d̄ = [d; n]
(Ē = [E_d 0], D̄ = [0 D_n]):

    e' = (A − L C) e + (Ē − L D̄) d̄ + (E_f − L D_f) f
    r  = V C e + V D̄ d̄ + V D_f f

so r = G_rd d̄ + G_rf f.  The design asks

* ‖G_rd‖∞ < γ — the bounded-real lemma ([Boyd1994] §2.7.3, with W = Vᵀ V:
  ``[[He(P A_L) + Cᵀ W C, P B_d + Cᵀ W D̄], [*, D̄ᵀ W D̄ − γ² I]] ≺ 0``);
* ‖G_rf(jω)‖₋ = σ_min(G_rf(jω)) ≥ β for ω in the band [ω1, ω2] — the
  generalized (finite-frequency) KYP lemma of [Iwasaki2005] Theorem 1 with
  Π = diag(−I, β² I): there are Hermitian P₂, Q₂ ≽ 0 with

      Fᴴ [[−Q₂, P₂ + j ω_c Q₂], [P₂ − j ω_c Q₂, −ω1 ω2 Q₂]] F
        − [C D_f]ᵀ W [C D_f] + diag(0, β² I) ≺ 0,     F = [[A_L, B_f], [I, 0]]

  (ω_c = (ω1 + ω2)/2; for ω1 = 0 the low-frequency form
  ``[[−Q₂, P₂], [P₂, ω2² Q₂]]``, real);

and maximizes β/γ.  Both conditions are homogeneous in (W, P, Q), so β = 1
is fixed and γ² minimized.  With L and V (W) both free the H− condition is
not jointly convex ([Wang2007]): the design alternates two convex steps
(block-coordinate descent on the bilinear matrix inequality, each step
feasible at the previous iterate, so γ never increases):

0. **start**: the best (after a V step) of the H∞ filter with V = I and a
   common Lyapunov matrix, Y = P L ([Gahinet1994]: min γ² subject to the
   bounded-real LMI in (P, Y) and the pole region), and the unified solution
   of [Ding2008] (:func:`unified_solution`; of the problem regularized by a
   fictitious noise ε I where D̄ D̄ᵀ is singular: :func:`_unified_starts`);
1. **V step** (L fixed): W, P₁ (bounded-real), P₂, Q₂ (GKYP) and γ²: an exact
   convex program for the given L (the optimal weight V for it);
2. **L step** (P₁, P₂, Q₂ fixed): L, W and γ²; the one concave term
   −[A_L B_f]ᵀ Q₂ [A_L B_f] of the GKYP LMI is replaced by its tangent at the
   current gain (a conservative, convex bound: the convex–concave procedure
   of [Lipp2016]); the pole region with the Lyapunov matrices of the current
   A_L (fixed).

Steps 1–2 repeat ``iterations`` times (an L step kept only when the certified
ratio grows; stopping when it grows by less than :data:`REL_TOL` relative); the
last accepted V step gives the exported V.  The eigenvalues
of A − L C stay in the region Re λ < −α, |λ| < r ([Chilali1996]).

The exported γ and β are **certified** (:func:`_certify`): the smallest γ² and
the largest β² for which the bounded-real and GKYP matrices, evaluated at the
exported L, W and the V step's Lyapunov matrices, are negative definite (the
solver meets its LMIs only to its tolerance).  The design re-computes both from
the exported L and V (γ_true = ‖G_rd‖∞ by slycot's AB13DD through
python-control's ``linfnorm``; β_true = the minimum of σ_min(G_rf(jω)) on a
dense grid over the band, refined locally) and records γ_true ≤ γ and
β_true ≥ β as conditions: the design is refused (exit 3) when either fails.
V is scaled to ‖V‖₂ = 1 (r in output units).

**Threshold.**  symfdi alarms on the instantaneous ‖r(t)‖₂, so for an
energy-bounded disturbance ‖d̄‖₂ ≤ δ_d (option ``energy``) and zero initial
error the guaranteed threshold is the energy-to-peak (generalized H2) gain
([Wilson1989]) ``sup_t ‖r(t)‖₂ ≤ sqrt(λ_max(V C W_c Cᵀ Vᵀ)) δ_d``, W_c the
controllability Gramian of (A_L, B_d) (scipy's Lyapunov solver): the scalar
``threshold``.  It exists only without direct feedthrough (``noise`` absent:
with D̄ ≠ 0 the gain is infinite and no threshold is exported); for Gaussian
noise no such bound holds (the scenario's Monte-Carlo threshold applies).  For
an amplitude-bounded disturbance sup_t ‖d̄(t)‖₂ ≤ a (option ``amplitude``, not
with ``energy``) ``threshold`` = :func:`peak_to_peak` × a, an upper bound of the
induced L∞ → L∞ gain (the L1 norm of the impulse response, [Dahleh1995]).

Continuous time only (the discrete KYP and bounded-real LMIs are not
implemented): a discrete observer is refused, as for the sliding-mode kinds.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from types import SimpleNamespace
from typing import Any, Mapping

import numpy as np

from symfdi._validate import integer, matrix, number, positive
from symfdi.analysis.conditions import Condition, require, with_hint
from symfdi.analysis import explain
from symfdi.analysis.observability import detectable
from symfdi.analysis.zeros import zero_structure
from symfdi.errors import SolverError, SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import _lmi
from symfdi.observers._options import check_keys, check_rate
from symfdi.observers._warnings import finish
from symfdi.observers.base import Design
from symfdi.observers.canonical import continuous_plant, plant_rates

__all__ = ["KEYS", "KIND", "conditions", "validate", "design", "residual_systems",
           "recomputed_bounds", "energy_to_peak", "peak_to_peak", "unified_solution",
           "DEFAULT_ITERATIONS", "DEFAULT_SPEEDUP"]

KIND = "fdo-hinf"
KEYS = frozenset({"band", "alpha", "radius", "iterations", "faults", "noise", "energy",
                  "amplitude"})

#: Default number of alternating (V, L) iterations.
DEFAULT_ITERATIONS = 10
#: Default disk radius: this many times the fastest plant pole modulus.
DEFAULT_SPEEDUP = 10.0
#: The iteration stops when γ² decreases by less than this, relative.
REL_TOL = 1e-3
#: Strict-LMI margin (the LMIs are normalized by β² = 1).
EPS_LMI = 1e-7
#: Points of the frequency grid that re-computes β (then refined locally).
GRID = 400
#: Relative slack of the re-computed bounds against the certified ones (the rounding
#: of AB13DD and of the singular values).
CHECK_TOL = 1e-8
#: Margin of the certified bounds (relative to the LMI matrices' norm): the rounding
#: of evaluating the matrices and their eigenvalues in floating point.
CERT_MARGIN = 1e-10
#: Regularized unified solutions tried as starts when D̄ D̄ᵀ is singular.
REG_STEPS = 4
#: The tail bound of :func:`peak_to_peak` is at most this fraction of the integral.
PP_TAIL = 1e-4
#: Simpson steps per doubling interval of :func:`peak_to_peak` (a multiple of 4).
PP_POINTS = 64


@dataclass(frozen=True)
class _Setup:
    """The parsed options and the channels of one design."""

    band: tuple[float, float]
    alpha: float
    radius: float
    iterations: int
    energy: float
    amplitude: float | None
    faults: tuple[str, ...]
    E_f: np.ndarray
    D_f: np.ndarray
    E_d: np.ndarray           # Ē = [E_d 0]
    D_d: np.ndarray           # D̄ = [0 D_n]
    noise: bool


# --------------------------------------------------------------------------
# options and conditions
# --------------------------------------------------------------------------

def _faults(plant: LinearModel, options) -> tuple[str, ...]:
    """``faults`` (names), default the actuator faults (non-zero E_f columns), else all."""
    if "faults" not in options:
        act = tuple(f for j, f in enumerate(plant.faults) if np.any(plant.E_f[:, j]))
        return act or tuple(plant.faults)
    sel = options["faults"]
    if (not isinstance(sel, (list, tuple)) or not sel
            or not all(isinstance(s, str) for s in sel)):
        raise SpecError(f"must be a non-empty list of fault names from {list(plant.faults)}, "
                        f"got {sel!r:.60}", key="faults")
    unknown = [s for s in sel if s not in plant.faults]
    if unknown:
        raise SpecError(f"unknown fault(s) {', '.join(unknown)}; the plant's faults are "
                        f"{', '.join(plant.faults) or '(none)'}", key="faults")
    if len(set(sel)) != len(sel):
        raise SpecError(f"lists a fault twice: {list(sel)}", key="faults")
    return tuple(sel)


def _band(value, a_min: float) -> tuple[float, float]:
    if value is None:
        return 0.0, a_min
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise SpecError(f"must be [omega_1, omega_2] in rad/s, got {value!r:.60}", key="band")
    w1 = number(value[0], "band", "entry [0] ", nonneg=True)
    w2 = number(value[1], "band", "entry [1] ", positive=True)
    if not w1 < w2:
        raise SpecError(f"must satisfy 0 <= omega_1 < omega_2, got [{w1:g}, {w2:g}]; "
                        "list the band's lower edge first", key="band")
    return w1, w2


def _setup(plant: LinearModel, options: Mapping[str, Any]) -> _Setup:
    check_keys(options, KEYS, KIND)
    a_min, a_max = plant_rates(plant.A)
    scale = float(np.linalg.norm(plant.A, 2))
    band = _band(options.get("band"), a_min)
    check_rate(band[1], "band", scale, "the upper band edge omega_2 =")
    alpha = positive(options.get("alpha", 0.0), "alpha", allow_zero=True)
    check_rate(alpha, "alpha", scale, "the decay rate alpha =")
    radius = positive(options.get("radius", DEFAULT_SPEEDUP * a_max), "radius")
    check_rate(radius, "radius", scale, "the radius =")
    if not radius > alpha:
        raise SpecError(f"radius = {radius:g} must exceed alpha = {alpha:g} (the region "
                        "Re < -alpha, |lambda| < radius is empty otherwise)", key="radius")
    iters = integer(options.get("iterations", DEFAULT_ITERATIONS), "iterations", minimum=0,
                    maximum=100, why="(each iteration solves two LMIs)")
    energy = positive(options.get("energy", 1.0), "energy")
    amplitude = None
    if "amplitude" in options:
        if "energy" in options:
            raise SpecError("give one of energy (energy-bounded d) and amplitude "
                            "(amplitude-bounded d): the threshold uses one", key="amplitude")
        amplitude = positive(options["amplitude"], "amplitude")
    names = _faults(plant, options)
    idx = [plant.faults.index(f) for f in names]
    p = plant.p
    E_d, D_d = plant.E_d, np.zeros((p, plant.E_d.shape[1]))
    noise = "noise" in options
    if noise:
        D_n = matrix(options["noise"], "noise", (p, p))
        E_d, D_d = np.hstack([E_d, np.zeros((plant.n, p))]), np.hstack([D_d, D_n])
    return _Setup(band, alpha, radius, iters, energy, amplitude, names, plant.E_f[:, idx],
                  plant.D_f[:, idx], E_d, D_d, noise)


def _conditions(plant: LinearModel, s: _Setup) -> tuple[Condition, ...]:
    det = detectable(plant.A, plant.C)
    det = with_hint(det, explain.unobservable(plant.A, det.data.get("unstable_modes", ()),
                                              plant.states, plant.outputs, False))
    q = len(s.faults)
    has_d = bool(np.any(s.E_d) or np.any(s.D_d))
    dist = Condition("a disturbance channel", has_d,
                     f"E_d has {plant.E_d.shape[1]} column(s)"
                     + (", noise D_n given" if s.noise else ", no noise declared")
                     + ("" if has_d else "; without a disturbance gamma = 0 and beta/gamma is "
                        "unbounded: declare unknown inputs or set noise (measurement noise)"),
                     {"unknown_inputs": plant.E_d.shape[1], "noise": s.noise})
    if q == 0 or not np.any(np.vstack([s.E_f, s.D_f])):
        return det, dist, Condition("a fault channel", False,
                                    "the plant has no fault (or only zero columns); declare "
                                    "plant.faults", {"faults": q})
    zs = zero_structure(plant.A, s.E_f, plant.C, s.D_f)
    rank = Condition("normal rank of G_f = number of faults", zs.normal_rank == q,
                     f"normal rank {zs.normal_rank} of the fault transfer matrix for "
                     f"{q} fault(s) {', '.join(s.faults)} with {plant.p} output(s)"
                     + ("" if zs.normal_rank == q else
                        "; sigma_min(G_rf) = 0 at every frequency: choose at most "
                        f"{zs.normal_rank} faults with `faults`"),
                     {"normal_rank": zs.normal_rank, "faults": q, "outputs": plant.p})
    z = zs.zeros
    tol = 1e-8 * max(1.0, float(np.linalg.norm(plant.A, 2)))
    on = [w for w in z if abs(w.real) <= tol and s.band[0] - tol <= abs(w.imag) <= s.band[1] + tol]
    band = Condition("no invariant zero of (A, E_f, C, D_f) on j[omega_1, omega_2]", not on,
                     f"band [{s.band[0]:.6g}, {s.band[1]:.6g}] rad/s; invariant zeros "
                     f"{', '.join(f'{w:.6g}' for w in z) or '(none)'}"
                     + ("" if not on else "; sigma_min(G_rf(j omega)) = 0 there: choose a "
                        "band that excludes omega = " + ", ".join(f"{abs(w.imag):.6g}"
                                                                 for w in on)),
                     {"zeros": [[float(w.real), float(w.imag)] for w in z],
                      "band": list(s.band)})
    return det, dist, Condition("a fault channel", True, f"faults {', '.join(s.faults)}",
                                {"faults": q}), rank, band


def conditions(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """(C, A) detectable, a disturbance channel, a fault channel, normal rank of G_f
    equal to the number of faults, no invariant zero of the fault system in the band."""
    plant = continuous_plant(plant)
    return _conditions(plant, _setup(plant, options))


def validate(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The pre-solve step (every option parsed, the conditions); the LMIs' feasibility
    is left to :func:`design`."""
    return conditions(plant, options)


# --------------------------------------------------------------------------
# the residual systems and their norms (numpy, slycot)
# --------------------------------------------------------------------------

def residual_systems(plant: LinearModel, L, V, E_d, D_d, E_f, D_f):
    """((A_L, B_d, C_r, D_rd), (A_L, B_f, C_r, D_rf)): the state-space data of G_rd
    and G_rf (module docstring)."""
    A_L = plant.A - L @ plant.C
    C_r = V @ plant.C
    return (A_L, E_d - L @ D_d, C_r, V @ D_d), (A_L, E_f - L @ D_f, C_r, V @ D_f)


def hinf_norm(A, B, C, D) -> float:
    """‖C (sI − A)⁻¹ B + D‖∞ (slycot AB13DD via python-control's ``linfnorm``)."""
    import control

    if not np.any(B) and not np.any(D):
        return 0.0
    g, _ = control.linfnorm(control.ss(A, B, C, D))
    return float(g)


def _sigma_min(A, B, C, D, w: float) -> float:
    n = A.shape[0]
    G = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
    return float(np.linalg.svd(G, compute_uv=False)[-1])


def h_minus(A, B, C, D, band: tuple[float, float]) -> tuple[float, float]:
    """(min σ_min(G(jω)), ω at the minimum) over the band: a grid of :data:`GRID`
    points (linear and logarithmic) refined by a bounded scalar search."""
    from scipy.optimize import minimize_scalar

    w1, w2 = band
    lo = max(w1, w2 * 1e-6)
    grid = np.unique(np.concatenate([np.linspace(w1, w2, GRID // 2),
                                     np.geomspace(lo, w2, GRID // 2), [w1, w2]]))
    vals = np.array([_sigma_min(A, B, C, D, w) for w in grid])
    k = int(np.argmin(vals))
    best, wbest = float(vals[k]), float(grid[k])
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if b > a:
        res = minimize_scalar(lambda w: _sigma_min(A, B, C, D, w), bounds=(a, b),
                              method="bounded", options={"xatol": 1e-10 * max(b, 1.0)})
        if res.fun < best:
            best, wbest = float(res.fun), float(res.x)
    return best, wbest


def energy_to_peak(A, B, C, D) -> float:
    """sup ‖y(t)‖₂ / ‖d‖₂ with zero initial state ([Wilson1989]):
    sqrt(λ_max(C W_c Cᵀ)), A W_c + W_c Aᵀ + B Bᵀ = 0; ``inf`` when D ≠ 0."""
    from scipy.linalg import solve_continuous_lyapunov

    if np.any(D):
        return math.inf
    Wc = solve_continuous_lyapunov(A, -B @ B.T)
    M = C @ ((Wc + Wc.T) / 2) @ C.T
    return float(np.sqrt(max(np.max(np.linalg.eigvalsh((M + M.T) / 2)), 0.0)))


def peak_to_peak(A, B, C, D) -> float:
    """An upper bound of the peak-to-peak gain sup_t ‖y(t)‖₂ / sup_t ‖d(t)‖₂ (zero
    initial state), A Hurwitz: the L1 norm of the impulse response,
    ‖D‖₂ + ∫₀^∞ ‖C e^{A t} B‖₂ dt ([Dahleh1995] ch. 5, with Euclidean norms at each
    t: ‖y(t)‖ ≤ ‖D‖ ‖d(t)‖ + ∫ ‖h(τ)‖ ‖d(t − τ)‖ dτ).  The integral on [0, T] by
    Simpson's rule on doubling intervals from 1/‖A‖ (:data:`PP_POINTS` steps each, the
    state stepped exactly by e^{A Δ}), each with its Richardson error estimate
    |S_m − S_{m/2}| added; the tail on [T, ∞) by the rigorous bound

        ∫_T^∞ ‖C e^{A t} B‖₂ dt ≤ sqrt(tr(Mᵀ X M) / (2 c)),   M = e^{A T} B,
        (A + c I)ᵀ X + X (A + c I) + Cᵀ C = 0,   c = σ/2,

    σ = −max Re λ(A) (Cauchy–Schwarz with the weight e^{−c t}; ‖·‖₂ ≤ ‖·‖_F), T
    doubled from 10/σ until the tail is below :data:`PP_TAIL` of the integral."""
    from scipy.linalg import expm, solve_continuous_lyapunov

    A, B, C = (np.asarray(X, dtype=float) for X in (A, B, C))
    static = float(np.linalg.norm(D, 2)) if np.size(D) else 0.0
    if not np.any(B) or not np.any(C):
        return static
    sigma = -float(np.max(np.linalg.eigvals(A).real))
    if not sigma > 0:
        return math.inf
    c = sigma / 2
    X = solve_continuous_lyapunov((A + c * np.eye(A.shape[0])).T, -C.T @ C)

    def tail(T, Y):                                  # Y = e^{A T}
        M = Y @ B
        return math.sqrt(max(float(np.trace(M.T @ X @ M)), 0.0) / (2 * c))

    def piece(a, b, Y):                              # ∫_a^b ‖C e^{A t} B‖ dt, Y = e^{A a}
        m = PP_POINTS
        Phi = expm(A * ((b - a) / m))
        Ys = [Y]
        for _ in range(m):
            Ys.append(Ys[-1] @ Phi)
        v = np.linalg.norm(C @ np.array(Ys) @ B, 2, axis=(1, 2))
        S = (b - a) / (3 * m) * (v[0] + v[-1] + 4 * v[1:-1:2].sum() + 2 * v[2:-1:2].sum())
        S2 = (b - a) / (1.5 * m) * (v[0] + v[-1] + 4 * v[2:-1:4].sum() + 2 * v[4:-1:4].sum())
        return S + abs(S - S2), Ys[-1]

    T = 10.0 / sigma
    edges, t = [0.0], 1.0 / max(float(np.linalg.norm(A, 2)), sigma)
    while t < T:
        edges.append(t)
        t *= 2
    edges.append(T)
    body, Y = 0.0, np.eye(A.shape[0])
    for a, b in zip(edges[:-1], edges[1:]):
        val, Y = piece(a, b, Y)
        body += val
    while tail(T, Y) > PP_TAIL * body and T < 1e4 / sigma:   # the tail against the integral
        val, Y = piece(T, 2 * T, Y)
        body, T = body + val, 2 * T
    return static + body + tail(T, Y)


def recomputed_bounds(plant: LinearModel, L, V, s: _Setup) -> dict[str, float]:
    """γ_true, β_true (and where they are attained) of the exported L and V."""
    sd, sf = residual_systems(plant, L, V, s.E_d, s.D_d, s.E_f, s.D_f)
    beta, w_beta = h_minus(*sf, s.band)
    return {"gamma_true": hinf_norm(*sd), "beta_true": beta, "omega_beta": w_beta,
            "energy_to_peak": energy_to_peak(*sd), "peak_to_peak": peak_to_peak(*sd)}


# --------------------------------------------------------------------------
# the LMI steps: small SDPs handed to Clarabel directly
# --------------------------------------------------------------------------
# Each LMI is an affine matrix function F(x) of the unknowns' coordinates x, taken
# from numpy evaluations at x = 0 and at the unit vectors (exact for an affine F);
# F(x) ≼ −ε I goes to Clarabel's PSD-triangle cone, a Hermitian F through its real
# embedding [[Re F, −Im F], [Im F, Re F]].  Building the same programs with cvxpy
# costs 0.15–0.2 s of canonicalization per program (and 2 s to import cvxpy), about
# 100 times the solve; see the report's solve_time.

class _SDP:
    """Unknowns (symmetric, Hermitian, general matrices, scalars) and LMIs over them."""

    def __init__(self):
        self.blocks: list[tuple[str, str, tuple[int, int], int]] = []
        self.size = 0
        self.rows: list[tuple[np.ndarray, np.ndarray, int]] = []

    def var(self, name: str, kind: str, shape=(1, 1)) -> None:
        r, c = shape
        k = {"sym": r * (r + 1) // 2, "herm": r * r, "mat": r * c, "scalar": 1}[kind]
        self.blocks.append((name, kind, shape, self.size))
        self.size += k

    def values(self, x: np.ndarray) -> dict:
        out = {}
        for name, kind, (r, c), at in self.blocks:
            if kind == "scalar":
                out[name] = float(x[at])
            elif kind == "mat":
                out[name] = x[at:at + r * c].reshape(r, c)
            else:
                iu, ju = _triu(r)
                S = np.zeros((r, r))
                S[iu] = x[at:at + iu[0].size]
                S = S + np.triu(S, 1).T
                if kind == "herm":
                    K = np.zeros((r, r))
                    K[ju] = x[at + iu[0].size:at + r * r]
                    S = S + 1j * (K - K.T)
                out[name] = S
        return out

    def lmi(self, F, eps: float) -> None:
        """F(values) ≼ −eps I, F affine in the unknowns."""
        F0 = _real(F(self.values(np.zeros(self.size))))
        N = F0.shape[0]
        b = _svec(-F0 - eps * np.eye(N))
        A = np.empty((b.size, self.size))
        for i in range(self.size):
            e = np.zeros(self.size)
            e[i] = 1.0
            A[:, i] = _svec(_real(F(self.values(e))) - F0)
        self.rows.append((A, b, N))

    def solve(self, objective: str, *, observer: str, what: str, tried: str) -> dict:
        """Minimize the scalar ``objective``; SolverError unless Clarabel solves it."""
        import clarabel
        import scipy.sparse as sp

        A = sp.csc_matrix(np.vstack([a for a, _, _ in self.rows]))
        b = np.concatenate([bb for _, bb, _ in self.rows])
        cones = [clarabel.PSDTriangleConeT(N) for _, _, N in self.rows]
        q = np.zeros(self.size)
        q[next(at for nm, _, _, at in self.blocks if nm == objective)] = 1.0
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        sol = clarabel.DefaultSolver(sp.csc_matrix((self.size, self.size)), q, A, b, cones,
                                     settings).solve()
        status = str(sol.status)
        self.status = status
        if status not in ("Solved", "AlmostSolved"):    # the bounds are re-checked anyway
            hint = ("the LMIs are infeasible" if "Infeasible" in status
                    else "the solver stopped short of its accuracy")
            raise _lmi.solver_failure(observer, what, f"clarabel status {status!r} ({hint}); "
                                      f"tried {tried}")
        self.solve_time = getattr(self, "solve_time", 0.0) + float(sol.solve_time)
        return self.values(np.asarray(sol.x, dtype=float))


@functools.lru_cache(maxsize=32)
def _triu(r: int):
    """The upper-triangle indices of an r × r matrix, with and without the diagonal."""
    return np.triu_indices(r), np.triu_indices(r, 1)


def _real(F: np.ndarray) -> np.ndarray:
    """F made symmetric; a complex Hermitian F as its real embedding."""
    F = (F + F.conj().T) / 2
    if np.iscomplexobj(F):
        return np.block([[F.real, -F.imag], [F.imag, F.real]])
    return F


def _svec(M: np.ndarray) -> np.ndarray:
    """Clarabel's vectorization: the upper triangle by columns, off-diagonals × √2."""
    i, j = np.triu_indices(M.shape[0])
    order = np.lexsort((i, j))
    i, j = i[order], j[order]
    return M[i, j] * np.where(i == j, 1.0, np.sqrt(2.0))


def _brl(P1, A_L, B_d, C, D_d, W, g):
    """The bounded-real LMI matrix of ‖V G_d‖∞² < g (W = Vᵀ V, [Boyd1994] §2.7.3)."""
    k = B_d.shape[1]
    X = P1 @ A_L
    return np.block([[X + X.T + C.T @ W @ C, P1 @ B_d + C.T @ W @ D_d],
                     [(P1 @ B_d + C.T @ W @ D_d).T, D_d.T @ W @ D_d - g * np.eye(k)]])


def _gkyp(P2, Q2, top, top0, C, D_f, W, band):
    """The GKYP LMI matrix of σ_min(V G_f(jω)) ≥ 1 on the band ([Iwasaki2005]
    Theorem 1), ``top`` = [A_L B_f]; −topᵀ Q₂ top is replaced by its tangent at
    ``top0`` (exact when top0 = top, conservative otherwise, Q₂ ≽ 0)."""
    w1, w2 = band
    n, nq = top.shape
    bot = np.eye(n, nq)
    if w1 == 0:
        R, S = P2, w2 * w2 * Q2                       # [[−Q, P], [P, ω2² Q]]
    else:
        R, S = P2 + 1j * (w1 + w2) / 2 * Q2, -w1 * w2 * Q2
    quad = top.T @ Q2 @ top0 + top0.T @ Q2 @ top - top0.T @ Q2 @ top0
    CD = np.hstack([C, D_f])
    Pi = np.zeros((nq, nq))
    Pi[n:, n:] = np.eye(nq - n)
    return (-quad + top.T @ R @ bot + bot.T @ R.conj().T @ top + bot.T @ S @ bot
            - CD.T @ W @ CD + Pi)


def _region(P3, P4, A_L, alpha: float, radius: float):
    """The decay and disk LMIs ([Chilali1996]) of A_L with Lyapunov matrices P3, P4."""
    X = P4 @ A_L
    return (P3 @ A_L + A_L.T @ P3 + 2 * alpha * P3,
            np.block([[-radius * P4, X.T], [X, -radius * P4]]))


def _start(plant, s: _Setup, observer: str) -> np.ndarray:
    """Step 0: the H∞ filter with V = I, a common P and Y = P L ([Gahinet1994])."""
    n, p = plant.n, plant.p
    A, C, I_p = plant.A, plant.C, np.eye(plant.p)
    sdp = _SDP()
    sdp.var("P", "sym", (n, n))
    sdp.var("Y", "mat", (n, p))
    sdp.var("g", "scalar")

    def AL(v):       # P A_L with A_L = A − P⁻¹ Y C
        return v["P"] @ A - v["Y"] @ C

    sdp.lmi(lambda v: -v["P"], EPS_LMI)
    sdp.lmi(lambda v: -v["g"] * np.eye(1), 0.0)
    sdp.lmi(lambda v: _brl(np.eye(n), AL(v), v["P"] @ s.E_d - v["Y"] @ s.D_d, C, s.D_d,
                           I_p, v["g"]), EPS_LMI)
    sdp.lmi(lambda v: AL(v) + AL(v).T + 2 * s.alpha * v["P"], EPS_LMI)
    sdp.lmi(lambda v: np.block([[-s.radius * v["P"], AL(v).T], [AL(v), -s.radius * v["P"]]]),
            EPS_LMI)
    got = sdp.solve("g", observer=observer, what="H-infinity filter LMI (start, V = I)",
                    tried=f"alpha = {s.alpha:g}, radius = {s.radius:g}")
    return np.linalg.solve(got["P"], got["Y"]), sdp.solve_time


def _v_step(plant, s: _Setup, L: np.ndarray, observer: str):
    """Step 1: (W, P₁, P₂, Q₂, γ²) for the fixed gain L (exact for that L)."""
    n, p = plant.n, plant.p
    C = plant.C
    A_L = plant.A - L @ C
    top = np.hstack([A_L, s.E_f - L @ s.D_f])
    herm = "herm" if s.band[0] > 0 else "sym"
    sdp = _SDP()
    for nm, kind, shape in (("P1", "sym", (n, n)), ("P2", herm, (n, n)), ("Q2", herm, (n, n)),
                            ("W", "sym", (p, p)), ("g", "scalar", (1, 1))):
        sdp.var(nm, kind, shape)
    sdp.lmi(lambda v: -v["P1"], EPS_LMI)
    sdp.lmi(lambda v: -v["Q2"], 0.0)
    sdp.lmi(lambda v: -v["W"], 0.0)
    sdp.lmi(lambda v: _brl(v["P1"], A_L, s.E_d - L @ s.D_d, C, s.D_d, v["W"], v["g"]),
            EPS_LMI)
    sdp.lmi(lambda v: _gkyp(v["P2"], v["Q2"], top, top, C, s.D_f, v["W"], s.band), EPS_LMI)
    got = sdp.solve("g", observer=observer, what="H-/H-infinity LMI (V step)", tried=_tried(s))
    got["W"] = _psd(got["W"])
    got["solve_time"] = sdp.solve_time
    return got


def _l_step(plant, s: _Setup, L0: np.ndarray, fix: dict, observer: str):
    """Step 2: (L, W, γ²) with P₁, P₂, Q₂ fixed, the concave term linearized at L0,
    the region with the Lyapunov matrices of A − L0 C."""
    from scipy.linalg import solve_continuous_lyapunov, solve_discrete_lyapunov

    n, p = plant.n, plant.p
    A, C = plant.A, plant.C
    A0 = A - L0 @ C
    P3 = _sym(solve_continuous_lyapunov((A0 + s.alpha * np.eye(n)).T, -np.eye(n)))
    P4 = _sym(solve_discrete_lyapunov(A0.T / s.radius, np.eye(n)))
    top0 = np.hstack([A0, s.E_f - L0 @ s.D_f])
    sdp = _SDP()
    sdp.var("L", "mat", (n, p))
    sdp.var("W", "sym", (p, p))
    sdp.var("g", "scalar")
    top = lambda v: np.hstack([A - v["L"] @ C, s.E_f - v["L"] @ s.D_f])  # noqa: E731
    sdp.lmi(lambda v: -v["W"], 0.0)
    sdp.lmi(lambda v: _brl(fix["P1"], A - v["L"] @ C, s.E_d - v["L"] @ s.D_d, C, s.D_d,
                           v["W"], v["g"]), EPS_LMI)
    sdp.lmi(lambda v: _gkyp(fix["P2"], fix["Q2"], top(v), top0, C, s.D_f, v["W"], s.band),
            EPS_LMI)
    sdp.lmi(lambda v: _region(P3, P4, A - v["L"] @ C, s.alpha, s.radius)[0], EPS_LMI)
    sdp.lmi(lambda v: _region(P3, P4, A - v["L"] @ C, s.alpha, s.radius)[1], EPS_LMI)
    got = sdp.solve("g", observer=observer, what="H-/H-infinity LMI (L step)", tried=_tried(s))
    return got["L"], got["g"], sdp.solve_time



def _tried(s: _Setup) -> str:
    return (f"band [{s.band[0]:g}, {s.band[1]:g}] rad/s, alpha = {s.alpha:g}, "
            f"radius = {s.radius:g}; widen the region or change the band")


def _sym(X):
    X = np.asarray(X, dtype=float)
    return (X + X.T) / 2


def _herm(X):
    X = np.asarray(X)
    return (X + X.conj().T) / 2


def _psd(X):
    w, U = np.linalg.eigh(_sym(X))
    return (U * np.clip(w, 0.0, None)) @ U.T


def _psd_h(X):
    w, U = np.linalg.eigh(_herm(X))
    return (U * np.clip(w, 0.0, None)) @ U.conj().T


def _sqrt_psd(W):
    w, U = np.linalg.eigh(_sym(W))
    return (U * np.sqrt(np.clip(w, 0.0, None))) @ U.T


# --------------------------------------------------------------------------
# the design
# --------------------------------------------------------------------------

def unified_solution(plant: LinearModel, E_d, D_d):
    """The unified solution ([Ding2008] §7.2, Theorem 7.6) for D_d of full row rank:
    L = (Y Cᵀ + E_d D_dᵀ) R⁻¹, V = R^(−1/2), R = D_d D_dᵀ, Y ≥ 0 the stabilizing
    solution of the filter Riccati equation

        A Y + Y Aᵀ − (Y Cᵀ + E_d D_dᵀ) R⁻¹ (C Yᵀ + D_d E_dᵀ) + E_d E_dᵀ = 0,

    so that G_rd is co-inner (‖G_rd‖∞ = 1) and σ_i(G_rf(jω)) is maximal at every ω:
    the optimum of every H−/H∞ ratio, on every band.  Returns (L, V) or None when
    D_d D_dᵀ is singular."""
    from scipy.linalg import solve_continuous_are

    R = D_d @ D_d.T
    w = np.linalg.eigvalsh(R) if R.size else np.zeros(0)
    if not w.size or w[0] <= 1e-12 * max(w[-1], 1e-300):
        return None
    S = E_d @ D_d.T
    Y = solve_continuous_are(plant.A.T, plant.C.T, E_d @ E_d.T, R, s=S)
    L = np.linalg.solve(R, (Y @ plant.C.T + S).T).T
    wr, U = np.linalg.eigh(R)
    return L, (U / np.sqrt(wr)) @ U.T


def _scaled(plant: LinearModel, s: _Setup, tau: float):
    """The plant and setup in the time scale t/tau (A/tau, E/tau, frequencies/tau): the
    norms of G_rd and G_rf at corresponding frequencies are unchanged, L scales by 1/tau,
    and the LMI data become of order 1."""
    sp = SimpleNamespace(A=plant.A / tau, C=plant.C, n=plant.n, p=plant.p)
    return sp, replace(s, E_d=s.E_d / tau, E_f=s.E_f / tau, alpha=s.alpha / tau,
                       radius=s.radius / tau, band=(s.band[0] / tau, s.band[1] / tau))


def _in_region(plant, s: _Setup, L) -> bool:
    lam = np.linalg.eigvals(plant.A - L @ plant.C)
    return bool(np.all(lam.real < -s.alpha) and np.all(np.abs(lam) < s.radius))


def _unified_starts(plant, s: _Setup) -> list[np.ndarray]:
    """Candidate gains from :func:`unified_solution`: of the problem itself where
    D̄ D̄ᵀ is invertible (the optimum), else of the problem regularized by a
    fictitious measurement noise ε I (D̄_ε = [D̄ ε I], Ē_ε = [Ē 0]) for
    ε = ε₀ 10^(−k), k = 0 … :data:`REG_STEPS` − 1, ε₀ = ‖C‖ ‖Ē‖ / a_min + ‖D̄‖ (the
    size of the disturbance in the outputs).  The true G_rd is a block of the
    regularized one, so each candidate's ratio is at least the regularized
    optimum, which grows as ε decreases; the fault channel decides which ε is
    best (small ε: high gain, good for actuator faults; large ε: a slow observer
    that does not follow a sensor fault).  Only gains with poles in the region."""
    got = unified_solution(plant, s.E_d, s.D_d)
    if got is not None:
        return [got[0]] if _in_region(plant, s, got[0]) else []
    a_min = plant_rates(plant.A)[0]
    eps0 = (np.linalg.norm(plant.C, 2) * np.linalg.norm(s.E_d, 2) / a_min
            + np.linalg.norm(s.D_d, 2))
    out = []
    for k in range(REG_STEPS):
        e = eps0 * 10.0 ** (-k)
        E = np.hstack([s.E_d, np.zeros((plant.n, plant.p))])
        D = np.hstack([s.D_d, e * np.eye(plant.p)])
        got = unified_solution(plant, E, D)
        if got is not None and _in_region(plant, s, got[0]):
            out.append(got[0])
    return out


def _schur_bound(M, k: int) -> float:
    """λ_max(M₂₂ − M₂₁ M₁₁⁻¹ M₁₂) of the Hermitian M with its last k rows and columns
    as the second block; ``inf`` unless M₁₁ ≺ 0 (M + t diag(0, I_k) ≺ 0 ⇔ M₁₁ ≺ 0 and
    t < −that)."""
    M = _herm(M)
    m = M.shape[0] - k
    M11, M12, M22 = M[:m, :m], M[:m, m:], M[m:, m:]
    if m and not np.linalg.eigvalsh(M11)[-1] < 0:
        return math.inf
    S = M22 - (M12.conj().T @ np.linalg.solve(M11, M12) if m else 0.0)
    return float(np.linalg.eigvalsh(_herm(S))[-1])


def _certify(plant, s: _Setup, L, fix) -> tuple[float, float]:
    """(γ², β²) certified by the bounded-real and GKYP matrices of the module docstring
    evaluated in floating point at the exported L and W and the V step's P₁, P₂ and
    Q₂ (Q₂ projected onto Q₂ ≽ 0, as [Iwasaki2005] requires): the smallest γ² and
    the largest β² for which both are negative definite (:func:`_schur_bound`), with
    a margin of :data:`CERT_MARGIN` × the matrices' norm for the rounding of the
    evaluation.  The solver's own γ², β² = 1 hold only to its tolerance; these hold
    exactly (up to that rounding), over all frequencies and the whole band, so
    γ_true ≤ γ and β_true ≥ β.  Where the solver's point misses negative
    definiteness of the first block by its tolerance, P₁ and P₂ are moved along
    t X, X the Lyapunov matrix of A − L C (A_Lᵀ X + X A_L = −I, which adds −t I to
    that block), t on a geometric grid, and the best certificate is kept.
    (nan, nan) when none certifies."""
    from scipy.linalg import solve_continuous_lyapunov

    W, Q2 = _psd(fix["W"]), _psd_h(fix["Q2"])
    A_L = plant.A - L @ plant.C
    B_d, B_f = s.E_d - L @ s.D_d, s.E_f - L @ s.D_f
    k_d, k_f = B_d.shape[1], B_f.shape[1]
    X = _sym(solve_continuous_lyapunov(A_L.T, -np.eye(plant.n)))
    top = np.hstack([A_L, B_f])
    scale = max(1.0, float(np.linalg.norm(fix["P1"], 2)), float(np.linalg.norm(fix["P2"], 2)))
    g2 = b2 = math.nan
    for t in [0.0] + [scale * 10.0 ** -k for k in range(10, 2, -1)]:
        Mb = _brl(fix["P1"] + t * X, A_L, B_d, plant.C, s.D_d, W, 0.0)
        Mf = _gkyp(fix["P2"] + t * X, Q2, top, top, plant.C, s.D_f, W, s.band)
        Mf[-k_f:, -k_f:] -= np.eye(k_f)                 # β² = 0: M_f + β² diag(0, I)
        g = _schur_bound(Mb, k_d) + CERT_MARGIN * max(1.0, float(np.linalg.norm(Mb, 2)))
        b = -_schur_bound(Mf, k_f) - CERT_MARGIN * max(1.0, float(np.linalg.norm(Mf, 2)))
        if math.isfinite(g) and not g >= g2:
            g2 = max(g, 0.0)
        if math.isfinite(b) and b > 0 and not b <= b2:
            b2 = b
    if math.isnan(g2) or math.isnan(b2):
        return math.nan, math.nan
    return g2, b2


def _ratio2(fix) -> float:
    return fix["b2"] / fix["g2"] if fix["g2"] > 0 else math.inf


def _v_certified(sp, ss, L, name):
    fix = _v_step(sp, ss, L, name)
    fix["g2"], fix["b2"] = _certify(sp, ss, L, fix)
    return fix


def _iterate(plant: LinearModel, s: _Setup, name: str, start: bool = False):
    """(L, the last V step, the certified β²/γ² of each accepted iterate, solve time):
    steps 0–2 of the module docstring in the time scale tau = the fastest plant pole
    modulus.  The start is the best (after a V step) of the candidates of
    :func:`_unified_starts` and the H∞ filter (``start`` = True: the H∞ filter
    only); an L step is accepted when the certified ratio grows, and the iteration
    stops when it grows by less than :data:`REL_TOL` relative."""
    tau = plant_rates(plant.A)[1]
    sp, ss = _scaled(plant, s, tau)
    L0, t_solve = _start(sp, ss, name)
    starts = [L0] + ([] if start else _unified_starts(sp, ss))
    fix, L = None, None
    for cand in starts:
        got = _v_certified(sp, ss, cand, name)
        t_solve += got["solve_time"]
        if math.isfinite(got["g2"]) and (fix is None or _ratio2(got) > _ratio2(fix)):
            L, fix = cand, got
    if fix is None:
        raise _lmi.solver_failure(name, "H-/H-infinity LMI (V step)",
                                  "no start gives a certified bound; " + _tried(s))
    history = [_ratio2(fix)]
    for _ in range(s.iterations):
        try:
            L_new, _, t_l = _l_step(sp, ss, L, fix, name)
            fix_new = _v_certified(sp, ss, L_new, name)
        except SolverError:
            break                    # the linearized step failed: keep the last iterate
        t_solve += t_l + fix_new["solve_time"]
        if not (math.isfinite(fix_new["g2"]) and _ratio2(fix_new) > _ratio2(fix)):
            break                    # no progress (solver accuracy): keep the last iterate
        improved = _ratio2(fix_new) > (1 + REL_TOL) * _ratio2(fix)
        L, fix = L_new, fix_new
        history.append(_ratio2(fix))
        if not improved:
            break
    return L * tau, fix, history, t_solve


def _threshold_note(s: _Setup, e2p: float) -> str:
    if s.amplitude is not None:
        return ("threshold = peak-to-peak bound x amplitude: sup ||r(t)|| for "
                "sup ||d(t)|| <= amplitude, zero initial error")
    if math.isfinite(e2p):
        return ("threshold = energy-to-peak gain x energy: sup ||r(t)|| for ||d||_2 <= "
                "energy, zero initial error")
    return ("no energy-to-peak bound (the noise reaches r directly): set amplitude for "
            "amplitude-bounded d, or use the scenario's Monte-Carlo threshold")


def design(plant: LinearModel, name: str, options: Mapping[str, Any]) -> Design:
    """The H−/H∞ fault-detection observer (matrices ``L``, ``V``; module docstring).

    Raises SpecError for a bad option, ConditionError for a failing existence
    condition or a re-computed bound that the LMI's does not cover, SolverError
    for an infeasible LMI.
    """
    plant = continuous_plant(plant)
    s = _setup(plant, options)
    conds = require(name, _conditions(plant, s))
    L, fix, history, t_solve = _iterate(plant, s, name)
    V = _sqrt_psd(fix["W"])
    nv = float(np.linalg.norm(V, 2))
    if not nv > 0:
        raise SpecError(f"observer {name!r}: the residual weight V is 0", key="noise")
    V = V / nv
    gamma, beta = math.sqrt(fix["g2"]) / nv, math.sqrt(fix["b2"]) / nv
    got = recomputed_bounds(plant, L, V, s)
    checks = (
        Condition("gamma_true <= gamma", got["gamma_true"] <= gamma * (1 + CHECK_TOL),
                  f"re-computed ||G_rd||_inf = {got['gamma_true']:.6g}, LMI bound gamma = "
                  f"{gamma:.6g}", {"gamma_true": got["gamma_true"], "gamma": gamma}),
        Condition("beta_true >= beta", got["beta_true"] >= beta * (1 - CHECK_TOL),
                  f"re-computed min sigma_min(G_rf(j omega)) on the band = "
                  f"{got['beta_true']:.6g} at omega = {got['omega_beta']:.6g} rad/s, LMI "
                  f"bound beta = {beta:.6g}", {"beta_true": got["beta_true"], "beta": beta}))
    conds = require(name, conds + checks)
    e2p, p2p = got["energy_to_peak"], got["peak_to_peak"]
    scalars = {"gamma": gamma, "beta": beta, "omega_1": s.band[0], "omega_2": s.band[1],
               "alpha": s.alpha, "radius": s.radius, "peak_to_peak": p2p}
    if math.isfinite(e2p):
        scalars.update(energy_to_peak=e2p)
    if s.amplitude is not None:
        scalars.update(amplitude=s.amplitude, threshold=p2p * s.amplitude)
    else:
        scalars.update(energy=s.energy)
        if math.isfinite(e2p):
            scalars.update(threshold=e2p * s.energy)
    report = {"gamma_lmi": gamma, "beta_lmi": beta, "ratio": beta / gamma if gamma else math.inf,
              "gamma_true": got["gamma_true"], "beta_true": got["beta_true"],
              "omega_beta": got["omega_beta"], "faults": list(s.faults),
              "disturbances": list(plant.unknown_inputs) + (
                  [f"noise_{o}" for o in plant.outputs] if s.noise else []),
              "iterations": len(history) - 1,
              "ratio_history": [math.sqrt(h) for h in history],
              "gamma_solver": math.sqrt(fix["g"]) / nv, "beta_solver": 1.0 / nv,
              "solver": "clarabel", "solve_time": t_solve,
              "scheme": ("best of the H-infinity filter and the (regularized) unified "
                         "solution as start, then alternating V and L LMI steps; "
                         "certified bounds"),
              "threshold_note": _threshold_note(s, e2p)}
    mats = {"L": L, "V": V}
    if s.noise:
        mats["D_n"] = s.D_d[:, plant.E_d.shape[1]:]
    A_L = plant.A - L @ plant.C
    return finish(name, KIND, plant, mats, scalars=scalars,
                  observer_poles=np.linalg.eigvals(A_L), conditions=conds, report=report,
                  error_dynamics=A_L, discrete_possible=False)
