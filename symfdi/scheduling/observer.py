"""One scheduled observer: the designs of one observer at every grid point of a
scheduling variable σ, and the rule that turns them into one observer at any σ.

Two rules (docs/scheduling.md):

* ``"linear"`` — Luenberger and (steady-state) Kalman designs.  The plant
  model, the gain and the operating point of each grid point (A_j, B_j, C_j,
  D_j, L_j, x_op,j, u_op,j, y_op,j and the equilibrium residual r_op,j) are
  interpolated linearly in σ between the two grid points around it (σ is
  clamped to the grid: no extrapolation), and the observer at σ is the
  output-injection observer of those ([Thesis] Eq 4.20, the linearization
  family of [Rugh2000] §3)::

      δx = x̂ − x_op(σ),  δu = u − u_op(σ),  e = y − y_op(σ) − C(σ) δx − D(σ) δu
      x̂' = r_op(σ) + A(σ) δx + B(σ) δu + L(σ) e           (x̂[k+1] = x_op(σ) + … when discrete)
      r = e

  At a grid point this is exactly that point's design (the common form of
  :mod:`symfdi.observers.form` in absolute coordinates).
* ``"nearest"`` — every other kind (UIO, sliding-mode observers): the design
  of the grid point nearest σ is used as it is (the lower one at a tie), since
  an interpolated UIO loses (H C − I) E_d = 0 and an interpolated sliding-mode
  observer its canonical coordinates ([ChenPatton1999] ch. 3; [Edwards1998]).
  Each point's design is stored as its common form in absolute coordinates
  (:mod:`symfdi.export.operating`); at a switch from point i to point j the
  observer state is carried over so that the estimate x̂ does not jump
  (:meth:`ScheduledObserver.transfer`: z_j = C_x,j⁻¹ (x̂ − D_xu,j u − D_xy,j y)).

The frozen-observer check (:func:`frozen_stability`) computes, for the linear
rule, the poles of A(σ) − L(σ) C(σ) at every grid point and at every midpoint
with the interpolated matrices, and for the nearest rule each point's own
observer poles.  That every frozen observer is stable does **not** prove that
the observer is stable while σ moves (:data:`CAVEAT`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from symfdi._numerics import freeze
from symfdi.analysis.conditions import Condition
from symfdi.errors import ConditionError, SpecError
from symfdi.export.operating import observer_offsets
from symfdi.observers.base import Design
from symfdi.observers.form import is_recursive, observer_form

__all__ = ["ScheduledObserver", "assemble", "frozen_stability", "rule_for", "CAVEAT",
           "LINEAR_ARRAYS", "NEAREST_ARRAYS", "STABLE_TOL"]

#: Said wherever a frozen-stability check is reported (printed, and in the JSON).
CAVEAT = ("every frozen observer along the grid is stable (at the grid points and at the "
          "midpoints), which does not prove stability while the scheduling variable moves: "
          "a scheduled observer is known to stay stable only for slow enough variation "
          "[Rugh2000]; check it in simulation")

#: A continuous pole with real part above −STABLE_TOL (1/s), or a discrete one with
#: modulus above 1 − STABLE_TOL, is not asymptotically stable.
STABLE_TOL = 1e-9

#: The arrays of the linear rule, stacked over the grid (first axis).
LINEAR_ARRAYS = ("A", "B", "C", "D", "L", "x_op", "u_op", "y_op", "r_op")
#: The arrays of the nearest rule: each point's common form in absolute coordinates.
NEAREST_ARRAYS = ("A_z", "B_u", "B_y", "k_z", "C_x", "C_x_inv", "D_xu", "D_xy", "C", "D",
                  "k_y", "z0")
_INJECTION_ARRAYS = ("C_e", "D_e", "k_e", "S", "Gamma", "G_v", "delta")


def rule_for(design: Design) -> str:
    """``"linear"`` for a Luenberger or steady-state Kalman design, else ``"nearest"``."""
    if design.kind in ("luenberger", "kalman") and not is_recursive(design):
        return "linear"
    return "nearest"


@dataclass(frozen=True, eq=False)
class ScheduledObserver:
    """The designs of one observer over the grid of ``variable`` (module docstring).

    ``arrays`` maps each name of :data:`LINEAR_ARRAYS` or :data:`NEAREST_ARRAYS`
    (and, for a sliding-mode observer, its injection) to an array whose first
    axis runs over ``grid``; ``law`` is the injection's switching law (None for a
    linear kind); ``stability`` the frozen-observer records; ``comparison`` the
    fixed-vs-scheduled false-alarm counts when they were computed.
    """

    name: str
    kind: str
    variable: str
    role: str
    grid: np.ndarray
    rule: str
    designs: tuple[Design, ...]
    arrays: Mapping[str, np.ndarray]
    law: str | None
    stability: tuple[Mapping[str, Any], ...] = ()
    comparison: Mapping[str, Any] | None = None
    #: ``time`` and ``sample_time`` of an observer read from arrays only (npz, mat:
    #: :func:`symfdi.scheduling.load_scheduled`), which has no ``designs``.
    info: Mapping[str, Any] | None = None

    # -- what it is -------------------------------------------------------------
    @property
    def time(self) -> str:
        return self.designs[0].time if self.designs else self.info["time"]

    @property
    def sample_time(self) -> float | None:
        return self.designs[0].sample_time if self.designs else self.info["sample_time"]

    @property
    def caveat(self) -> str:
        """What the frozen-observer check does not prove (:data:`CAVEAT`)."""
        return CAVEAT

    @property
    def plant(self):
        """The linear model of the first grid point (its names and sizes); None for an
        observer read from arrays only."""
        return self.designs[0].plant if self.designs else None

    @property
    def sizes(self) -> tuple[int, int, int, int]:
        """(n_z, m, p, n): the lengths of z, u, y and x̂."""
        a = self.arrays
        if self.rule == "nearest":
            return a["z0"].shape[1], a["B_u"].shape[2], a["C"].shape[1], a["C_x"].shape[1]
        return a["x_op"].shape[1], a["B"].shape[2], a["C"].shape[1], a["A"].shape[1]

    # -- where σ is ---------------------------------------------------------------
    def segment(self, sigma: float) -> tuple[int, float]:
        """(j, w): σ (clamped to the grid) lies between grid[j] and grid[j + 1] at
        weight w ∈ [0, 1] (w = 0 for a one-point grid)."""
        g = self.grid
        if len(g) == 1:
            return 0, 0.0
        s = min(max(float(sigma), float(g[0])), float(g[-1]))
        j = min(int(np.searchsorted(g, s, side="right")) - 1, len(g) - 2)
        return j, (s - float(g[j])) / (float(g[j + 1]) - float(g[j]))

    def point(self, sigma: float) -> int:
        """The index of the grid point nearest σ (the lower one at a tie)."""
        j, w = self.segment(sigma)
        return j + 1 if w > 0.5 else j

    def at(self, sigma: float) -> dict[str, np.ndarray]:
        """The arrays in use at σ: interpolated (linear rule) or the nearest point's."""
        if self.rule == "nearest":
            j = self.point(sigma)
            return {k: v[j] for k, v in self.arrays.items()}
        j, w = self.segment(sigma)
        if w == 0.0:
            return {k: v[j] for k, v in self.arrays.items()}
        return {k: (1.0 - w) * v[j] + w * v[j + 1] for k, v in self.arrays.items()}

    # -- running it ---------------------------------------------------------------
    def frozen(self, sigma: float):
        """The observer frozen at σ: a function (z, u, y) → (z_next | z_dot, x̂, r)."""
        M = self.at(sigma)
        discrete = self.time == "discrete"
        if self.rule == "linear":
            A, B, C, D, L = (M[k] for k in ("A", "B", "C", "D", "L"))

            def step(z, u, y):
                dx, du = z - M["x_op"], u - M["u_op"]
                e = y - M["y_op"] - C @ dx - D @ du
                out = A @ dx + B @ du + L @ e + M["r_op"]
                return (out + M["x_op"] if discrete else out), z.copy(), e
            return step
        law = self.law

        def step(z, u, y):
            out = M["A_z"] @ z + M["B_u"] @ u + M["B_y"] @ y + M["k_z"]
            if law is not None:
                s = M["S"] @ (M["C_e"] @ z + M["D_e"] @ u - y + M["k_e"])
                out = out + M["G_v"] @ (M["Gamma"] @ _switch(law, s, float(M["delta"])))
            x_hat = M["C_x"] @ z + M["D_xu"] @ u + M["D_xy"] @ y
            return out, x_hat, y - M["C"] @ x_hat - M["D"] @ u - M["k_y"]
        return step

    def step(self, sigma: float, z, u, y):
        """(z_next | z_dot, x̂, r) of the observer at σ (what the generated C computes)."""
        f = self.frozen(sigma)
        return f(*(np.asarray(a, dtype=float).reshape(-1) for a in (z, u, y)))

    def transfer(self, i: int, j: int, z, u, y) -> np.ndarray:
        """The state at point ``j`` with the estimate x̂ that state ``z`` gives at point
        ``i`` (nearest rule; the linear rule's state is x̂ itself)."""
        z, u, y = (np.asarray(a, dtype=float).reshape(-1) for a in (z, u, y))
        if self.rule == "linear" or i == j:
            return z.copy()
        a = self.arrays
        return self.state_for(j, a["C_x"][i] @ z + a["D_xu"][i] @ u + a["D_xy"][i] @ y, u, y)

    def state_for(self, j: int, x_hat, u, y) -> np.ndarray:
        """The state that gives the estimate ``x_hat`` at grid point ``j`` (the
        linear rule's state is x̂ itself)."""
        x_hat, u, y = (np.asarray(a, dtype=float).reshape(-1) for a in (x_hat, u, y))
        if self.rule == "linear":
            return x_hat.copy()
        a = self.arrays
        return a["C_x_inv"][j] @ (x_hat - a["D_xu"][j] @ u - a["D_xy"][j] @ y)

    def rate(self) -> float:
        """The fastest rate [1/s] of the frozen observers (their spectral radius and, for
        a boundary-layer injection, its gain ‖C_e G_v Γ‖ ‖S‖ / δ): the step of a
        continuous-time integration of it must stay below about 1/rate."""
        out = 0.0
        if not self.designs:
            return self._array_rate()
        for fm in (observer_form(d) for d in self.designs):
            out = max(out, float(np.max(np.abs(np.linalg.eigvals(fm.A_z)), initial=0.0)))
            if fm.injection is not None and np.isfinite(fm.injection.lipschitz):
                out = max(out, fm.injection.lipschitz)
        return out


    def _array_rate(self) -> float:
        """:meth:`rate` from the arrays: the spectral radius of A − L C or A_z per grid
        point and the boundary layer's gain ‖C_e G_v Γ‖ ‖S‖ / δ."""
        a, out = self.arrays, 0.0
        for j in range(len(self.grid)):
            F = a["A"][j] - a["L"][j] @ a["C"][j] if self.rule == "linear" else a["A_z"][j]
            out = max(out, float(np.max(np.abs(np.linalg.eigvals(F)), initial=0.0)))
            if self.law is not None and float(a["delta"][j]) > 0:
                out = max(out, float(np.linalg.norm(a["C_e"][j] @ a["G_v"][j] @ a["Gamma"][j], 2)
                                     * np.linalg.norm(a["S"][j], 2) / float(a["delta"][j])))
        return out


def _switch(law: str, s: np.ndarray, delta: float) -> np.ndarray:
    from symfdi.observers.form import switching_law

    return switching_law(law, s, delta)


# -- building one ---------------------------------------------------------------------
def _linear_arrays(d: Design) -> dict[str, np.ndarray]:
    pl = d.plant
    return {"A": pl.A, "B": pl.B, "C": pl.C, "D": pl.D, "L": np.asarray(d.matrices["L"]),
            "x_op": pl.x_op, "u_op": pl.u_op, "y_op": pl.y_op, "r_op": pl.residual_op}


def _nearest_arrays(d: Design) -> tuple[dict[str, np.ndarray], str | None]:
    fm = observer_form(d)
    if fm.recursion is not None:
        raise SpecError(f"observer {d.name!r}: a recursive Kalman filter (steady = false) "
                        "cannot be scheduled; use steady = true (its steady-state gain "
                        "is interpolated)", key=f"observers.{d.name}.steady")
    off = observer_offsets(d, "absolute", fm)
    out = {"A_z": fm.A_z, "B_u": fm.B_u, "B_y": fm.B_y, "k_z": off.k_z, "C_x": fm.C_x,
           "C_x_inv": np.linalg.inv(fm.C_x), "D_xu": fm.D_xu, "D_xy": fm.D_xy,
           "C": d.plant.C, "D": d.plant.D, "k_y": off.k_y, "z0": off.z0}
    inj = fm.injection
    if inj is None:
        return out, None
    out.update(C_e=inj.C_e, D_e=inj.D_e, k_e=off.k_e, S=inj.S, Gamma=inj.Gamma, G_v=inj.G_v,
               delta=np.array(float(inj.delta)))
    return out, inj.law


def assemble(name: str, variable: str, role: str, grid: Sequence[float],
             designs: Sequence[Design], *, check: bool = True) -> ScheduledObserver:
    """The scheduled observer of ``designs`` (one per value of ``grid``, increasing).

    With ``check`` the frozen observers must be stable (:func:`frozen_stability`);
    an unstable one raises :class:`ConditionError` (exit 3) naming σ and the pole.
    """
    designs = tuple(designs)
    grid = np.asarray(grid, dtype=float).reshape(-1)
    if len(designs) != len(grid) or not designs:
        raise SpecError(f"needs one design per grid value, got {len(designs)} designs for "
                        f"{len(grid)} values", key="designs")
    if len(grid) > 1 and not np.all(np.diff(grid) > 0):
        raise SpecError("the grid must be strictly increasing", key="grid")
    kinds = {(d.kind, d.time) for d in designs}
    if len(kinds) != 1:
        raise SpecError(f"the designs of {name!r} differ in kind or time: {sorted(kinds)}",
                        key="designs")
    rule = rule_for(designs[0])
    law = None
    per_point = []
    for d in designs:
        if rule == "linear":
            per_point.append(_linear_arrays(d))
        else:
            arrays, law = _nearest_arrays(d)
            per_point.append(arrays)
    arrays = {}
    for k in per_point[0]:
        shapes = {np.shape(a[k]) for a in per_point}
        if len(shapes) != 1:
            raise SpecError(f"the designs of {name!r} differ in the shape of {k}: "
                            f"{sorted(shapes)}", key=f"designs.{k}")
        arrays[k] = freeze(np.stack([np.asarray(a[k], dtype=float) for a in per_point]))
    obs = ScheduledObserver(name, designs[0].kind, variable, role, grid, rule, designs,
                            MappingProxyType(arrays), law)
    records = frozen_stability(obs)
    if check:
        bad = [r for r in records if not r["stable"]]
        if bad:
            raise ConditionError(name, [_unstable(obs, r) for r in bad])
    return ScheduledObserver(name, obs.kind, variable, role, grid, rule, designs,
                             obs.arrays, law, tuple(records))


def frozen_stability(obs: ScheduledObserver) -> list[dict[str, Any]]:
    """The frozen observer's poles at every grid point and (linear rule) every midpoint:
    ``{"sigma", "where", "poles", "stable"}`` records in σ order."""
    out = []
    where = [(float(g), "grid point") for g in obs.grid]
    if obs.rule == "linear":
        mids = [(float(a + b) / 2.0, "midpoint") for a, b in zip(obs.grid[:-1], obs.grid[1:])]
        where = sorted(where + mids)
    discrete = obs.time == "discrete"
    for s, kind in where:
        if obs.rule == "linear":
            M = obs.at(s)
            poles = np.linalg.eigvals(M["A"] - M["L"] @ M["C"])
        else:
            poles = np.asarray(obs.designs[obs.point(s)].observer_poles, dtype=complex)
        poles = sorted((complex(z) for z in poles), key=lambda z: (z.real, z.imag))
        worst = max((abs(z) - 1.0 if discrete else z.real for z in poles), default=-np.inf)
        out.append({"sigma": s, "where": kind, "poles": poles,
                    "stable": bool(worst < -STABLE_TOL)})
    return out


def _unstable(obs: ScheduledObserver, rec: Mapping[str, Any]) -> Condition:
    discrete = obs.time == "discrete"
    z = max(rec["poles"], key=lambda v: abs(v) if discrete else v.real)
    j, _ = obs.segment(rec["sigma"])
    between = (f"; add grid points between {obs.grid[j]:.6g} and {obs.grid[j + 1]:.6g}"
               if rec["where"] == "midpoint" else "")
    bound = "|z| < 1" if discrete else "Re < 0"
    return Condition(f"frozen observer stable at {obs.variable} = {rec['sigma']:.6g} "
                     f"({rec['where']})", False,
                     f"pole {z:.6g} of A(sigma) - L(sigma) C(sigma) is not in {bound}"
                     + between if obs.rule == "linear" else
                     f"observer pole {z:.6g} is not in {bound}")
