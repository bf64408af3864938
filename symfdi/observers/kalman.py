"""Kalman observer: steady-state gains and the time-varying filter
([Thesis] §4.3.2, Eqs 4.22–4.31).

Notation (docs/design-file.md; the thesis writes F for A and H for C):

    x' = A x + B u + G w,   y = C x + D u + v     (x[k+1] = ... when sampled)

with process noise ``w`` of covariance ``Q`` (g × g), measurement noise ``v``
of covariance ``R`` (p × p) and the noise input ``G`` (n × g, default I).

Steady state
------------
continuous
    P solves the CARE ``A P + P Aᵀ − P Cᵀ R⁻¹ C P + G Q Gᵀ = 0`` (the control
    Riccati equation of the dual pair, ``scipy.linalg.solve_continuous_are(Aᵀ,
    Cᵀ, G Q Gᵀ, R)``; solved by SLICOT SB02MD), ``L = P Cᵀ R⁻¹``; the
    observer is that of the Luenberger kind, ``x̂' = A x̂ + B u + L (y − C x̂
    − D u)``.
discrete
    P is the a-priori (predicted) covariance, solving the DARE
    ``P = A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + G Q Gᵀ``
    (``solve_discrete_are(Aᵀ, Cᵀ, G Q Gᵀ, R)``; solved by SLICOT SB02OD);
    ``K = P Cᵀ (C P Cᵀ + R)⁻¹`` is the measurement-update gain (Eq 4.29 at
    steady state) and ``L = A K`` the one-step predictor gain: ``x̂[k+1|k] = A x̂[k|k−1] + B u + L (y − C
    x̂[k|k−1] − D u)``.

Conditions: R > 0 (judged against the scale of the output noise, see
:func:`r_positive`), Q ≥ 0, (A, C) detectable and (A, G Q^½) without
uncontrollable modes on the imaginary axis (unit circle): then the Riccati
equation has a unique stabilizing solution P ≥ 0 ([Kucera1972];
[Anderson1979] §4.4).

Options: ``Q`` (default I), ``R`` (default I), ``G`` (default I, n × n).  A
number is a multiple of I, a flat list a diagonal.

Recursive filter
----------------
``steady = false`` (discrete only; default ``true``) designs the time-varying
filter of [Thesis] Eqs 4.25–4.31 ([Anderson1979] ch. 3; [Simon2006] ch. 5):
predict/correct with the covariance P_k started at ``P0`` (the a-priori
covariance P[0|−1]; matrix, flat list = diagonal, number = multiple of I;
default I; symmetric ≥ 0), gain ``K_k = P[k|k−1] Cᵀ (C P[k|k−1] Cᵀ + R)⁻¹``,
P[k|k] in Joseph's form.  The design is the steady-state one (same conditions,
same ``L``, ``K``, ``P``: the limit of K_k and L_k = A K_k, exported for
comparison) plus ``P0`` and the scalar ``steady = 0``; the equations are
:class:`symfdi.observers.form.KalmanRecursion`.  A steady-state design is
unchanged (no ``steady``, no ``P0``).

The same recursion as an immutable value for interactive use is
:class:`KalmanFilter`.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple

import numpy as np
import scipy.linalg as sla

from symfdi import _validate
from symfdi._numerics import EPS, freeze, norm2, real_schur, single_blas_thread
from symfdi.analysis import explain
from symfdi.analysis.conditions import Condition, require, with_hint
from symfdi.analysis.observability import (detectable, fmt_list, is_stable,
                                           no_uncontrollable_boundary_modes,
                                           positive_semidefinite)
from symfdi.errors import SolverError, SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import _options
from symfdi.observers._gain import check_time
from symfdi.observers._warnings import finish
from symfdi.observers.base import Design
from symfdi.observers.form import KalmanRecursion

__all__ = ["KEYS", "conditions", "validate", "design", "r_positive", "KalmanFilter"]

KIND = "kalman"
KEYS = frozenset({"Q", "R", "G", "steady", "P0"})


# ---------------------------------------------------------------------------
# options
def _symmetric(M: np.ndarray, key: str) -> np.ndarray:
    scale = max(1.0, float(np.max(np.abs(M)))) if M.size else 1.0
    asym = float(np.max(np.abs(M - M.T))) if M.size else 0.0
    if asym > 1e3 * EPS * scale:
        raise SpecError(f"must be symmetric (a covariance); max |{key} - {key}ᵀ| = {asym:.3g}",
                        key=key)
    return (M + M.T) / 2


def _parse(plant: LinearModel, options: Mapping[str, Any]):
    _options.check_keys(options, KEYS, KIND)
    discrete = check_time(plant, options)
    n, p = plant.n, plant.p
    if "G" in options:
        raw = options["G"]
        try:
            shape = np.shape(np.array(raw, dtype=float))
        except (TypeError, ValueError, OverflowError):
            shape = ()
        g = shape[1] if len(shape) == 2 else n   # a number or a flat list: n x n
        G = _options.parse_matrix(raw, "G", (n, g))
    else:
        G = np.eye(n)
    g = G.shape[1]
    Q = _symmetric(_options.parse_matrix(options.get("Q", 1.0), "Q", (g, g)), "Q")
    R = _symmetric(_options.parse_matrix(options.get("R", 1.0), "R", (p, p)), "R")
    _finite_noise(Q, R, G)
    return discrete, Q, R, G, "G" in options


def _parse_recursive(plant: LinearModel, options: Mapping[str, Any], discrete: bool):
    """``P0`` of the recursive filter (``steady = false``), or None for the steady-state
    design; refuses ``steady = false`` in continuous time and ``P0`` without it."""
    steady = _validate.boolean(options.get("steady", True), "steady")
    if steady:
        if "P0" in options:
            raise SpecError("is the initial covariance of the recursive filter, used only with "
                            "steady = false; remove it or set steady = false", key="P0")
        return None
    if not discrete:
        raise SpecError('is false (the recursive filter of Eqs 4.25–4.31), which is discrete '
                        'only, but the observer is continuous; set time = "discrete" (with '
                        'plant.sample_time) or leave steady = true', key="steady")
    n = plant.n
    P0 = _symmetric(_options.parse_matrix(options.get("P0", 1.0), "P0", (n, n)), "P0")
    w = np.linalg.eigvalsh(P0) if n else np.zeros(0)
    if w.size and not (np.all(np.isfinite(w)) and w[0] >= -n * EPS * max(1.0, abs(w[-1]))):
        raise SpecError(f"must be a covariance, symmetric ≥ 0; its smallest eigenvalue is "
                        f"{w[0]:.3g}; give a positive semidefinite P0 (default I)", key="P0")
    return P0


#: Entries below this bound (times the order) cannot give an eigenvalue or a
#: spectral norm that overflows (``|λ| ≤ ‖M‖₂ ≤ n max |m_ij|``).
_SAFE_ENTRY = 1e300


def _surely_finite(M: np.ndarray) -> bool:
    """Every entry finite and ``n max |m_ij| ≤ _SAFE_ENTRY``: then the
    eigenvalues and ‖M‖₂ are finite without computing them."""
    return bool(M.size == 0 or (np.all(np.isfinite(M))
                                and np.abs(M).max() * max(M.shape) <= _SAFE_ENTRY))


def _finite_noise(Q: np.ndarray, R: np.ndarray, G: np.ndarray) -> None:
    """Refuse a noise model whose own numbers overflow: the eigenvalues of Q
    and R, or ``G Q Gᵀ`` (the process-noise covariance the Riccati equation
    uses), not finite.  Moderate entries (:func:`_surely_finite`) pass
    without a decomposition."""
    with np.errstate(all="ignore"):
        for M, key in ((Q, "Q"), (R, "R")):
            if _surely_finite(M):
                continue
            if M.size and not np.all(np.isfinite(np.linalg.eigvalsh(M))):
                raise SpecError(f"its eigenvalues overflow (largest entry {np.max(np.abs(M)):.3g});"
                                f" scale the noise model down (Q and R together)", key=key)
        W = G @ Q @ G.T
        if _surely_finite(W):
            return
        if not np.all(np.isfinite(W)) or (W.size and not np.isfinite(norm2(W))):
            size = np.float64(norm2(G)) ** 2 * norm2(Q)
            raise SpecError(f"G Q Gᵀ overflows (‖G‖₂² ‖Q‖₂ = {size:.3g}); "
                            "scale the noise model down (Q and R together)",
                            key="G" if norm2(G) > 1 else "Q")


def r_positive(C: np.ndarray, R: np.ndarray, W: np.ndarray) -> Condition:
    """Condition ``R > 0``, judged against the scale of the other data.

    R must be numerically nonsingular by itself (``λ_min(R) > p ε ‖R‖₂``, the
    bound of a rank decision) and not negligible against the data it is
    combined with: the Riccati solvers form ``Cᵀ R⁻¹ C`` and its product with
    ``W = G Q Gᵀ`` (the Hamiltonian of the CARE, the symplectic pencil of the
    DARE), so ``‖C‖₂² max(1, ‖W‖₂) / λ_min(R)`` must be finite.  R = 1e-320·I
    has condition number 1 but fails the second test; R = I with Q = 1e200·I
    passes (its design is exact).  The second test is made first with the
    Frobenius norms (upper bounds of the spectral ones): when those give a
    finite ratio, so do the spectral norms, and their SVDs are skipped.
    """
    p = R.shape[0]
    with np.errstate(all="ignore"):
        w = np.linalg.eigvalsh(R) if R.size else np.zeros(0)
        tol = p * EPS * norm2(R) if R.size else 0.0
        data = (np.float64(np.linalg.norm(C)) ** 2 * max(1.0, float(np.linalg.norm(W)))
                if R.size else 0.0)
        ratio = data / w[0] if w.size and w[0] > 0 else np.inf
        if w.size and w[0] > 0 and not np.isfinite(ratio):     # the bound overflows: exactly
            data = np.float64(norm2(C)) ** 2 * max(1.0, norm2(W))
            ratio = data / w[0]
    ok = bool(w.size == 0 or (w[0] > tol and np.isfinite(ratio)))
    detail = f"eigenvalues of R: {fmt_list(w, 4)}"
    if not ok and w[0] <= tol:
        detail += f"; smallest {w[0]:.3g} is not > 0 (nor above p·ε·‖R‖ = {tol:.3g})"
    elif not ok:
        detail += (f"; smallest {w[0]:.3g} is negligible against the data: ‖C‖²·max(1, ‖G Q "
                   f"Gᵀ‖)/λ_min(R) overflows (needs λ_min(R) > {data / np.finfo(float).max:.3g})"
                   "; raise R or scale Q and C down")
    return Condition("R > 0", ok, detail, {"eigenvalues": w, "tol": tol})


def _sqrt_psd(Q: np.ndarray) -> np.ndarray:
    """The symmetric square root of Q ≥ 0 (negative rounding clipped)."""
    d = np.diagonal(Q)
    if np.array_equal(Q, np.diag(d)):            # the usual diagonal covariance
        return np.diag(np.sqrt(np.clip(d, 0.0, None)))
    w, V = np.linalg.eigh(Q)
    return V @ np.diag(np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _conditions(plant: LinearModel, discrete: bool, Q, R, G) -> tuple[Condition, ...]:
    """The four conditions, each failing one with its explanation
    (:mod:`symfdi.analysis.explain`)."""
    r_pos, q_psd = r_positive(plant.C, R, G @ Q @ G.T), positive_semidefinite(Q, "Q")
    det = detectable(plant.A, plant.C, discrete)
    bnd = no_uncontrollable_boundary_modes(plant.A, G @ _sqrt_psd(Q), discrete,
                                           names=("A", "G Q^½"))
    # the explanations only for a failing condition (a holding one keeps none)
    return (
        r_pos if r_pos.holds else
        with_hint(r_pos, explain.r_not_positive(r_pos.data["eigenvalues"], plant.outputs)),
        q_psd if q_psd.holds else with_hint(q_psd, explain.q_not_psd(q_psd.data["eigenvalues"])),
        det if det.holds else
        with_hint(det, explain.unobservable(plant.A, det.data["unstable_modes"],
                                            plant.states, plant.outputs, discrete)),
        bnd if bnd.holds else
        with_hint(bnd, explain.boundary_modes(plant.A, bnd.data["boundary_modes"],
                                              plant.states, discrete)),
    )


def conditions(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """``R > 0``, ``Q ≥ 0``, ``(A, C) detectable``, ``(A, G Q^½) has no
    uncontrollable mode on the imaginary axis`` (``on the unit circle`` when
    discrete).  Never raises for a failing condition; bad option values
    (shapes, asymmetric covariances) raise SpecError."""
    discrete, Q, R, G, _ = _parse(plant, options)
    _parse_recursive(plant, options, discrete)
    return _conditions(plant, discrete, Q, R, G)


# ---------------------------------------------------------------------------
# steady-state design
#: Relative residual above which a solution gets one Newton correction
#: (about 450 eps: SB02MD's Schur method lands at 1e-14 … 2e-12 on the
#: benchmark plants of order 10 … 400, the correction brings those above
#: this to 5e-15 … 2e-14).
REFINE_ABOVE = 1e-13
#: A solution this accurate is kept without trying the next solver.
GOOD_RESIDUAL = 1e-10


def _slicot(A, C, W, R, discrete):
    """SLICOT through slycot, on the dual (control) form of the equation.

    continuous: SB02MD, the Schur method on the Hamiltonian matrix
    ``[[Aᵀ, −Cᵀ R⁻¹ C], [−W, −A]]`` ([Laub1979]); discrete: SB02OD, the
    deflating subspace of the extended symplectic pencil, which needs no
    inverse of A ([VanDooren1981b]).  SB02MD's discrete variant inverts A
    and loses up to 1e-3 relative on the benchmark plants, so it is not used.
    """
    import slycot

    p, n = C.shape
    if discrete:
        return slycot.sb02od(n, p, A.T.copy(), C.T.copy(), W.copy(), R.copy(), "D")[0]
    G = C.T @ np.linalg.solve(R, C)
    return slycot.sb02md(n, A.T.copy(), (G + G.T) / 2, W.copy(), "C")[0]


def _scipy(A, C, W, R, discrete):
    """scipy's generalized-eigenvalue (QZ) solver on the extended pencil
    ([Arnold1984]), with balancing."""
    if discrete:
        return sla.solve_discrete_are(A.T, C.T, W, R)
    return sla.solve_continuous_are(A.T, C.T, W, R)


def _solvers(discrete):
    """The solvers in the order they are tried: SLICOT (3–4× faster than
    scipy's QZ for the CARE, 1.5–3× for the DARE), then scipy."""
    if discrete:
        return (("slycot.sb02od", _slicot), ("scipy.linalg.solve_discrete_are", _scipy))
    return (("slycot.sb02md", _slicot), ("scipy.linalg.solve_continuous_are", _scipy))


def _lyapunov_schur(T, U, F, discrete):
    """X with ``A_c X + X A_cᵀ = F`` (continuous) or ``A_c X A_cᵀ − X = F``
    (discrete) for ``A_c = U T Uᵀ`` in real Schur form: Bartels–Stewart
    (LAPACK DTRSYL) / the Schur method for the Stein equation (SLICOT SB03MD,
    [Barraud1977]).  ``None`` when the solver reports a singular operator."""
    if discrete:
        import slycot

        with warnings.catch_warnings():
            warnings.simplefilter("error")       # SB03MD warns: perturbed eigenvalues used
            try:
                X, scale = slycot.sb03md57(T, U, F.copy(), dico="D", job="X", fact="F",
                                           trana="T")[2:4]
            except (RuntimeError, Warning):
                return None
        return X / scale if scale > 0 else None
    Y, scale, info = sla.lapack.dtrsyl(T, T, U.T @ F @ U, trana="N", tranb="T", isgn=1)
    return U @ (Y / scale) @ U.T if info >= 0 and scale > 0 else None


class _Solution(NamedTuple):
    P: np.ndarray
    L: np.ndarray
    K: np.ndarray | None
    residual: float
    condition: float | None
    poles: np.ndarray
    solver: str
    P_eigenvalues: np.ndarray

    def acceptable(self, discrete) -> bool:
        """Stabilizing, P ≥ 0 and a relative residual below 1e-6."""
        w = self.P_eigenvalues
        psd = w.size == 0 or w[0] >= -1e3 * EPS * max(1.0, abs(w[-1]))
        return bool(np.all(is_stable(self.poles, discrete)) and psd and self.residual < 1e-6)


def _equation(A, C, W, R, P, discrete):
    """The gains and the residual of the observer Riccati equation at P:
    ``(L, K, Res, ‖Res‖_F / Σ ‖term‖_F, terms)``."""
    if discrete:
        S = C @ P @ C.T + R
        K = np.linalg.solve(S, C @ P).T          # P Cᵀ S⁻¹ (S symmetric)
        L = A @ K
        terms = [A @ P @ A.T, P, L @ S @ L.T, W]
        res = terms[0] - terms[1] - terms[2] + terms[3]
    else:
        K = None
        L = np.linalg.solve(R, C @ P).T          # P Cᵀ R⁻¹
        terms = [A @ P, P @ A.T, L @ R @ L.T, W]
        res = terms[0] + terms[1] - terms[2] + terms[3]
    res = (res + res.T) / 2
    tot = sum(np.linalg.norm(t) for t in terms)
    rel = float(np.linalg.norm(res) / tot) if tot > 0 else 0.0
    return L, K, res, rel, terms


def _refined(A, C, W, R, P, discrete, solver) -> _Solution:
    """P with at most one Newton correction, its gains, residual, condition
    estimate and observer poles.

    Newton ([Kleinman1968]; [Hewer1971]) in correction form from the closed
    loop ``A_c = A − L C`` of P: ``A_c E + E A_cᵀ = −Res(P)`` (continuous),
    ``A_c E A_cᵀ − E = −Res(P)`` (discrete), ``P ← P + E``; one step
    reduces the residual of a backward-stable solution to rounding level
    ([Benner1998]).  It is taken only when the residual exceeds
    ``REFINE_ABOVE`` and kept only when it lowers the residual.

    condition: ``‖Ω⁻¹‖ · Σ ‖data term‖_F / ‖P‖_F`` with Ω the Lyapunov
    (Stein) operator of the closed loop; ``‖Ω⁻¹‖₂`` on symmetric arguments
    is ``‖X‖₂`` for ``Ω(X) = I`` (the operator is positive), so the estimate
    costs one more solve on the Schur form that also gives the poles (after
    [Byers1985] / [Kenney1990]: perturbations of size δ in the data
    move P by about κ δ relative).
    """
    n = A.shape[0]
    P = (P + P.T) / 2
    L, K, res, rel, terms = _equation(A, C, W, R, P, discrete)
    T, U, poles = real_schur(A - L @ C)
    if rel > REFINE_ABOVE and np.all(is_stable(poles, discrete)):
        E = _lyapunov_schur(T, U, -res, discrete)
        if E is not None:
            P1 = P + (E + E.T) / 2
            L1, K1, res1, rel1, terms1 = _equation(A, C, W, R, P1, discrete)
            if rel1 < rel:
                P, L, K, rel, terms = P1, L1, K1, rel1, terms1
                solver += " + 1 Newton step"
                T, U, poles = real_schur(A - L @ C)
    X = _lyapunov_schur(T, U, -np.eye(n), discrete) if np.all(is_stable(poles, discrete)) \
        else None
    with np.errstate(over="ignore", invalid="ignore"):  # an estimate may overflow: the
        nP = float(np.linalg.norm(P))                     # export writes it as null
        data = [np.linalg.norm(W), np.linalg.norm(terms[0]) + np.linalg.norm(terms[1]),
                np.linalg.norm(terms[2])]
        cond = float(norm2(X) * sum(data) / nP) if nP > 0 and X is not None else None
    w_P = np.linalg.eigvalsh(P) if P.size else np.zeros(0)
    return _Solution(P, L, K, rel, cond, poles, solver, w_P)


def _solve(name, A, C, W, R, discrete, conds) -> _Solution:
    """The first solution of :func:`_solvers` that is stabilizing with a
    residual below ``GOOD_RESIDUAL``; else the best acceptable one; else
    SolverError with what every solver gave."""
    best, notes = None, []
    for solver, solve in _solvers(discrete):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # SLICOT's accuracy warnings: judged below
                P = solve(A, C, W, R, discrete)
        except (np.linalg.LinAlgError, ValueError, RuntimeError) as exc:
            notes.append(f"{solver} failed: {exc}")
            continue
        sol = _refined(A, C, W, R, P, discrete, solver)
        if sol.acceptable(discrete):
            if best is None or sol.residual < best.residual:
                best = sol
            if sol.residual <= GOOD_RESIDUAL:
                break
        else:
            w_P = sol.P_eigenvalues if sol.P.size else np.zeros(1)
            notes.append(f"{sol.solver} returned P with relative residual {sol.residual:.3g}, "
                         f"smallest eigenvalue {w_P[0]:.3g}, observer poles "
                         f"{fmt_list(sol.poles, 4)}")
    if best is None:
        raise SolverError(name, [Condition("stabilizing Riccati solution", False,
                                           "; ".join(notes))], conds)
    return best


def validate(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The pre-solve step of :func:`design` (the registry's ``validate``):
    :func:`conditions`, which already parses every option and checks the poles."""
    return conditions(plant, options)


def design(plant: LinearModel, name: str, options: Mapping[str, Any]) -> Design:
    """Steady-state Kalman gain (docs/design-file.md: ``L, P, Q, R``, ``G`` when given,
    discrete also ``K``).

    The Riccati equation is solved by SLICOT (:func:`_slicot`), or by scipy
    when SLICOT fails or misses ``GOOD_RESIDUAL``, and refined by one Newton
    step when its residual is above ``REFINE_ABOVE``; the report names the
    solver.  BLAS runs on one thread meanwhile
    (:func:`symfdi._numerics.single_blas_thread`).

    Raises
    ------
    SpecError
        bad option values.
    ConditionError
        a condition of :func:`conditions` fails.
    SolverError
        no solver returns a stabilizing solution P ≥ 0 with a relative
        residual below 1e-6.
    """
    discrete, Q, R, G, g_given = _parse(plant, options)
    P0 = _parse_recursive(plant, options, discrete)
    with single_blas_thread(plant.n):
        conds = require(name, _conditions(plant, discrete, Q, R, G))
        W = G @ Q @ G.T
        sol = _solve(name, plant.A, plant.C, (W + W.T) / 2, R, discrete, conds)
    matrices: dict[str, np.ndarray] = {"L": sol.L, "P": sol.P, "Q": Q, "R": R}
    if g_given:
        matrices["G"] = G
    if sol.K is not None:
        matrices["K"] = sol.K
    report = {
        "riccati_residual": sol.residual,
        "riccati_condition": sol.condition,
        "solver": sol.solver,
        "P_eigenvalues": sol.P_eigenvalues,
    }
    scalars = None
    if P0 is not None:                       # the recursive filter: steady-state gains kept
        matrices["P0"] = P0                  # for comparison (the limit of K_k, L_k)
        scalars = {"steady": 0.0}
        report["filter"] = "recursive (Eqs 4.25-4.31), gain K_k from P_k started at P0"
    return finish(name, KIND, plant, matrices, observer_poles=sol.poles, conditions=conds,
                  report=report, error_dynamics=plant.A - sol.L @ plant.C, scalars=scalars)


# ---------------------------------------------------------------------------
# time-varying filter
def _frozen(a) -> np.ndarray:
    return freeze(np.asarray(a, dtype=float))


@dataclass(frozen=True, eq=False)
class KalmanFilter:
    """The discrete Kalman filter recursion ([Thesis] Eqs 4.25–4.31) as an
    immutable value: :meth:`predict`, :meth:`correct` and :meth:`step` return
    a new filter and leave this one unchanged.

    ``x`` and ``P`` are the current estimate and its error covariance;
    ``stage`` says whether they are a-priori (``"prior"``: x̂[k|k−1],
    P[k|k−1], after :meth:`predict`) or a-posteriori (``"posterior"``:
    x̂[k|k], P[k|k], after :meth:`correct`).  After a correction,
    ``innovation`` (ỹ, Eq 4.27), ``S`` (Eq 4.28) and ``K`` (Eq 4.29) hold
    the last measurement update (they are residuals for fault detection).

    Build one with :meth:`from_design` (a discrete ``kalman`` design) or
    :meth:`from_matrices`.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    W: np.ndarray          # G Q Gᵀ
    R: np.ndarray
    x: np.ndarray
    P: np.ndarray
    stage: str = "prior"
    k: int = 0
    innovation: np.ndarray | None = None
    S: np.ndarray | None = None
    K: np.ndarray | None = None

    # -- construction -----------------------------------------------------
    @classmethod
    def from_matrices(cls, A, B, C, D=None, *, Q, R, G=None, x0=None, P0=None) -> "KalmanFilter":
        """A filter for ``x[k+1] = A x + B u + G w``, ``y = C x + D u + v``,
        starting from the a-priori estimate ``x0`` (default 0) with covariance
        ``P0`` (default I)."""
        A = np.atleast_2d(np.asarray(A, dtype=float))
        n = A.shape[0]
        B = np.asarray(B, dtype=float).reshape(n, -1)
        C = np.asarray(C, dtype=float).reshape(-1, n)
        p, m = C.shape[0], B.shape[1]
        D = np.zeros((p, m)) if D is None else np.asarray(D, dtype=float).reshape(p, m)
        G = np.eye(n) if G is None else np.asarray(G, dtype=float).reshape(n, -1)
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        R = np.atleast_2d(np.asarray(R, dtype=float))
        if Q.shape != (G.shape[1],) * 2:
            raise SpecError(f"must have shape {(G.shape[1],) * 2}, got {Q.shape}", key="Q")
        if R.shape != (p, p):
            raise SpecError(f"must have shape {(p, p)}, got {R.shape}", key="R")
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
        P0 = np.eye(n) if P0 is None else np.asarray(P0, dtype=float).reshape(n, n)
        return cls(_frozen(A), _frozen(B), _frozen(C), _frozen(D), _frozen(G @ Q @ G.T),
                   _frozen(R), _frozen(x0), _frozen(P0))

    @classmethod
    def from_design(cls, design_: Design, *, x0=None, P0=None) -> "KalmanFilter":
        """A filter for the plant and noise model of a discrete ``kalman``
        design, starting from ``x0`` (default 0) with ``P0`` (default: the
        design's ``P0`` for a recursive design, else its steady-state a-priori
        P, so that the gain starts at K)."""
        if design_.kind != KIND or not design_.plant.is_discrete:
            raise SpecError("KalmanFilter needs a discrete 'kalman' design, got "
                            f"kind {design_.kind!r}, time {design_.time!r}", key="time")
        pl, M = design_.plant, design_.matrices
        G = M.get("G", np.eye(pl.n))
        if P0 is None:
            P0 = M["P0"] if "P0" in M else M["P"]
        return cls.from_matrices(pl.A, pl.B, pl.C, pl.D, Q=M["Q"], R=M["R"], G=G, x0=x0, P0=P0)

    # -- recursion ----------------------------------------------------------
    def _u(self, u) -> np.ndarray:
        m = self.B.shape[1]
        return np.zeros(m) if u is None else np.asarray(u, dtype=float).reshape(m)

    def _recursion(self) -> KalmanRecursion:
        return KalmanRecursion(self.A, self.B, self.C, self.D, self.W, self.R, self.P)

    def predict(self, u=None) -> "KalmanFilter":
        """Time update: x̂⁻ = A x̂ + B u (Eq 4.25), P⁻ = A P Aᵀ + G Q Gᵀ (Eq 4.26)
        (:meth:`KalmanRecursion.predict <symfdi.observers.form.KalmanRecursion.predict>`)."""
        x, P = self._recursion().predict(self.x[:, None], self.P, self._u(u)[:, None])
        return dataclasses.replace(self, x=_frozen(x[:, 0]), P=_frozen(P),
                                   stage="prior", k=self.k + 1)

    def correct(self, y, u=None) -> "KalmanFilter":
        """Measurement update with y (and u when D ≠ 0):

        ỹ = y − C x̂⁻ − D u (Eq 4.27), S = C P⁻ Cᵀ + R (Eq 4.28),
        K = P⁻ Cᵀ S⁻¹ (Eq 4.29), x̂ = x̂⁻ + K ỹ (Eq 4.30), and
        P = (I − K C) P⁻ (Eq 4.31), evaluated in the Joseph form
        (I − K C) P⁻ (I − K C)ᵀ + K R Kᵀ, which stays symmetric ≥ 0.
        """
        y = np.asarray(y, dtype=float).reshape(self.C.shape[0])
        x, P, nu, K = self._recursion().correct(self.x[:, None], self.P,
                                                self._u(u)[:, None], y[:, None])
        S = self.C @ self.P @ self.C.T + self.R
        return dataclasses.replace(self, x=_frozen(x[:, 0]), P=_frozen(P),
                                   stage="posterior", innovation=_frozen(nu[:, 0]),
                                   S=_frozen((S + S.T) / 2), K=_frozen(K))

    def step(self, u, y) -> "KalmanFilter":
        """One sample: correct with y[k] (and u[k]), then predict with u[k];
        the result holds x̂[k+1|k], P[k+1|k] and the innovation of sample k."""
        return self.correct(y, u).predict(u)
