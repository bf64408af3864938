"""Observers of a part of the plant: an output subset and extra decoupled channels.

The options ``outputs`` (``luenberger``, ``uio``) and ``decouple`` (``uio``) of
docs/design-file.md: the observers of a bank for fault isolation
([ChenPatton1999] §2.5 and §3.4; [Frank1990]).

* ``outputs = ["h2", "h3"]`` — the measured outputs the observer uses (the
  dedicated and generalized observer schemes for sensor faults): it is
  designed on ``y_s = S_y y``, ``S_y`` the rows of the identity that select
  those outputs, and its gains on the other outputs are zero (``L = L_s S_y``,
  ``K = K_s S_y``, ``H = H_s S_y``).  The design exports ``S_y``; its residual
  is ``S_yᵀ S_y (y − ŷ)``, zero in the outputs it does not use
  (:attr:`symfdi.observers.form.ObserverForm.S_y`).
* ``decouple = ["f_leak", "f_Q1"]`` — fault channels added to E_d for a UIO:
  its error, and so its residual, does not respond to them
  (``E_d ← [E_d, E_f[:, j]]``, the unknown-input observer of [ChenPatton1999]
  ch. 3 on the extended disturbance).  Only channels that enter the state
  can be decoupled so; a fault that enters a used output (D_f) is refused
  (leave that output out with ``outputs`` instead).

:func:`part` returns the model the kind is designed on (the subset's
C, D, D_f; the extended E_d and unknown inputs; the other faults).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from symfdi.errors import SpecError
from symfdi.models.linear import LinearModel

__all__ = ["parse_outputs", "parse_decouple", "part", "selection", "pad"]


def _names(value: Any, key: str, known, what: str) -> list[str]:
    if not isinstance(value, (list, tuple)) or not value or \
            not all(isinstance(v, str) for v in value):
        raise SpecError(f"must be a non-empty list of {what} names, got {value!r}", key=key)
    dup = sorted({v for v in value if list(value).count(v) > 1})
    if dup:
        raise SpecError(f"lists {', '.join(dup)} more than once", key=key)
    unknown = [v for v in value if v not in known]
    if unknown:
        raise SpecError(f"unknown {what}(s) {', '.join(unknown)}; the plant's {what}s: "
                        f"{', '.join(known) or 'none'}", key=key)
    return list(value)


def parse_outputs(plant: LinearModel, options: Mapping[str, Any]) -> list[int] | None:
    """The indices of ``options["outputs"]`` in the plant's outputs (None: all)."""
    if "outputs" not in options:
        return None
    names = _names(options["outputs"], "outputs", plant.outputs, "output")
    return sorted(plant.outputs.index(o) for o in names)


def parse_decouple(plant: LinearModel, options: Mapping[str, Any],
                   keep: list[int] | None) -> list[int]:
    """The indices of ``options["decouple"]`` in the plant's faults ([] when absent)."""
    if "decouple" not in options:
        return []
    value = options["decouple"]
    if isinstance(value, (list, tuple)):
        ud = [v for v in value if v in plant.unknown_inputs]
        if ud:
            raise SpecError(f"{', '.join(ud)} is an unknown input, decoupled already; list "
                            "fault channels only", key="decouple")
    names = _names(value, "decouple", plant.faults, "fault")
    rows = list(range(plant.p)) if keep is None else keep
    out = []
    for f in names:
        j = plant.faults.index(f)
        hit = [plant.outputs[i] for i in rows if plant.D_f[i, j] != 0]
        if hit:
            raise SpecError(f"{f} enters the output(s) {', '.join(hit)} (D_f): a UIO decouples "
                            "channels of the state only; leave those outputs out with "
                            "outputs = [...]", key="decouple")
        out.append(j)
    return out


def selection(p: int, keep: list[int]) -> np.ndarray:
    """S_y: the rows ``keep`` of the p × p identity (y_s = S_y y)."""
    return np.eye(p)[keep]


def pad(M_s: np.ndarray, keep: list[int] | None, p: int) -> np.ndarray:
    """A gain on y_s as a gain on y: M_s S_y (zero columns for the outputs not used)."""
    return M_s if keep is None else M_s @ selection(p, keep)


def part(plant: LinearModel, keep: list[int] | None, decouple: list[int] = ()) -> LinearModel:
    """The model the observer is designed on: the outputs ``keep`` (None: all), the
    fault columns ``decouple`` moved from E_f to E_d (module docstring)."""
    if keep is None and not decouple:
        return plant
    rows = list(range(plant.p)) if keep is None else list(keep)
    rest = [j for j in range(len(plant.faults)) if j not in decouple]
    cont = plant.continuous
    return dataclasses.replace(
        plant, C=plant.C[rows], D=plant.D[rows], D_f=plant.D_f[np.ix_(rows, rest)],
        E_d=np.hstack([plant.E_d, plant.E_f[:, list(decouple)]]), E_f=plant.E_f[:, rest],
        outputs=tuple(plant.outputs[i] for i in rows),
        unknown_inputs=tuple(plant.unknown_inputs) + tuple(plant.faults[j] for j in decouple),
        faults=tuple(plant.faults[j] for j in rest),
        output_point={plant.outputs[i]: plant.output_point[plant.outputs[i]] for i in rows
                      if plant.outputs[i] in plant.output_point},
        continuous=None if cont is None else part(cont, keep, decouple))
