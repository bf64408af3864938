"""Every observer kind in the form the simulation engine runs.

The equations of each kind are written once, in :mod:`symfdi.observers.form`
(the core :class:`~symfdi.observers.form.ObserverForm`, built by the kind's
record of the registry): with the observer state ``z``,
the input ``u`` and the measurement ``y`` (deviations from the design's
operating point),

    z' = A_z z + B_u u + B_y y + G_v v          (z[k+1] = … for discrete designs)
    x̂  = C_x z + D_xu u + D_xy y
    v  = Γ φ_δ(S e_y),   e_y = C_e z + D_e u − y,   f̂ = W v

(φ_δ the unit-vector or component-wise sign law, smoothed by the boundary
layer δ when δ > 0).  :class:`SimulationForm` extends that form with what the
simulation needs on top:

* the residual r = y − ŷ with ŷ = C x̂ + D u, i.e.
  r = H_r y − C_r z − R_u u with H_r = I − C D_xy, C_r = C C_x,
  R_u = C D_xu + D (for the discrete Kalman predictor r is the innovation),
  each premultiplied by S_yᵀ S_y for an observer on an output subset
  (``ObserverForm.S_y``: zero in the outputs it does not use);
* for the sliding-mode kinds e_y = −r (checked), so the injection is
  evaluated from the residual;
* the initial observer state for an initial estimate x̂0:
  z0 = C_x⁻¹ (x̂0 − D_xu u0 − D_xy y0);
* the injection's gain inside the boundary layer, ``Lip = ‖C_e G_v Γ‖ ‖S‖/δ``
  (:attr:`~symfdi.observers.form.Injection.lipschitz`), from which the engine
  chooses its internal step.

Names: A, B, C, D of the design's plant; the observer matrices as in
:mod:`symfdi.observers.form` (L, F, T, K, H, G, P, F, G_l, G_n, P_0, M, W).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from symfdi.errors import SpecError
from symfdi.observers.base import Design
from symfdi.observers.form import Injection, ObserverForm
from symfdi.observers.form import observer_form as core_form

__all__ = ["SimulationForm", "observer_form"]


@dataclass(frozen=True, eq=False)
class SimulationForm(ObserverForm):
    """One design in the simulation form (module docstring); u, y are deviations.

    The core form of :mod:`symfdi.observers.form` plus the residual map
    r = H_r y − C_r z − R_u u and the initial state z0 = Z_x x̂0 + Z_u u0 + Z_y y0.
    """

    design: Design
    H_r: np.ndarray
    C_r: np.ndarray
    R_u: np.ndarray
    Z_x: np.ndarray
    Z_u: np.ndarray
    Z_y: np.ndarray

    @property
    def name(self) -> str:
        return self.design.name

    @property
    def discrete(self) -> bool:
        return self.design.plant.is_discrete

    @property
    def G_v(self) -> np.ndarray | None:
        """The injection's input matrix (None for a linear kind)."""
        return None if self.injection is None else self.injection.G_v

    @property
    def W(self) -> np.ndarray | None:
        """The fault reconstruction f̂ = W v (None without an injection or W)."""
        return None if self.injection is None else self.injection.W


def _check_residual_drive(design: Design, inj: Injection, C_r, R_u, H_r) -> None:
    """e_y = C_e z + D_e u − y must be −r for the injection to be driven by the residual."""
    scale = max(1.0, float(np.abs(C_r).max()), float(np.abs(R_u).max()))
    if not (np.allclose(inj.C_e, C_r, atol=1e-9 * scale) and
            np.allclose(inj.D_e, R_u, atol=1e-9 * scale) and
            np.allclose(H_r, np.eye(H_r.shape[0]))):
        raise SpecError("the injection's output error e_y is not the negative output "
                        "residual (C x̂ + D u − y); cannot simulate this design",
                        key=f"observers.{design.name}")


def observer_form(design: Design) -> SimulationForm:
    """The simulation form of ``design`` (from :func:`symfdi.observers.form.observer_form`).

    Raises
    ------
    SpecError
        For an unknown kind, a missing or misshapen matrix, a discrete SMO
        (the message of :mod:`symfdi.observers.form`), located under
        ``observers.NAME``.
    """
    try:
        core = core_form(design)
    except SpecError as exc:
        raise exc.located(prefix=f"observers.{design.name}") from None
    pl = design.plant
    C, D = np.asarray(pl.C), np.asarray(pl.D)
    Cxi = np.linalg.inv(core.C_x)
    Pi = core.residual_map                      # S_yᵀ S_y for an observer on an output subset
    H_r = Pi @ (np.eye(pl.p) - C @ core.D_xy)
    C_r = Pi @ C @ core.C_x
    R_u = Pi @ (C @ core.D_xu + D)
    if core.injection is not None:
        _check_residual_drive(design, core.injection, C_r, R_u, H_r)
    base = {f.name: getattr(core, f.name) for f in dataclasses.fields(ObserverForm)}
    return SimulationForm(**base, design=design, H_r=H_r, C_r=C_r, R_u=R_u, Z_x=Cxi,
                          Z_u=-Cxi @ core.D_xu, Z_y=-Cxi @ core.D_xy)
