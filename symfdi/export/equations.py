"""The observer equations of a design evaluated with numpy or CasADi (for C code).

By default the equations take u and y **as the plant gives them** (absolute, the
plant's units) and return x̂ in absolute units, the operating point and the
equilibrium residual entering as constant terms (:mod:`symfdi.export.operating`);
``coordinates="deviation"`` gives the same observer on deviations from the
operating point.

The equations themselves (the common form z⁺ = A_z z + B_u u + B_y y + G_v v,
x̂ = C_x z + D_xu u + D_xy y, v = Γ φ_δ(S e_y), and each kind's matrices) are
written once, in :mod:`symfdi.observers.form`, and built by each kind's record
of the registry (:mod:`symfdi.observers.registry`).  This module evaluates
them: with numpy (callables on 1-D arrays, the reference the C code is checked
against) and with CasADi (symbols, turned into C by :mod:`symfdi.export._c`).
It also holds the rule that turns a design name into the C identifier of its
exported symbols (:func:`c_identifier`).

Using it
--------
>>> eq = observer_rhs(design)                 # numpy               # doctest: +SKIP
>>> z_dot = eq.f(z, u, y); x_hat = eq.x_hat(z, u, y)                 # doctest: +SKIP
>>> fun = observer_rhs(design, "casadi").function()   # casadi.Function   # doctest: +SKIP

``ObserverForm`` (:func:`symfdi.observers.form.observer_form`) holds the matrices
of the common form, which python-control and the MATLAB example use directly.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from symfdi.errors import SpecError
from symfdi.observers.base import Design
from symfdi.export.operating import Offsets, check_coordinates, observer_offsets
from symfdi.observers.form import ObserverForm, observer_form, switching_law

__all__ = ["ObserverEquations", "observer_rhs", "c_identifier"]


class _Numpy:
    name = "numpy"

    @staticmethod
    def vec(x, size):
        a = np.asarray(x, dtype=float).reshape(-1)
        if a.size != size:
            raise ValueError(f"expected a vector of {size} entries, got {a.size}")
        return a

    @staticmethod
    def mv(M, x):
        return M @ x

    @staticmethod
    def const(c):
        return np.asarray(c, dtype=float)

    @staticmethod
    def unit(s, delta):
        return switching_law("unit", s, delta)

    @staticmethod
    def sign(s, delta):
        return switching_law("sign", s, delta)

    # the operations of KalmanRecursion (columns, matrices) and the layout of vec P
    c = staticmethod(np.asarray)
    T = staticmethod(np.transpose)
    solve = staticmethod(np.linalg.solve)

    @staticmethod
    def col(v):
        return np.reshape(v, (-1, 1))

    @staticmethod
    def unvec(v, n):
        return np.reshape(v, (n, n))            # row by row

    @staticmethod
    def cat(x, P):
        return np.concatenate([np.reshape(x, -1), np.reshape(P, -1)])


class _Casadi:
    name = "casadi"

    def __init__(self):
        import casadi

        self.ca = casadi

    def vec(self, x, size):
        x = self.ca.vec(x) if hasattr(x, "sparsity") else self.ca.DM(np.asarray(x, float)
                                                                    .reshape(-1, 1))
        if x.numel() != size:
            raise ValueError(f"expected a vector of {size} entries, got {x.numel()}")
        return x

    def mv(self, M, x):
        return self.ca.mtimes(self.ca.DM(np.asarray(M, dtype=float)), x)

    def const(self, c):
        return self.ca.DM(np.asarray(c, dtype=float).reshape(-1, 1))

    def unit(self, s, delta):
        ca = self.ca
        ns = ca.sqrt(ca.sumsqr(s))
        if delta > 0:
            return s / (ns + delta)
        return s / ca.if_else(ns > 0, ns, 1.0)   # s = 0 gives 0, never 0/0

    def sign(self, s, delta):
        ca = self.ca
        if delta > 0:
            return s / (ca.fabs(s) + delta)
        return ca.sign(s)

    def c(self, M):
        return self.ca.DM(np.asarray(M, dtype=float))

    @staticmethod
    def T(a):
        return a.T

    def solve(self, S, B):
        return self.ca.solve(S, B)

    @staticmethod
    def col(v):
        return v

    def unvec(self, v, n):
        return self.ca.reshape(v, n, n).T       # row by row (CasADi reshapes by columns)

    def cat(self, x, P):
        return self.ca.vertcat(x, self.ca.reshape(P.T, -1, 1))


class ObserverEquations:
    """The equations of one design as callables of (z, u, y).

    Built by :func:`observer_rhs`.  With the numpy backend the callables take
    and return 1-D float arrays; with the CasADi backend they take CasADi
    column vectors (SX/MX symbols or DM) and return CasADi expressions.

    Attributes
    ----------
    form : ObserverForm
        The matrices of the common form.
    backend : str
        ``"numpy"`` or ``"casadi"``.
    """

    def __init__(self, form: ObserverForm, ops: Any, name: str, offsets: Offsets | None = None,
                 plant_CD: tuple[np.ndarray, np.ndarray] | None = None):
        self.form = form
        self.backend = ops.name
        self.name = name
        self._ops = ops
        zeros = np.zeros
        self.offsets = offsets
        self._k_z = zeros(form.n_z) if offsets is None else offsets.k_z
        self._k_e = (zeros(0 if form.injection is None else form.p) if offsets is None
                     else offsets.k_e)
        self._k_y = zeros(form.p) if offsets is None else offsets.k_y
        self._C, self._D = plant_CD if plant_CD is not None else (None, None)

    @property
    def coordinates(self) -> str:
        """``"absolute"`` or ``"deviation"`` (:mod:`symfdi.export.operating`)."""
        return "deviation" if self.offsets is None else self.offsets.coordinates

    @property
    def z0(self) -> np.ndarray:
        """The observer state to start from: x̂(0) = x_op (0 in deviation coordinates);
        for the recursive Kalman filter followed by vec P0."""
        z0 = np.zeros(self.form.n_z) if self.offsets is None else self.offsets.z0.copy()
        rec = self.form.recursion
        return z0 if rec is None else np.concatenate([z0, rec.P0.reshape(-1)])

    # sizes and meaning ---------------------------------------------------
    @property
    def time(self) -> str:
        return self.form.time

    @property
    def is_discrete(self) -> bool:
        """True: :meth:`f` gives z[k+1]; False: it gives dz/dt."""
        return self.form.time == "discrete"

    @property
    def sizes(self) -> tuple[int, int, int]:
        """(n_z, m, p): the lengths of z, u and y (for the recursive Kalman filter z
        is [x̂[k|k−1]; vec P[k|k−1]], n + n² entries)."""
        rec = self.form.recursion
        return (self.form.n_z if rec is None else rec.size), self.form.m, self.form.p

    def _args(self, z, u, y):
        """(z, u, y) checked; z cut to its estimate part (the recursive filter's x̂)."""
        o = self._ops
        z = o.vec(z, self.sizes[0])
        return (z[:self.form.n_z], o.vec(u, self.form.m), o.vec(y, self.form.p))

    # the equations --------------------------------------------------------
    def v(self, z, u, y):
        """The injection v = Γ φ_δ(S e_y) (None for linear kinds)."""
        inj = self.form.injection
        if inj is None:
            return None
        z, u, y = self._args(z, u, y)
        return self._v(z, u, y)

    def _v(self, z, u, y):
        o, inj = self._ops, self.form.injection
        e_y = o.mv(inj.C_e, z) + o.mv(inj.D_e, u) - y + o.const(self._k_e)
        s = o.mv(inj.S, e_y)
        phi = o.unit(s, inj.delta) if inj.law == "unit" else o.sign(s, inj.delta)
        return o.mv(inj.Gamma, phi)

    def f(self, z, u, y):
        """dz/dt (continuous) or z[k+1] (discrete)."""
        if self.form.recursion is not None:
            return self._recursive_f(z, u, y)
        o, fm = self._ops, self.form
        z, u, y = self._args(z, u, y)
        out = o.mv(fm.A_z, z) + o.mv(fm.B_u, u) + o.mv(fm.B_y, y) + o.const(self._k_z)
        if fm.injection is not None:
            out = out + o.mv(fm.injection.G_v, self._v(z, u, y))
        return out

    def _recursive_f(self, z, u, y):
        """z[k+1] = [x̂[k+1|k]; vec P[k+1|k]] of the recursive Kalman filter
        (:class:`~symfdi.observers.form.KalmanRecursion`, [Thesis] Eqs 4.25–4.31),
        on deviations from the operating point inside: x̂ − x_op, u − u_op, y − y_op
        (zero offsets in deviation coordinates), the equilibrium residual added to
        x̂[k+1|k] as for the steady-state predictor (:mod:`symfdi.export.operating`)."""
        o, rec, n = self._ops, self.form.recursion, self.form.n_z
        z = o.vec(z, rec.size)
        u, y = o.vec(u, self.form.m), o.vec(y, self.form.p)
        off = self.offsets
        absolute = off is not None and off.coordinates == "absolute"
        x_op, u_op, y_op = ((off.x_op, off.u_op, off.y_op) if absolute else
                            (np.zeros(n), np.zeros(self.form.m), np.zeros(self.form.p)))
        r_op = np.zeros(n) if off is None else off.residual
        x = o.col(z[:n] - o.const(x_op))
        P = o.unvec(z[n:], n)
        xn, Pn, _, _ = rec.step(x, P, o.col(u - o.const(u_op)), o.col(y - o.const(y_op)), o)
        return o.cat(xn + o.col(o.const(x_op + r_op)), Pn)

    def x_hat(self, z, u, y):
        """The state estimate x̂ = C_x z + D_xu u + D_xy y."""
        o, fm = self._ops, self.form
        z, u, y = self._args(z, u, y)
        return o.mv(fm.C_x, z) + o.mv(fm.D_xu, u) + o.mv(fm.D_xy, y)

    def r(self, z, u, y):
        """The residual r = y − ŷ, ŷ = C x̂ + D u (+ y_op − C x_op − D u_op in
        absolute coordinates; S_yᵀ S_y (y − ŷ) for an observer on an output subset):
        the output error as ``symfdi simulate`` evaluates it."""
        if self._C is None:
            raise ValueError("r needs the plant's C and D (build with observer_rhs)")
        o = self._ops
        x_hat = self.x_hat(z, u, y)
        z, u, y = self._args(z, u, y)
        r = y - o.mv(self._C, x_hat) - o.mv(self._D, u) - o.const(self._k_y)
        plain = self.form.S_y is None and self.form.V is None
        return r if plain else o.mv(self.form.residual_map, r)

    def f_hat(self, z, u, y):
        """The fault estimate f̂ = W v (None when the design has no W)."""
        inj = self.form.injection
        if inj is None or inj.W is None:
            return None
        return self._ops.mv(inj.W, self.v(z, u, y))

    def state_from_estimate(self, x_hat, u, y):
        """The observer state z that gives the estimate ``x_hat`` (for initial values).

        Solves x̂ = C_x z + D_xu u + D_xy y for z (C_x is invertible for every
        kind); the recursive Kalman filter's z is followed by vec P0.  numpy
        backend only.
        """
        if self.backend != "numpy":
            raise ValueError("state_from_estimate needs the numpy backend")
        fm = self.form
        x_hat = np.asarray(x_hat, float).reshape(-1)
        u = np.asarray(u, float).reshape(-1)
        y = np.asarray(y, float).reshape(-1)
        z = np.linalg.solve(fm.C_x, x_hat - fm.D_xu @ u - fm.D_xy @ y)
        return z if fm.recursion is None else np.concatenate([z, fm.recursion.P0.reshape(-1)])

    # CasADi function -------------------------------------------------------
    def output_names(self) -> tuple[str, ...]:
        """Names of the outputs of :meth:`function`, in order."""
        names = ["z_next" if self.is_discrete else "z_dot", "x_hat", "r"]
        inj = self.form.injection
        if inj is not None:
            names.append("v")
            if inj.W is not None:
                names.append("f_hat")
        return tuple(names)

    def function(self, name: str | None = None):
        """A ``casadi.Function`` (z, u, y) → (z_next | z_dot, x_hat, r[, v[, f_hat]]).

        Needs the CasADi backend; SX symbols, so the generated C is flat code.
        """
        if self.backend != "casadi":
            raise ValueError("function() needs the casadi backend: observer_rhs(design, "
                             "'casadi')")
        ca = self._ops.ca
        n_z, m, p = self.sizes
        z, u, y = ca.SX.sym("z", n_z), ca.SX.sym("u", m), ca.SX.sym("y", p)
        outs = [self.f(z, u, y), self.x_hat(z, u, y), self.r(z, u, y)]
        inj = self.form.injection
        if inj is not None:
            v = self.v(z, u, y)
            outs.append(v)
            if inj.W is not None:
                outs.append(self._ops.mv(inj.W, v))
        return ca.Function(name or self.name, [z, u, y], outs, ["z", "u", "y"],
                           list(self.output_names()))


def observer_rhs(design: Design, backend: str = "numpy",
                 coordinates: str = "absolute") -> ObserverEquations:
    """The observer of ``design`` as functions of (z, u, y) for numpy or CasADi.

    Parameters
    ----------
    design : Design
        Any kind of the registry (:func:`symfdi.observers.kinds`).
    backend : {"numpy", "casadi"}
        numpy: callables on 1-D float arrays.  casadi: callables on CasADi
        column vectors (symbols or numbers), plus :meth:`ObserverEquations.function`.
    coordinates : {"absolute", "deviation"}
        absolute (default): u, y and x̂ as the plant gives them, z started at
        ``z0`` for x̂(0) = x_op; deviation: all of them minus the operating
        point (:mod:`symfdi.export.operating`).

    Returns
    -------
    ObserverEquations
        ``f(z, u, y)`` is dz/dt for a continuous design and z[k+1] for a
        discrete one; ``x_hat(z, u, y)`` the state estimate; ``r`` the
        residual y − ŷ; ``v`` and ``f_hat`` the injection and fault estimate of
        the SMO kinds.  The
        equations of each kind are in :mod:`symfdi.observers.form`.

    Raises
    ------
    SpecError
        Unknown backend, unknown kind, a missing or misshapen matrix, or a
        discrete SMO.
    """
    if backend == "numpy":
        ops: Any = _Numpy()
    elif backend == "casadi":
        ops = None
    else:
        raise SpecError(f"unknown backend {backend!r}; expected 'numpy' or 'casadi'",
                        key="backend")
    check_coordinates(coordinates)
    form = observer_form(design)
    offsets = observer_offsets(design, coordinates, form)
    if ops is None:
        ops = _Casadi()
    suffix = "step" if form.time == "discrete" else "rhs"
    return ObserverEquations(form, ops, f"{c_identifier(design.name)}_{suffix}", offsets,
                             (np.asarray(design.plant.C), np.asarray(design.plant.D)))


def c_identifier(name: str) -> str:
    """``name`` made the C identifier of its exported symbols (rule: :mod:`symfdi.export._c`).

    Each run of characters other than ASCII letters and digits becomes one ``_``,
    leading and trailing ``_`` are dropped, and ``obs_`` is put in front of a
    result that starts with a digit or is one of CasADi's reserved names
    (``null``, ``jac``, ``hess``); an empty result is ``obs``.
    """
    base = "_".join(re.findall(r"[A-Za-z0-9]+", name))
    if not base:
        return "obs"
    if base[0].isdigit() or base in ("null", "jac", "hess"):
        base = "obs_" + base
    return base
