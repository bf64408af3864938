"""Kalman observer: steady-state gains and the time-varying filter
(thesis §4.3.2, Eqs 4.22–4.31).

Notation (CONTRACT §4; the thesis writes F for A and H for C):

    x' = A x + B u + G w,   y = C x + D u + v     (x[k+1] = ... when sampled)

with process noise ``w`` of covariance ``Q`` (g × g), measurement noise ``v``
of covariance ``R`` (p × p) and the noise input ``G`` (n × g, default I).

Steady state
------------
continuous
    P solves the CARE ``A P + P Aᵀ − P Cᵀ R⁻¹ C P + G Q Gᵀ = 0`` (the control
    Riccati equation of the dual pair, ``scipy.linalg.solve_continuous_are(Aᵀ,
    Cᵀ, G Q Gᵀ, R)``), ``L = P Cᵀ R⁻¹``; the observer is that of the Luenberger
    kind, ``x̂' = A x̂ + B u + L (y − C x̂ − D u)``.
discrete
    P is the a-priori (predicted) covariance, solving the DARE
    ``P = A P Aᵀ − A P Cᵀ (C P Cᵀ + R)⁻¹ C P Aᵀ + G Q Gᵀ``
    (``solve_discrete_are(Aᵀ, Cᵀ, G Q Gᵀ, R)``); ``K = P Cᵀ (C P Cᵀ + R)⁻¹``
    is the measurement-update gain (Eq 4.29 at steady state) and ``L = A K``
    the one-step predictor gain: ``x̂[k+1|k] = A x̂[k|k−1] + B u + L (y − C
    x̂[k|k−1] − D u)``.

Conditions: R > 0, Q ≥ 0, (A, C) detectable and (A, G Q^½) without
uncontrollable modes on the imaginary axis (unit circle): then the Riccati
equation has a unique stabilizing solution P ≥ 0 (Kučera 1972; Anderson &
Moore 1979 §4.4).

Options: ``Q`` (default I), ``R`` (default I), ``G`` (default I, n × n).  A
number is a multiple of I, a flat list a diagonal.

The time-varying recursion (Eqs 4.25–4.31) is :class:`KalmanFilter`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
import scipy.linalg as sla

from symfdi._numerics import EPS, freeze, real_schur
from symfdi.analysis.conditions import Condition, require
from symfdi.analysis.observability import (detectable, fmt_list, is_stable,
                                           no_uncontrollable_boundary_modes, positive_definite,
                                           positive_semidefinite)
from symfdi.errors import SolverError, SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers import _options
from symfdi.observers._gain import check_time
from symfdi.observers.base import Design, make_design

__all__ = ["KEYS", "conditions", "design", "KalmanFilter"]

KIND = "kalman"
KEYS = frozenset({"Q", "R", "G"})


# ---------------------------------------------------------------------------
# options
def _symmetric(M: np.ndarray, key: str) -> np.ndarray:
    scale = max(1.0, float(np.max(np.abs(M)))) if M.size else 1.0
    asym = float(np.max(np.abs(M - M.T))) if M.size else 0.0
    if asym > 1e3 * EPS * scale:
        raise SpecError(f"must be symmetric (a covariance); max |{key} - {key}ᵀ| = {asym:.3g}",
                        key=key)
    return (M + M.T) / 2


def _parse(plant: LinearModel, options: Mapping[str, Any]):
    _options.check_keys(options, KEYS, KIND)
    discrete = check_time(plant, options)
    n, p = plant.n, plant.p
    if "G" in options:
        raw = options["G"]
        try:
            shape = np.shape(np.array(raw, dtype=float))
        except (TypeError, ValueError, OverflowError):
            shape = ()
        g = shape[1] if len(shape) == 2 else n   # a number or a flat list: n x n
        G = _options.parse_matrix(raw, "G", (n, g))
    else:
        G = np.eye(n)
    g = G.shape[1]
    Q = _symmetric(_options.parse_matrix(options.get("Q", 1.0), "Q", (g, g)), "Q")
    R = _symmetric(_options.parse_matrix(options.get("R", 1.0), "R", (p, p)), "R")
    return discrete, Q, R, G, "G" in options


def _sqrt_psd(Q: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(Q)
    return V @ np.diag(np.sqrt(np.clip(w, 0.0, None))) @ V.T


def _conditions(plant: LinearModel, discrete: bool, Q, R, G) -> tuple[Condition, ...]:
    return (
        positive_definite(R, "R"),
        positive_semidefinite(Q, "Q"),
        detectable(plant.A, plant.C, discrete),
        no_uncontrollable_boundary_modes(plant.A, G @ _sqrt_psd(Q), discrete,
                                         names=("A", "G Q^½")),
    )


def conditions(plant: LinearModel, options: Mapping[str, Any]) -> tuple[Condition, ...]:
    """``R > 0``, ``Q ≥ 0``, ``(A, C) detectable``, ``(A, G Q^½) has no
    uncontrollable mode on the imaginary axis`` (``on the unit circle`` when
    discrete).  Never raises for a failing condition; bad option values
    (shapes, asymmetric covariances) raise SpecError."""
    discrete, Q, R, G, _ = _parse(plant, options)
    return _conditions(plant, discrete, Q, R, G)


# ---------------------------------------------------------------------------
# steady-state design
def _riccati_numbers(A, C, W, R, P, L, discrete):
    """Relative residual and a first-order condition estimate of the ARE,
    and the observer poles eig(A − L C).

    residual: ``‖Res(P)‖_F / Σ ‖term‖_F`` over the terms of the equation.
    condition: ``‖Ω⁻¹‖ · Σ ‖data term‖_F / ‖P‖_F`` with Ω the Lyapunov (Stein)
    operator of the closed loop ``A_c = A − L C``; ``‖Ω⁻¹‖₂`` on symmetric
    arguments is ``‖X‖₂`` for ``Ω(X) = I`` (the operator is positive), so the
    estimate costs one Lyapunov solve (after Byers 1985 / Kenney & Hewer
    1990: perturbations of size δ in the data move P by about κ δ relative).
    """
    Ac = A - L @ C
    n = A.shape[0]
    if discrete:
        S = C @ P @ C.T + R
        APC = A @ P @ C.T
        terms = [A @ P @ A.T, P, APC @ np.linalg.solve(S, APC.T), W]
        res = terms[0] - terms[1] - terms[2] + terms[3]
        X = sla.solve_discrete_lyapunov(Ac, np.eye(n))
        poles = np.linalg.eigvals(Ac)
    else:
        PC = P @ C.T
        terms = [A @ P, P @ A.T, PC @ np.linalg.solve(R, PC.T), W]
        res = terms[0] + terms[1] - terms[2] + terms[3]
        # one real Schur form A_c = U T Uᵀ gives the observer poles and the
        # Lyapunov solve (Bartels–Stewart: T Y + Y Tᵀ = −I, X = U Y Uᵀ)
        T, U, poles = real_schur(Ac)
        Y, scale, info = sla.lapack.dtrsyl(T, T, -np.eye(n), trana="N", tranb="T", isgn=1)
        X = U @ (Y / scale) @ U.T if info >= 0 and scale > 0 else \
            sla.solve_continuous_lyapunov(Ac, -np.eye(n))
    tot = sum(np.linalg.norm(t) for t in terms)
    rel = float(np.linalg.norm(res) / tot) if tot > 0 else 0.0
    nP = float(np.linalg.norm(P))
    data = [np.linalg.norm(W), np.linalg.norm(terms[0]) + np.linalg.norm(terms[1]),
            np.linalg.norm(terms[2])]
    cond = float(np.linalg.norm(X, 2) * sum(data) / nP) if nP > 0 else None
    return rel, cond, poles


def design(plant: LinearModel, name: str, options: Mapping[str, Any]) -> Design:
    """Steady-state Kalman gain (CONTRACT §4: ``L, P, Q, R``, ``G`` when given,
    discrete also ``K``).

    Raises
    ------
    SpecError
        bad option values.
    ConditionError
        a condition of :func:`conditions` fails.
    SolverError
        scipy's Riccati solver fails or returns a non-stabilizing solution.
    """
    discrete, Q, R, G, g_given = _parse(plant, options)
    conds = require(name, _conditions(plant, discrete, Q, R, G))
    A, C = plant.A, plant.C
    W = G @ Q @ G.T
    W = (W + W.T) / 2
    solver = "scipy.linalg.solve_discrete_are" if discrete else \
        "scipy.linalg.solve_continuous_are"
    try:
        if discrete:
            P = sla.solve_discrete_are(A.T, C.T, W, R)
        else:
            P = sla.solve_continuous_are(A.T, C.T, W, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(name, [Condition("stabilizing Riccati solution", False,
                                           f"{solver} failed: {exc}")], conds) from None
    P = (P + P.T) / 2
    matrices: dict[str, np.ndarray] = {}
    if discrete:
        S = C @ P @ C.T + R
        K = np.linalg.solve(S, C @ P).T          # P Cᵀ S⁻¹ (S symmetric)
        L = A @ K
    else:
        K = None
        L = np.linalg.solve(R, C @ P).T          # P Cᵀ R⁻¹
    rel, cond, poles = _riccati_numbers(A, C, W, R, P, L, discrete)
    w_P = np.linalg.eigvalsh(P) if P.size else np.zeros(0)
    stable = bool(np.all(is_stable(poles, discrete)))
    psd = bool(w_P.size == 0 or w_P[0] >= -1e3 * EPS * max(1.0, abs(w_P[-1])))
    if not (stable and psd and rel < 1e-6):
        raise SolverError(name, [Condition(
            "stabilizing Riccati solution", False,
            f"{solver} returned P with relative residual {rel:.3g}, smallest eigenvalue "
            f"{w_P[0] if w_P.size else 0:.3g}, observer poles {fmt_list(poles, 4)}")], conds)
    matrices["L"] = L
    matrices["P"] = P
    matrices["Q"] = Q
    matrices["R"] = R
    if g_given:
        matrices["G"] = G
    if K is not None:
        matrices["K"] = K
    report = {
        "riccati_residual": rel,
        "riccati_condition": cond,
        "solver": solver,
        "P_eigenvalues": w_P,
    }
    return make_design(name, KIND, plant, matrices, observer_poles=poles, conditions=conds,
                       report=report)


# ---------------------------------------------------------------------------
# time-varying filter
def _frozen(a) -> np.ndarray:
    return freeze(np.asarray(a, dtype=float))


@dataclass(frozen=True, eq=False)
class KalmanFilter:
    """The discrete Kalman filter recursion (thesis Eqs 4.25–4.31) as an
    immutable value: :meth:`predict`, :meth:`correct` and :meth:`step` return
    a new filter and leave this one unchanged.

    ``x`` and ``P`` are the current estimate and its error covariance;
    ``stage`` says whether they are a-priori (``"prior"``: x̂[k|k−1],
    P[k|k−1], after :meth:`predict`) or a-posteriori (``"posterior"``:
    x̂[k|k], P[k|k], after :meth:`correct`).  After a correction,
    ``innovation`` (ỹ, Eq 4.27), ``S`` (Eq 4.28) and ``K`` (Eq 4.29) hold
    the last measurement update (they are residuals for fault detection).

    Build one with :meth:`from_design` (a discrete ``kalman`` design) or
    :meth:`from_matrices`.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    W: np.ndarray          # G Q Gᵀ
    R: np.ndarray
    x: np.ndarray
    P: np.ndarray
    stage: str = "prior"
    k: int = 0
    innovation: np.ndarray | None = None
    S: np.ndarray | None = None
    K: np.ndarray | None = None

    # -- construction -----------------------------------------------------
    @classmethod
    def from_matrices(cls, A, B, C, D=None, *, Q, R, G=None, x0=None, P0=None) -> "KalmanFilter":
        """A filter for ``x[k+1] = A x + B u + G w``, ``y = C x + D u + v``,
        starting from the a-priori estimate ``x0`` (default 0) with covariance
        ``P0`` (default I)."""
        A = np.atleast_2d(np.asarray(A, dtype=float))
        n = A.shape[0]
        B = np.asarray(B, dtype=float).reshape(n, -1)
        C = np.asarray(C, dtype=float).reshape(-1, n)
        p, m = C.shape[0], B.shape[1]
        D = np.zeros((p, m)) if D is None else np.asarray(D, dtype=float).reshape(p, m)
        G = np.eye(n) if G is None else np.asarray(G, dtype=float).reshape(n, -1)
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        R = np.atleast_2d(np.asarray(R, dtype=float))
        if Q.shape != (G.shape[1],) * 2:
            raise SpecError(f"must have shape {(G.shape[1],) * 2}, got {Q.shape}", key="Q")
        if R.shape != (p, p):
            raise SpecError(f"must have shape {(p, p)}, got {R.shape}", key="R")
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
        P0 = np.eye(n) if P0 is None else np.asarray(P0, dtype=float).reshape(n, n)
        return cls(_frozen(A), _frozen(B), _frozen(C), _frozen(D), _frozen(G @ Q @ G.T),
                   _frozen(R), _frozen(x0), _frozen(P0))

    @classmethod
    def from_design(cls, design_: Design, *, x0=None, P0=None) -> "KalmanFilter":
        """A filter for the plant and noise model of a discrete ``kalman``
        design, starting from ``x0`` (default 0) with ``P0`` (default: the
        design's steady-state a-priori P, so the gain starts at K)."""
        if design_.kind != KIND or not design_.plant.is_discrete:
            raise SpecError("KalmanFilter needs a discrete 'kalman' design, got "
                            f"kind {design_.kind!r}, time {design_.time!r}", key="time")
        pl, M = design_.plant, design_.matrices
        G = M.get("G", np.eye(pl.n))
        return cls.from_matrices(pl.A, pl.B, pl.C, pl.D, Q=M["Q"], R=M["R"], G=G, x0=x0,
                                 P0=M["P"] if P0 is None else P0)

    # -- recursion ----------------------------------------------------------
    def _u(self, u) -> np.ndarray:
        m = self.B.shape[1]
        return np.zeros(m) if u is None else np.asarray(u, dtype=float).reshape(m)

    def predict(self, u=None) -> "KalmanFilter":
        """Time update: x̂⁻ = A x̂ + B u (Eq 4.25), P⁻ = A P Aᵀ + G Q Gᵀ (Eq 4.26)."""
        u = self._u(u)
        x = self.A @ self.x + self.B @ u
        P = self.A @ self.P @ self.A.T + self.W
        return dataclasses.replace(self, x=_frozen(x), P=_frozen((P + P.T) / 2),
                                   stage="prior", k=self.k + 1)

    def correct(self, y, u=None) -> "KalmanFilter":
        """Measurement update with y (and u when D ≠ 0):

        ỹ = y − C x̂⁻ − D u (Eq 4.27), S = C P⁻ Cᵀ + R (Eq 4.28),
        K = P⁻ Cᵀ S⁻¹ (Eq 4.29), x̂ = x̂⁻ + K ỹ (Eq 4.30), and
        P = (I − K C) P⁻ (Eq 4.31), evaluated in the Joseph form
        (I − K C) P⁻ (I − K C)ᵀ + K R Kᵀ, which stays symmetric ≥ 0.
        """
        y = np.asarray(y, dtype=float).reshape(self.C.shape[0])
        nu = y - self.C @ self.x - self.D @ self._u(u)
        S = self.C @ self.P @ self.C.T + self.R
        S = (S + S.T) / 2
        K = np.linalg.solve(S, self.C @ self.P).T
        x = self.x + K @ nu
        IKC = np.eye(self.A.shape[0]) - K @ self.C
        P = IKC @ self.P @ IKC.T + K @ self.R @ K.T
        return dataclasses.replace(self, x=_frozen(x), P=_frozen((P + P.T) / 2),
                                   stage="posterior", innovation=_frozen(nu), S=_frozen(S),
                                   K=_frozen(K))

    def step(self, u, y) -> "KalmanFilter":
        """One sample: correct with y[k] (and u[k]), then predict with u[k];
        the result holds x̂[k+1|k], P[k+1|k] and the innovation of sample k."""
        return self.correct(y, u).predict(u)
