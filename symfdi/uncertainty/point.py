"""What one sweep point computes (docs/sweep.md): the plant there, and for each design
its error-dynamics poles and its steady-state fault-free bias.

Every observer runs as its common form (:mod:`symfdi.observers.form`)::

    z⁺ = A_z z + B_u u + B_y y + G_v Γ φ(S e_y),   e_y = C_e z + D_e u − y

in deviations from the operating point of the model it was designed on.

* **Error poles** of a design on the plant at θ: the form rebuilt on the
  plant's model at θ with the design's gains kept — eig(A(θ) − L C(θ)) for a
  Luenberger or Kalman design; eig(T(θ) A(θ) − K₁ C(θ)), T(θ) = I − H C(θ),
  K₁ = K − F H for a UIO ([ChenPatton1999] ch. 3); for a sliding-mode
  observer the poles of the sliding motion on S e_y = 0: with B = G_v Γ,
  M = S C_e and N an orthonormal basis of ker M,
  eig(Nᵀ (I − B (M B)⁻¹ M) A_z N) ([Edwards1998] §3.3, the equivalent
  injection; [Utkin1992]).
* **Bias**: the plant's steady state at θ (its equilibrium; in closed loop
  with the scenario's state feedback u = u_ref − K (x − x_op) where the plant
  is not asymptotically stable) drives the nominal form; its steady state
  gives the evaluated signal (r = y − ŷ, or for a sliding-mode observer in
  ideal sliding S e_y = 0 the equivalent injection v = Γ w, the fault
  estimate W v, …).  For a sliding-mode observer ``gain_used`` is ‖w‖₂ (unit
  law) or ‖w‖_∞ (sign law): the share of the switching gain ρ that the
  steady mismatch takes; sliding holds only while it is below 1.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from symfdi.errors import SymfdiError, one_line
from symfdi.observers.form import observer_form

__all__ = ["plant_record", "error_poles", "steady_state", "bias", "bias_deviation",
           "bias_columns", "closed_loop_verdict", "controller_gain", "STABLE_TOL"]

#: A continuous pole with real part above −STABLE_TOL (1/s) is not asymptotically stable.
STABLE_TOL = 1e-9


def _sorted(z) -> list[complex]:
    return sorted((complex(v) for v in np.ravel(z)), key=lambda v: (v.real, v.imag))


def plant_record(plant, lin, given: Mapping[str, float], poles=None) -> dict[str, Any]:
    """Poles (``poles`` when computed already) and equilibrium of the linearized plant
    ``lin``; a note when the solved states are not isolated (∂f/∂x over them is
    singular)."""
    rec: dict[str, Any] = {"poles": _sorted(lin.poles()) if poles is None else poles,
                           "equilibrium": {s: lin.operating_point[s] for s in plant.states},
                           "note": None}
    free = [i for i, s in enumerate(plant.states) if s not in given]
    if free:
        J = np.asarray(lin.A)[np.ix_(free, free)]
        sv = np.linalg.svd(J, compute_uv=False)
        if sv[-1] <= 1e-10 * max(sv[0], 1e-300):
            rec["note"] = (f"the equilibrium is not isolated: df/dx over the solved states "
                           f"({', '.join(plant.states[i] for i in free)}) is singular "
                           f"(sigma_min = {sv[-1]:.3g}, sigma_max = {sv[0]:.3g})")
    return rec


def model_for(design, lin):
    """The model at the point on which ``design``'s form is rebuilt: ``lin`` itself,
    or its ZOH model at the design's sample time for a discrete design."""
    return lin.discretize(design.sample_time) if design.time == "discrete" else lin


def error_poles(design, model) -> list[complex]:
    """The error-dynamics poles of ``design`` (gains kept) on ``model`` (module docstring)."""
    form = observer_form(dataclasses.replace(design, plant=model))
    if form.injection is None:
        if design.kind == "uio":
            M = design.matrices
            H, F, K = (np.asarray(M[k]) for k in ("H", "F", "K"))
            T = np.eye(model.n) - H @ model.C
            return _sorted(np.linalg.eigvals(T @ model.A - (K - F @ H) @ model.C))
        return _sorted(np.linalg.eigvals(form.A_z))
    inj = form.injection
    B = inj.G_v @ inj.Gamma
    Ms = inj.S @ inj.C_e
    _, s, Vt = np.linalg.svd(Ms)
    N = Vt[int(np.sum(s > 1e-12 * s[0])):].T
    P = np.eye(form.n_z) - B @ np.linalg.solve(Ms @ B, Ms)
    return _sorted(np.linalg.eigvals(N.T @ P @ form.A_z @ N))


def steady_state(plant, lin, controller, x_op: Mapping[str, float]):
    """``(u, y, how)`` at the plant's steady state, or ``(None, None, reason)``.

    ``lin`` is the plant linearized at its equilibrium; where it is not
    asymptotically stable the steady state is that of the closed loop
    f(x, u_ref − K (x − x_op), d) = 0 (Newton on every state, from the
    equilibrium), with ``controller`` the scenario's K (None: not defined)."""
    start = steady_start(plant, lin, controller, x_op)
    if isinstance(start, tuple):
        return start
    K, xr, u_ref, x, op = (start[k] for k in ("K", "x_ref", "u_ref", "x", "op"))
    for _ in range(NEWTON_STEPS):
        pt = _point(plant, x, u_ref - K @ (x - xr), op)
        f, _ = plant.evaluate(pt)
        J = plant.jacobians(pt)
        step = np.linalg.lstsq(J["A"] - J["B"] @ K, -f, rcond=None)[0]
        x = x + step
        if np.linalg.norm(step) <= NEWTON_RTOL * (1.0 + np.linalg.norm(x)):
            break
    u = u_ref - K @ (x - xr)
    pt = _point(plant, x, u, op)
    f, y = plant.evaluate(pt)
    J = plant.jacobians(pt)
    return closed_loop_verdict(x, u, f, y, J["A"], J["B"], K)


#: Newton's iteration on the closed-loop steady state: at most NEWTON_STEPS steps, until
#: ‖step‖ ≤ NEWTON_RTOL (1 + ‖x‖).
NEWTON_STEPS, NEWTON_RTOL = 50, 1e-13


def steady_start(plant, lin, controller, x_op, poles=None):
    """The open-loop steady state ``(u, y, how)``, ``(None, None, reason)``, or where the
    closed loop is needed Newton's start: a dict of K, x_ref, u_ref, x (the equilibrium)
    and op (:func:`steady_state`; ``poles`` those of ``lin`` when known)."""
    op = dict(lin.operating_point)
    unstable = [z for z in (lin.poles() if poles is None else poles) if z.real > -STABLE_TOL]
    if not unstable:
        return _vec(op, plant.inputs), np.array([lin.output_point[k] for k in plant.outputs]), \
            "open loop"
    worst = max(unstable, key=lambda z: z.real)
    if controller is None:
        return None, None, (f"not defined: the plant is not asymptotically stable (pole "
                            f"{worst:.4g}) and the scenario has no [scenario.controller]")
    return {"K": np.asarray(controller, dtype=float), "x_ref": _vec(x_op, plant.states),
            "u_ref": _vec(op, plant.inputs), "x": _vec(op, plant.states), "op": op}


def closed_loop_verdict(x, u, f, y, A, B, K):
    """``(u, y, "closed loop")`` where Newton's end point x (f = dx/dt there, A, B the
    Jacobians) is a stable closed-loop steady state, else ``(None, None, reason)``."""
    scale = 1.0 + float(np.max(np.abs(A) @ np.abs(x), initial=0.0))
    if not (np.all(np.isfinite(f)) and np.max(np.abs(f), initial=0.0) <= 1e-9 * scale):
        return None, None, ("not defined: no closed-loop steady state found (max |dx/dt| = "
                            f"{np.max(np.abs(f)):.3g} after Newton)")
    cl = np.linalg.eigvals(A - B @ K)
    if np.max(cl.real) > -STABLE_TOL:
        return None, None, (f"not defined: the closed loop with the scenario's K is not "
                            f"stable here (pole {max(cl, key=lambda z: z.real):.4g})")
    return u, y, "closed loop"


def controller_gain(spec) -> np.ndarray | None:
    """The state-feedback gain K of the spec's ``[scenario.controller]`` (None without)."""
    if spec.scenario is None:
        return None
    from symfdi.simulation.scenario import parse_scenario

    parsed = parse_scenario(spec.scenario, spec, file=spec.file)
    if parsed.controller is None:
        return None
    return np.asarray(parsed.controller["K"], dtype=float)


def _vec(values: Mapping[str, float], names) -> np.ndarray:
    return np.array([float(values.get(k, 0.0)) for k in names])


def _point(plant, x, u, op) -> dict[str, float]:
    return {**{k: float(op.get(k, 0.0)) for k in plant.unknown_inputs},
            **dict(zip(plant.states, map(float, x))), **dict(zip(plant.inputs, map(float, u)))}


def bias(design, u, y, signal: str = "output") -> dict[str, Any]:
    """The steady state of ``design``'s evaluated ``signal`` driven by ``u``, ``y``
    (absolute), with ``gain_used`` and the equivalent injection for a sliding-mode
    observer (module docstring)."""
    pl = design.plant
    du = np.asarray(u, dtype=float) - _vec(pl.operating_point, pl.inputs)
    dy = np.asarray(y, dtype=float) - _vec(pl.output_point, pl.outputs)
    return bias_deviation(design, du, dy, signal)


def bias_deviation(design, du, dy, signal: str = "output") -> dict[str, Any]:
    """:func:`bias` from the deviations ``du``, ``dy`` of the plant's steady input and
    output from the design's operating point (the bias is linear in them)."""
    return bias_columns(design, np.asarray(du, dtype=float)[:, None],
                        np.asarray(dy, dtype=float)[:, None], signal)[0]


def bias_columns(design, DU, DY, signal: str = "output") -> list[dict[str, Any]]:
    """:func:`bias_deviation` of every column of ``DU`` (m × N) and ``DY`` (p × N), one
    factorization of the design's steady-state equations for all of them."""
    N = DU.shape[1]
    try:
        sig, V, Wc, inj = steady_signal(design, DU, DY, signal)
    except np.linalg.LinAlgError:
        return [{"note": "not defined: the observer's steady-state equations are singular"}
                for _ in range(N)]
    out = []
    for j in range(N):
        rec: dict[str, Any] = {"note": None}
        if V is not None:
            w = Wc[:, j]
            rec["gain_used"] = float(np.max(np.abs(w)) if inj.law == "sign"
                                     else np.linalg.norm(w))
            rec["equivalent_injection"] = V[:, j].tolist()
        if sig is None:
            rec["note"] = f"not defined: signal {signal!r} does not apply to this design"
        else:
            rec.update(signal=signal, bias=[float(v) for v in sig[:, j]],
                       bias_norm=float(np.linalg.norm(sig[:, j])))
        out.append(rec)
    return out


def steady_signal(design, DU, DY, signal: str = "output", s: complex = 0.0):
    """``(signal, v, w, injection)``: the columns of ``design``'s evaluated ``signal`` (None
    where it does not apply), equivalent injection v = Γ w and w (None without
    injection) in the steady state driven by the columns of ``DU``, ``DY`` — constant
    (``s`` = 0), or phasors at s = jω (the frequency response: A_z − s I, or
    A_z − e^{s T} I for a discrete design).  Raises LinAlgError where singular."""
    form = observer_form(design)
    rhs = -(form.B_u @ DU + form.B_y @ DY)
    inj = form.injection
    I = np.eye(form.n_z)
    if inj is None:
        shift = np.exp(s * design.sample_time) if design.time == "discrete" else s
        Z, V, Wc = np.linalg.solve(form.A_z - shift * I, rhs), None, None
    else:
        B = inj.G_v @ inj.Gamma
        k = B.shape[1]
        big = np.block([[form.A_z - s * I, B],
                        [inj.S @ inj.C_e, np.zeros((inj.S.shape[0], k))]])
        sol = np.linalg.solve(big, np.vstack([rhs, inj.S @ (DY - inj.D_e @ DU)]))
        Z, Wc = sol[:form.n_z], sol[form.n_z:]
        V = inj.Gamma @ Wc
    return _signal_columns(design, form, Z, V, DU, DY, signal), V, Wc, inj


def _signal_columns(design, form, Z, V, DU, DY, signal):
    """The evaluated ``signal`` (columns) from the steady observer state Z and injection V."""
    pl = design.plant
    Xh = form.C_x @ Z + form.D_xu @ DU + form.D_xy @ DY
    if signal == "output":
        return DY - (pl.C @ Xh + pl.D @ DU)
    if V is None:
        return None
    W = design.matrices.get("W")
    Ws = design.matrices.get("W_s")
    if signal == "injection":
        return V
    if signal == "fault" and W is not None:
        return np.asarray(W) @ V
    if signal == "unexplained_injection" and W is not None:
        W = np.asarray(W)
        return V - np.linalg.pinv(W) @ (W @ V)
    if signal == "sensor_fault" and Ws is not None:
        return np.asarray(Ws) @ V
    return None


def failure_note(exc: Exception) -> str:
    """One line for a point where a step was refused (an error of symfdi's own)."""
    if isinstance(exc, SymfdiError):
        return one_line(str(exc))
    return f"{type(exc).__name__}: {one_line(str(exc))}"
