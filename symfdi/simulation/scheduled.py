"""A scheduled observer run on a simulated plant's sampled signals, and its alarms.

The observer does not act on the plant, so it can run after the plant: on the
inputs u[k] and measurements y[k] of a run (:class:`~symfdi.simulation.engine.Trace`),
one sample at a time (docs/scheduling.md).  At sample k the scheduling variable
σ_k is the input's value u[k] (an input σ) or the observer's own estimate
x̂[k] of the state (a state σ); the observer frozen at σ_k
(:meth:`ScheduledObserver.frozen <symfdi.scheduling.observer.ScheduledObserver.frozen>`)
gives x̂[k] and r[k], and then either its step z[k+1] (discrete) or, with u[k]
and y[k] held over the sample (zero-order hold), z(t_{k+1}) by the classical
fourth-order Runge–Kutta method in ``substeps`` equal steps.  With the
nearest rule a change of grid point carries the state over with x̂ kept
(``transfer``).  σ_k comes from the estimate of the sample before, x̂[k−1].

Without a switching injection the frozen observer is affine in its state, and
the same arithmetic runs fast: the nearest rule's (and a fixed design's)
one-sample map is precomputed per grid point, the linear rule's interpolation
and Runge–Kutta steps run in one compiled ``jax.lax.scan`` (as the batched
simulation does, :mod:`symfdi.simulation.batch`); ``fast=False`` keeps the
plain loop, which the tests compare them with.

The observer object is duck-typed (``frozen``, ``point``, ``transfer``,
``state_for``, ``rule``, ``time``, ``rate``), so this module does not import the
scheduling package above it.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Callable

import numpy as np

from symfdi.simulation.residuals import confirmed_alarms

__all__ = ["run_scheduled", "substeps_for", "alarm_count"]


def substeps_for(observer, sample_time: float, cap: int = 10_000) -> int:
    """Runge–Kutta steps per sample: h · rate ≤ 1/2 (1 for a discrete observer)."""
    if observer.time == "discrete":
        return 1
    return int(min(cap, max(1, math.ceil(2.0 * sample_time * observer.rate()))))


def _rk4(f, z, h, n):
    for _ in range(n):
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        z = z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return z


def run_scheduled(observer, u: np.ndarray, y: np.ndarray, sample_time: float, *,
                  sigma: Callable[[np.ndarray, np.ndarray, np.ndarray], float]
                  | tuple[str, int],
                  x0: np.ndarray, substeps: int | None = None,
                  fast: bool = True) -> dict[str, Any]:
    """Run ``observer`` on the samples ``u`` (K × m) and ``y`` (K × p) from the
    initial estimate x̂(0) = ``x0``.

    ``sigma`` is ``("state", i)`` (σ_k = x̂_i of the sample before: x̂[k−1], x̂(0)
    at k = 0, since the estimate at k needs the observer chosen at σ_k) or
    ``("input", i)`` (σ_k = u_i[k]), or a function ``sigma(x_hat, u_k, y_k)`` of
    the same arguments (then the linear rule runs the plain loop).
    Returns ``xhat`` (K × n), ``r`` (K × p), ``sigma`` (K,), ``point`` (K,: the
    grid point nearest σ) and ``substeps``.

    Without a switching injection the frozen observer is affine in its state, so
    the Runge–Kutta steps are matrix–vector products (precomputed per grid point
    for the nearest rule: z[k+1] = Φ_j z[k] + Γ_j [u; y; 1]); ``fast = False``
    runs the plain per-sample loop on :meth:`frozen` instead, which the fast
    path equals up to rounding (tests/test_scheduling.py)."""
    n_sub = substeps_for(observer, sample_time) if substeps is None else int(substeps)
    u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if not callable(sigma) and (not fast or observer.law is not None
                                or observer.rule == "nearest"):
        sigma = _sigma_function(*sigma)
    if not fast or observer.law is not None:
        return _run_loop(observer, u, y, sample_time, sigma, x0, n_sub)
    if observer.rule == "nearest":
        return _run_switched(observer, u, y, sample_time, sigma, x0, n_sub)
    return _run_linear(observer, u, y, sample_time, sigma, x0, n_sub)


def _sigma_function(role: str, idx: int):
    """σ from the estimate (a state) or from the input (an input)."""
    if role == "state":
        return lambda xh, u, y: float(xh[idx])
    return lambda xh, u, y: float(u[idx])


def _run_loop(observer, u, y, sample_time, sigma, x0, n_sub) -> dict[str, Any]:
    """The plain loop: the frozen observer's functions at every sample."""
    K = u.shape[0]
    h = sample_time / n_sub
    x_hat = x0
    active = observer.point(sigma(x_hat, u[0], y[0]))
    z = observer.state_for(active, x_hat, u[0], y[0])
    xs, rs, sg, pts = [], [], np.empty(K), np.empty(K, dtype=int)
    for k in range(K):
        uk, yk = u[k], y[k]
        s = sigma(x_hat, uk, yk)
        j = observer.point(s)
        if observer.rule == "nearest" and j != active:
            z = observer.transfer(active, j, z, uk, yk)
            active = j
        f = observer.frozen(s)
        out, x_hat, r = f(z, uk, yk)
        xs.append(x_hat)
        rs.append(r)
        sg[k], pts[k] = s, j
        if observer.time == "discrete":
            z = out
        else:
            z = _rk4(lambda zz: f(zz, uk, yk)[0], z, h, n_sub)
    return {"xhat": np.array(xs), "r": np.array(rs), "sigma": sg, "point": pts,
            "substeps": n_sub}


def _affine_step(F: np.ndarray, G: np.ndarray, discrete: bool, h: float, n_sub: int):
    """(Φ, Γ) of one sample of z' = F z + G w with w held (RK4 in ``n_sub`` steps of h;
    z[k+1] = F z + G w when discrete): z_next = Φ z + Γ w.  RK4 is linear in (z, w),
    so its steps applied to [I | 0] with the forcing [0 | G] give [Φ | Γ]."""
    if discrete:
        return F, G
    n = F.shape[0]
    M = np.hstack([np.eye(n), np.zeros_like(G)])

    def f(Z):
        out = F @ Z
        out[:, n:] += G
        return out
    M = _rk4(f, M, h, n_sub)
    return M[:, :n], M[:, n:]


def _run_switched(observer, u, y, sample_time, sigma, x0, n_sub) -> dict[str, Any]:
    """The nearest rule: each grid point's one-sample map precomputed, z[k+1] =
    Φ_j z[k] + Γ_j [u_k; y_k; 1]; x̂ and r are affine in (z, u, y) as well."""
    a, K = observer.arrays, u.shape[0]
    discrete, h = observer.time == "discrete", sample_time / n_sub
    w = np.hstack([u, y, np.ones((K, 1))])
    maps = []
    for j in range(len(observer.grid)):
        G = np.hstack([a["B_u"][j], a["B_y"][j], a["k_z"][j].reshape(-1, 1)])
        maps.append(_affine_step(a["A_z"][j], G, discrete, h, n_sub))
    Cx = [a["C_x"][j] for j in range(len(observer.grid))]
    Dx = [np.hstack([a["D_xu"][j], a["D_xy"][j], np.zeros((Cx[j].shape[0], 1))])
          for j in range(len(observer.grid))]
    x_hat = x0
    active = observer.point(sigma(x_hat, u[0], y[0]))
    z = observer.state_for(active, x_hat, u[0], y[0])
    xs, sg, pts = np.empty((K, x0.size)), np.empty(K), np.empty(K, dtype=int)
    for k in range(K):
        s = sigma(x_hat, u[k], y[k])
        j = observer.point(s)
        if j != active:
            z = observer.transfer(active, j, z, u[k], y[k])
            active = j
        x_hat = xs[k] = Cx[j] @ z + Dx[j] @ w[k]
        Phi, Gam = maps[j]
        z = Phi @ z + Gam @ w[k]
        sg[k], pts[k] = s, j
    C, D, k_y = a["C"][pts], a["D"][pts], a["k_y"][pts]
    r = y - np.einsum("kpn,kn->kp", C, xs) - np.einsum("kpm,km->kp", D, u) - k_y
    return {"xhat": xs, "r": r, "sigma": sg, "point": pts, "substeps": n_sub}


def _run_linear(observer, u, y, sample_time, sigma, x0, n_sub) -> dict[str, Any]:
    """The linear rule: at each sample the interpolated model, then the RK4 steps of
    the affine error dynamics ζ' = (A − L C) ζ + b, ζ = x̂ − x_op(σ) — one
    ``lax.scan`` over the samples (:mod:`symfdi.simulation.batch`), or, for a
    one-point grid (a fixed design), the precomputed map of :func:`_run_switched`.
    ``sigma`` must be ``("state" | "input", index)`` here: the scan cannot call
    back into Python."""
    if len(observer.grid) == 1:
        if not callable(sigma):
            sigma = _sigma_function(*sigma)
        return _run_switched(_Constant(observer), u, y, sample_time, sigma, x0, n_sub)
    if callable(sigma):
        return _run_loop(observer, u, y, sample_time, sigma, x0, n_sub)
    import jax

    from symfdi.simulation.batch import compilation_cache

    compilation_cache()
    with jax.enable_x64(True):
        xs, rs, sg = (np.asarray(v) for v in _linear_scan(
            observer, u, y, x0, sigma, sample_time / n_sub, n_sub))
    g = observer.grid
    j = np.clip(np.searchsorted(g, np.clip(sg, g[0], g[-1]), side="right") - 1, 0, len(g) - 2)
    w = (np.clip(sg, g[0], g[-1]) - g[j]) / (g[j + 1] - g[j])
    return {"xhat": xs, "r": rs, "sigma": sg, "point": np.where(w > 0.5, j + 1, j),
            "substeps": n_sub}


_LINEAR_NAMES = ("A", "B", "C", "D", "L", "x_op", "u_op", "y_op", "r_op")


def _linear_scan(observer, u, y, x0, sigma, h, n_sub):
    """x̂ (K × n), r (K × p) and σ (K,) of the linear rule, traced with JAX (one
    compilation per sizes, σ, time and step: :func:`_linear_fn`)."""
    role, idx = sigma
    a, G = observer.arrays, len(observer.grid)
    shapes = tuple(a[k].shape[1:] for k in _LINEAR_NAMES)
    fn = _linear_fn(role, int(idx), observer.time == "discrete", float(h), int(n_sub), shapes)
    flat = np.hstack([np.asarray(a[k]).reshape(G, -1) for k in _LINEAR_NAMES])
    return fn(flat, np.asarray(observer.grid), u, y, x0)


@functools.lru_cache(maxsize=32)
def _linear_fn(role: str, idx: int, discrete: bool, h: float, n_sub: int, shapes):
    import jax
    import jax.numpy as jnp
    from jax import lax

    cuts = np.cumsum([0] + [int(np.prod(sh)) for sh in shapes])

    def at(T, g, s):
        """The arrays interpolated at σ (one row of the flat table: (1 − w) T_j + w T_j+1,
        exactly T_j at w = 0)."""
        s = jnp.clip(s, g[0], g[-1])
        j = jnp.clip(jnp.searchsorted(g, s, side="right") - 1, 0, g.shape[0] - 2)
        wt = (s - g[j]) / (g[j + 1] - g[j])
        P = (1.0 - wt) * T[j] + wt * T[j + 1]
        return {k: P[cuts[i]:cuts[i + 1]].reshape(shapes[i])
                for i, k in enumerate(_LINEAR_NAMES)}

    def run(T, g, u, y, x0):
        def body(carry, ex):
            z, x_prev = carry
            uk, yk = ex
            s = x_prev[idx] if role == "state" else uk[idx]
            M = at(T, g, s)
            dx, du = z - M["x_op"], uk - M["u_op"]
            Ddu = M["D"] @ du
            r = yk - M["y_op"] - M["C"] @ dx - Ddu
            F = M["A"] - M["L"] @ M["C"]
            b = M["B"] @ du + M["L"] @ (yk - M["y_op"] - Ddu) + M["r_op"]
            if discrete:
                return (F @ dx + b + M["x_op"], z), (z, r, s)

            def rk4(_, d):
                k1 = F @ d + b
                k2 = F @ (d + 0.5 * h * k1) + b
                k3 = F @ (d + 0.5 * h * k2) + b
                k4 = F @ (d + h * k3) + b
                return d + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            return (lax.fori_loop(0, n_sub, rk4, dx) + M["x_op"], z), (z, r, s)

        _, out = lax.scan(body, (x0, x0), (u, y))
        return out
    return jax.jit(run)


class _Constant:
    """A one-point linear-rule observer seen as a one-point switched one: its common
    form in absolute coordinates, z = x̂ (A_z = A − L C, …)."""

    def __init__(self, obs):
        a = obs.arrays
        A, B, C, D, L = (a[k][0] for k in ("A", "B", "C", "D", "L"))
        x_op, u_op, y_op, r_op = (a[k][0] for k in ("x_op", "u_op", "y_op", "r_op"))
        n, m = A.shape[0], B.shape[1]
        k_y = y_op - C @ x_op - D @ u_op
        k_z = r_op - A @ x_op - B @ u_op - L @ k_y
        if obs.time == "discrete":
            k_z = k_z + x_op
        one = lambda M: M[None]  # noqa: E731
        self.arrays = {"A_z": one(A - L @ C), "B_u": one(B - L @ D), "B_y": one(L),
                       "k_z": one(k_z), "C_x": one(np.eye(n)), "D_xu": one(np.zeros((n, m))),
                       "D_xy": one(np.zeros((n, C.shape[0]))), "C": one(C), "D": one(D),
                       "k_y": one(k_y)}
        self.grid, self.time = obs.grid, obs.time
        self.point = lambda s: 0
        self.transfer = lambda i, j, z, u, y: z
        self.state_for = lambda j, x_hat, u, y: np.asarray(x_hat, dtype=float).copy()


def alarm_count(norm: np.ndarray, threshold: float, *, start: int = 0,
                confirm: int = 1) -> tuple[int, int]:
    """(alarm samples, alarm episodes) of ``norm`` against ``threshold`` from sample
    ``start`` on: an episode is a maximal run of confirmed alarms
    (:func:`~symfdi.simulation.residuals.confirmed_alarms`)."""
    a = confirmed_alarms(np.asarray(norm)[start:], threshold, confirm)
    onsets = int(np.count_nonzero(a[1:] & ~a[:-1])) + int(a[:1].sum())
    return int(np.count_nonzero(a)), onsets
