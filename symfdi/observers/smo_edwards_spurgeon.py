"""Edwards–Spurgeon sliding-mode observer (kind ``smo-edwards-spurgeon``).

[Edwards1994] and their book [Edwards1998] ch. 6; Edwards, Spurgeon &
Patton [Edwards2000], as used by [Khooban2012] (the wheelchair paper,
Eqs 7–15).  Notation: A, B, C, E_f (the papers' D), T, L, G_l, G_n, P_0,
A22s, A_0, W; see
:mod:`symfdi.observers.canonical` for the canonical form and the proofs.

Observer (docs/design-file.md; [Edwards2000]; [Khooban2012] Eqs 7–8):

    x̂' = A x̂ + B u − G_l e_y + G_n ν,      e_y = C x̂ − y,
    ν  = −ρ P_0 e_y / (‖P_0 e_y‖ + δ),

    G_l = T⁻¹ [A12; A22 − A22s],   G_n = ‖C E_f‖ T⁻¹ [0; I_p]   ([Khooban2012] Eq 10)

with ``T`` the canonical-form transformation ([Khooban2012] Eq 9 and its
Appendix): ``C T⁻¹ = [0 I_p]``, ``T E_f = [0; E2]``, ``A11`` of
``T A T⁻¹`` stable.  ``A22s`` has the eigenvalues ``poles``;
``P_0 A22s + A22sᵀ P_0 = −I``.  Hence ``A_0 = A − G_l C`` is block
triangular in the canonical coordinates and

    eig(A_0) = {invariant zeros of (A, E_f, C)} ∪ sliding_poles ∪ poles.

For ``ρ ≥ ‖f‖ + η`` ([Khooban2012] Eq 11) the error reaches the sliding surface
``e_y = 0`` in finite time: with δ = 0, ``V = e_yᵀ P_0 e_y`` obeys
``V' ≤ −2 ‖P_0 e_y‖ (‖C E_f‖ η − ‖A21 e1‖)``; since ``e1' = (A11 + L A21) e1``
decays, once ``‖A21 e1‖ ≤ ‖C E_f‖ η / 2`` the bound
``d√V/dt ≤ −‖C E_f‖ η √λmin(P_0) / 2`` gives a reaching time of at most
``2 √V / (‖C E_f‖ η √λmin(P_0))``.

Actuator-fault reconstruction ([Edwards2000]): ``f̂ = W ν`` with
``W = ‖C E_f‖ (C E_f)⁺`` (q × p), where ν is the injection signal defined
above — in sliding its equivalent value ν_eq satisfies
``‖C E_f‖ ν_eq = C E_f f``.  The δ-smoothed ν gives f̂ to within
``‖(C E_f)⁺ A22s e_y‖ = O(δ)`` at a constant fault; the report's
``smoothing_sensitivity`` S predicts it as ``S δ ‖f‖ / (ρ − ‖f‖)``
(:func:`~symfdi.observers.canonical.smoothing_sensitivity`).

Sensor-fault estimate ([Khooban2012] Eq 15, garbled in the seed and reconstructed
in :func:`~symfdi.observers.canonical.sensor_reconstruction`): with
``y = C x + f₀``, f₀ ∈ Rᵖ slowly varying and no actuator fault, sliding gives
``f̂₀ = W_s ν_eq`` with ``W_s = −‖C E_f‖ (A22 − A21 A11⁻¹ A12)⁻¹``
(= −C A⁻¹ G_n), exported with ``sensor_estimate = true``.  (The paper announces
estimates of both f_i and f₀ before its Eqs 14–15; what survives as Eq 15 is
the one of f₀: the actuator estimate f̂ = W ν is [Edwards2000]'s, not Eq 15.)
Reaching under a sensor fault needs ``ρ ‖C E_f‖ > ‖S f₀‖`` (S the Schur
complement) plus a margin for the reaching of the jump of e_y at an abrupt
onset; with δ > 0 the estimate misses f₀ by
``S⁻¹ (A21 A11⁻¹ A12 − A22s) e_y = O(δ)``.

Options (docs/spec.md §Observers): ``sliding_poles`` (the n − p − r free poles of the
sliding motion), ``poles`` (the p poles of A22s), ``rho`` (default 1),
``delta`` (default 0.01, ≥ 0), ``faults`` (a subset of the plant's actuator
faults forming E_f; default all of them: one observer per hypothesis builds a
bank) and ``sensor_estimate`` (default false: export ``W_s``).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from symfdi._validate import boolean
from symfdi.analysis.conditions import Condition, require
from symfdi.errors import SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import canonical as cn
from symfdi.observers._gain import ill_conditioned
from symfdi.observers._options import check_keys, check_pole_count, parse_poles, parse_positive
from symfdi.observers._warnings import finish
from symfdi.observers.base import Design
from symfdi.observers.placement import IllConditionedPlacement

__all__ = ["KEYS", "KIND", "conditions", "validate", "design", "identities"]

KIND = "smo-edwards-spurgeon"
KEYS = frozenset({"sliding_poles", "poles", "rho", "delta", "faults", "sensor_estimate"})

DEFAULT_RHO = 1.0
DEFAULT_DELTA = 0.01


def conditions(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """rank C = p, rank(C E_f) = rank(E_f) = q, invariant zeros of (A, E_f, C) stable."""
    check_keys(options, KEYS, KIND)
    plant = cn.continuous_plant(plant)
    ch = cn.select_channels(plant, options)
    return cn.explained_sliding_conditions(plant, ch)


def validate(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The pre-solve step of :func:`design` (the registry's ``validate``): the options
    parsed in :func:`design`'s order, the conditions, and, where they hold, the lengths
    and region of ``sliding_poles`` (n − p − r) and ``poles`` (p)."""
    check_keys(options, KEYS, KIND)
    plant_c = cn.continuous_plant(plant)
    ch = cn.select_channels(plant_c, options)
    sp, poles, _, _ = _parse(options)
    conds = conditions(plant_c, options)
    if all(c.holds for c in conds):
        _check_counts(plant_c, ch.E, sp, poles)
    return conds


def _check_counts(plant: LinearModel, E: np.ndarray, sp, poles):
    """The pole lists against what the canonical form leaves assignable; returns it."""
    form = cn.output_form(plant.A, E, plant.C)
    if sp is not None:
        check_pole_count(sp, plant.n - plant.p - form.r, discrete=False, key="sliding_poles",
                         fixed=form.zeros,
                         what="free sliding-motion poles (n − p − r, r = number of invariant "
                              "zeros of (A, E_f, C))")
    if poles is not None:
        check_pole_count(poles, plant.p, discrete=False, key="poles",
                         what="poles of the stable design matrix A22s (p, one per output)")
    return form


def _parse(options: Mapping[str, Any]):
    """Option checks that do not depend on the plant (done before anything else)."""
    sp = (parse_poles(options["sliding_poles"], key="sliding_poles")
          if "sliding_poles" in options else None)
    poles = parse_poles(options["poles"], key="poles") if "poles" in options else None
    rho = parse_positive(options.get("rho", DEFAULT_RHO), "rho")
    delta = parse_positive(options.get("delta", DEFAULT_DELTA), "delta", allow_zero=True)
    boolean(options.get("sensor_estimate", False), "sensor_estimate")
    return sp, poles, rho, delta


def design(plant: LinearModel, name: str, options: Mapping[str, Any]) -> Design:
    """Design the Edwards–Spurgeon observer ([Edwards2000]; [Khooban2012] Eqs 7–15).

    Raises
    ------
    SpecError
        For bad options (unknown key, pole list of the wrong length or not
        stable, non-positive rho, negative delta, unknown fault names).
    ConditionError
        When rank(C E_f) ≠ q or an invariant zero of (A, E_f, C) is not in the
        open left half plane; the detail names the ranks or the zeros.
    """
    check_keys(options, KEYS, KIND)
    plant_c = cn.continuous_plant(plant)
    ch = cn.select_channels(plant_c, options)
    sp, poles, rho, delta = _parse(options)
    conds = require(name, conditions(plant_c, options))
    A, C, E = plant_c.A, plant_c.C, ch.E
    n, p = plant_c.n, plant_c.p
    form = cn.output_form(A, E, C)
    free = n - p - form.r
    if sp is not None:
        check_pole_count(sp, free, discrete=False, key="sliding_poles", fixed=form.zeros,
                         what="free sliding-motion poles (n − p − r, r = number of invariant "
                              "zeros of (A, E_f, C))")
    if poles is not None:
        check_pole_count(poles, p, discrete=False, key="poles",
                         what="poles of the stable design matrix A22s (p, one per output)")
    else:
        poles = cn.default_poles(A, p)
    try:
        cf = cn.canonical_form(A, E, C, sp)
    except IllConditionedPlacement as exc:  # the sliding-motion pair is observable: exit 3
        raise ill_conditioned(name, exc, free, C.shape[0] - E.shape[1]) from None
    except ValueError as exc:  # placement refused (e.g. a multiplicity above rank)
        raise SpecError(f"cannot place the sliding poles: {exc}", key="sliding_poles") from None
    A22s = cn.pole_matrix(poles)
    P0 = cn.lyapunov_P0(A22s)
    G_l, G_n, gamma = cn.observer_gains(cf, A22s)
    A0 = A - G_l @ C
    W = cn.reconstruction_gain(C @ E, gamma)
    report = _report(plant_c, cf, A22s, P0, G_l, G_n, gamma, poles, rho, delta, ch)
    mats = {"T": cf.T, "G_l": G_l, "G_n": G_n, "P_0": P0, "A_0": A0, "W": W}
    if options.get("sensor_estimate", False):
        mats["W_s"] = _sensor_estimate(plant_c, cf, gamma, report)
    return finish(
        name, KIND, plant_c, mats,
        scalars={"rho": rho, "delta": delta},
        observer_poles=np.linalg.eigvals(A0), conditions=conds, report=report,
        error_dynamics=A0, placed=True, discrete_possible=False)


def _sensor_estimate(plant: LinearModel, cf, gamma: float, report: dict) -> np.ndarray:
    """W_s of [Khooban2012] Eq 15 (module docstring), its report entries added to
    ``report``."""
    sr = cn.sensor_reconstruction(cf, gamma)
    report["W_s_convention"] = ("f0_hat = W_s nu (one entry per output, the offset y - C x "
                                "of a slowly varying sensor fault; no actuator fault), "
                                "W_s = -||C E_f|| (A22 - A21 A11^-1 A12)^-1 "
                                "(wheelchair paper Eq 15)")
    report["sensor_fault_channels"] = list(plant.outputs)
    report["W_s_schur_complement"] = sr.S.tolist()
    report["W_s_rank"] = sr.rank
    if sr.rank < plant.p:
        B = np.where(np.abs(sr.blind) > 1e-12, sr.blind, 0.0)      # rounding-level entries
        dirs = "; ".join(cn.fmt_values(B[:, j]) for j in range(B.shape[1]))
        report["W_s_blind"] = (f"A is singular (a plant pole at 0): a constant sensor offset "
                               f"along the output direction(s) {dirs} (C v, A v = 0) is a "
                               "shift of the state to the observer and gives nu_eq = 0; W_s "
                               "(a truncated pseudo-inverse) reconstructs the offset's "
                               "component orthogonal to them")
    return sr.W_s


def identities(A, E, C, T, G_l, G_n, P_0, A_0) -> dict[str, float]:
    """Residuals of the defining identities of an exported design (docs/design-file.md).

    Shared with :mod:`symfdi.observers.smo_tan_edwards`.  Each entry is a
    relative residual (0 for an exact design) or a margin (negative is good).
    """
    A, E, C, T = (np.asarray(M, dtype=float) for M in (A, E, C, T))
    n, p = A.shape[0], C.shape[0]
    k = n - p
    Tinv = np.linalg.inv(T)
    CT = C @ Tinv
    TE = T @ E
    At = T @ A @ Tinv
    CG = C @ G_n
    nrm = max(np.linalg.norm(C, 2) * np.linalg.norm(Tinv, 2), 1e-300)
    return {
        "C_Tinv_minus_0_I": float(np.linalg.norm(CT - np.hstack([np.zeros((p, k)), np.eye(p)]),
                                                 2) / nrm),
        "T_E_top": float(np.linalg.norm(TE[:k], 2) / max(np.linalg.norm(TE, 2), 1e-300)),
        "A11_max_real": float(np.max(np.linalg.eigvals(At[:k, :k]).real)) if k else None,
        "A_0_max_real": float(np.max(np.linalg.eigvals(A_0).real)),
        "A_0_residual": float(np.linalg.norm(A_0 - (A - G_l @ C), 2)
                              / max(np.linalg.norm(A, 2), 1.0)),
        "P_0_asymmetry": float(np.linalg.norm(P_0 - P_0.T, 2) / np.linalg.norm(P_0, 2)),
        "P_0_min_eig": float(np.min(np.linalg.eigvalsh((P_0 + P_0.T) / 2))),
        "C_G_n_cond": float(np.linalg.cond(CG)),
    }


def _report(plant, cf, A22s, P0, G_l, G_n, gamma, poles, rho, delta, ch) -> dict:
    A, C, E = plant.A, plant.C, ch.E
    p = plant.p
    eig0 = np.linalg.eigvals(A - G_l @ C)
    requested = np.concatenate([cf.zeros, cf.sliding_poles, np.asarray(poles, complex)])
    ids = identities(A, E, C, cf.T, G_l, G_n, P0, A - G_l @ C)
    lyap = float(np.linalg.norm(P0 @ A22s + A22s.T @ P0 + np.eye(p), 2))
    pl = cf.placement
    rep = {
        "method": "canonical form (Edwards, Spurgeon & Patton 2000 §2; wheelchair Eq 9)",
        "fault_channels": list(ch.names),
        "sensor_faults_left_out": list(ch.skipped),
        "invariant_zeros": cn.pairs(cf.zeros),
        "fixed_modes": cn.pairs(cf.zeros),
        "sliding_poles_requested": cn.pairs(cf.sliding_poles),
        "sliding_poles_achieved": cn.pairs(np.linalg.eigvals(cf.blocks()[0])),
        "sliding_placement_kappa": (pl.kappa if pl is not None else 1.0),
        "placement_method": (pl.method if pl is not None else None),
        "A22s_poles": cn.pairs(poles),
        "A22s": np.asarray(A22s).tolist(),
        "observer_poles_requested": cn.pairs(requested),
        "pole_error": cn.pole_error(eig0, requested),
        "lyapunov_residual_P_0": lyap,
        "norm_C_E_f": gamma,
        "smoothing_sensitivity": cn.smoothing_sensitivity(A - G_l @ C, G_n, P0, C, E,
                                                          cn.reconstruction_gain(C @ E, gamma)),
        "smoothing_note": "steady |f - f_hat| ~ smoothing_sensitivity * delta * |f| / "
                          "(rho - |f|) at a constant fault",
        "reaching_condition": f"rho = {rho:g} must exceed ‖f‖ + eta (the fault bound plus a "
                              "reaching margin eta > 0)",
        "W_convention": "f_hat = W nu, nu = -rho P_0 e_y/(||P_0 e_y|| + delta), "
                        "e_y = C x_hat - y",
        "T0": "identity (C T^-1 = [0 I_p])",
        "L": cf.L.tolist(),
        "identities": ids,
    }
    return rep
