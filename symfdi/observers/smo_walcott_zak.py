"""Walcott–Żak robust sliding-mode observer (kind ``smo-walcott-zak``), [Thesis] §4.5.

[Walcott1987] / [Walcott1988] (Walcott & Żak), the
"constrained Lyapunov problem" form of [Edwards1998] ch. 6, as the
thesis's robust SMO (RSMO, Eqs 4.58–4.82).  Names: A, B, C, E, G, P, F, ρ, η
as in the thesis; ``E`` is the direction of the matched uncertainty/fault
(``E_f`` or ``E_d``).

Plant ``x' = A x + B u + E ξ(t, x, u)`` with ``‖ξ‖ ≤ bound`` (the matched
nonlinearity / uncertainty / fault of [Thesis] §4.7).  Observer (Eq 4.58;
docs/design-file.md):

    x̂' = A x̂ + B u − G e_y + v,      e_y = C x̂ − y,
    v   = −ρ P⁻¹ Cᵀ Fᵀ F e_y / ‖F e_y‖     (F e_y ≠ 0; Eq 4.61),

with the design conditions of Walcott & Żak's constrained Lyapunov problem
(thesis: G makes A_0 of Eq 4.59 Hurwitz; the matching condition with ρ
chosen by Eq 4.62, η > 0)

    P > 0,   (A − G C)ᵀ P + P (A − G C) < 0,   P E = Cᵀ Fᵀ.

Since ``P⁻¹ Cᵀ Fᵀ = E``, ``v = E ν`` with ``ν = −ρ F e_y/‖F e_y‖`` (q
entries), and ``e = x̂ − x`` obeys ``e' = A_0 e + E (ν − ξ)`` (Eq 4.59,
``A_0 = A − G C``).  ``V = eᵀ P e`` gives
``V' = eᵀ(A_0ᵀ P + P A_0) e − 2 ρ ‖F e_y‖ − 2 (F e_y)ᵀ ξ < 0`` for
``ρ ≥ bound + η`` ([Thesis] Eqs 4.69–4.79): the error decays whatever ξ is.
On the sliding surface ``s = F e_y = 0`` (Eq 4.60),
``ν_eq = ξ − (F C E)⁻¹ F C A_0 e`` with ``F C E = Eᵀ P E > 0``, and the
reduced motion (Eqs 4.80–4.82) is stable, so ``ν_eq → ξ``:
``ξ̂ = W v`` with ``W = (Eᵀ E)⁻¹ Eᵀ`` (q × n), v the injection above (δ-smoothed:
``v = −ρ P⁻¹ Cᵀ Fᵀ F e_y / (‖F e_y‖ + δ)``).

Existence ([Edwards1998] ch. 6): rank(C E) = rank(E) = q and
the invariant zeros of (A, E, C) stable.  For a zero z with direction x
(``C x = 0``), ``xᴴ (A_0ᵀ P + P A_0 + 2 α P) x = 2 (Re z + α) xᴴ P x``, so
every LMI region must contain the zeros; they are checked before solving.

Design as a convex program (cvxpy + Clarabel, :mod:`symfdi.observers._lmi`):
with ``Y = P G`` and P restricted to the subspace ``N_cᵀ P E = 0``
(N_c spanning ker C; this is ``P E ∈ range Cᵀ``, i.e. ``P E = Cᵀ Fᵀ``
with ``Fᵀ = (C Cᵀ)⁻¹ C P E``; imposed as a linear equality and made exact by
projecting the recovered P onto the subspace):

    minimize t + ‖Y‖_F/‖A‖   subject to   I ≼ P ≼ t I,
                              He(P A − Y C) + 2 α P ≼ −ε I,
                              [[−r P, (P A − Y C)ᵀ], [P A − Y C, −r P]] ≼ −ε I,

i.e. a well-conditioned P and a moderate gain for which ``eig(A − G C)``
lies in ``{Re λ < −α, |λ| < r}``; ``G = P⁻¹ Y``, ε = 10⁻⁶ max(1, ‖A‖)
(10⁻³ max(1, ‖A‖) with SCS, :data:`symfdi.observers._lmi.SOLVER_SETTINGS`).
P and F are then scaled so that ``‖F‖₂ = 1`` (the problem is homogeneous; G
does not change), which makes δ a boundary layer on ``‖F e_y‖``.  The region comes from ``poles``
(α = min −Re pᵢ, r = 2 max |pᵢ|) or ``speedup`` s (α = s a_min,
r = 2 s a_max, with a_min, a_max the smallest non-zero and the largest
modulus of the plant poles, :func:`~symfdi.observers.canonical.plant_rates`:
the plant's own time scale; the thesis places observer poles 10 times
faster, the default s = 10).  With ``speedup`` a region that would exclude an
invariant zero is shrunk to contain it (``report["region_note"]`` and a
``region-cut`` warning, :mod:`symfdi.observers._warnings`); with ``poles`` it is
refused.

Options: ``poles`` or ``speedup``; ``rho`` (switching gain; default
``bound + eta`` when ``bound`` is given, else 1); ``eta`` (reaching margin,
default 0.1); ``bound`` (the bound on ‖ξ‖; ``rho < bound + eta`` is
refused); ``delta`` (smoothing, default 0); ``E`` (``"E_f"`` or ``"E_d"``);
``faults`` (a subset of the actuator faults).  Default E: the actuator faults
(non-zero E_f columns) if any, else E_d.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from symfdi.analysis.conditions import Condition, require
from symfdi.errors import SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import _lmi
from symfdi.observers import canonical as cn
from symfdi.observers._options import (check_keys, check_rate, parse_poles, parse_positive,
                                       parse_speedup, stable)
from symfdi.observers import _warnings
from symfdi.observers.base import Design, DesignWarning

__all__ = ["KEYS", "KIND", "METHODS", "conditions", "validate", "design", "region",
           "parse_method"]

KIND = "smo-walcott-zak"
KEYS = frozenset({"poles", "speedup", "rho", "eta", "bound", "delta", "E", "faults", "method"})
METHODS = ("canonical", "lmi")

DEFAULT_SPEEDUP = 10.0
DEFAULT_ETA = 0.1
DEFAULT_RHO = 1.0
EQUALITY_TOL = 1e-6       # ‖P E − Cᵀ Fᵀ‖ ≤ EQUALITY_TOL ‖P E‖ (acceptance)


def conditions(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """rank C = p, rank(C E) = rank(E) = q, invariant zeros of (A, E, C) stable."""
    check_keys(options, KEYS, KIND)
    plant = cn.continuous_plant(plant)
    ch = cn.select_channels(plant, options, allow_E=True)
    return cn.explained_sliding_conditions(plant, ch)


def validate(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The pre-solve step of :func:`design` (the registry's ``validate``): the options
    parsed in :func:`design`'s order (poles xor speedup, the channels, the gains), the
    conditions, and, where they hold, the LMI region (:func:`region`: its poles, its
    rates against ‖A‖ and the invariant zeros).  Only the LMI's feasibility is left."""
    check_keys(options, KEYS, KIND)
    if "poles" in options and "speedup" in options:
        raise SpecError("give poles or speedup, not both", key="speedup")
    plant_c = cn.continuous_plant(plant)
    cn.select_channels(plant_c, options, allow_E=True)
    _gains(options)
    conds = conditions(plant_c, options)
    if all(c.holds for c in conds):
        region(plant_c.A, next(c.data["zeros"] for c in conds if "zeros" in c.data), options)
    return conds


def region(A: np.ndarray, zeros: np.ndarray, options: Mapping[str, Any]):
    """The LMI region ``(alpha, radius, note)`` from ``poles`` / ``speedup``.

    See the module docstring; ``note`` says how a speedup region was adapted
    to the invariant zeros (empty when it was not).
    """
    zeros = np.asarray(zeros, dtype=complex)
    zmax_re = float(np.max(zeros.real)) if zeros.size else -np.inf
    zmax_abs = float(np.max(np.abs(zeros))) if zeros.size else 0.0
    if "poles" in options:
        poles = parse_poles(options["poles"], key="poles")
        if poles.size == 0:
            raise SpecError("must list at least one pole", key="poles")
        bad = poles[~stable(poles, False)]
        if bad.size:
            raise SpecError(f"pole(s) {cn.fmt_values(bad)} not in the open left half plane "
                            "(Re < 0)", key="poles")
        alpha = float(np.min(-poles.real))
        radius = 2.0 * float(np.max(np.abs(poles)))
        if zeros.size and (alpha >= -zmax_re or radius <= zmax_abs):
            raise SpecError(
                f"the region Re < -{alpha:g}, |lambda| < {radius:g} spanned by the poles must "
                f"contain the invariant zeros {cn.fmt_values(zeros)} of (A, E, C), which "
                "stay eigenvalues of the sliding motion; ask for slower poles", key="poles")
        return _checked(A, alpha, radius, "poles", "")
    alpha, radius = speedup_region(A, options)
    note = []
    if zeros.size and alpha >= -zmax_re * 0.5:
        alpha = -zmax_re * 0.5
        note.append(f"decay rate reduced to {alpha:.6g} (half the slowest invariant zero's "
                    f"decay {-zmax_re:.6g})")
    if zeros.size and radius <= 2.0 * zmax_abs:
        radius = 2.0 * zmax_abs
        note.append(f"radius raised to {radius:.6g} (twice the largest invariant zero modulus)")
    return _checked(A, alpha, radius, "speedup", "; ".join(note))


def speedup_region(A: np.ndarray, options: Mapping[str, Any]) -> tuple[float, float]:
    """``(s a_min, 2 s a_max)`` for ``speedup`` s (default 10), a_min and a_max the
    plant's own rates (:func:`~symfdi.observers.canonical.plant_rates`), before any
    adaptation to the invariant zeros."""
    s = parse_speedup(options.get("speedup", DEFAULT_SPEEDUP), "speedup")
    a_min, a_max = cn.plant_rates(A)
    return s * a_min, 2.0 * s * a_max


def _cut(A: np.ndarray, options: Mapping[str, Any], alpha: float, radius: float):
    """The ``region-cut`` warnings of a speedup region adapted to the zeros."""
    if "poles" in options:
        return []
    key = "speedup" if "speedup" in options else "the default speedup"
    a0, r0 = speedup_region(A, options)
    out = []
    if alpha < a0:
        out.append(_warnings.region_cut("decay rate alpha", a0, alpha, "half the slowest "
                                        "invariant zero's decay", key=key))
    if radius > r0:
        out.append(DesignWarning(
            "region-cut", f"LMI radius raised from {r0:.6g} to {radius:.6g} (twice the largest "
            "invariant zero modulus): observer poles may be faster than the speedup asks",
            {"asked": r0, "got": radius, "key": key}))
    return out


def _checked(A: np.ndarray, alpha: float, radius: float, key: str, note: str):
    """The region, refused when the LMI data ``2 α P``, ``r P`` would swamp ``P A``
    (:func:`~symfdi.observers._options.check_rate`)."""
    scale = float(np.linalg.norm(A, 2))
    check_rate(alpha, key, scale, "the decay rate alpha =")
    check_rate(radius, key, scale, "the radius r =")
    return alpha, radius, note


def _gains(options: Mapping[str, Any]):
    eta = parse_positive(options.get("eta", DEFAULT_ETA), "eta")
    bound = None
    if "bound" in options:
        bound = parse_positive(options["bound"], "bound", allow_zero=True)
    if "rho" in options:
        rho = parse_positive(options["rho"], "rho")
        if bound is not None and rho < bound + eta:
            raise SpecError(f"rho = {rho:g} is below bound + eta = {bound + eta:g}; the "
                            "reaching condition needs rho >= bound + eta", key="rho")
    else:
        rho = bound + eta if bound is not None else DEFAULT_RHO
    delta = parse_positive(options.get("delta", 0.0), "delta", allow_zero=True)
    parse_method(options)
    return rho, eta, bound, delta


def parse_method(options: Mapping[str, Any]) -> str:
    """``method``: ``"lmi"`` (default: the kind's convex program, as before) or
    ``"canonical"`` (the structural construction of :mod:`symfdi.observers._structural`,
    re-verified, falling back to the LMI where it fails a check)."""
    m = options.get("method", "lmi")
    if m not in METHODS:
        raise SpecError(f"must be \"canonical\" or \"lmi\", got {m!r}", key="method")
    return m


def design(plant: LinearModel, name: str, options: Mapping[str, Any], *,
           solver: str = _lmi.DEFAULT_SOLVER) -> Design:
    """Solve the constrained Lyapunov problem and return G, P, F ([Thesis] Eqs 4.58–4.62).

    ``solver``: the LMI solver, ``"CLARABEL"`` (default) or ``"SCS"``
    (:data:`symfdi.observers._lmi.SOLVER_SETTINGS`).

    Raises
    ------
    SpecError
        Bad options (both poles and speedup, a pole not stable or a region
        excluding an invariant zero, rho below bound + eta, ...).
    ConditionError
        rank(C E) ≠ q or an unstable invariant zero of (A, E, C).
    SolverError
        Clarabel reports anything but ``optimal``, or the recovered P, G fail
        the strict inequalities or the equality check.
    """
    check_keys(options, KEYS, KIND)
    if "poles" in options and "speedup" in options:
        raise SpecError("give poles or speedup, not both", key="speedup")
    plant_c = cn.continuous_plant(plant)
    ch = cn.select_channels(plant_c, options, allow_E=True)
    rho, eta, bound, delta = _gains(options)
    conds = require(name, conditions(plant_c, options))
    zeros = next(c.data["zeros"] for c in conds if "zeros" in c.data)
    A, C, E = plant_c.A, plant_c.C, ch.E
    alpha, radius, note = region(A, zeros, options)
    method = parse_method(options)
    _lmi.margin_eps(np.zeros((1, 1)), solver)     # an unknown solver: ValueError, either method
    got, fallback = None, None
    if method == "canonical":
        got, fallback = _canonical(A, C, E, alpha, radius)
    if got is None:
        P, G, F, info, eps = _solve(name, A, C, E, alpha, radius, solver)
        got = _checked_candidate(A, C, E, P, G, F, alpha, radius, disk=True)
        ok, P, F, A0, mg, eq_res = got
        if not ok:
            tried = (f"decay rate alpha = {alpha:.6g}, radius r = {radius:.6g}, "
                     f"margin eps = {eps:.3g}")
            raise _lmi.solver_failure(
                name, "constrained Lyapunov problem (Walcott–Żak)",
                f"clarabel returned 'optimal' but the recovered matrices fail the checks: "
                f"lambda_min(P) = {mg['P_min_eig']:.3g}, lambda_max(A_0' P + P A_0 + 2 alpha "
                f"P) = {mg['decay_lmi_max_eig']:.3g}, disk "
                f"{mg.get('disk_max_eig', float('nan')):.3g}, |P E - C' F'|/|P E| = "
                f"{eq_res:.3g}; tried {tried}")
        solved = _lmi_report(info, eps)
    else:
        _, P, F, A0, mg, eq_res = got[0]
        G, solved = got[1], got[2]
    W = np.linalg.solve(E.T @ E, E.T)
    eps = solved.pop("eps")
    report = {
        "method": ("constrained Lyapunov LMI (Walcott & Zak 1988; Edwards & Spurgeon 1998 "
                   "ch. 6), Y = P G, P in {N_c' P E = 0}" if solved["construction"] == "lmi"
                   else "canonical form (Edwards & Spurgeon 1998 §6): Riccati sliding motion, "
                        "P = T' diag(c P1, I) T, least-effort gain"),
        **solved,
        "fallback": fallback,
        "channel": ch.source,
        "channels": list(ch.names),
        "sensor_faults_left_out": list(ch.skipped),
        "invariant_zeros": cn.pairs(zeros),
        "region": {"alpha": alpha, "radius": radius, "eps": eps},
        "region_note": note,
        "margins": mg,
        "gain_norm": float(np.linalg.norm(G, 2)),
        "equality_residual": eq_res,
        "smoothing_sensitivity": cn.smoothing_sensitivity(A0, E, F, C, E, np.eye(E.shape[1])),
        "smoothing_note": "steady |xi - xi_hat| ~ smoothing_sensitivity * delta * |xi| / "
                          "(rho - |xi|) at a constant xi",
        "F_C_E_min_eig": float(np.min(np.linalg.eigvalsh(
            ((F @ C @ E) + (F @ C @ E).T) / 2))),
        "reaching_condition": (f"rho = {rho:g} >= bound + eta" if bound is not None else
                               f"rho = {rho:g} must exceed the bound on ||xi|| plus eta = "
                               f"{eta:g}"),
        "W_convention": "xi_hat = W v, v = -rho P^-1 C' F' F e_y/(||F e_y|| + delta), "
                        "e_y = C x_hat - y",
    }
    scalars = {"rho": rho, "eta": eta, "delta": delta, "alpha": alpha, "radius": radius}
    if bound is not None:
        scalars["bound"] = bound
    return _warnings.finish(name, KIND, plant_c, {"G": G, "P": P, "F": F, "W": W},
                            scalars=scalars, observer_poles=np.linalg.eigvals(A0),
                            conditions=conds, report=report, error_dynamics=A0,
                            extra=_cut(A, options, alpha, radius), discrete_possible=False)


def _checked_candidate(A, C, E, P, G, F, alpha: float, radius: float, *, disk: bool):
    """``(ok, P, F, A_0, margins, equality residual)`` of a candidate (P, G, F), P and F
    scaled to ``‖F‖₂ = 1`` (the problem is homogeneous; G does not change), every
    condition recomputed from the matrices: P > 0, the Lyapunov and decay-rate
    inequalities, ``P E = Cᵀ Fᵀ`` to :data:`EQUALITY_TOL`, and the radius: the disk LMI
    with ``disk`` (the LMI's certificate), else the spectral radius of A_0 below r."""
    c = float(np.linalg.norm(F, 2))
    P, F = P / c, F / c
    A0 = A - G @ C
    mg = _lmi.margins(P, A0, alpha=alpha, radius=radius if disk else None)
    PE = P @ E
    eq_res = float(np.linalg.norm(PE - C.T @ F.T, 2) / np.linalg.norm(PE, 2))
    in_disk = mg["disk_max_eig"] < 0 if disk else mg["spectral_radius"] < radius
    ok = bool(mg["P_min_eig"] > 0 and mg["lyapunov_max_eig"] < 0
              and mg["decay_lmi_max_eig"] < 0 and in_disk and eq_res <= EQUALITY_TOL)
    return ok, P, F, A0, mg, eq_res


def _canonical(A, C, E, alpha: float, radius: float):
    """The structural construction (:func:`symfdi.observers._structural.construct`),
    checked; returns ``((candidate), G, report entries), None`` or, where it breaks
    down or fails a check, ``None, why`` (the caller then solves the LMI)."""
    import time

    from symfdi.observers import _structural

    t0 = time.perf_counter()
    try:
        con = _structural.construct(A, E, C, alpha, radius=radius)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return None, f"canonical construction broke down ({exc}); solved the LMI"
    F = np.linalg.solve(C @ C.T, C @ con.P @ E).T
    cand = _checked_candidate(A, C, E, con.P, con.G, F, alpha, radius, disk=False)
    if not cand[0]:
        mg = cand[4]
        return None, (f"canonical construction failed its checks (lambda_max decay LMI "
                      f"{mg['decay_lmi_max_eig']:.3g}, spectral radius "
                      f"{mg['spectral_radius']:.6g} against r = {radius:.6g}); solved the LMI")
    info = {"construction": "canonical", "solver": None, "status": "constructed",
            "solve_time_s": 0.0, "total_time_s": time.perf_counter() - t0,
            "compile_time_s": 0.0, "build_time_s": 0.0, "cached_problem": False,
            "objective": None, "solver_attempts": [], "eps": 0.0,
            "canonical": _structural.summary(con)}
    return (cand, con.G, info), None


def _lmi_report(info, eps: float) -> dict:
    """The report entries of a solved LMI."""
    return {"construction": "lmi", "solver": info.solver, "status": info.status,
            "solve_time_s": info.solve_time, "total_time_s": info.total_time,
            "compile_time_s": info.compile_time, "build_time_s": info.build_time,
            "cached_problem": info.cached, "objective": info.objective,
            "solver_attempts": list(info.attempts), "eps": eps}


def _solve(name: str, A, C, E, alpha: float, radius: float | None, solver: str):
    """The LMI program; returns P, G, F, SolveInfo and the margin eps used.

    P is a symmetric Variable with ``N_cᵀ P E = 0`` as the equality
    ``(Eᵀ ⊗ N_cᵀ) vec(P) = 0`` (:func:`symfdi.observers._lmi.program`); the
    recovered P is projected onto that subspace
    (:func:`~symfdi.observers._lmi.project_equality`), so ``P E = Cᵀ Fᵀ``
    holds to rounding.
    """
    n, p = A.shape[0], C.shape[0]
    q = E.shape[1]
    Nc = cn.output_coordinates(C)[1][:, :n - p]          # orthonormal basis of ker C
    eps = _lmi.margin_eps(A, solver)
    data = _lmi.program_data(A, C, alpha=alpha, eps=eps, radius=radius,
                             K=np.kron(E.T, Nc.T) if n > p else None)
    prog = _lmi.program("equality", n, p, q, data)
    tried = f"decay rate alpha = {alpha:.6g}, radius r = {radius:.6g}, margin eps = {eps:.3g}"
    info = prog.solve(data, observer=name, what="constrained Lyapunov problem (Walcott–Żak)",
                      tried=tried, solver=solver)
    Pv, Yv = prog.values()
    Pv = _lmi.project_equality(Pv, Nc, E)
    G = np.linalg.solve(Pv, Yv)
    F = np.linalg.solve(C @ C.T, C @ Pv @ E).T
    return Pv, G, F, info, eps
