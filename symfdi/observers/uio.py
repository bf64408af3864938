"""Unknown input observer of Chen & Patton ([Thesis] §4.3.3, Eqs 4.32–4.43;
[ChenPatton1999], "Robust Model-Based Fault Diagnosis for Dynamic
Systems", ch. 3).

Notation as in Chen & Patton and docs/design-file.md: for ``x' = A x + B u + E_d d``,
``y = C x`` the observer

    z' = F z + T B u + K y,     x̂ = z + H y        ([Thesis] Eqs 4.34–4.35)

(``z[k+1] = F z[k] + T B u[k] + K y[k]`` for a discrete plant) with

    H = E_d [(C E_d)ᵀ C E_d]⁻¹ (C E_d)ᵀ,   T = I − H C,   A1 = T A,
    F = A1 − K1 C,                        K = K1 + F H,

gives the error ``e = x − x̂`` the dynamics ``e' = F e`` whatever ``d`` is
(Eqs 4.38–4.43), because ``(H C − I) E_d = 0`` and ``F T + K C − T A = 0``.

``H`` is computed from an orthonormal basis E0 of range(E_d):
``H = E0 (C E0)⁺``.  When E_d has full column rank this is the formula above;
when its columns are dependent it is the same matrix as ``E_d (C E_d)⁺`` and
still satisfies ``(H C − I) E_d = 0``.

Conditions ([ChenPatton1999] Theorem 3.2): rank(C E_d) = rank(E_d) and
(C, A1) detectable.  The unobservable modes of (C, A1) are the invariant
zeros of (A, E_d, C); they are eigenvalues of F whatever K1 is, so they are
fixed and reported, and ``poles`` lists the n − (number of fixed modes)
others.  ``speedup`` multiplies the plant poles eig(A) ([Thesis] §4.4), the
fastest ones when fewer are assignable (see :mod:`symfdi.observers._gain`);
whether a plant pole lies on the stability boundary is judged with a
tolerance from the (balanced) plant A, not from A1: A1 = (I − H C) A grows
with ‖H‖ ~ 1/σ_min(C E_d) (‖A1‖ ≈ 1e8 for a plant with poles −1, −2, −3
whose unknown input reaches y through a 1e-9 entry of C).  The conditions
on (C, A1) are decided on its balanced pair
(:func:`symfdi.analysis.observability.balance_pair`).

A plant with a feedthrough D ≠ 0 is refused (the observer above is stated
for y = C x; use y − D u as the measurement and a plant without D).

Options ``decouple`` (fault channels added to E_d: the conditions above are
then those of the extended E_d) and ``outputs`` (the measured outputs it uses;
``H = H_s S_y``, ``K = K_s S_y`` and the design exports ``S_y``): the
observers of a bank for fault isolation, :mod:`symfdi.observers._subsets`.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from symfdi._numerics import orth
from symfdi.analysis import explain
from symfdi.analysis.conditions import Condition, require, with_hint
from symfdi.analysis.observability import detectable, fmt_list, observable, rank_condition
from symfdi.analysis.zeros import invariant_zeros
from symfdi.errors import NotAvailableError, SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import _options, _subsets
from symfdi.observers._gain import (check_time, injection_gain, parse_pole_spec,
                                    requested_poles)
from symfdi.observers._warnings import finish
from symfdi.observers.base import Design

__all__ = ["KEYS", "conditions", "validate", "design", "uio_matrices"]

KIND = "uio"
KEYS = frozenset({"poles", "speedup", "decouple", "outputs"})

RANK_NAME = "rank(C E_d) = rank(E_d)"
DETECT_NAME = "(C, A1) detectable"


def _check(plant: LinearModel, options: Mapping[str, Any]):
    """(discrete, pole spec, the model designed on, the outputs kept or None)."""
    _options.check_keys(options, KEYS, KIND)
    discrete = check_time(plant, options)
    spec = parse_pole_spec(options)
    keep = _subsets.parse_outputs(plant, options)
    plant = _subsets.part(plant, keep, _subsets.parse_decouple(plant, options, keep))
    if plant.E_d.shape[1] == 0:
        raise SpecError("a UIO needs unknown inputs: the plant has no E_d columns (declare "
                        "plant.unknown_inputs, give plant.E_d, or list fault channels in "
                        "decouple)")
    if np.any(plant.D != 0):
        raise NotAvailableError(
            f"the UIO is stated for y = C x, but the plant has a feedthrough D ≠ 0 "
            f"(max |D| = {float(np.max(np.abs(plant.D))):.3g}); use y − D u as the measurement "
            f"and give the plant without D")
    return discrete, spec, plant, keep


def uio_matrices(A, C, E_d):
    """``H``, ``T = I − H C`` and ``A1 = T A`` ([Thesis] Eqs 4.39–4.41).

    ``H = E0 (C E0)⁺`` with E0 an orthonormal basis of range(E_d) (module
    docstring).
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    n, p = A.shape[0], C.shape[0]
    E0 = orth(E_d)
    if E0.shape[1] == 0:
        H = np.zeros((n, p))
    else:
        H = E0 @ np.linalg.pinv(C @ E0)
    T = np.eye(n) - H @ C
    return H, T, T @ A


def _conditions(plant: LinearModel, discrete: bool):
    A, C, E = plant.A, plant.C, plant.E_d
    scale = float(np.linalg.norm(C, 2) * np.linalg.norm(E, 2))
    c_rank = with_hint(
        rank_condition(RANK_NAME, ("rank(C E_d)", C @ E, scale), ("rank(E_d)", E)),
        explain.relative_degree(C, E, plant.unknown_inputs, plant.states, "E_d",
                                "a Luenberger or Kalman observer (no decoupling)"))
    if not c_rank.holds:
        c_det = Condition(DETECT_NAME, False,
                          f"not evaluated (A1 = (I − H C) A needs {RANK_NAME})", {})
        return (c_rank, c_det), None
    H, T, A1 = uio_matrices(A, C, E)
    obs = observable(A1, C, names=("A1", "C"))
    det = detectable(A1, C, discrete, names=("A1", "C"), name=DETECT_NAME)
    z = invariant_zeros(A, E, C)
    data = dict(det.data)
    data["invariant_zeros"] = z
    if obs.holds:
        detail = f"(C, A1) observable: all {plant.n} modes observable"
    else:
        detail = det.detail
    detail += (f"; invariant zeros of (A, E_d, C): {fmt_list(z)}" if z.size
               else "; (A, E_d, C) has no finite invariant zeros")
    c_det = Condition(DETECT_NAME, det.holds, detail, data)
    # the unstable unobservable modes of (C, A1): the unstable invariant zeros of (A, E_d, C)
    c_det = with_hint(c_det, explain.uio_zeros(det.data["unstable_modes"], plant.unknown_inputs))
    return (c_rank, c_det), (H, T, A1, obs.holds)


def conditions(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """``rank(C E_d) = rank(E_d)`` and ``(C, A1) detectable`` (its detail lists
    the unobservable modes of (C, A1) and the invariant zeros of (A, E_d, C)).
    Never raises for a failing condition; a plant without unknown inputs or
    with D ≠ 0, and bad options, raise SpecError.  When both hold, the poles
    that :func:`design` would place are checked too (a ``poles`` list of the
    wrong length raises the same SpecError as in :func:`design`)."""
    discrete, spec, plant, _ = _check(plant, options)
    conds, mats = _conditions(plant, discrete)
    if mats is not None and all(c.holds for c in conds):
        _, _, A1, obs = mats
        requested_poles(A1, plant.C, spec, discrete=discrete, observable=obs,
                        reference=plant.poles(), boundary=plant.A)
    return conds


def validate(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The pre-solve step of :func:`design` (the registry's ``validate``):
    :func:`conditions`, which already parses every option and checks the poles."""
    return conditions(plant, options)


def design(plant: LinearModel, name: str, options: Mapping[str, Any]) -> Design:
    """Design ``F, T, K, H`` (docs/design-file.md).

    Raises
    ------
    SpecError
        bad options; no unknown inputs; a ``poles`` list of the wrong length
        (naming how many are assignable and the fixed modes).
    NotAvailableError
        the plant has D ≠ 0.
    ConditionError
        rank(C E_d) ≠ rank(E_d), or (C, A1) not detectable (an unstable
        invariant zero of (A, E_d, C)).
    SolverError
        the placement missed the requested poles.
    """
    full = plant
    discrete, spec, plant, keep = _check(plant, options)
    conds, mats = _conditions(plant, discrete)
    conds = require(name, conds)
    H, T, A1, obs = mats
    C = plant.C
    g = injection_gain(A1, C, spec, discrete=discrete, observer=name, observable=obs,
                       reference=plant.poles(), boundary=plant.A)
    K1 = g.L
    F = A1 - K1 @ C
    K = K1 + F @ H
    report = g.report()
    report["invariant_zeros"] = conds[1].data["invariant_zeros"]
    report["K1"] = K1
    report["decoupling_residual"] = float(
        np.linalg.norm((H @ C - np.eye(plant.n)) @ plant.E_d)
        / max(np.linalg.norm(plant.E_d), 1e-300))
    if spec.speedup is not None:
        report["speedup"] = spec.speedup
        report["speedup_default"] = spec.default
        report["plant_poles"] = plant.poles()
    out = {"F": F, "T": T, "K": _subsets.pad(K, keep, full.p), "H": _subsets.pad(H, keep, full.p)}
    if keep is not None:
        out["S_y"] = _subsets.selection(full.p, keep)
    if plant.E_d.shape[1] > full.E_d.shape[1]:
        report["decoupled_faults"] = list(plant.unknown_inputs[full.E_d.shape[1]:])
    return finish(name, KIND, full, out,
                  observer_poles=g.achieved, conditions=conds, report=report,
                  error_dynamics=F, placed=True)
