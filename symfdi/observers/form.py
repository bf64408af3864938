"""The observer equations of every kind, in one place (the core of every runnable form).

Every form of a design that *runs* the observer (the simulation, the generated
C code, the python-control system, the MATLAB/Octave example) evaluates the
matrices of :class:`ObserverForm` built here, so that they agree by
construction: :mod:`symfdi.simulation.forms` extends the form with the
residual map, :mod:`symfdi.export.equations` evaluates it with numpy or CasADi.
Each kind's builder is its :meth:`ObserverKind.form
<symfdi.observers.registry.ObserverKind.form>` (:mod:`symfdi.observers.registry`).
Names follow the literature and docs/design-file.md: A, B, C, D (plant), L, P, F, T,
K, H (linear observers), G, G_l, G_n, P_0, M, W (sliding-mode observers),
rho, delta (switching gain and boundary layer).

The common form
---------------
Each kind is written with an observer state ``z`` (``n_z`` entries), the
known input ``u`` (m) and the measurement ``y`` (p)::

    z⁺ = A_z z + B_u u + B_y y + G_v v          (z⁺ = dz/dt, or z[k+1] when discrete)
    x̂  = C_x z + D_xu u + D_xy y
    v  = Γ φ_δ(S e_y),   e_y = C_e z + D_e u − y    (= ŷ − y: the output error)
    f̂  = W v                                        (fault estimate, where W exists)

``v`` is the injection signal as docs/design-file.md names it for each kind (Utkin's
ν); ``W`` of a design multiplies it.  Linear kinds have no injection.  The
switching function is one of

* ``"unit"``: φ_δ(s) = s / (‖s‖₂ + δ) — the unit-vector injection of
  [Walcott1988], [Edwards1994], [Tan2002];
* ``"sign"``: φ_δ(s)ᵢ = sᵢ / (|sᵢ| + δ) — Utkin's component-wise signum.

With δ = 0 these are the discontinuous laws s/‖s‖ and sgn(s), taken as 0 at
s = 0; δ > 0 is the boundary-layer (smoothed) version every implementation on
a computer uses.  δ is ``design.scalars["delta"]`` (0 when absent).

Throughout, ``ȳ = y − D u = C x`` is the measurement without the plant's
feedthrough; with D = 0 (the usual case) every formula below is literally the
one of docs/design-file.md.

The equations per kind
----------------------
``luenberger`` ([Thesis] Eqs 4.20–4.21), ``kalman`` continuous (Kalman–Bucy)::

    x̂' = A x̂ + B u + L (y − C x̂ − D u)                         z = x̂

``kalman`` discrete — the one-step *predictor* x̂[k+1|k], with L = A K and K
the measurement-update gain (docs/design-file.md)::

    x̂[k+1|k] = A x̂[k|k−1] + B u[k] + L (y[k] − C x̂[k|k−1] − D u[k])
    (the filtered estimate is x̂[k|k] = x̂[k|k−1] + K (y[k] − C x̂[k|k−1] − D u[k]))

``kalman`` discrete with ``steady = false`` — the *recursive* filter of
[Thesis] Eqs 4.25–4.31 ([Anderson1979] ch. 3; [Simon2006] ch. 5), whose gain
K_k follows the covariance P_k (:class:`KalmanRecursion`, the form's
``recursion``; A_z, B_u, B_y are those of the steady-state predictor, kept for
comparison).  Per sample k, from x̂[k|k−1], P[k|k−1]::

    ỹ_k = y[k] − C x̂[k|k−1] − D u[k]                   innovation (4.27), the residual
    S_k = C P[k|k−1] Cᵀ + R                             (4.28)
    K_k = P[k|k−1] Cᵀ S_k⁻¹                             (4.29)
    x̂[k|k] = x̂[k|k−1] + K_k ỹ_k                        (4.30)
    P[k|k] = (I − K_k C) P[k|k−1] (I − K_k C)ᵀ + K_k R K_kᵀ   (4.31, Joseph form)
    x̂[k+1|k] = A x̂[k|k] + B u[k]                       (4.25)
    P[k+1|k] = A P[k|k] Aᵀ + G Q Gᵀ                     (4.26)

so that x̂[k+1|k] = A x̂[k|k−1] + B u + L_k ỹ_k with L_k = A K_k → L of the
steady-state design.  Its observer state is z = [x̂[k|k−1]; vec P[k|k−1]]
(n + n² entries, P row by row), started at [x̂0; vec P0].

``luenberger`` discrete and ``uio`` discrete are the same difference
equations with z[k+1] in place of z'.

``uio`` ([ChenPatton1999], ch. 3)::

    z' = F z + T B u + K ȳ,   x̂ = z + H ȳ

``smo-utkin`` ([Thesis] Eqs 4.54–4.55; [Utkin1992]; [Edwards1998]
§6.2).  ``T`` is the change of coordinates T x = [x₁; y] (C T⁻¹ = [0 I_p]),
``Ã = T A T⁻¹`` and ``B̃ = T B`` are partitioned conformably (x₁ has n − p
entries), ``L`` is (n − p) × p and ``M`` the switching gain (1 × 1, or p × p;
also accepted from ``scalars["M"]``).  The observer state is z = [x̂₁; ŷ]::

    x̂₁' = Ã₁₁ x̂₁ + Ã₁₂ ŷ + B̃₁ u + L ν
    ŷ'  = Ã₂₁ x̂₁ + Ã₂₂ ŷ + B̃₂ u − ν,     ν = M sgn_δ(ŷ − ȳ)
    x̂   = T⁻¹ z,   f̂ = W ν

i.e. z' = Ã z + B̃ u + [L; −I_p] ν with e_y = C T⁻¹ z − ȳ (which is ŷ − ȳ
when C T⁻¹ = [0 I_p]); the injection output v is ν (p entries).  On the
sliding surface e_y = 0, ν_eq = Ã₂₁ e₁ and the state error obeys
e₁' = (Ã₁₁ + L Ã₂₁) e₁ ([Thesis] Eqs 4.56–4.57).  A design with the linear
output-error gain ``G_l`` (n × p; option ``linear_poles``/``linear_speedup``,
[Thesis] Eq 4.6 reconstructed) adds −T G_l e_y::

    z' = (Ã − T G_l C T⁻¹) z + (B̃ − T G_l D) u + T G_l y + [L; −I_p] ν

``smo-walcott-zak`` ([Walcott1988]; [Thesis] Eqs 4.58–4.61)::

    x̂' = A x̂ + B u − G e_y + v,   v = −rho P⁻¹ Cᵀ Fᵀ F e_y / (‖F e_y‖ + δ)
    e_y = C x̂ − ȳ,   f̂ = W v

v has n entries (it is E ν with ν = −rho F e_y/(‖F e_y‖ + δ), since
P⁻¹ Cᵀ Fᵀ = E), so W is q × n.

``smo-edwards-spurgeon``, ``smo-tan-edwards`` ([Edwards1994];
[Edwards2000]; [Tan2002]; wheelchair paper)::

    x̂' = A x̂ + B u − G_l e_y + G_n v,   v = −rho P_0 e_y / (‖P_0 e_y‖ + δ)
    e_y = C x̂ − ȳ,   f̂ = W v          (v: p entries, the papers' ν)

``T`` and ``A_0 = A − G_l C`` are exported for analysis; the equations do not
need them.

Sliding-mode observers are continuous-time designs (docs/spec.md); a discrete
SMO is refused.


Using it
--------
>>> form = observer_form(design)            # the matrices below   # doctest: +SKIP
>>> form.A_z, form.injection                                       # doctest: +SKIP

A kind added with :func:`symfdi.register_kind` builds its own
:class:`ObserverForm` (linear kinds: ``injection = None``).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np

from symfdi.errors import SpecError
from symfdi.observers.base import Design

__all__ = [
    "Injection",
    "ObserverForm",
    "switching_law",
    "observer_form",
    "luenberger_form",
    "kalman_form",
    "KalmanRecursion",
    "array_ops",
    "is_recursive",
    "uio_form",
    "utkin_form",
    "walcott_zak_form",
    "edwards_spurgeon_form",
    "fdo_hinf_form",
]


@dataclass(frozen=True, eq=False)
class Injection:
    """The switched term v = Γ φ_δ(S e_y), e_y = C_e z + D_e u − y, added as G_v v.

    ``law`` is ``"unit"`` or ``"sign"`` (see the module docstring); ``W`` maps
    v to the fault estimate f̂ (None when the design has no W).
    """

    C_e: np.ndarray
    D_e: np.ndarray
    S: np.ndarray
    Gamma: np.ndarray
    G_v: np.ndarray
    law: str
    delta: float
    W: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Number of entries of v."""
        return self.Gamma.shape[0]

    @functools.cached_property
    def lipschitz(self) -> float:
        """The gain of e_y ↦ C_e G_v v inside the boundary layer,
        ‖C_e G_v Γ‖₂ ‖S‖₂ / δ (``inf`` for δ = 0): a step h with h · lipschitz ≤ 1/2
        resolves the layer (the simulation chooses its internal step from it)."""
        if not self.delta > 0:
            return np.inf
        return float(np.linalg.norm(self.C_e @ self.G_v @ self.Gamma, 2)
                     * np.linalg.norm(self.S, 2)) / self.delta

    def __call__(self, e_y, xp=np, mm=None):
        """v = Γ φ_δ(S e_y) for the rows of ``e_y`` (one vector or a batch), in the
        array namespace ``xp``; ``mm(a, M)`` is the product a Mᵀ (default ``a @ M.T``)."""
        mm = mm or (lambda a, M: a @ M.T)
        return mm(switching_law(self.law, mm(e_y, self.S), self.delta, xp), self.Gamma)


@dataclass(frozen=True, eq=False)
class ObserverForm:
    """The matrices of the common form (module docstring) of one design.

    ``time`` is ``"continuous"`` (the equations give dz/dt) or ``"discrete"``
    (they give z[k+1]); ``state`` says what z is, in words.
    """

    kind: str
    time: str
    sample_time: float | None
    A_z: np.ndarray
    B_u: np.ndarray
    B_y: np.ndarray
    C_x: np.ndarray
    D_xu: np.ndarray
    D_xy: np.ndarray
    injection: Injection | None
    state: str
    #: the time-varying recursion of a recursive Kalman filter (None: time-invariant)
    recursion: "KalmanRecursion | None" = dataclasses.field(default=None, kw_only=True)
    #: an observer on an output subset (its design's matrix S_y, the rows of the identity
    #: that select the outputs it uses): its residual is S_yᵀ S_y (y − ŷ), zero in the
    #: other outputs (:mod:`symfdi.observers._subsets`); None: every output
    S_y: "np.ndarray | None" = dataclasses.field(default=None, kw_only=True)
    #: the residual weight of a fault-detection observer (``fdo-hinf``'s V, p × p):
    #: r = V (y − ŷ); None: no weight
    V: "np.ndarray | None" = dataclasses.field(default=None, kw_only=True)

    @property
    def residual_map(self) -> np.ndarray:
        """The p × p map applied to y − ŷ to give the residual: S_yᵀ S_y, or I, times V
        on the left for a weighted residual."""
        Pi = np.eye(self.p) if self.S_y is None else self.S_y.T @ self.S_y
        return Pi if self.V is None else self.V @ Pi

    @property
    def n_z(self) -> int:
        """Entries of the estimate part of z (the recursive filter's z adds vec P:
        :attr:`KalmanRecursion.size`)."""
        return self.A_z.shape[0]

    @property
    def time_varying(self) -> bool:
        """Whether the gain changes every sample (the recursive Kalman filter)."""
        return self.recursion is not None

    @property
    def n(self) -> int:
        return self.C_x.shape[0]

    @property
    def m(self) -> int:
        return self.B_u.shape[1]

    @property
    def p(self) -> int:
        return self.B_y.shape[1]

    @property
    def n_v(self) -> int:
        """Number of entries of the injection v (0 for a linear kind)."""
        return 0 if self.injection is None else self.injection.size

    @property
    def is_linear(self) -> bool:
        return self.injection is None


# --------------------------------------------------------------------------
# input checks (one place): the matrices and scalars a kind needs
# --------------------------------------------------------------------------

def _need(design: Design, name: str, shape: tuple[int | None, int | None], what: str):
    M = design.matrices.get(name)
    if M is None:
        raise SpecError(f"design {design.name!r} of kind {design.kind!r} has no matrix {name} "
                        f"({what}); it is needed to run the observer", key=f"matrices.{name}")
    M = np.asarray(M, dtype=float)
    want = tuple(M.shape[i] if s is None else s for i, s in enumerate(shape))
    if M.shape != want:
        raise SpecError(f"design {design.name!r}: {name} ({what}) must have shape {want}, "
                        f"got {M.shape}", key=f"matrices.{name}")
    return M


def _scalar(design: Design, name: str, default: float | None, what: str, *,
            positive: bool = False) -> float:
    v = design.scalars.get(name, default)
    if v is None:
        raise SpecError(f"design {design.name!r} of kind {design.kind!r} has no scalar {name} "
                        f"({what}); it is needed to run the observer", key=f"scalars.{name}")
    v = float(v)
    if not np.isfinite(v) or v < 0 or (positive and v == 0):
        raise SpecError(f"design {design.name!r}: {name} ({what}) must be a finite number "
                        f"{'> 0' if positive else '>= 0'}, got {v!r}", key=f"scalars.{name}")
    return v


def _fault_map(design: Design, k: int) -> np.ndarray | None:
    if "W" not in design.matrices:
        return None
    W = np.asarray(design.matrices["W"], dtype=float)
    if W.shape[1] != k:
        raise SpecError(f"design {design.name!r}: W (fault reconstruction f̂ = W v) must have "
                        f"{k} columns, one per entry of the injection v, got shape {W.shape}",
                        key="matrices.W")
    return W


# --------------------------------------------------------------------------
# the kinds
# --------------------------------------------------------------------------

def luenberger_form(design: Design) -> ObserverForm:
    """x̂' = A x̂ + B u + L (y − C x̂ − D u) ([Thesis] Eq 4.20): any output-injection
    observer with the gain ``matrices["L"]`` (n × p)."""
    pl = design.plant
    n, p = pl.n, pl.p
    L = _need(design, "L", (n, p), "observer gain, n × p")
    return _output_injection_form(design, L)


def _output_injection_form(design: Design, G: np.ndarray,
                           inj: "Injection | None" = None) -> ObserverForm:
    """The form of x̂' = A x̂ + B u + G (y − C x̂ − D u) (+ the injection ``inj``) with
    z = x̂: the Luenberger observer and the Walcott–Żak and Edwards–Spurgeon SMOs."""
    pl = design.plant
    n, p = pl.n, pl.p
    A, B, C, D = pl.A, pl.B, pl.C, pl.D
    return ObserverForm(design.kind, design.time, design.sample_time,
                        A - G @ C, B - G @ D, G.copy(), np.eye(n), np.zeros((n, pl.m)),
                        np.zeros((n, p)), inj, "x̂, the state estimate")


class _ArrayOps:
    """The few operations :class:`KalmanRecursion` needs, for numpy or jax.numpy:
    constants as they are, ``T`` over the last two axes, ``solve`` batched."""

    def __init__(self, xp=np):
        self.xp = xp

    def c(self, M):
        return M

    def T(self, a):
        return self.xp.swapaxes(a, -1, -2)

    def solve(self, S, B):
        return self.xp.linalg.solve(S, B)


@dataclass(frozen=True, eq=False)
class KalmanRecursion:
    """The recursive discrete Kalman filter ([Thesis] Eqs 4.25–4.31;
    [Anderson1979] ch. 3; [Simon2006] ch. 5) on deviations from the operating
    point: ``x[k+1] = A x + B u + G w``, ``y = C x + D u + v``, ``W = G Q Gᵀ``.

    :meth:`correct` and :meth:`predict` are written once for every array
    backend: ``ops`` gives constants (``c``), the transpose of the last two
    axes (``T``) and ``solve``; vectors are columns (n × 1, or stacked
    ``(..., n, 1)``), covariances ``(..., n, n)``.  numpy/jax.numpy:
    :func:`array_ops`; CasADi: :mod:`symfdi.export.equations`.  P is
    symmetrized after each update ((P + Pᵀ)/2, exact in floating point), so that
    P stored row by row or column by column is the same vector.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    W: np.ndarray
    R: np.ndarray
    P0: np.ndarray

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def size(self) -> int:
        """Entries of the observer state z = [x̂[k|k−1]; vec P[k|k−1]]: n + n²."""
        return self.n + self.n * self.n

    def correct(self, x, P, u, y, ops=None):
        """Measurement update: ``(x̂[k|k], P[k|k], ỹ_k, K_k)`` from x̂[k|k−1], P[k|k−1].

        ỹ = y − C x − D u (Eq 4.27), S = C P Cᵀ + R (Eq 4.28), K = P Cᵀ S⁻¹
        (Eq 4.29, as (S⁻¹ C P)ᵀ, S and P symmetric), x + K ỹ (Eq 4.30) and
        P[k|k] = (I − K C) P (I − K C)ᵀ + K R Kᵀ (Eq 4.31 in Joseph's form,
        [Simon2006] ch. 5, which keeps P[k|k] symmetric ≥ 0 in rounding)."""
        o = ops or _NUMPY
        C, D, R = o.c(self.C), o.c(self.D), o.c(self.R)
        e = y - C @ x - D @ u
        S = C @ P @ o.T(C) + R
        S = (S + o.T(S)) / 2
        K = o.T(o.solve(S, C @ P))
        IKC = o.c(np.eye(self.n)) - K @ C
        P_post = IKC @ P @ o.T(IKC) + K @ R @ o.T(K)
        return x + K @ e, (P_post + o.T(P_post)) / 2, e, K

    def predict(self, x, P, u, ops=None):
        """Time update: x̂[k+1|k] = A x̂[k|k] + B u (Eq 4.25), P[k+1|k] = A P[k|k] Aᵀ
        + G Q Gᵀ (Eq 4.26)."""
        o = ops or _NUMPY
        A = o.c(self.A)
        P_next = A @ P @ o.T(A) + o.c(self.W)
        return A @ x + o.c(self.B) @ u, (P_next + o.T(P_next)) / 2

    def step(self, x, P, u, y, ops=None):
        """One sample: ``(x̂[k+1|k], P[k+1|k], ỹ_k, K_k)``."""
        xc, Pc, e, K = self.correct(x, P, u, y, ops)
        xn, Pn = self.predict(xc, Pc, u, ops)
        return xn, Pn, e, K


_NUMPY = _ArrayOps(np)


def array_ops(xp=np) -> _ArrayOps:
    """The operations of :class:`KalmanRecursion` in the array namespace ``xp``."""
    return _NUMPY if xp is np else _ArrayOps(xp)


def is_recursive(design: Design) -> bool:
    """Whether ``design`` is the recursive Kalman filter (``steady = false``:
    scalar ``steady`` = 0; a design without the scalar is steady)."""
    return design.kind == "kalman" and float(design.scalars.get("steady", 1.0)) != 1.0


def _recursion(design: Design) -> KalmanRecursion:
    """The :class:`KalmanRecursion` of a discrete ``kalman`` design with steady = 0."""
    pl = design.plant
    n, p = pl.n, pl.p
    steady = float(design.scalars["steady"])
    if steady != 0.0:
        raise SpecError(f"design {design.name!r}: scalar steady must be 1 (steady-state gain) "
                        f"or 0 (recursive filter), got {steady!r}", key="scalars.steady")
    if design.time != "discrete":
        raise SpecError(f"design {design.name!r}: the recursive Kalman filter (steady = 0) is "
                        "discrete, but the design is continuous", key="scalars.steady")
    P0 = _need(design, "P0", (n, n), "initial covariance P[0|−1], n × n")
    R = _need(design, "R", (p, p), "measurement-noise covariance, p × p")
    Q = _need(design, "Q", (None, None), "process-noise covariance, g × g")
    G = _need(design, "G", (n, Q.shape[0]), "noise input, n × g") if "G" in design.matrices \
        else np.eye(n)
    if Q.shape != (G.shape[1],) * 2:
        raise SpecError(f"design {design.name!r}: Q (process-noise covariance) must have shape "
                        f"{(G.shape[1],) * 2}, got {Q.shape}", key="matrices.Q")
    W = G @ Q @ G.T
    return KalmanRecursion(*(np.array(M, dtype=float) for M in (
        pl.A, pl.B, pl.C, pl.D, (W + W.T) / 2, R, P0)))


def kalman_form(design: Design) -> ObserverForm:
    """The Kalman–Bucy filter, or (discrete) the one-step predictor with L = A K:
    :func:`luenberger_form` with the state x̂[k|k−1] when discrete; with
    ``steady = 0`` also the :class:`KalmanRecursion` (``recursion``)."""
    form = luenberger_form(design)
    if not is_recursive(design) and design.time != "discrete":
        return form
    if not is_recursive(design):
        return dataclasses.replace(
            form, state="x̂[k|k−1], the one-step predicted state (Kalman predictor, L = A K)")
    return dataclasses.replace(
        form, recursion=_recursion(design),
        state="[x̂[k|k−1]; vec P[k|k−1]], the recursive Kalman filter's predicted state and "
              "covariance (gain K_k from P, Eqs 4.25–4.31)")


def fdo_hinf_form(design: Design) -> ObserverForm:
    """x̂' = A x̂ + B u + L (y − C x̂ − D u), r = V (y − C x̂ − D u): the H−/H∞
    fault-detection observer ([Wang2007]; :mod:`symfdi.observers.fdo_hinf`)."""
    p = design.plant.p
    V = _need(design, "V", (p, p), "residual weight, p × p")
    return dataclasses.replace(luenberger_form(design), V=V)


def uio_form(design: Design) -> ObserverForm:
    """z' = F z + T B u + K ȳ, x̂ = z + H ȳ, ȳ = y − D u ([ChenPatton1999], ch. 3)."""
    pl = design.plant
    n, p = pl.n, pl.p
    F = _need(design, "F", (n, n), "UIO dynamics, n × n")
    T = _need(design, "T", (n, n), "T = I − H C, n × n")
    K = _need(design, "K", (n, p), "K = K1 + F H, n × p")
    H = _need(design, "H", (n, p), "(H C − I) E_d = 0, n × p")
    B, D = pl.B, pl.D
    return ObserverForm(design.kind, design.time, design.sample_time,
                        F.copy(), T @ B - K @ D, K.copy(), np.eye(n), -H @ D, H.copy(), None,
                        "z, with x̂ = z + H (y − D u)")


def utkin_form(design: Design) -> ObserverForm:
    """Utkin's observer in the coordinates T x = [x₁; y] ([Thesis] Eqs 4.54–4.55)."""
    pl = design.plant
    n, p = pl.n, pl.p
    T = _need(design, "T", (n, n), "coordinates T x = [x1; y], n × n")
    L = _need(design, "L", (n - p, p), "gain of the reduced block, (n − p) × p")
    if "M" in design.matrices:
        M = np.asarray(design.matrices["M"], dtype=float)
        if M.shape == (1, 1):
            M = M[0, 0] * np.eye(p)
        elif M.shape != (p, p):
            raise SpecError(f"design {design.name!r}: M (switching gain) must be 1 × 1 or "
                            f"{p} × {p}, got shape {M.shape}", key="matrices.M")
    else:
        M = _scalar(design, "M", None, "switching gain", positive=True) * np.eye(p)
    delta = _scalar(design, "delta", 0.0, "boundary layer")
    if np.linalg.cond(T) > 1.0 / np.finfo(float).eps:
        raise SpecError(f"design {design.name!r}: T (change of coordinates) is singular "
                        f"(condition number {np.linalg.cond(T):.3g})", key="matrices.T")
    Ti = np.linalg.inv(T)
    A_t = T @ pl.A @ Ti
    B_t = T @ pl.B
    C_t = pl.C @ Ti
    B_y = np.zeros((n, p))
    if "G_l" in design.matrices:         # the linear output-error gain, −T G_l e_y
        TG = T @ _need(design, "G_l", (n, p), "linear output-error gain, n × p")
        A_t, B_t, B_y = A_t - TG @ C_t, B_t - TG @ pl.D, TG
    G_v = np.vstack([L, -np.eye(p)])
    inj = Injection(C_t, pl.D.copy(), np.eye(p), M, G_v, "sign", delta,
                    _fault_map(design, p))
    return ObserverForm(design.kind, design.time, design.sample_time,
                        A_t, B_t, B_y, Ti, np.zeros((n, pl.m)), np.zeros((n, p)),
                        inj, "z = [x̂1; ŷ] = T x̂ (Utkin coordinates)")


def walcott_zak_form(design: Design) -> ObserverForm:
    """x̂' = A x̂ + B u − G e_y + v, v = −rho P⁻¹ Cᵀ Fᵀ F e_y/(‖F e_y‖ + δ).

    [Walcott1988]; [Thesis] Eqs 4.58–4.61.
    """
    pl = design.plant
    n, p = pl.n, pl.p
    G = _need(design, "G", (n, p), "linear output-error gain, n × p")
    P = _need(design, "P", (n, n), "Lyapunov matrix, n × n")
    F = _need(design, "F", (None, p), "P E = Cᵀ Fᵀ, k × p")
    rho = _scalar(design, "rho", None, "switching gain", positive=True)
    delta = _scalar(design, "delta", 0.0, "boundary layer")
    try:
        Gamma = -rho * np.linalg.solve(P, pl.C.T @ F.T)
    except np.linalg.LinAlgError:
        raise SpecError(f"design {design.name!r}: P is singular", key="matrices.P") from None
    inj = Injection(pl.C.copy(), pl.D.copy(), F.copy(), Gamma, np.eye(n), "unit", delta,
                    _fault_map(design, n))
    return _output_injection_form(design, G, inj)


def edwards_spurgeon_form(design: Design) -> ObserverForm:
    """x̂' = A x̂ + B u − G_l e_y + G_n v, v = −rho P_0 e_y/(‖P_0 e_y‖ + δ).

    [Edwards1994]; [Tan2002] (same observer, LMI design).
    """
    pl = design.plant
    n, p = pl.n, pl.p
    G_l = _need(design, "G_l", (n, p), "linear gain, n × p")
    G_n = _need(design, "G_n", (n, p), "nonlinear gain, n × p")
    P_0 = _need(design, "P_0", (p, p), "output-error Lyapunov matrix, p × p")
    rho = _scalar(design, "rho", None, "switching gain", positive=True)
    delta = _scalar(design, "delta", 0.0, "boundary layer")
    inj = Injection(pl.C.copy(), pl.D.copy(), P_0.copy(), -rho * np.eye(p), G_n.copy(), "unit",
                    delta, _fault_map(design, p))
    return _output_injection_form(design, G_l, inj)


def observer_form(design: Design) -> ObserverForm:
    """The matrices of the common form (module docstring) of ``design``, built by
    its kind's :meth:`~symfdi.observers.registry.ObserverKind.form`.

    Raises :class:`~symfdi.errors.SpecError` for a kind not in the registry, a
    discrete design of a continuous-only kind, or a design that lacks a matrix
    or scalar its kind needs (or has one of the wrong shape).
    """
    from symfdi.observers.registry import get_kind

    kind = get_kind(design.kind)
    if kind.continuous_only and design.time != "continuous":
        raise SpecError(f"design {design.name!r}: kind {design.kind!r} is a continuous-time "
                        f"design (docs/spec.md), but the design is {design.time!r}", key="time")
    form = kind.form(design)
    if not isinstance(form, ObserverForm):
        raise TypeError(f"kind {design.kind!r}: form() returned a {type(form).__name__}, "
                        "expected an ObserverForm")
    if "S_y" in design.matrices and form.S_y is None:
        form = dataclasses.replace(form, S_y=_selection(design, form.p))
    return form


def _selection(design: Design, p: int) -> np.ndarray:
    """The design's S_y, checked: distinct rows of the p × p identity."""
    S = _need(design, "S_y", (None, p), "output selection, rows of the identity")
    rows = np.flatnonzero(S.any(axis=0))
    if S.shape[0] == 0 or not np.array_equal(S, np.eye(p)[rows]):
        raise SpecError(f"design {design.name!r}: S_y (output selection) must be distinct "
                        f"rows of the {p} × {p} identity, in order", key="matrices.S_y")
    return S.copy()


# --------------------------------------------------------------------------
# the switching law (numpy, jax.numpy)
# --------------------------------------------------------------------------

def switching_law(law: str, s, delta: float, xp=np):
    """φ_δ(s) of the module docstring in the array namespace ``xp`` (numpy or
    jax.numpy), over the last axis of ``s`` (one vector, or a batch of them):
    ``"unit"`` s/(‖s‖ + δ), ``"sign"`` sᵢ/(|sᵢ| + δ); with δ = 0 the discontinuous
    laws s/‖s‖ and sgn(s), 0 at s = 0 (never 0/0)."""
    if law == "sign":
        return s / (xp.abs(s) + delta) if delta > 0 else xp.sign(s)
    ns = xp.sqrt(xp.sum(s * s, axis=-1, keepdims=True))
    return s / (ns + delta) if delta > 0 else s / xp.where(ns > 0, ns, 1.0)


