"""Every observer kind in the form the simulation engine runs.

The equations of each kind are written once, in
:mod:`symfdi.export.equations` (CONTRACT §4): with the observer state ``z``,
the input ``u`` and the measurement ``y`` (deviations from the design's
operating point),

    z' = A_z z + B_u u + B_y y + G_v v          (z[k+1] = … for discrete designs)
    x̂  = C_x z + D_xu u + D_xy y
    v  = Γ φ_δ(S e_y),   e_y = C_e z + D_e u − y,   f̂ = W v

(φ_δ the unit-vector or component-wise sign law, smoothed by the boundary
layer δ when δ > 0).  This module adds what the simulation needs on top:

* the residual r = y − ŷ with ŷ = C x̂ + D u, i.e.
  r = H_r y − C_r z − R_u u with H_r = I − C D_xy, C_r = C C_x,
  R_u = C D_xu + D (for the discrete Kalman predictor r is the innovation);
* for the sliding-mode kinds e_y = −r (checked), so the injection is
  evaluated from the residual;
* the initial observer state for an initial estimate x̂0:
  z0 = C_x⁻¹ (x̂0 − D_xu u0 − D_xy y0);
* the injection's gain inside the boundary layer, ``Lip = ‖C_e G_v Γ‖ ‖S‖/δ``,
  from which the engine chooses its internal step.

Names: A, B, C, D of the design's plant; the observer matrices as in
:mod:`symfdi.export.equations` (L, F, T, K, H, G, P, F, G_l, G_n, P_0, M, W).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symfdi.errors import SpecError
from symfdi.export.equations import switching_law
from symfdi.observers.base import Design

__all__ = ["ObserverForm", "Injection", "observer_form", "SMO_KINDS", "KNOWN_KINDS"]

SMO_KINDS = ("smo-utkin", "smo-walcott-zak", "smo-edwards-spurgeon", "smo-tan-edwards")
KNOWN_KINDS = ("luenberger", "kalman", "uio") + SMO_KINDS


@dataclass(frozen=True, eq=False)
class Injection:
    """v = Γ φ_δ(S e_y) with ``law`` ``unit`` (s/(‖s‖ + δ)) or ``sign``
    (sᵢ/(|sᵢ| + δ)); δ = 0 gives the discontinuous laws (0 at s = 0).

    ``lipschitz`` bounds the gain of e_y ↦ C_e G_v v inside the boundary layer
    (``inf`` for δ = 0).
    """

    law: str
    S: np.ndarray
    Gamma: np.ndarray
    delta: float
    lipschitz: float

    def __call__(self, e_y, xp=np, mm=None):
        mm = mm or (lambda a, M: a @ M.T)
        return mm(switching_law(self.law, mm(e_y, self.S), self.delta, xp), self.Gamma)


@dataclass(frozen=True, eq=False)
class ObserverForm:
    """One design in the simulation form (module docstring); u, y are deviations."""

    design: Design
    A_z: np.ndarray
    B_u: np.ndarray
    B_y: np.ndarray
    C_x: np.ndarray
    D_xu: np.ndarray
    D_xy: np.ndarray
    H_r: np.ndarray
    C_r: np.ndarray
    R_u: np.ndarray
    Z_x: np.ndarray            # z0 = Z_x x̂0 + Z_u u0 + Z_y y0
    Z_u: np.ndarray
    Z_y: np.ndarray
    G_v: np.ndarray | None = None
    injection: Injection | None = None
    W: np.ndarray | None = None

    @property
    def name(self) -> str:
        return self.design.name

    @property
    def kind(self) -> str:
        return self.design.kind

    @property
    def discrete(self) -> bool:
        return self.design.plant.is_discrete

    @property
    def nz(self) -> int:
        return self.A_z.shape[0]

    @property
    def nv(self) -> int:
        return 0 if self.G_v is None else self.G_v.shape[1]


def observer_form(design: Design) -> ObserverForm:
    """The simulation form of ``design`` (from :func:`symfdi.export.equations.observer_form`).

    Raises
    ------
    SpecError
        For an unknown kind, a missing or misshapen matrix, a discrete SMO
        (the message of :mod:`symfdi.export.equations`), located under
        ``observers.NAME``.
    """
    from symfdi.export import equations as eqs

    try:
        ef = eqs.observer_form(design)
    except SpecError as exc:
        raise exc.located(prefix=f"observers.{design.name}") from None
    pl = design.plant
    C, D = np.asarray(pl.C), np.asarray(pl.D)
    p = pl.p
    C_x, D_xu, D_xy = (np.asarray(ef.C_x, dtype=float), np.asarray(ef.D_xu, dtype=float),
                       np.asarray(ef.D_xy, dtype=float))
    Cxi = np.linalg.inv(C_x)
    H_r = np.eye(p) - C @ D_xy
    C_r = C @ C_x
    R_u = C @ D_xu + D
    inj = G_v = W = None
    if ef.injection is not None:
        ei = ef.injection
        # e_y = C_e z + D_e u − y must be −r for the injection to be driven by the residual
        scale = max(1.0, float(np.abs(C_r).max()), float(np.abs(R_u).max()))
        if not (np.allclose(ei.C_e, C_r, atol=1e-9 * scale) and
                np.allclose(ei.D_e, R_u, atol=1e-9 * scale) and
                np.allclose(H_r, np.eye(p))):
            raise SpecError("the injection's output error e_y is not the negative output "
                            "residual (C x̂ + D u − y); cannot simulate this design",
                            key=f"observers.{design.name}")
        S, Gamma = np.asarray(ei.S, dtype=float), np.asarray(ei.Gamma, dtype=float)
        G_v = np.asarray(ei.G_v, dtype=float)
        delta = float(ei.delta)
        lip = (float(np.linalg.norm(C_r @ G_v @ Gamma, 2) * np.linalg.norm(S, 2)) / delta
               if delta > 0 else np.inf)
        inj = Injection(ei.law, S, Gamma, delta, lip)
        W = None if ei.W is None else np.asarray(ei.W, dtype=float)
    return ObserverForm(design=design, A_z=np.asarray(ef.A_z, dtype=float),
                        B_u=np.asarray(ef.B_u, dtype=float), B_y=np.asarray(ef.B_y, dtype=float),
                        C_x=C_x, D_xu=D_xu, D_xy=D_xy, H_r=H_r, C_r=C_r, R_u=R_u,
                        Z_x=Cxi, Z_u=-Cxi @ D_xu, Z_y=-Cxi @ D_xy, G_v=G_v, injection=inj, W=W)
