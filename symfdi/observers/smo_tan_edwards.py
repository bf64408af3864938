"""Tan–Edwards LMI design of the Edwards–Spurgeon observer (kind ``smo-tan-edwards``).

[Tan2001] ("An LMI approach for designing sliding mode observers",
IJC 74:1559) and [Tan2002] (Automatica 38:1815, §2), as cited by the wheelchair
paper: the observer of :mod:`~symfdi.observers.smo_edwards_spurgeon` with the
linear gain and the sliding motion found by one convex program instead of
pole placement.  Names: A, C, E_f (the papers' D), T, T0, L, P, P_0, Y, G_l,
G_n, A_0, W; canonical form and proofs in :mod:`~symfdi.observers.canonical`.

Work in the coordinates of steps 1–2 of the canonical form
(``C = [0 T0]``, ``E_f = [0; [0; D0]]``).  Find a symmetric P partitioned
as ``[[P11, P12], [P12ᵀ, P22]]`` (P11 of size n − p) whose block P12 has
its last q columns zero, ``P12 = [P121 0]``, and Y (n × p) with

    minimize t + ‖Y‖_F/‖A‖   subject to   I ≼ P ≼ t I,
    P A − Y C + (P A − Y C)ᵀ + 2 α P ≼ −ε I         ([Tan2001]).

Then ``G_l = P⁻¹ Y`` (mapped back to the original coordinates),
``L = P11⁻¹ P12 = [L° 0]``, ``T = [[I, L], [0, T0]] T2`` (so
``C T⁻¹ = [0 I_p]``, ``T E_f = [0; E2]``), ``P_0 = T0 (P22 − P12ᵀ P11⁻¹ P12) T0ᵀ``
and ``G_n = ‖C E_f‖ T⁻¹ [0; I_p]``; P and Y are scaled so that
``‖P_0‖₂ = 1`` (the LMI is homogeneous; G_l and L do not change), which
makes δ a boundary layer on ``‖P_0 e_y‖ ≈ ‖e_y‖``.  The structure makes P block diagonal in
the canonical coordinates, ``P = Tᵀ diag(P11, P_0) T`` (original
coordinates), hence ([Tan2001])

    P G_n = ‖C E_f‖ Cᵀ P_0,     P E_f = Cᵀ (P_0 C E_f),

so the observer is also a Walcott–Żak observer with ``F = (P_0 C E_f)ᵀ``; the
sliding motion ``A11 + L A21`` and the output-error block A22s of
``T A_0 T⁻¹`` satisfy ``P11 (A11 + L A21) + (·)ᵀ + 2 α P11 < 0`` and
``P_0 A22s + A22sᵀ P_0 + 2 α P_0 < 0``: every eigenvalue of ``A_0 = A − G_l C``
and of the sliding motion has real part below −α.  An invariant zero z of
``(A, E_f, C)`` is an eigenvalue of the sliding motion, so ``α < −Re z`` is
required (checked before solving).

Observer, injection ν and fault reconstruction ``f̂ = W ν`` with
``W = ‖C E_f‖ (C E_f)⁺`` exactly as for ``smo-edwards-spurgeon``:
``x̂' = A x̂ + B u − G_l e_y + G_n ν``, ``ν = −ρ P_0 e_y/(‖P_0 e_y‖ + δ)``,
``e_y = C x̂ − y``.

Options: ``alpha`` (decay-rate bound ≥ 0; default ``min(10 a_min, −max Re z / 2)``
over the invariant zeros z, ``10 a_min`` without zeros, a_min the smallest non-zero
modulus of the plant poles, :func:`~symfdi.observers.canonical.plant_rates`: on
the plant's own time scale, as ``smo-walcott-zak``'s default speedup; a cut by the
zeros is warned of), ``rho`` (default 1), ``delta``
(default 0.01) and ``faults`` (as for Edwards–Spurgeon).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from symfdi.analysis.conditions import Condition, require
from symfdi.errors import SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import _lmi
from symfdi.observers import canonical as cn
from symfdi.observers._options import check_keys, check_rate, parse_positive
from symfdi.observers import _warnings
from symfdi.observers.base import Design
from symfdi.observers.smo_edwards_spurgeon import DEFAULT_DELTA, DEFAULT_RHO, identities
from symfdi.observers.smo_walcott_zak import METHODS, parse_method

__all__ = ["KEYS", "KIND", "METHODS", "conditions", "validate", "design"]

KIND = "smo-tan-edwards"
KEYS = frozenset({"alpha", "rho", "delta", "faults", "method"})

#: The default alpha is DEFAULT_SPEEDUP × the slowest plant rate (as smo-walcott-zak's
#: default speedup), capped at half the decay of the slowest invariant zero.
DEFAULT_SPEEDUP = 10.0


def conditions(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """rank C = p, rank(C E_f) = rank(E_f) = q, invariant zeros of (A, E_f, C) stable."""
    check_keys(options, KEYS, KIND)
    plant = cn.continuous_plant(plant)
    ch = cn.select_channels(plant, options)
    return cn.explained_sliding_conditions(plant, ch)


def validate(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The pre-solve step of :func:`design` (the registry's ``validate``): the options
    parsed in :func:`design`'s order, the conditions, and, where they hold, ``alpha``
    against the slowest invariant zero and ‖A‖ (:func:`_alpha`).  Only the LMI's
    feasibility is left."""
    check_keys(options, KEYS, KIND)
    plant_c = cn.continuous_plant(plant)
    ch = cn.select_channels(plant_c, options)
    alpha = (parse_positive(options["alpha"], "alpha", allow_zero=True)
             if "alpha" in options else None)
    parse_positive(options.get("rho", DEFAULT_RHO), "rho")
    parse_positive(options.get("delta", DEFAULT_DELTA), "delta", allow_zero=True)
    parse_method(options)
    conds = conditions(plant_c, options)
    if alpha is not None and all(c.holds for c in conds):
        _alpha(plant_c.A, cn.output_form(plant_c.A, ch.E, plant_c.C).zeros, alpha)
    return conds


def _alpha(A: np.ndarray, zeros: np.ndarray, alpha: float) -> float:
    """Refuse a decay rate ``alpha`` not below that of the slowest invariant zero (an
    eigenvalue of the sliding motion, [Tan2001]) or above ‖A‖/ε."""
    zdecay = float(-np.max(zeros.real)) if zeros.size else np.inf
    if alpha >= zdecay:
        raise SpecError(f"alpha = {alpha:g} must be below {zdecay:.6g}, the decay rate of "
                        f"the slowest invariant zero of (A, E_f, C) (zeros "
                        f"{cn.fmt_values(zeros)} are eigenvalues of the sliding motion)",
                        key="alpha")
    return check_rate(alpha, "alpha", float(np.linalg.norm(A, 2)), "the decay rate alpha =")


def design(plant: LinearModel, name: str, options: Mapping[str, Any], *,
           solver: str = _lmi.DEFAULT_SOLVER) -> Design:
    """Solve the Tan–Edwards LMI and return T, G_l, G_n, P_0, A_0, W.

    ``solver``: the LMI solver, ``"CLARABEL"`` (default) or ``"SCS"``
    (:data:`symfdi.observers._lmi.SOLVER_SETTINGS`).

    Raises
    ------
    SpecError
        Bad options, or ``alpha`` not below the decay of the slowest
        invariant zero.
    ConditionError
        rank(C E_f) ≠ q or an unstable invariant zero of (A, E_f, C).
    SolverError
        Clarabel reports anything but ``optimal``, or the recovered matrices
        fail the strict inequalities.
    """
    check_keys(options, KEYS, KIND)
    plant_c = cn.continuous_plant(plant)
    ch = cn.select_channels(plant_c, options)
    alpha_opt = (parse_positive(options["alpha"], "alpha", allow_zero=True)
                 if "alpha" in options else None)
    rho = parse_positive(options.get("rho", DEFAULT_RHO), "rho")
    delta = parse_positive(options.get("delta", DEFAULT_DELTA), "delta", allow_zero=True)
    method = parse_method(options)
    _lmi.margin_eps(np.zeros((1, 1)), solver)     # an unknown solver: ValueError, either method
    conds = require(name, conditions(plant_c, options))
    A, C, E = plant_c.A, plant_c.C, ch.E
    n, p, q = plant_c.n, plant_c.p, ch.q
    k = n - p
    form = cn.output_form(A, E, C)
    zeros = form.zeros
    zdecay = float(-np.max(zeros.real)) if zeros.size else np.inf
    cut = []
    if alpha_opt is None:
        asked = DEFAULT_SPEEDUP * cn.plant_rates(A)[0]
        alpha = min(asked, zdecay / 2)
        if alpha < asked:
            cut.append(_warnings.region_cut("decay rate alpha", asked, alpha, "half the "
                                            "slowest invariant zero's decay", key="the "
                                            "default alpha"))
    else:
        alpha = alpha_opt
        if alpha >= zdecay:
            raise SpecError(f"alpha = {alpha:g} must be below {zdecay:.6g}, the decay rate of "
                            f"the slowest invariant zero of (A, E_f, C) (zeros "
                            f"{cn.fmt_values(zeros)} are eigenvalues of the sliding motion)",
                            key="alpha")
        check_rate(alpha, "alpha", float(np.linalg.norm(A, 2)), "the decay rate alpha =")
    got, fallback = _canonical(A, E, C, alpha) if method == "canonical" else (None, None)
    if got is None:
        got = _lmi_path(name, form, A, C, k, q, alpha, solver)
    T, Tinv, G_l, L, P0, Pfull, mg, solved = got
    eps = solved.pop("eps")
    gamma = float(np.linalg.norm(C @ E, 2))
    G_n = gamma * Tinv @ np.vstack([np.zeros((k, p)), np.eye(p)])
    A0 = A - G_l @ C
    W = cn.reconstruction_gain(C @ E, gamma)
    # checks, recomputed from the recovered matrices
    At0 = T @ A0 @ Tinv
    A22s = At0[k:, k:]
    H0 = P0 @ A22s + A22s.T @ P0 + 2 * alpha * P0
    sliding = np.linalg.eigvals((T @ A @ Tinv)[:k, :k]) if k else np.zeros(0, complex)
    wz_res = float(np.linalg.norm(Pfull @ E - C.T @ (P0 @ C @ E), 2)
                   / np.linalg.norm(Pfull @ E, 2))
    gn_res = float(np.linalg.norm(Pfull @ G_n - gamma * C.T @ P0, 2)
                   / max(np.linalg.norm(Pfull @ G_n, 2), 1e-300))
    tried = f"decay rate alpha = {alpha:.6g}, margin eps = {eps:.3g}"
    p0min = float(np.min(np.linalg.eigvalsh(P0)))
    if not (mg["P_min_eig"] > 0 and mg["lyapunov_max_eig"] < 0
            and mg["decay_lmi_max_eig"] < 0 and p0min > 0):
        raise _lmi.solver_failure(
            name, "Tan–Edwards LMI",
            f"{solved['solver'] or 'the canonical construction'} returned 'optimal' but the "
            f"recovered matrices fail the checks: "
            f"lambda_min(P) = {mg['P_min_eig']:.3g}, lambda_max(A_0' P + P A_0 + 2 alpha P) = "
            f"{mg['decay_lmi_max_eig']:.3g}, lambda_min(P_0) = {p0min:.3g}; tried {tried}")
    report = {
        "method": ("Tan & Edwards 2001 LMI in the canonical coordinates, P12 = [P121 0]"
                   if solved["construction"] == "lmi" else
                   "canonical form (Edwards & Spurgeon 1998 §6): Riccati sliding motion, "
                   "P = T' diag(c P1, I) T, least-effort gain"),
        **solved,
        "fallback": fallback,
        "gain_norm": float(np.linalg.norm(G_l, 2)),
        "fault_channels": list(ch.names),
        "sensor_faults_left_out": list(ch.skipped),
        "invariant_zeros": cn.pairs(zeros),
        "alpha": alpha,
        "eps": eps,
        "margins": mg,
        "sliding_poles": cn.pairs(sliding),
        "A22s_poles": cn.pairs(np.linalg.eigvals(A22s)),
        "A22s_lyapunov_max_eig": float(np.max(np.linalg.eigvalsh((H0 + H0.T) / 2))),
        "walcott_zak_residual": wz_res,
        "G_n_residual": gn_res,
        "P": Pfull.tolist(),
        "norm_C_E_f": gamma,
        "smoothing_sensitivity": cn.smoothing_sensitivity(A0, G_n, P0, C, E, W),
        "smoothing_note": "steady |f - f_hat| ~ smoothing_sensitivity * delta * |f| / "
                          "(rho - |f|) at a constant fault",
        "W_convention": "f_hat = W nu, nu = -rho P_0 e_y/(||P_0 e_y|| + delta), "
                        "e_y = C x_hat - y",
        "T0": "identity (C T^-1 = [0 I_p])",
        "L": L.tolist(),
        "identities": identities(A, E, C, T, G_l, G_n, P0, A0),
    }
    return _warnings.finish(
        name, KIND, plant_c,
        {"T": T, "G_l": G_l, "G_n": G_n, "P_0": P0, "A_0": A0, "W": W},
        scalars={"rho": rho, "delta": delta, "alpha": alpha},
        observer_poles=np.linalg.eigvals(A0), conditions=conds, report=report,
        error_dynamics=A0, extra=cut, discrete_possible=False)


def _canonical(A, E, C, alpha: float):
    """The structural construction (:mod:`symfdi.observers._structural`) as
    ``(the tuple of _lmi_path (P_0 = I), None)``, or ``(None, why)`` where it breaks
    down or its P does not certify the decay rate (the caller then solves the LMI
    and reports ``why`` as ``report["fallback"]``)."""
    import time

    from symfdi.observers import _structural

    t0 = time.perf_counter()
    try:
        con = _structural.construct(A, E, C, alpha)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return None, f"canonical construction broke down ({exc}); solved the LMI"
    p = C.shape[0]
    mg = _lmi.margins(con.P, A - con.G @ C, alpha=alpha, radius=None)
    if not (mg["P_min_eig"] > 0 and mg["lyapunov_max_eig"] < 0
            and mg["decay_lmi_max_eig"] < 0):
        return None, (f"canonical construction failed its checks (lambda_min(P) = "
                      f"{mg['P_min_eig']:.3g}, lambda_max decay LMI "
                      f"{mg['decay_lmi_max_eig']:.3g}); solved the LMI")
    solved = {"construction": "canonical", "solver": None, "status": "constructed",
              "solver_attempts": [], "solve_time_s": 0.0,
              "total_time_s": time.perf_counter() - t0, "compile_time_s": 0.0,
              "build_time_s": 0.0, "cached_problem": False, "objective": None, "eps": 0.0,
              "canonical": _structural.summary(con)}
    return (con.T, con.Tinv, con.G, con.L, np.eye(p), con.P, mg, solved), None


def _lmi_path(name: str, form, A, C, k: int, q: int, alpha: float, solver: str):
    """The Tan–Edwards LMI: ``(T, T⁻¹, G_l, L, P_0, P, margins, report entries)``."""
    p = C.shape[0]
    Ab, Cb = form.A, form.C
    P, Y, info, eps = _solve(name, Ab, Cb, k, q, alpha, solver)
    Gbar = np.linalg.solve(P, Y)
    P11, P12, P22 = P[:k, :k], P[:k, k:], P[k:, k:]
    L = np.linalg.solve(P11, P12) if k else np.zeros((0, p))
    L[:, p - q:] = 0.0                      # exact zeros of P12 give exact zeros of L
    P0s = P22 - P12.T @ L if k else P22
    P0 = form.T0 @ P0s @ form.T0.T
    P0 = (P0 + P0.T) / 2
    # The LMI is homogeneous in (P, Y): scale so that ‖P_0‖₂ = 1 (G_l and L do not
    # change), which gives delta the meaning of a boundary layer on ‖P_0 e_y‖ ≈ ‖e_y‖.
    c = float(np.linalg.norm(P0, 2))
    P, P0 = P / c, P0 / c
    T, Tinv = cn.l_transform(form, L)
    mg = _lmi.margins(P, Ab - Gbar @ Cb, alpha=alpha, radius=None)
    solved = {"construction": "lmi", "solver": info.solver, "status": info.status,
              "solver_attempts": list(info.attempts), "solve_time_s": info.solve_time,
              "total_time_s": info.total_time, "compile_time_s": info.compile_time,
              "build_time_s": info.build_time, "cached_problem": info.cached,
              "objective": info.objective, "eps": eps}
    return T, Tinv, form.T2inv @ Gbar, L, P0, form.T2.T @ P @ form.T2, mg, solved


def _solve(name: str, A: np.ndarray, C: np.ndarray, k: int, q: int, alpha: float,
           solver: str):
    """The LMI in the coordinates of steps 1–2; returns P, Y, SolveInfo, eps.

    P lives in the unit basis of the symmetric matrices with
    ``P[:k, n-q:] = 0`` (:func:`symfdi.observers._lmi.program`, ``"pattern"``),
    so the zero block is exact.
    """
    n, p = A.shape[0], C.shape[0]
    eps = _lmi.margin_eps(A, solver)
    data = _lmi.program_data(A, C, alpha=alpha, eps=eps)
    prog = _lmi.program("pattern", n, p, q, data)
    info = prog.solve(data, observer=name, what="Tan–Edwards LMI",
                      tried=f"decay rate alpha = {alpha:.6g}, margin eps = {eps:.3g}",
                      solver=solver)
    Pv, Yv = prog.values()
    return Pv, Yv, info, eps
