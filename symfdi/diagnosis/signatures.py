"""Which faults each designed observer's evaluated signal responds to (the structure matrix).

Every kind is written in the common form of :mod:`symfdi.observers.form`
(z' = A_z z + B_y y + G_v v, x̂ = C_x z + D_xy y, with u = 0: the response
to faults is linear and does not depend on u).  With N = C_x⁻¹ (I − D_xy C),
an observer of the plant satisfies A_z N + B_y C = N A (checked), and the error
ε = z − N x obeys ([ChenPatton1999] §3.2, the residual generator in error
coordinates)::

    ε' = A_z ε + (B_y D_w − N E_w) w + G_v v,   r = −C C_x ε + (I − C D_xy) D_w w

with w = [f; d] entering the plant through E_w = [E_f E_d], D_w = [D_f 0].
The plant's own poles (the wheelchair's pole at 0) drop out.  A linear kind's
residual is r.  A sliding-mode kind, under ideal sliding S e_y = 0 with
e_y = C_e ε − D_w w, has the equivalent injection v = Γ ν_eq given by the
descriptor system ([Utkin1992]; [Edwards1998] §6.2; linear in w)::

    [[sI − A_z, −G_v Γ], [S C_e, 0]] [ε; ν] = [B_w; S D_w] w

and the fault estimate f̂ = W v.  For each input channel the DC gain (s = 0,
z = 1) and the peak gain over a logarithmic frequency grid of the signal's
norm are computed; a channel counts as seen when its peak gain exceeds
``SEEN`` times the gain it would have without cancellation (the product of
the norms of the maps it passes through), so that an exact decoupling, which
leaves rounding of 1e-12 or less, is told from a weak response.  The
scenario's low-pass ``filter`` is not included (it changes no DC gain).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from symfdi.errors import SpecError
from symfdi.observers.form import ObserverForm, observer_form

__all__ = ["Signature", "signature", "design_signature", "SEEN"]

#: A channel is seen when its peak gain exceeds SEEN × its gain without cancellation.
SEEN = 1e-7
#: Points of the frequency grid.
POINTS = 160

SIGNALS = ("output", "injection", "fault", "unexplained_injection")


@dataclass(frozen=True)
class Signature:
    """Gains from each channel to one observer signal; ``seen`` its 0/1 pattern."""

    signal: str
    channels: tuple[str, ...]
    dc: tuple[float, ...]
    peak: tuple[float, ...]
    bound: tuple[float, ...]
    note: str = ""

    @property
    def seen(self) -> tuple[bool, ...]:
        return tuple(bool(p > SEEN * b) for p, b in zip(self.peak, self.bound))

    def as_dict(self, faults) -> dict:
        top = max([p for c, p in zip(self.channels, self.peak) if c in faults] or [0.0])
        return {"signal": self.signal, "note": self.note, "channels": {
            c: {"seen": s, "dc_gain": d, "peak_gain": p,
                "relative_peak": (p / top if top > 0 else 0.0) if c in faults else None}
            for c, s, d, p in zip(self.channels, self.seen, self.dc, self.peak)}}


def _points(form: ObserverForm, ts: float | None) -> np.ndarray:
    """λ on the imaginary axis (or the unit circle), the DC point first."""
    if form.time == "discrete":
        theta = np.concatenate([[0.0], np.logspace(-4, 0, POINTS) * np.pi])
        return np.exp(1j * theta)
    eig = np.abs(np.linalg.eigvals(form.A_z)) if form.n_z else np.ones(1)
    eig = eig[eig > 0]
    lo = float(eig.min()) if eig.size else 1.0
    hi = float(eig.max()) if eig.size else 1.0
    return np.concatenate([[0.0], 1j * np.logspace(np.log10(lo) - 3, np.log10(hi) + 3, POINTS)])


def _maps(form: ObserverForm, A, C, E_w, D_w):
    """(N, B_w, C_r, D_r) of the error system; refuses a form that is not an observer of A, C."""
    N = np.linalg.solve(form.C_x, np.eye(form.n) - form.D_xy @ C)
    res = form.A_z @ N + form.B_y @ C - N @ A
    scale = (np.linalg.norm(form.A_z) * np.linalg.norm(N) + np.linalg.norm(form.B_y)
             * np.linalg.norm(C) + np.linalg.norm(N) * np.linalg.norm(A))
    if np.linalg.norm(res) > 1e-8 * max(scale, 1e-300):
        raise SpecError(f"the {form.kind} form is not an observer of the plant "
                        f"(‖A_z N + B_y C − N A‖ = {np.linalg.norm(res):.3g}); no signature")
    B_w = form.B_y @ D_w - N @ E_w
    Pi = form.residual_map        # S_yᵀ S_y: an observer on an output subset
    return N, B_w, -Pi @ C @ form.C_x, Pi @ (np.eye(C.shape[0]) - C @ form.D_xy) @ D_w


def _gains(points, solve, cols):
    dc, peak, bound = np.zeros(cols), np.zeros(cols), np.zeros(cols)
    for k, lam in enumerate(points):
        G, B = solve(lam)
        g = np.linalg.norm(G, axis=0)
        if k == 0:
            dc = g
        peak = np.maximum(peak, g)
        bound = np.maximum(bound, B)
    return dc, peak, bound


def signature(form: ObserverForm, A, C, E_w, D_w, names, signal: str = "output") -> Signature:
    """Gains from the channels ``names`` (columns of E_w, D_w) to ``signal`` of ``form``."""
    A, C = np.asarray(A, float), np.asarray(C, float)
    N, B_w, C_r, D_r = _maps(form, A, C, E_w, D_w)
    pts = _points(form, form.sample_time)
    nz, q = form.n_z, B_w.shape[1]
    cn = np.linalg.norm(np.vstack([B_w, D_r]), axis=0)
    if form.injection is None or signal == "output":
        if form.injection is not None:
            return Signature(signal, tuple(names), (0.0,) * q, (0.0,) * q, (1.0,) * q,
                             "ideal sliding holds the residual at 0: evaluate a sliding-mode "
                             "observer on signal = \"injection\" or \"fault\"")
        if signal != "output":
            raise SpecError(f"a linear {form.kind} observer has no {signal} signal")

        def solve(lam):
            X = np.linalg.solve(lam * np.eye(nz) - form.A_z, B_w)
            nx = np.linalg.norm(np.linalg.inv(lam * np.eye(nz) - form.A_z), 2)
            return C_r @ X + D_r, (np.linalg.norm(C_r, 2) * nx + 1.0) * cn
        return Signature(signal, tuple(names), *map(tuple, _gains(pts, solve, q)))
    inj = form.injection
    G, S, Gam = inj.G_v @ inj.Gamma, inj.S, inj.Gamma
    k = Gam.shape[1]
    out = Gam
    if signal in ("fault", "unexplained_injection"):
        if inj.W is None:
            raise SpecError(f"the {form.kind} design has no W: no {signal} signal")
        out = inj.W @ Gam if signal == "fault" else \
            (np.eye(inj.W.shape[1]) - np.linalg.pinv(inj.W) @ inj.W) @ Gam
    rhs = np.vstack([B_w, S @ D_w])
    rn = np.linalg.norm(rhs, axis=0)

    def solve(lam):
        M = np.block([[lam * np.eye(nz) - form.A_z, -G], [S @ inj.C_e, np.zeros((S.shape[0], k))]])
        X = np.linalg.solve(M, rhs)
        return out @ X[nz:], np.linalg.norm(out, 2) * np.linalg.norm(np.linalg.inv(M), 2) * rn
    try:
        gains = _gains(pts, solve, q)
    except np.linalg.LinAlgError:
        return Signature(signal, tuple(names), (np.inf,) * q, (np.inf,) * q, (1.0,) * q,
                         "the sliding dynamics are singular on the frequency grid")
    return Signature(signal, tuple(names), *map(tuple, gains),
                     note="equivalent injection under ideal sliding")


def design_signature(design, signal: str = "output", *, C=None, E_w=None, D_w=None,
                     names=None) -> Signature:
    """:func:`signature` of a :class:`~symfdi.observers.base.Design` for the faults and
    unknown inputs of its plant (or the given channels: a bank observer designed on
    a modified plant is judged against the faults of the original one)."""
    pl = design.plant
    if E_w is None:
        E_w = np.hstack([pl.E_f, pl.E_d])
        D_w = np.hstack([pl.D_f, np.zeros((pl.p, pl.E_d.shape[1]))])
        names = tuple(pl.faults) + tuple(pl.unknown_inputs)
    return signature(observer_form(design), pl.A, pl.C if C is None else C, E_w, D_w, names,
                     signal)
