"""Luenberger observer by MIMO pole placement ([Thesis] §4.3.1, Eqs 4.9–4.21).

Notation as in the thesis and docs/design-file.md: the observer

    x̂' = A x̂ + B u + L (y − C x̂ − D u)            ([Thesis] Eq 4.12)

(``x̂[k+1] = ...`` for a discrete plant) has the error dynamics
``e' = (A − L C) e`` (Eq 4.18); ``L`` places eig(A − L C), computed as the
state feedback of the dual pair (Aᵀ, Cᵀ) (Eqs 4.20–4.21) with
:func:`symfdi.observers.placement.place`.

Options (docs/spec.md §Observers): ``poles`` (the assignable observer poles) or
``speedup`` (``speedup ×`` the plant poles; the thesis uses 10, which is also
the default when neither is given); ``outputs`` (the measured outputs it uses:
an observer of a bank for sensor faults, :mod:`symfdi.observers._subsets`;
``L = L_s S_y`` and the design exports ``S_y``).  See :mod:`symfdi.observers._gain` for
the treatment of unstable plant poles and of discrete plants.

Conditions: (A, C) observable, so that any poles can be assigned; if it is
only detectable, the unobservable (stable) modes are fixed, ``poles`` lists
the others, and the design reports the fixed modes; an undetectable pair is
refused with the offending modes.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from symfdi.analysis import explain
from symfdi.analysis.conditions import Condition, require, with_hint
from symfdi.analysis.observability import detectable, observable
from symfdi.models.linear import LinearModel
from symfdi.observers import _options, _subsets
from symfdi.observers._gain import (check_time, injection_gain, parse_pole_spec,
                                    requested_poles)
from symfdi.observers._warnings import finish
from symfdi.observers.base import Design

__all__ = ["KEYS", "conditions", "validate", "design"]

KIND = "luenberger"
KEYS = frozenset({"poles", "speedup", "outputs"})


def _check(plant: LinearModel, options: Mapping[str, Any]):
    """(discrete, pole spec, the model designed on, the outputs kept or None)."""
    _options.check_keys(options, KEYS, KIND)
    discrete = check_time(plant, options)
    keep = _subsets.parse_outputs(plant, options)
    return discrete, parse_pole_spec(options), _subsets.part(plant, keep), keep


def _conditions(plant: LinearModel, discrete: bool) -> tuple[Condition, ...]:
    obs = observable(plant.A, plant.C)
    if obs.holds:
        return (obs,)
    return (_explained_detectable(plant, discrete),)


def _explained_detectable(plant: LinearModel, discrete: bool) -> Condition:
    """``(A, C) detectable``, failing with the states of its unstable unobservable modes."""
    det = detectable(plant.A, plant.C, discrete)
    return with_hint(det, explain.unobservable(plant.A, det.data["unstable_modes"],
                                               plant.states, plant.outputs, discrete))


def conditions(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The existence condition: ``(A, C) observable`` when it holds, otherwise
    ``(A, C) detectable`` (holding with fixed modes, or failing with the
    unstable unobservable modes).  Never raises for a failing condition; when
    it holds, the poles that :func:`design` would place are checked too, so a
    ``poles`` list of the wrong length (or a ``speedup`` that gives no stable
    pole) raises the same SpecError as in :func:`design`."""
    discrete, spec, plant, _ = _check(plant, options)
    conds = _conditions(plant, discrete)
    if conds[0].holds:
        requested_poles(plant.A, plant.C, spec, discrete=discrete,
                        observable=conds[0].name == "(A, C) observable")
    return conds


def validate(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """The pre-solve step of :func:`design` (the registry's ``validate``):
    :func:`conditions`, which already parses every option and checks the poles."""
    return conditions(plant, options)


def design(plant: LinearModel, name: str, options: Mapping[str, Any]) -> Design:
    """Design the Luenberger gain ``L`` (docs/design-file.md: matrices ``{"L"}``).

    Raises
    ------
    SpecError
        bad options; a ``poles`` list of the wrong length (naming how many are
        assignable and the fixed modes) or outside the stability region; a
        pole repeated more than rank(C) times; a ``speedup`` with plant poles
        on the stability boundary.
    ConditionError
        (A, C) not detectable.
    SolverError
        the placement missed the requested poles by more than
        :data:`symfdi.observers._gain.PLACEMENT_TOL`.
    """
    discrete, spec, sub, keep = _check(plant, options)
    conds = require(name, _conditions(sub, discrete))
    g = injection_gain(sub.A, sub.C, spec, discrete=discrete, observer=name,
                       observable=conds[0].name == "(A, C) observable")
    mats = {"L": _subsets.pad(g.L, keep, plant.p)}
    if keep is not None:
        mats["S_y"] = _subsets.selection(plant.p, keep)
    report = g.report()
    if spec.speedup is not None:
        report["speedup"] = spec.speedup
        report["speedup_default"] = spec.default
        report["plant_poles"] = plant.poles()
    return finish(name, KIND, plant, mats, observer_poles=g.achieved,
                  conditions=conds, report=report,
                  error_dynamics=sub.A - g.L @ sub.C, placed=True)


def observer_poles(design_: Design) -> np.ndarray:
    """eig(A − L C) of a Luenberger design."""
    P = design_.plant
    return np.linalg.eigvals(P.A - design_.matrices["L"] @ P.C)
