"""Sensitivities at the nominal point by automatic differentiation (docs/sweep.md).

d(quantity)/d(parameter) for every parameter p of the plant's equations and the
smooth quantities of a sweep point (:mod:`symfdi.uncertainty.point`), computed
by JAX (forward mode) through the symbolic plant:

* **equilibrium** x(p): the states the spec gives stay fixed, the others
  solve F(x, u, d, 0; p) = 0; by the implicit-function theorem
  ∂x_s/∂p = −(∂F/∂x_s)⁺ ∂F/∂p (refused where ∂F/∂x_s is singular, or where
  the given states stop being an equilibrium as p moves).  First derivatives
  at p₀ need only the tangent x(p₀) + ∂x/∂p (p − p₀), which is what is traced;
* **linearization** A(p) = ∂F/∂x, B, C, D, E_f, D_f at x(p) (JAX's Jacobians
  of the same equations CasADi linearizes);
* **plant poles** and **error poles** of each nominal design (its gains
  kept): eig(A(p) − L C(p)) (Luenberger, Kalman–Bucy); eig(T(p) A(p) − K₁ C(p)),
  T(p) = I − H C(p) (UIO, [ChenPatton1999] ch. 3); the sliding motion of a
  sliding-mode observer on ker M(p), M = S C_e ([Edwards1998] §3.3), in the
  smooth basis N(p) = (I − M⁺M) N₀.  A simple eigenvalue λ with right and left
  eigenvectors v, w has dλ = wᴴ dM v / (wᴴ v) ([Wilkinson1965] §2.8); a
  repeated one has no derivative and is flagged;
* **bias**: the steady fault-free bias of each design's evaluated signal,
  s = Φ [u_ss(p) − u₀; y_ss(p) − y₀] with Φ the nominal design's (linear)
  steady-state map (:func:`symfdi.uncertainty.point.bias_deviation`) and the
  plant's steady state in open loop, or for a plant that is not
  asymptotically stable in closed loop with the scenario's K
  (∂x/∂p = −(A − B K)⁻¹ ∂F/∂p);
* **fault gain**: the same signal's steady state per unit of each scenario
  fault on the linearized plant at p, Φ [−K δx; (C − D K) δx + D_f],
  δx = −(A − B K)⁻¹ E_f (1 for an exact fault estimate at nominal);
* **gains at the input frequency**: for each sine among the scenario's inputs
  (frequency f, s = 2π j f), the phasor of the same signal per unit amplitude
  of that input and of each scenario fault, Φ(s) [δu; C δx + D δu + Y_f] with
  δx = (sI − A + B K)⁻¹ G, G = [B e_j, E_f], δu = [e_j, 0] − K δx, Y_f = [0, D_f],
  and Φ(s) the nominal design's map of phasors (A_z − s I in its steady-state
  equations).  The input gain is the fault estimate that the scenario's own
  input produces through the mismatch (0 at nominal for an exact
  reconstruction); complex, smooth in p (its modulus is not, at 0), so the
  derivative is that of the phasor and the ranking uses |p ∂G/∂p|.

Re-designed gains are left out: an iterative, Riccati or LMI design is not a
closed-form function of p (for pole placement it is, but not uniquely).
Ranked by the scaled sensitivity |p ∂q/∂p| (the change of q for a 100 %
change of p, in q's units; a pole at 0 has no relative scale).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from symfdi.errors import ConditionError, SpecError
from symfdi.uncertainty import point as pt

__all__ = ["Sensitivities", "sensitivities", "eigenvalue_derivatives", "fault_gain",
           "frequency_gain", "SIMPLE_RTOL"]

SCHEMA = "symfdi.sensitivity/1"

#: An eigenvalue closer than SIMPLE_RTOL·max(1, |λ|) to another is treated as repeated.
SIMPLE_RTOL = 1e-6

#: XLA options of the one compiled derivative program (small: compile time dominates).
_FAST_COMPILE = {"xla_backend_optimization_level": 0,
                 "xla_llvm_disable_expensive_passes": True}


@dataclass(frozen=True)
class Sensitivities:
    """The derivatives at the nominal point: ``rows`` one dict per quantity
    (``group``, ``quantity``, ``value``, ``derivative`` name → value, ``note``),
    ``parameters`` the nominal values, ``swept`` the ``[sweep.parameters]`` names."""

    plant: str
    file: str | None
    parameters: Mapping[str, float]
    swept: tuple[str, ...]
    rows: tuple[Mapping[str, Any], ...]

    def ranking(self, names: Sequence[str] | None = None) -> dict[str, list[tuple[str, float]]]:
        """Per group, the parameters ``names`` (default: the swept ones, else all) by
        decreasing ‖p ∂q/∂p‖₂ over the group's quantities."""
        names = list(names or self.swept or self.parameters)
        out: dict[str, dict[str, float]] = {}
        for r in self.rows:
            if r["derivative"] is None:
                continue
            g = out.setdefault(r["group"], {k: 0.0 for k in names})
            for k in names:
                g[k] += abs(self.parameters[k] * complex(r["derivative"][k])) ** 2
        return {grp: sorted(((k, float(np.sqrt(v))) for k, v in g.items()),
                            key=lambda kv: -kv[1]) for grp, g in out.items()}

    def table(self) -> str:
        """The ranking as the lines ``symfdi sweep --sensitivities`` prints."""
        lines = [f"sensitivities of {self.plant} at the nominal point, ranked by "
                 "||p dq/dp|| over each group's quantities:"]
        for grp, ranked in self.ranking().items():
            lines.append(f"  {grp}: " + ", ".join(f"{k} {v:.4g}" for k, v in ranked))
        skipped = sorted({r["note"] for r in self.rows if r["derivative"] is None})
        lines += [f"  not differentiated: {n}" for n in skipped]
        return "\n".join(lines)

    def document(self) -> dict[str, Any]:
        """The content of sensitivity.json (complex numbers as [re, im])."""
        def plain(z):
            z = complex(z)
            return [z.real, z.imag] if z.imag else z.real
        rows = [{**r, "value": plain(r["value"]),
                 "derivative": None if r["derivative"] is None else
                 {k: plain(v) for k, v in r["derivative"].items()}} for r in self.rows]
        return {"schema": SCHEMA, "plant": self.plant, "spec": self.file,
                "parameters": dict(self.parameters), "swept": list(self.swept),
                "ranking": {g: [[k, v] for k, v in rk]
                            for g, rk in self.ranking(list(self.parameters)).items()},
                "quantities": rows}

    def csv_bytes(self) -> bytes:
        """sensitivity.csv: one row per (quantity, parameter), ranked within a quantity."""
        fh = io.StringIO()
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["group", "quantity", "value", "parameter", "parameter_value", "swept",
                    "derivative", "derivative_imag", "scaled", "rank", "note"])
        for r in self.rows:
            v = complex(r["value"])
            if r["derivative"] is None:
                w.writerow([r["group"], r["quantity"], repr(v.real), "", "", "", "", "", "",
                            "", r["note"]])
                continue
            scaled = {k: abs(p * complex(r["derivative"][k])) for k, p in
                      self.parameters.items()}
            for rank, k in enumerate(sorted(scaled, key=lambda k: -scaled[k]), 1):
                d = complex(r["derivative"][k])
                w.writerow([r["group"], r["quantity"], repr(v.real), k,
                            repr(self.parameters[k]), k in self.swept, repr(d.real),
                            repr(d.imag), repr(scaled[k]), rank, r["note"] or ""])
        return fh.getvalue().encode()

    def files(self) -> dict[str, bytes]:
        return {"sensitivity.json": (json.dumps(self.document(), indent=1) + "\n").encode(),
                "sensitivity.csv": self.csv_bytes()}

    def write(self, out_dir):
        from symfdi._files import write_files

        return write_files(self.files(), out_dir, file=self.file)


# -- eigenvalues ------------------------------------------------------------------------
def eigenvalue_derivatives(M0: np.ndarray, dM: np.ndarray):
    """``[(λ, dλ or None)]`` sorted by (Re, Im): dλ/dp_k = wᴴ (∂M/∂p_k) v / (wᴴ v) for a
    simple eigenvalue of ``M0`` (``dM`` is n × n × n_p); None for a repeated one."""
    import scipy.linalg as sla

    lam, W, V = sla.eig(M0, left=True, right=True)
    out = []
    for i in sorted(range(len(lam)), key=lambda i: (lam[i].real, lam[i].imag)):
        gap = np.delete(np.abs(lam - lam[i]), i)
        if gap.size and gap.min() <= SIMPLE_RTOL * max(1.0, abs(lam[i])):
            out.append((complex(lam[i]), None))
            continue
        w, v = W[:, i], V[:, i]
        out.append((complex(lam[i]),
                    np.einsum("i,ijk,j->k", w.conj(), dM, v) / (w.conj() @ v)))
    return out


# -- the observer's error dynamics in JAX -----------------------------------------------
def _error_matrix(design) -> Callable | None:
    """A function (A, C) → the matrix whose eigenvalues are ``design``'s error poles on a
    plant with (A, C), gains kept (:func:`symfdi.uncertainty.point.error_poles`), or None
    for a kind or time not covered here."""
    import jax.numpy as jnp

    M = {k: np.asarray(v, dtype=float) for k, v in design.matrices.items()
         if isinstance(v, (np.ndarray, list))}
    if design.time != "continuous":
        return None
    from symfdi.observers.form import is_recursive

    if design.kind in ("luenberger", "kalman") and "L" in M and not is_recursive(design):
        return lambda A, C: A - M["L"] @ C
    if design.kind == "uio":
        K1 = M["K"] - M["F"] @ M["H"]
        return lambda A, C: (jnp.eye(A.shape[0]) - M["H"] @ C) @ A - K1 @ C
    if design.kind in ("smo-edwards-spurgeon", "smo-tan-edwards"):
        rho = float(design.scalars["rho"])

        def es(A, C):
            return A - M["G_l"] @ C, -rho * M["G_n"], M["P_0"] @ C
        return _sliding(es, design)
    if design.kind == "smo-walcott-zak":
        rho = float(design.scalars["rho"])

        def wz(A, C):
            Gamma = -rho * jnp.linalg.solve(M["P"], C.T @ M["F"].T)
            return A - M["G"] @ C, Gamma, M["F"] @ C
        return _sliding(wz, design)
    return None


def _sliding(parts, design):
    """The sliding motion on ker M: N⁺ (I − B (M B)⁻¹ M) A_z N, N = (I − M⁺ M) N₀ with
    N₀ an orthonormal basis of ker M at nominal (smooth in the plant, same spectrum)."""
    import jax.numpy as jnp

    A_z0, _, M0 = (np.asarray(x) for x in parts(np.asarray(design.plant.A),
                                                np.asarray(design.plant.C)))
    _, s, Vt = np.linalg.svd(M0)
    N0 = Vt[int(np.sum(s > 1e-12 * s[0])):].T

    def motion(A, C):
        A_z, B, Ms = parts(A, C)
        n = A_z.shape[0]
        P = jnp.eye(n) - B @ jnp.linalg.solve(Ms @ B, Ms)
        N = N0 - Ms.T @ jnp.linalg.solve(Ms @ Ms.T, Ms @ N0)
        return jnp.linalg.solve(N.T @ N, N.T @ P @ A_z @ N)
    return motion


# -- the steady-state maps -----------------------------------------------------------------
def _phi(design, signal: str, s: complex = 0.0) -> np.ndarray | None:
    """Φ with signal = Φ [δu; δy] at steady state (``s`` = 0), or of the phasors at
    s = jω (:func:`symfdi.uncertainty.point.steady_signal`); None where the signal does
    not apply or the equations are singular."""
    pl = design.plant
    m, p = pl.m, pl.p
    I = np.eye(m + p)
    try:
        sig = pt.steady_signal(design, I[:m], I[m:], signal, s)[0]
    except np.linalg.LinAlgError:
        return None
    return None if sig is None else (sig if s else np.real(sig))


def fault_gain(lin, Phi: np.ndarray, K, faults: Sequence[int]) -> np.ndarray:
    """Φ [−K δx; (C − D K) δx + D_f] with δx = −(A − B K)⁻¹ E_f (numpy, for a check):
    the steady signal per unit fault on ``lin`` (K = None: open loop)."""
    A, B, C, D = (np.asarray(M) for M in (lin.A, lin.B, lin.C, lin.D))
    K = np.zeros((B.shape[1], A.shape[0])) if K is None else np.asarray(K)
    E_f, D_f = np.asarray(lin.E_f)[:, faults], np.asarray(lin.D_f)[:, faults]
    dx = -np.linalg.solve(A - B @ K, E_f)
    return Phi @ np.vstack([-K @ dx, (C - D @ K) @ dx + D_f])


def frequency_gain(lin, Phi_w: np.ndarray, K, s: complex, input_index: int,
                   faults: Sequence[int]) -> np.ndarray:
    """The phasor of the evaluated signal per unit sine of input ``input_index`` and of
    each fault ``faults`` (columns) at s = jω on ``lin`` in closed loop with K (numpy,
    for a check; ``Phi_w`` = :func:`_phi` at s)."""
    A, B, C, D = (np.asarray(M) for M in (lin.A, lin.B, lin.C, lin.D))
    m, n = B.shape[1], A.shape[0]
    K = np.zeros((m, n)) if K is None else np.asarray(K)
    E_f, D_f = np.asarray(lin.E_f)[:, faults], np.asarray(lin.D_f)[:, faults]
    U = np.hstack([np.eye(m)[:, [input_index]], np.zeros((m, len(faults)))])
    G = np.hstack([B[:, [input_index]], E_f])
    Y_f = np.hstack([np.zeros((C.shape[0], 1)), D_f])
    dx = np.linalg.solve(s * np.eye(n) - A + B @ K, G)
    du = U - K @ dx
    return Phi_w @ np.vstack([du, C @ dx + D @ du + Y_f])


# -- the computation ------------------------------------------------------------------------
def sensitivities(spec, designs=None) -> Sensitivities:
    """The sensitivities of ``spec``'s plant poles and of each design's error poles,
    bias and fault gain to every plant parameter, at the nominal point (module
    docstring).  ``designs`` default to the spec's, designed at nominal.

    Raises :class:`SpecError` for a plant not given as equations,
    :class:`ConditionError` where the equilibrium is not isolated."""
    if spec.symbolic is None:
        raise SpecError("sensitivities need a plant given as equations or a built-in model "
                        "(they differentiate its equations)", key="plant", file=spec.file)
    if designs is None:
        from symfdi.pipeline import design_all

        designs = design_all(spec)
    return _Derivation(spec, tuple(designs)).run()


class _Derivation:
    def __init__(self, spec, designs):
        import jax

        self.spec, self.designs, plant = spec, designs, spec.symbolic
        self.plant = plant
        jp = plant.jax()
        self.f, self.h = jp.f, jp.h
        self.lin = plant.linearize()
        op = self.lin.operating_point
        vec = (lambda names: np.array([float(op.get(k, 0.0)) for k in names]))
        self.x0, self.u0, self.d0 = vec(plant.states), vec(plant.inputs), \
            vec(plant.unknown_inputs)
        self.w0 = np.zeros(len(plant.faults))
        self.p0 = np.asarray(jp.p)
        first = jax.jit(lambda x: [jax.jacfwd(fn, i)(*self._at(x)) for fn in (self.f, self.h)
                                   for i in (0, 1, 4)], compiler_options=_FAST_COMPILE)
        self.Fx, self.Fu, self.Fp, self.hx, self.hu, self.hp = \
            (np.asarray(M) for M in first(self.x0))
        self.S = self._equilibrium_slope()
        self.K = pt.controller_gain(spec)

    def jac(self, fn):
        """(fn(p₀), ∂fn/∂p at p₀) as numpy arrays, traced and compiled once (forward mode;
        the program is small, so XLA's expensive optimizations are not worth their time)."""
        import jax

        val, der = jax.jit(lambda p: (fn(p), jax.jacfwd(fn)(p)),
                           compiler_options=_FAST_COMPILE)(self.p0)
        return jax.tree_util.tree_map(np.asarray, val), jax.tree_util.tree_map(np.asarray, der)

    def _at(self, x, u=None, p=None):
        return (x, self.u0 if u is None else u, self.d0, self.w0, self.p0 if p is None else p)

    def _equilibrium_slope(self) -> np.ndarray:
        """∂x/∂p of the equilibrium (implicit-function theorem, module docstring)."""
        from symfdi.analysis.conditions import Condition

        states = self.plant.states
        free = [i for i, s in enumerate(states) if s not in self.plant.operating_point]
        S = np.zeros((len(states), len(self.p0)))
        if not free:
            X = np.zeros((0, len(self.p0)))
        else:
            J = self.Fx[:, free]
            sv = np.linalg.svd(J, compute_uv=False)
            if sv[-1] <= 1e-10 * max(sv[0], 1e-300):
                raise ConditionError("sensitivities", [Condition(
                    "isolated equilibrium", False,
                    f"dF/dx over the solved states ({', '.join(states[i] for i in free)}) is "
                    f"singular (sigma_min = {sv[-1]:.3g}, sigma_max = {sv[0]:.3g}), so the "
                    "equilibrium has no derivative in the parameters; give these states in "
                    "operating_point")])
            X = np.linalg.lstsq(J, -self.Fp, rcond=None)[0]
            S[free] = X
        rest = self.Fx[:, free] @ X + self.Fp
        if np.max(np.abs(rest), initial=0.0) > 1e-8 * (1.0 + np.max(np.abs(self.Fp))):
            from symfdi.analysis.conditions import Condition

            k = int(np.argmax(np.max(np.abs(rest), axis=1)))
            raise ConditionError("sensitivities", [Condition(
                "equilibrium under parameter changes", False,
                f"the given states stop being an equilibrium when the parameters move "
                f"(d{states[k]}/dt changes by {np.max(np.abs(rest[k])):.3g} per unit "
                "parameter); leave out states in operating_point to have them solved for")])
        return S

    # the plant as a function of p
    def _model(self, p, x=None, u=None):
        import jax
        import jax.numpy as jnp

        x = self.x0 + self.S @ (p - self.p0) if x is None else x
        args = self._at(x, u, p)
        A, B, E_f = (jax.jacfwd(self.f, i)(*args) for i in (0, 1, 3))
        C, D, D_f = (jax.jacfwd(self.h, i)(*args) for i in (0, 1, 3))
        return tuple(jnp.reshape(M, s) for M, s in zip(
            (A, B, C, D, E_f, D_f), self._shapes()))

    def _shapes(self):
        n, m, p, q = (len(getattr(self.plant, k)) for k in ("states", "inputs", "outputs",
                                                           "faults"))
        return ((n, n), (n, m), (p, n), (p, m), (n, q), (p, q))

    def _steady(self):
        """(slope of x_ss, gain or None, how) of the plant's steady state, or a note."""
        poles = np.linalg.eigvals(self.Fx)
        if np.max(poles.real) <= -pt.STABLE_TOL:
            return self.S, None, "open loop"
        if self.K is None:
            return None, None, ("the plant is not asymptotically stable and the scenario has "
                                "no [scenario.controller]")
        Acl = self.Fx - self.Fu @ self.K
        if np.max(np.linalg.eigvals(Acl).real) > -pt.STABLE_TOL:
            return None, None, "the closed loop with the scenario's K is not stable"
        return -np.linalg.solve(Acl, self.Fp), self.K, "closed loop"

    def run(self) -> Sensitivities:
        S_ss, K, how = self._steady()
        Kz = np.zeros((len(self.u0), len(self.x0))) if K is None else K
        traced: dict[str, Callable] = {}      # model → quantity, all compiled together
        for d in self.designs:
            E = _error_matrix(d)
            if E is not None:
                traced[f"{d.name}/err"] = (lambda m, E=E: E(m[0], m[2]))
            Phi = _phi(d, self._signal(d))
            if Phi is not None and S_ss is not None and self._faults():
                traced[f"{d.name}/gain"] = (lambda m, Phi=Phi: self._fault_gain(m, Phi, Kz))
            for name, f in (self._frequencies() if Phi is not None and S_ss is not None
                            else []):
                Phi_w = _phi(d, self._signal(d), 2j * np.pi * f)
                if Phi_w is not None:
                    traced[f"{d.name}/freq/{name}"] = (
                        lambda m, Phi_w=Phi_w, f=f, name=name:
                        self._frequency_gain(m, Phi_w, Kz, 2j * np.pi * f, name))

        def quantities(p):
            m = self._model(p)
            return {"model": m, **{k: fn(m) for k, fn in traced.items()}}
        val, der = self.jac(quantities)
        self.mats0, self.dmats = val.pop("model"), der.pop("model")
        rows = self._poles("plant poles", "plant pole", self.mats0[0], self.dmats[0])
        for d in self.designs:
            rows += self._design_rows(d, val, der, S_ss, Kz, how)
        swept = tuple(n for g, n in self._swept() if g == "parameters")
        return Sensitivities(plant=self.plant.name, file=self.spec.file,
                             parameters=dict(self.plant.parameters), swept=swept,
                             rows=tuple(rows))

    def _fault_gain(self, m, Phi, Kz):
        import jax.numpy as jnp

        faults = self._faults()
        A, B, C, D, E_f, D_f = m
        dx = -jnp.linalg.solve(A - B @ Kz, E_f[:, faults])
        return Phi @ jnp.concatenate([-Kz @ dx, (C - D @ Kz) @ dx + D_f[:, faults]])

    def _frequency_gain(self, m, Phi_w, Kz, s, input_name):
        """The phasor of the evaluated signal per unit sine of ``input_name`` (columns: the
        input, then each scenario fault) at s = jω on the plant at p, in closed loop:
        δx = (sI − A + B K)⁻¹ G, δu = U − K δx, δy = C δx + D δu + Y_f (module docstring)."""
        import jax.numpy as jnp

        A, B, C, D, E_f, D_f = m
        faults = self._faults()
        j = self.plant.inputs.index(input_name)
        m, q = B.shape[1], len(faults)
        U = jnp.concatenate([jnp.eye(m)[:, j:j + 1], jnp.zeros((m, q))], axis=1)
        G = jnp.concatenate([B[:, j:j + 1], E_f[:, faults]], axis=1)
        Y_f = jnp.concatenate([jnp.zeros((C.shape[0], 1)), D_f[:, faults]], axis=1)
        dx = jnp.linalg.solve(s * jnp.eye(A.shape[0]) - A + B @ Kz, G)
        du = U - Kz @ dx
        return Phi_w @ jnp.concatenate([du, C @ dx + D @ du + Y_f])

    def _frequencies(self) -> list[tuple[str, float]]:
        """(input, frequency [Hz]) of each sine among the scenario's inputs."""
        out = []
        for name, sig in ((self.spec.scenario or {}).get("inputs") or {}).items():
            if isinstance(sig, Mapping) and sig.get("type") == "sine" and \
                    name in self.plant.inputs and float(sig.get("frequency", 0.0)) > 0:
                out.append((name, float(sig["frequency"])))
        return out

    def _design_rows(self, d, val, der, S_ss, Kz, how) -> list[dict[str, Any]]:
        rows: list[dict[str, Any]] = []
        if f"{d.name}/err" in val:
            rows += self._poles(f"{d.name} error poles", f"{d.name} error pole",
                                val[f"{d.name}/err"], der[f"{d.name}/err"])
        else:
            rows.append(_skip(f"{d.name} error poles",
                              f"{d.name}: kind {d.kind!r} ({d.time}) is not covered"))
        sig = self._signal(d)
        Phi = _phi(d, sig)
        if Phi is None:
            return rows + [_skip(f"{d.name} bias", f"{d.name}: signal {sig!r} does not apply")]
        if S_ss is None:
            return rows + [_skip(f"{d.name} bias", f"bias of {d.name}: {how}")]
        du = -Kz @ S_ss                                  # ∂u_ss/∂p, ∂y_ss/∂p
        db = Phi @ np.vstack([du, self.hx @ S_ss + self.hu @ du + self.hp])
        rows += [self._row(f"{d.name} bias", f"{d.name} {sig}[{i}] bias", 0.0, db[i])
                 for i in range(len(db))]                # the bias is 0 at nominal
        if f"{d.name}/gain" in val:
            g0, dg = val[f"{d.name}/gain"], der[f"{d.name}/gain"]
            names = [self.plant.faults[j] for j in self._faults()]
            rows += [self._row(f"{d.name} fault gain", f"{d.name} {sig}[{i}] per unit {f}",
                               g0[i, j], dg[i, j])
                     for i in range(g0.shape[0]) for j, f in enumerate(names)]
        for inp, hz in self._frequencies():
            key = f"{d.name}/freq/{inp}"
            if key not in val:
                continue
            g0, dg = val[key], der[key]
            names = [inp] + [self.plant.faults[j] for j in self._faults()]
            for j, src in enumerate(names):
                grp = f"{d.name} {'input' if j == 0 else 'fault'} gain at {hz:g} Hz"
                rows += [self._row(grp, f"{d.name} {sig}[{i}] per unit {src} at {hz:g} Hz",
                                   g0[i, j], dg[i, j]) for i in range(g0.shape[0])]
        return rows

    def _poles(self, group, label, M0, dM):
        return [self._row(group, f"{label} {i + 1}", lam, dlam,
                          None if dlam is not None else
                          f"{label} {i + 1} ({lam:.4g}) is repeated: no derivative")
                for i, (lam, dlam) in enumerate(eigenvalue_derivatives(M0, dM))]

    def _row(self, group, quantity, value, deriv, note=None):
        value = complex(value)
        return {"group": group, "quantity": quantity,
                "value": value if value.imag else value.real,
                "derivative": None if deriv is None else
                {k: (complex(v) if np.iscomplexobj(v) and complex(v).imag else float(np.real(v)))
                 for k, v in zip(self.plant.parameter_names, np.ravel(deriv))},
                "note": note}

    def _signal(self, design) -> str:
        from symfdi.uncertainty.sweep import signals_of

        return signals_of(self.spec, [design])[design.name]

    def _faults(self) -> list[int]:
        """The scenario's fault channels (indices in the plant's faults), else all."""
        chans = [f.get("channel") for f in (self.spec.scenario or {}).get("faults") or []
                 if isinstance(f, Mapping)]
        idx = [self.plant.faults.index(c) for c in dict.fromkeys(chans)
               if c in self.plant.faults]
        return idx if chans else list(range(len(self.plant.faults)))

    def _swept(self):
        sw = self.spec.sweep
        if not isinstance(sw, Mapping):
            return []
        return [("parameters", k) for k in (sw.get("parameters") or {})]


def _skip(group: str, note: str) -> dict[str, Any]:
    return {"group": group, "quantity": group, "value": float("nan"), "derivative": None,
            "note": note}
