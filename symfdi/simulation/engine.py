"""The simulation engine: plant and observers integrated together on a fixed grid.

Time grid and holds.  The grid is ``t_k = k Ts``.  Inputs, unknown inputs,
faults and measurement noise are sampled at ``t_k`` and held over
``[t_k, t_{k+1})``; process noise is added to the plant state at the end of
each sample.  Continuous-time observers are driven by the plant's continuous
output ``y(t)`` (plus the held noise and sensor faults), as an analogue
implementation would be; discrete-time observers by the samples ``y_k``.

Integration.
* Linear plant: plant and continuous observers form one linear system
  ``X' = A_J X + B_J w + G_J ν`` (X = plant state and every observer state,
  w the held exogenous vector, ν the stacked injections ``v`` of the
  sliding-mode observers).  The plant and the linear observers are advanced
  by the exact zero-order-hold transition over the sample (Van Loan's block
  exponential, as :func:`symfdi.models.linear.zoh`), not by Euler; the
  sliding-mode observers by the exact transition of the joint (plant, SMO)
  system over each internal step ``h = Ts / N``.
* Sliding-mode injections ν are evaluated at the start of each internal step
  and held over it ("small internal step"); designs that export a boundary
  layer δ > 0 use the smoothed law (v = Γ S e_y/(‖S e_y‖ + δ) or its
  component-wise form), the others the discontinuous law.  N is chosen so that
  ``h · Lip ≤ 1/2`` (Lip the injection's gain inside the layer: the layer is
  resolved), at most 50 by default; for the discontinuous laws (and layers
  too thin to resolve in 50 steps) N = 50.  The scenario's ``substeps``
  overrides this; the summary reports h · Lip per observer.
  The equivalent output injection ν_eq is the average of ν over each sample
  (optionally low-pass filtered); the fault estimate is f̂ = W ν_eq.
* Discrete observers are advanced once per sample by their difference
  equations; the recursive Kalman filter (``steady = false``) carries its
  covariance in its state, z = [x̂[k|k−1]; vec P[k|k−1]], and updates both by
  the predict/correct recursion of [Thesis] Eqs 4.25–4.31
  (:class:`~symfdi.observers.form.KalmanRecursion`); its residual is the
  innovation y_k − C x̂[k|k−1] − D u_k.
* Nonlinear plant: the same joint state, integrated by classical Runge–Kutta
  (RK4) over each internal step with ν held; N also keeps ``h · ρ(A_J) ≤ 0.2``
  (A_J of the linearization).

The step functions are written once against an array namespace ``xp`` and
run both eagerly with numpy (:meth:`Engine.run`, one realization) and traced
with JAX (:mod:`symfdi.simulation.batch`, ``lax.scan`` over time and
``vmap`` over realizations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
import scipy.linalg as sla

from symfdi.errors import SpecError
from symfdi.models.linear import LinearModel
from symfdi.observers.form import array_ops
from symfdi.simulation.forms import SimulationForm
# the upper bound on the internal steps per sample (also the range of scenario.substeps)
from symfdi.simulation.scenario import MAX_SUBSTEPS

__all__ = ["Engine", "Exogenous", "Trace", "numpy_scan", "DEFAULT_SMO_SUBSTEPS",
           "MAX_SUBSTEPS"]

#: Internal steps per sample for discontinuous injections (no boundary layer).
DEFAULT_SMO_SUBSTEPS = 50


@dataclass(frozen=True, eq=False)
class Exogenous:
    """Everything that drives one run, sampled on the grid (K samples).

    Absolute values (not deviations): ``u_ref`` (K × m) the scheduled inputs
    before state feedback, ``d`` (K × nd) unknown inputs, ``f_in`` (K × m)
    actuator faults added to the inputs, ``f`` (K × nf) the plant's fault
    channels, ``f_y`` (K × p) sensor faults added to the outputs, ``v`` (K × p)
    measurement noise, ``w`` (K × n) process noise added to the state at the
    end of each sample.
    """

    u_ref: np.ndarray
    d: np.ndarray
    f_in: np.ndarray
    f: np.ndarray
    f_y: np.ndarray
    v: np.ndarray
    w: np.ndarray

    @property
    def samples(self) -> int:
        return self.u_ref.shape[0]

    def replace(self, **kw) -> "Exogenous":
        fields = {k: getattr(self, k) for k in ("u_ref", "d", "f_in", "f", "f_y", "v", "w")}
        fields.update(kw)
        return Exogenous(**fields)


@dataclass(frozen=True, eq=False)
class Trace:
    """One run on the grid: plant signals and, per observer, its signals.

    ``x`` (K × n) plant state, ``u`` (K × m) applied (commanded) input, ``y``
    (K × p) measured output, all absolute.  Per observer name: ``r`` (K × p_i)
    residual y − ŷ, ``yhat``, ``xhat`` (absolute, the design's states), and for
    sliding-mode observers ``nu`` (K × nv, equivalent injection: the average of
    ν over the preceding sample, filtered) and ``fhat`` (K × q, when W is known).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    observers: dict[str, dict[str, np.ndarray]]


def _matmul_t(xp):
    """``a @ M.T``; for JAX as a sum of broadcast products, which XLA fuses into one
    elementwise kernel (the internal-step loop works on vectors of a few entries,
    where a matrix-product call per operation dominates the cost)."""
    if xp is np:
        return lambda a, M: a @ M.T

    def mm(a, M):
        M = np.asarray(M)
        if M.shape[1] == 0:
            return xp.zeros(a.shape[:-1] + (M.shape[0],))
        if M.shape[1] > 8:
            return a @ M.T
        out = a[..., 0:1] * M[:, 0]
        for k in range(1, M.shape[1]):
            out = out + a[..., k:k + 1] * M[:, k]
        return out
    return mm


def numpy_scan(f, init, xs, length=None):
    """``jax.lax.scan`` semantics in plain Python (outputs discarded)."""
    carry = init
    if xs is None:
        for _ in range(length):
            carry, _ = f(carry, None)
        return carry, None
    for item in zip(*xs):
        carry, _ = f(carry, item)
    return carry, None


def _capped_steps(need: float, cap: int) -> int:
    """``ceil(need)`` steps, at most ``cap`` (also for an infinite or NaN ``need``)."""
    return cap if not need <= cap else max(1, int(math.ceil(need)))


def _expm_zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH transition over h: expm([[A, B], [0, 0]] h) = [[Φ, Γ], [0, I]]."""
    n, k = A.shape[0], B.shape[1]
    M = np.zeros((n + k, n + k))
    M[:n, :n] = A
    M[:n, n:] = B
    E = sla.expm(M * h)
    return E[:n, :n], E[:n, n:]


class Engine:
    """Plant + observers precomputed for a grid (see the module docstring).

    Parameters
    ----------
    plant : LinearModel
        The simulated linear model (continuous, or discrete on the grid); also
        the linearization used by the nonlinear plant's bookkeeping.
    forms : sequence of SimulationForm
        The observers; their inputs and outputs are matched to the plant's by name.
    sample_time : float
        The grid period Ts.
    nonlinear : (f, h) or None
        Numpy callables ``f(x, u, d, fault) -> dx/dt`` and ``h(x, u, d, fault) -> y``
        on absolute values; when given, the plant is simulated nonlinearly.
    y_op : array
        The plant output at the operating point (absolute).
    K_c : (m × n) array or None
        State feedback u = u_ref − K_c (x − x_op) computed from the plant state at t_k.
    substeps : int or None
        Internal steps per sample; chosen automatically when None.
    injection_filter : dict name → time constant [s]
        First-order low-pass filter of the equivalent injection (0: none).
    """

    def __init__(self, plant: LinearModel, forms: Sequence[SimulationForm], sample_time: float, *,
                 nonlinear: tuple[Callable, Callable] | None = None, y_op=None, K_c=None,
                 substeps: int | None = None, injection_filter: dict | None = None,
                 jax_plant: tuple[Callable, Callable] | None = None):
        self.plant = plant
        self.forms = tuple(forms)
        self.Ts = float(sample_time)
        self.nonlinear = nonlinear
        self.jax_plant = jax_plant
        n, m, p = plant.n, plant.m, plant.p
        self.n, self.m, self.p = n, m, p
        self.nd, self.nf = plant.E_d.shape[1], plant.E_f.shape[1]
        op = plant.operating_point
        self.x_op = np.array([op.get(s, 0.0) for s in plant.states])
        self.u_op = np.array([op.get(s, 0.0) for s in plant.inputs])
        self.d_op = np.array([op.get(s, 0.0) for s in plant.unknown_inputs])
        self.y_op = (np.asarray(y_op, dtype=float) if y_op is not None
                     else plant.C @ self.x_op + plant.D @ self.u_op)
        self.K_c = None if K_c is None else np.asarray(K_c, dtype=float)
        if plant.is_discrete:
            if abs(plant.sample_time - self.Ts) > 1e-12 * self.Ts:
                raise SpecError(f"the plant is sampled at {plant.sample_time:g} s but the "
                                f"grid is {self.Ts:g} s", key="scenario.sample_time")
            if nonlinear is not None:
                raise SpecError("a discrete plant is simulated by its linear model only",
                                key="scenario.model")
        names = set()
        for fm in self.forms:
            if fm.name in names:
                raise SpecError(f"observer name {fm.name!r} appears twice",
                                key="scenario.observers")
            names.add(fm.name)
            if fm.discrete and abs(fm.design.plant.sample_time - self.Ts) > 1e-12 * self.Ts:
                raise SpecError(f"observer {fm.name!r} is discrete with sample time "
                                f"{fm.design.plant.sample_time:g} s but the grid is "
                                f"{self.Ts:g} s; use the same sample time",
                                key="scenario.sample_time")
            if plant.is_discrete and not fm.discrete:
                raise SpecError(f"observer {fm.name!r} is continuous but the plant is "
                                "discrete", key=f"observers.{fm.name}.time")
        self._maps = [self._io_map(fm) for fm in self.forms]
        self.cont = [i for i, fm in enumerate(self.forms) if not fm.discrete]
        self.disc = [i for i, fm in enumerate(self.forms) if fm.discrete]
        self.smo = [i for i in self.cont if self.forms[i].injection is not None]
        self.filters = {fm.name: float((injection_filter or {}).get(fm.name, 0.0))
                        for fm in self.forms}
        self._build_joint()
        self.substeps = self._choose_substeps(substeps)
        self._build_transitions()

    # -- wiring ---------------------------------------------------------------
    def _io_map(self, fm: SimulationForm) -> dict[str, Any]:
        dp, plant = fm.design.plant, self.plant

        def select(what: str, wanted, available) -> np.ndarray:
            """The 0/1 matrix picking the design's signals out of the plant's, by name."""
            bad = [s for s in wanted if s not in available]
            if bad:
                raise SpecError(f"observer {fm.name!r} uses {what}(s) {', '.join(bad)} that "
                                f"the simulated plant does not have ({what}s: "
                                f"{', '.join(available)})", key=f"observers.{fm.name}")
            S = np.zeros((len(wanted), len(available)))
            S[np.arange(len(wanted)), [available.index(s) for s in wanted]] = 1.0
            return S

        Su = select("input", dp.inputs, plant.inputs)
        Sy = select("output", dp.outputs, plant.outputs)
        op = dp.operating_point
        u_op = np.array([op.get(s, 0.0) for s in dp.inputs])
        x_op = np.array([op.get(s, 0.0) for s in dp.states])
        # the design's output at its operating point, taken from the plant's by name
        y_op = Sy @ self.y_op + dp.C @ (x_op - self._sub_x(dp) @ self.x_op) \
            if all(s in plant.states for s in dp.states) else Sy @ self.y_op
        return dict(Su=Su, Sy=Sy, u_op=u_op, x_op=x_op, y_op=y_op,
                    ix=[plant.states.index(s) if s in plant.states else -1 for s in dp.states])

    def _sub_x(self, dp: LinearModel) -> np.ndarray:
        S = np.zeros((dp.n, self.n))
        for i, s in enumerate(dp.states):
            S[i, self.plant.states.index(s)] = 1.0
        return S

    # exogenous vector w = [u_cmd (m), u_plant (m), d (nd), f (nf), v + f_y (p), 1]
    def _w_slices(self):
        m, nd, nf, p = self.m, self.nd, self.nf, self.p
        o = np.cumsum([0, m, m, nd, nf, p, 1])
        return [slice(o[i], o[i + 1]) for i in range(6)], int(o[-1])

    def _build_joint(self):
        """A_J, B_J, G_J and the linear maps to every observer's ỹ and residual."""
        n, p = self.n, self.p
        P = self.plant
        (s_uc, s_up, s_d, s_f, s_v, s_1), nw = self._w_slices()
        self.nw = nw
        offs = [0, n]
        for i in self.cont:
            offs.append(offs[-1] + self.forms[i].n_z)
        self.z_slices = {i: slice(offs[k + 1], offs[k + 2]) for k, i in enumerate(self.cont)}
        NX = offs[-1]
        self.NX = NX
        nus = [self.forms[i].n_v for i in self.smo]
        nu_off = np.concatenate([[0], np.cumsum(nus)]).astype(int)
        self.nu_slices = {i: slice(nu_off[k], nu_off[k + 1]) for k, i in enumerate(self.smo)}
        self.NV = int(nu_off[-1])

        # measured output (absolute) as Yx x + Yw w; for the linear plant x is the deviation
        Yw = np.zeros((p, nw))
        Yw[:, s_up] = P.D
        Yw[:, s_f] = P.D_f
        Yw[:, s_v] = np.eye(p)
        Yw[:, s_1] = (self.y_op - P.D @ self.u_op)[:, None]
        self.Yx_plant, self.Yw_plant = np.asarray(P.C), Yw

        # plant rows (linear): x' = A x + B (u_plant - u_op) + E_d (d - d_op) + E_f f
        A_J = np.zeros((NX, NX))
        B_J = np.zeros((NX, nw))
        G_J = np.zeros((NX, self.NV))
        A_J[:n, :n] = P.A
        B_J[:n, s_up] = P.B
        B_J[:n, s_d] = P.E_d
        B_J[:n, s_f] = P.E_f
        B_J[:n, s_1] = (-P.B @ self.u_op - P.E_d @ self.d_op)[:, None]

        # per observer: ũ = Su u_cmd − u_op ; ỹ = Sy y − y_op − D ũ   (linear in X, w)
        self.ut_w, self.yt_X, self.yt_w, self.r_X, self.r_w = {}, {}, {}, {}, {}
        for i, fm in enumerate(self.forms):
            mp = self._maps[i]
            ut_w = np.zeros((fm.B_u.shape[1], nw))
            ut_w[:, s_uc] = mp["Su"]
            ut_w[:, s_1] = -mp["u_op"][:, None]
            yt_x = mp["Sy"] @ self.Yx_plant                     # (p_i × n) on the plant state
            yt_w = mp["Sy"] @ Yw
            yt_w[:, s_1] -= mp["y_op"][:, None]
            self.ut_w[i] = ut_w
            self.yt_w[i] = yt_w
            yt_X = np.zeros((yt_x.shape[0], NX))
            yt_X[:, :n] = yt_x
            self.yt_X[i] = yt_X
            # residual r = H_r ỹ − C_r z − R_u ũ   (z is in X for continuous observers)
            rX = fm.H_r @ yt_X
            if i in self.z_slices:
                rX[:, self.z_slices[i]] -= fm.C_r
            self.r_X[i] = rX
            self.r_w[i] = fm.H_r @ yt_w - fm.R_u @ ut_w
            if i in self.z_slices:
                zs = self.z_slices[i]
                A_J[zs, zs] = fm.A_z
                A_J[zs, :] += fm.B_y @ yt_X
                B_J[zs, :] += fm.B_u @ ut_w + fm.B_y @ yt_w
                if i in self.nu_slices:
                    G_J[zs, self.nu_slices[i]] = fm.G_v
        self.A_J, self.B_J, self.G_J = A_J, B_J, G_J
        # stacked residual maps of the sliding-mode observers (their injections need e_y = −r)
        if self.smo:
            self.rs_X = np.vstack([self.r_X[i] for i in self.smo])
            self.rs_w = np.vstack([self.r_w[i] for i in self.smo])
            rs_off = np.concatenate([[0], np.cumsum([self.r_X[i].shape[0] for i in self.smo])])
            self.rs_slices = {i: slice(int(rs_off[k]), int(rs_off[k + 1]))
                              for k, i in enumerate(self.smo)}

    def _choose_substeps(self, substeps: int | None) -> int:
        """Internal steps per sample (see the module docstring).

        A boundary layer is resolved when ``h · Lip ≤ 1/2``; that needs
        ``N = ⌈2 Ts Lip⌉``.  A layer thinner than ``DEFAULT_SMO_SUBSTEPS`` steps can
        resolve is not resolved by default: the injection then acts as the
        discontinuous law sampled every h (chattering of amplitude about ‖Γ‖ h);
        the scenario's ``substeps`` overrides the choice.
        """
        if self.plant.is_discrete:
            return 1
        if substeps is not None:
            if not 1 <= int(substeps) <= MAX_SUBSTEPS:
                raise SpecError(f"{substeps} is out of range: the allowed range is "
                                f"[1, {MAX_SUBSTEPS}]", key="scenario.substeps")
            return int(substeps)
        N = 1
        for i in self.smo:
            # h · Lip ≤ 1/2 (an infinite Lip, no layer: the default)
            N = max(N, _capped_steps(2.0 * self.Ts * self.forms[i].injection.lipschitz,
                                     DEFAULT_SMO_SUBSTEPS))
        if self.nonlinear is not None:
            # RK4 accuracy: h ρ(A_J) ≤ 0.2 (local error ≈ (hλ)⁵/120 ≈ 3e-6 relative)
            lam = float(np.max(np.abs(np.linalg.eigvals(self.A_J)))) if self.NX else 0.0
            N = max(N, _capped_steps(5.0 * self.Ts * lam, MAX_SUBSTEPS))
        return min(N, MAX_SUBSTEPS)

    def layer_resolution(self) -> dict[str, float]:
        """Per sliding-mode observer: h · Lip (≤ 1/2: the boundary layer is resolved;
        inf: no boundary layer, the discontinuous law)."""
        h = self.Ts / self.substeps
        return {self.forms[i].name: h * self.forms[i].injection.lipschitz for i in self.smo}

    def _build_transitions(self):
        """Exact transitions (linear plant) or the RK4 step (nonlinear plant).

        Linear, continuous plant: the states that no injection reaches (plant
        and linear observers, set O) have the exact one-sample transition of
        the joint system.  The sliding-mode observers' states (set S) are
        advanced over the N internal steps by the exact transition over h of
        the joint (plant, S) system with ν held; the plant states at the internal
        instants, x_j = Φ_h^j x_k + Σ_{i<j} Φ_h^i Γ_h w, are linear in (x_k, w), so
        their contributions to S are formed for all j at once before the loop.
        """
        h = self.Ts / self.substeps
        self.h = h
        n, nw = self.n, self.nw
        self.P_w = np.zeros((self.NX, n))   # process noise enters the plant rows
        self.P_w[:n, :n] = np.eye(n)
        if self.plant.is_discrete:
            P = self.plant
            (s_uc, s_up, s_d, s_f, s_v, s_1), _ = self._w_slices()
            Bw = np.zeros((n, nw))
            Bw[:, s_up] = P.B
            Bw[:, s_d] = P.E_d
            Bw[:, s_f] = P.E_f
            Bw[:, s_1] = (-P.B @ self.u_op - P.E_d @ self.d_op)[:, None]
            self.Phi, self.Gam_w = np.asarray(P.A), Bw
            return
        if self.nonlinear is not None:
            return
        S = np.concatenate([np.arange(self.NX)[self.z_slices[i]] for i in self.smo]) \
            if self.smo else np.zeros(0, dtype=int)
        O = np.setdiff1d(np.arange(self.NX), S)
        self.idx_O, self.idx_S = O, S
        # full-sample exact transition of O (O does not depend on S or ν)
        Phi_O, Gam_O = _expm_zoh(self.A_J[np.ix_(O, O)], self.B_J[O], self.Ts)
        self.Phi_O, self.Gam_O = Phi_O, Gam_O
        # scatter matrices so that the step is a sum of matmuls (traceable, no index updates)
        self.E_O = np.zeros((self.NX, len(O)))
        self.E_O[O, np.arange(len(O))] = 1.0
        self.E_S = np.zeros((self.NX, len(S)))
        self.E_S[S, np.arange(len(S))] = 1.0
        if not self.smo:
            return
        N = self.substeps
        PS = np.concatenate([np.arange(n), S])
        Phi, Gam = _expm_zoh(self.A_J[np.ix_(PS, PS)],
                             np.hstack([self.B_J[PS], self.G_J[PS]]), h)
        ns = len(S)
        Pxx, Pxw = Phi[:n, :n], Gam[:n, :nw]
        Psx, Pss = Phi[n:, :n], Phi[n:, n:]
        Psw, Psn = Gam[n:, :nw], Gam[n:, nw:]
        # x_j = Xj [x_k; w] for j = 0..N-1
        Xj = np.zeros((N, n, n + nw))
        cur = np.hstack([np.eye(n), np.zeros((n, nw))])
        for j in range(N):
            Xj[j] = cur
            cur = Pxx @ cur + np.hstack([np.zeros((n, n)), Pxw])
        # contributions to S at each internal step and the SMOs' residual offsets
        RsX = self.rs_X                                   # residual rows on the joint state
        Rx, Rs = RsX[:, :n], RsX[:, S]
        self.sub_c = np.einsum("sn,jnk->jsk", Psx, Xj) + np.hstack(
            [np.zeros((ns, n)), Psw])[None]               # (N, ns, n + nw)
        self.sub_d = np.einsum("rn,jnk->jrk", Rx, Xj) + np.hstack(
            [np.zeros((Rx.shape[0], n)), self.rs_w])[None]
        self.sub_c2 = self.sub_c.reshape(N * ns, n + nw)
        self.sub_d2 = self.sub_d.reshape(N * Rx.shape[0], n + nw)
        self.Pss, self.Psn, self.Rs = Pss, Psn, Rs

    def _smo_nu(self, xp, r):
        """Stacked ν of the sliding-mode observers from their stacked residuals r."""
        mm = _matmul_t(xp)
        parts = [self.forms[i].injection(-r[..., self.rs_slices[i]], xp, mm) for i in self.smo]
        return xp.concatenate(parts, axis=-1)

    def advance(self, xp, X, w, scan):
        """The joint state at t_{k+1} from t_k (inputs w held) and ν averaged over the sample.

        ``scan(f, init, xs)`` is ``jax.lax.scan`` or its numpy equivalent
        (:func:`numpy_scan`); ``xs`` may be None with a length.
        """
        N = self.substeps
        if self.plant.is_discrete:
            return X @ self.Phi.T + w @ self.Gam_w.T, xp.zeros(self.NV)
        if self.nonlinear is None:
            n = self.n
            XO = X @ self.E_O
            XO_n = XO @ self.Phi_O.T + w @ self.Gam_O.T
            Xn = XO_n @ self.E_O.T
            if not self.smo:
                return Xn, xp.zeros(self.NV)
            xw = xp.concatenate([X[..., :n], w], axis=-1)
            ns, nr = len(self.idx_S), self.Rs.shape[0]
            c = (xw @ self.sub_c2.T).reshape((N, ns))
            d = (xw @ self.sub_d2.T).reshape((N, nr))

            mm = _matmul_t(xp)

            def body(carry, cd):
                Z, acc = carry
                cj, dj = cd
                nu = self._smo_nu(xp, mm(Z, self.Rs) + dj)
                return (mm(Z, self.Pss) + cj + mm(nu, self.Psn), acc + nu), None

            (Z, acc), _ = scan(body, (X @ self.E_S, xp.zeros(self.NV)), (c, d))
            return Xn + Z @ self.E_S.T, acc / N

        def body(carry, _):
            Xs, acc = carry
            Xs, nu = self.substep(xp, Xs, w)
            return (Xs, acc + nu), None

        (Xn, acc), _ = scan(body, (X, xp.zeros(self.NV)), None, length=N)
        return Xn, acc / N

    # -- one run (numpy) ---------------------------------------------------
    def initial(self, x0_abs: np.ndarray, xhat0: dict[str, np.ndarray], ex: Exogenous):
        """The initial joint state, discrete observer states and filter states.

        Each observer starts at its initial estimate x̂0: z0 solves
        x̂0 = C_x z0 + D_xu u0 + D_xy ŷ0 with the output ŷ0 = C x̂0 + D u0 that x̂0
        predicts (not the noisy first measurement, so that z0 does not depend
        on the noise; only the UIO, D_xy = H, uses it).
        """
        x0_abs = np.asarray(x0_abs, dtype=float)
        X = np.zeros(self.NX)
        X[:self.n] = x0_abs if self.nonlinear is not None else x0_abs - self.x_op
        w0 = self.w_vector(np, X, ex.u_ref[0], ex.d[0], ex.f_in[0], ex.f[0], ex.f_y[0], ex.v[0])
        zd = []
        for i, fm in enumerate(self.forms):
            mp = self._maps[i]
            dp = fm.design.plant
            xh = np.asarray(xhat0.get(fm.name, mp["x_op"]), dtype=float) - mp["x_op"]
            ut = w0 @ self.ut_w[i].T
            yhat = dp.C @ xh + dp.D @ ut
            z0 = fm.Z_x @ xh + fm.Z_u @ ut + fm.Z_y @ yhat
            if i in self.z_slices:
                X[self.z_slices[i]] = z0
            elif fm.recursion is not None:      # the recursive Kalman filter: [x̂; vec P0]
                zd.append(np.concatenate([z0, fm.recursion.P0.reshape(-1)]))
            else:
                zd.append(z0)
        return X, tuple(zd), np.zeros(self.NV)

    def control(self, xp, X, u_ref):
        if self.K_c is None:
            return u_ref
        x_dev = X[..., :self.n] - (self.x_op if self.nonlinear is not None else 0.0)
        return u_ref - x_dev @ self.K_c.T

    def w_vector(self, xp, X, u_ref, d, f_in, f, f_y, v):
        u_cmd = self.control(xp, X, u_ref)
        one = xp.ones(u_cmd.shape[:-1] + (1,))
        return xp.concatenate([u_cmd, u_cmd + f_in, d, f, v + f_y, one], axis=-1)

    def measured(self, xp, X, w):
        """The measured output (absolute) at the joint state X."""
        if self.nonlinear is None:
            return X[..., :self.n] @ self.Yx_plant.T + w @ self.Yw_plant.T
        (s_uc, s_up, s_d, s_f, s_v, s_1), _ = self._w_slices()
        hfun = self._h(xp)
        return hfun(X[..., :self.n], w[..., s_up], w[..., s_d], w[..., s_f]) + w[..., s_v]

    def ytilde(self, xp, i, X, w, y=None):
        """ỹ of observer i; ``y`` (the measured output) may be passed to avoid re-evaluating h."""
        if self.nonlinear is None:
            return X @ self.yt_X[i].T + w @ self.yt_w[i].T
        mp = self._maps[i]
        if y is None:
            y = self.measured(xp, X, w)
        return y @ mp["Sy"].T - mp["y_op"]

    def residual(self, xp, i, X, w, zd=None, y=None):
        fm = self.forms[i]
        if self.nonlinear is None and zd is None:
            return X @ self.r_X[i].T + w @ self.r_w[i].T
        yt = self.ytilde(xp, i, X, w, y)
        z = X[..., self.z_slices[i]] if zd is None else zd
        return yt @ fm.H_r.T - z @ fm.C_r.T - (w @ self.ut_w[i].T) @ fm.R_u.T

    def injections(self, xp, X, w):
        """ν of every sliding-mode observer at the joint state X (stacked)."""
        if not self.smo:
            return xp.zeros(X.shape[:-1] + (0,))
        if self.nonlinear is None:
            r = X @ self.rs_X.T + w @ self.rs_w.T
            parts = [self.forms[i].injection(-r[..., self.rs_slices[i]], xp) for i in self.smo]
        else:
            y = self.measured(xp, X, w)
            parts = [self.forms[i].injection(-self.residual(xp, i, X, w, y=y), xp)
                     for i in self.smo]
        return xp.concatenate(parts, axis=-1)

    def _f(self, xp):
        if xp is np:
            return self.nonlinear[0]
        return self.jax_plant[0]

    def _h(self, xp):
        if xp is np:
            return self.nonlinear[1]
        return self.jax_plant[1]

    def joint_rhs(self, xp, X, w, nu):
        """dX/dt for the nonlinear plant (observers linear, ν held)."""
        (s_uc, s_up, s_d, s_f, s_v, s_1), _ = self._w_slices()
        x = X[..., :self.n]
        parts = [self._f(xp)(x, w[..., s_up], w[..., s_d], w[..., s_f])]
        y = self.measured(xp, X, w) if self.cont else None
        for i in self.cont:
            fm = self.forms[i]
            z = X[..., self.z_slices[i]]
            dz = z @ fm.A_z.T + (w @ self.ut_w[i].T) @ fm.B_u.T \
                + self.ytilde(xp, i, X, w, y) @ fm.B_y.T
            if i in self.nu_slices:
                dz = dz + nu[..., self.nu_slices[i]] @ fm.G_v.T
            parts.append(dz)
        return xp.concatenate(parts, axis=-1)

    def substep(self, xp, X, w):
        """One RK4 internal step h of the nonlinear joint system, ν held; (X_next, ν)."""
        nu = self.injections(xp, X, w)
        h = self.h
        k1 = self.joint_rhs(xp, X, w, nu)
        k2 = self.joint_rhs(xp, X + 0.5 * h * k1, w, nu)
        k3 = self.joint_rhs(xp, X + 0.5 * h * k2, w, nu)
        k4 = self.joint_rhs(xp, X + h * k3, w, nu)
        return X + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4), nu

    def filter_gain(self) -> np.ndarray:
        """Per entry of the stacked ν: a = exp(−Ts/τ) (0 without filter)."""
        a = np.zeros(self.NV)
        for i in self.smo:
            tau = self.filters[self.forms[i].name]
            a[self.nu_slices[i]] = math.exp(-self.Ts / tau) if tau > 0 else 0.0
        return a

    def sample_outputs(self, xp, X, zd, w):
        """At t_k: measured y and every observer's residual and estimates."""
        y = self.measured(xp, X, w)
        rs, xh = [], []
        jd = 0
        for i, fm in enumerate(self.forms):
            yt = self.ytilde(xp, i, X, w, y)
            if fm.discrete:
                z = zd[jd] if fm.recursion is None else zd[jd][..., :fm.n_z]
                jd += 1
                r = yt @ fm.H_r.T - z @ fm.C_r.T - (w @ self.ut_w[i].T) @ fm.R_u.T
            else:
                z = X[..., self.z_slices[i]]
                r = self.residual(xp, i, X, w, y=y)
            rs.append(r)
            xh.append(z @ fm.C_x.T + yt @ fm.D_xy.T + (w @ self.ut_w[i].T) @ fm.D_xu.T
                      + self._maps[i]["x_op"])
        return y, rs, xh

    def discrete_update(self, xp, X, zd, w):
        out = []
        jd = 0
        y = self.measured(xp, X, w) if (self.disc and self.nonlinear is not None) else None
        for i, fm in enumerate(self.forms):
            if not fm.discrete:
                continue
            z = zd[jd]
            jd += 1
            yt = self.ytilde(xp, i, X, w, y)
            ut = w @ self.ut_w[i].T
            if fm.recursion is not None:
                out.append(self._recursive_update(xp, fm, z, ut, yt))
            else:
                out.append(z @ fm.A_z.T + ut @ fm.B_u.T + yt @ fm.B_y.T)
        return tuple(out)

    @staticmethod
    def _recursive_update(xp, fm, z, ut, yt):
        """z[k+1] = [x̂[k+1|k]; vec P[k+1|k]] of the recursive Kalman filter
        (:class:`~symfdi.observers.form.KalmanRecursion`, [Thesis] Eqs 4.25–4.31) from
        z = [x̂[k|k−1]; vec P[k|k−1]] (stacked rows allowed) and the deviations ũ, ỹ."""
        n, lead = fm.n_z, z.shape[:-1]
        x, P = z[..., :n, None], xp.reshape(z[..., n:], lead + (n, n))
        xn, Pn, _, _ = fm.recursion.step(x, P, ut[..., None], yt[..., None], array_ops(xp))
        return xp.concatenate([xn[..., 0], xp.reshape(Pn, lead + (n * n,))], axis=-1)

    def step(self, xp, scan, X, zd, filt, ex_k):
        """One sample in the array namespace ``xp`` (numpy, or jax.numpy inside
        ``lax.scan``): returns the state at t_{k+1} ``(X, zd, filt)`` and, at t_k,
        the exogenous vector w, the outputs y, the residuals and the estimates."""
        u_ref, d, f_in, f, f_y, v, wp = ex_k
        w = self.w_vector(xp, X, u_ref, d, f_in, f, f_y, v)
        y, rs, xh = self.sample_outputs(xp, X, zd, w)
        zd_next = self.discrete_update(xp, X, zd, w)
        Xn, nubar = self.advance(xp, X, w, scan)
        Xn = Xn + wp @ self.P_w.T
        a = self.filter_gain()
        filt_next = a * filt + (1 - a) * nubar
        return (Xn, zd_next, filt_next), (w, y, rs, xh)

    def step_numpy(self, X, zd, filt, ex_k):
        """One sample (numpy): outputs at t_k and the state at t_{k+1}."""
        state, (w, y, rs, xh) = self.step(np, numpy_scan, X, zd, filt, ex_k)
        return state, (y, w[self._w_slices()[0][0]], rs, xh, state[2])

    def run(self, x0_abs, xhat0: dict, ex: Exogenous, progress: bool = False,
            backend: str = "auto") -> Trace:
        """One realization.

        ``backend``: ``numpy`` (the reference loop), ``jax`` (the same step,
        jit-compiled and scanned) or ``auto`` (JAX for a nonlinear plant, whose
        equations are costly to call from Python, numpy otherwise).
        """
        if backend == "jax" or (backend == "auto" and self.nonlinear is not None
                                and self.jax_plant is not None):
            from symfdi.simulation.batch import jax_trace
            return jax_trace(self, x0_abs, xhat0, ex)
        K = ex.samples
        X, zd, filt = self.initial(x0_abs, xhat0, ex)
        xs = np.zeros((K, self.n))
        us = np.zeros((K, self.m))
        ys = np.zeros((K, self.p))
        R = [np.zeros((K, fm.design.plant.p)) for fm in self.forms]
        XH = [np.zeros((K, fm.design.plant.n)) for fm in self.forms]
        NU = np.zeros((K, self.NV))
        it = range(K)
        if progress:
            from tqdm.auto import tqdm
            it = tqdm(it, desc="simulate", leave=False)
        nu_prev = np.zeros(self.NV)
        for k in it:
            xs[k] = X[:self.n] + (0.0 if self.nonlinear is not None else self.x_op)
            ex_k = (ex.u_ref[k], ex.d[k], ex.f_in[k], ex.f[k], ex.f_y[k], ex.v[k], ex.w[k])
            (X, zd, filt), (y, u, rs, xh, _) = self.step_numpy(X, zd, filt, ex_k)
            ys[k], us[k] = y, u
            for i in range(len(self.forms)):
                R[i][k] = rs[i]
                XH[i][k] = xh[i]
            NU[k] = nu_prev      # ν averaged over the sample before t_k (causal)
            nu_prev = filt
        return self._trace(ex, xs, us, ys, R, XH, NU)

    def _trace(self, ex, xs, us, ys, R, XH, NU) -> Trace:
        t = np.arange(ex.samples) * self.Ts
        obs = {}
        for i, fm in enumerate(self.forms):
            d = {"r": R[i], "xhat": XH[i], "yhat": None}
            mp = self._maps[i]
            d["yhat"] = ys @ mp["Sy"].T - R[i]
            if i in self.nu_slices:
                nu = NU[..., self.nu_slices[i]]
                d["v"] = nu
                if fm.W is not None:
                    d["fhat"] = nu @ fm.W.T
            obs[fm.name] = d
        return Trace(t, xs, us, ys, obs)
