"""The per-point work of a sweep chunk, batched (docs/sweep.md, "Batching").

* **Detection runs**: the scenario at every point of a chunk is prepared as
  :func:`symfdi.api.simulate` prepares it (the plant's engine at the point,
  the nominal designs, thresholds and controller gain held), and the points
  whose engines share their structure (nonlinear plant, internal steps per
  sample, observers) are simulated together: the engine's sample step
  (:meth:`symfdi.simulation.engine.Engine.step`) scanned over time
  (:func:`symfdi.simulation.batch.scan_run`) and ``jax.vmap``-ped over the
  points, with the plant's parameters, operating point and initial values as
  the mapped arguments.  Each point's trace is then evaluated by
  :func:`symfdi.simulation.run.simulate` itself (thresholds, alarms, delays).
  A linear-model scenario, or a point whose engine differs, runs on its own.
* **Error poles**: ``np.linalg.eigvals`` on the stack of the chunk's error
  matrices (:func:`symfdi.uncertainty.point.error_poles`).

Only the batching differs from the per-point code: the traces agree to
rounding (vmap changes XLA's order of operations), the detection outcomes
(thresholds, alarms, delays in samples) are the same.
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from symfdi.errors import SpecError, SymfdiError
from symfdi.uncertainty import point as pt

__all__ = ["detection_runs", "prepared", "batched_poles"]


class _Replay:
    """An engine whose :meth:`run` returns a trace computed beforehand (the batch's)."""

    def __init__(self, engine, trace):
        self._engine, self._trace_done = engine, trace

    def __getattr__(self, name):
        return getattr(self._engine, name)

    def run(self, *args, **kwargs):
        return self._trace_done


def prepared(plant, designs, scenario: Mapping[str, Any], base_dir):
    """``(Scenario, Setup, designs)`` of ``scenario`` on ``plant``, as
    :func:`symfdi.api.simulate` builds them."""
    from symfdi.api import _API_FILE, _spec, _with_observers
    from symfdi.simulation.run import prepare
    from symfdi.simulation.scenario import parse_scenario

    sc = copy.deepcopy(dict(scenario))
    names = sc.get("observers")
    if names is not None:
        designs = [d for d in designs if d.name in names]
    file = str(Path(base_dir) / _API_FILE) if base_dir is not None else None
    spec = _with_observers(_spec(plant, {}, sc, file=file or _API_FILE),
                           {d.name: {"kind": d.kind, "time": d.time} for d in designs})
    parsed = parse_scenario(spec.scenario, spec, file=file)
    return parsed, prepare(parsed, designs), designs


def _key(setup):
    """What the engines of one batch share (None: not batched)."""
    e = setup.engine
    if e.nonlinear is None or e.jax_plant is None:
        return None
    return (e.substeps, e.h, e.NX, e.NV, setup.base.samples,
            None if e.K_c is None else e.K_c.tobytes(), e.P_w.tobytes())


def _batched_fn(template, symbolic):
    """jit(vmap) of one run of ``template``'s scan with the plant's parameters p, its
    operating point x_op and initial values as the mapped arguments."""
    import jax

    from symfdi.simulation.batch import scan_run

    jp = symbolic.jax()
    (s_uc, *_), _ = template._w_slices()

    def collect(X, zd, wv, y, rs, xh, nu_prev, aux):
        return (X[:template.n], wv[s_uc], y, tuple(rs), tuple(xh), nu_prev), aux

    def one(p, x_op, X0, zd0, filt0, xs):
        e = copy.copy(template)
        e.jax_plant = (lambda x, u, d, w: jp.f(x, u, d, w, p),
                       lambda x, u, d, w: jp.h(x, u, d, w, p))
        e.x_op = x_op
        return scan_run(e, X0, zd0, filt0, xs, collect)
    return jax.jit(jax.vmap(one))


def _traces(cache: dict, symbolic, group: Sequence[tuple[Any, Any]]):
    """The traces of the points ``group`` = [(plant, setup)], simulated together."""
    import jax
    import jax.numpy as jnp

    from symfdi.simulation.batch import compilation_cache

    compilation_cache()
    with jax.enable_x64(True):
        key = _key(group[0][1])
        fn = cache.get(key)
        if fn is None:
            fn = cache[key] = _batched_fn(group[0][1].engine, symbolic)
        args = [[], [], [], [], [], []]
        for plant, s in group:
            X0, zd0, filt0 = s.engine.initial(s.x0, s.xhat0, s.base)
            ex = s.base
            for a, v in zip(args, (plant.parameter_vector, s.engine.x_op, X0, tuple(zd0),
                                   filt0, (ex.u_ref, ex.d, ex.f_in, ex.f, ex.f_y, ex.v,
                                           ex.w))):
                a.append(v)
        pad = _padded(len(group)) - len(group)
        stacked = [jax.tree_util.tree_map(lambda *v: jnp.asarray(np.stack(v)),
                                          *(a + [a[-1]] * pad)) for a in args]
        with np.errstate(over="ignore", invalid="ignore"):
            out = jax.tree_util.tree_map(np.asarray, fn(*stacked))
    xs, us, ys, rs, xh, nu = out
    return [s.engine._trace(s.base, xs[k], us[k], ys[k], [r[k] for r in rs],
                            [x[k] for x in xh], nu[k]) for k, (_, s) in enumerate(group)]


def detection_runs(ctx, plants: Sequence[Any], scenario: Mapping[str, Any]) -> list[Any]:
    """The scenario's run at each of ``plants`` with ``ctx``'s nominal designs (a
    SimulationResult, or the one-line reason it did not finish), batched where the
    engines allow (module docstring)."""
    from symfdi.simulation.run import simulate

    base_dir = Path(ctx.spec.file).parent
    cache = ctx.__dict__.setdefault("_batched_runs", {})
    out: list[Any] = [None] * len(plants)
    groups: dict[Any, list[int]] = {}
    setups = {}
    for k, plant in enumerate(plants):
        try:
            setups[k] = prepared(plant, ctx.designs, scenario, base_dir)
        except SymfdiError as exc:
            out[k] = pt.failure_note(exc)
            continue
        groups.setdefault(_key(setups[k][1]), []).append(k)
    for key, idx in groups.items():
        traces = (_traces(cache, ctx.spec.symbolic, [(plants[k], setups[k][1]) for k in idx])
                  if key is not None else [None] * len(idx))
        for k, trace in zip(idx, traces):
            sc, setup, designs = setups[k]
            if trace is not None:
                setup = dataclasses.replace(setup, engine=_Replay(setup.engine, trace))
            try:
                out[k] = simulate(sc, designs, setup=setup)
            except SymfdiError as exc:
                if isinstance(exc, SpecError) and plants[k] is ctx.spec.symbolic:
                    raise
                out[k] = pt.failure_note(exc)
    return out


def batched_poles(mats: Sequence[np.ndarray]) -> list[list[complex]]:
    """The sorted eigenvalues of each matrix of ``mats`` (one LAPACK call per shape)."""
    out: list[list[complex]] = [None] * len(mats)      # type: ignore[list-item]
    by_shape: dict[tuple, list[int]] = {}
    for k, M in enumerate(mats):
        by_shape.setdefault(np.shape(M), []).append(k)
    for idx in by_shape.values():
        lam = np.linalg.eigvals(np.stack([mats[k] for k in idx]))
        for k, z in zip(idx, lam):
            out[k] = pt._sorted(z)
    return out


# -- the linearizations, steady states, error poles and biases of a chunk ------------------
@dataclasses.dataclass
class PointParts:
    """What :meth:`symfdi.uncertainty.sweep._Context.evaluate` needs of one point,
    computed for the whole chunk: ``lin`` (a LinearModel, or the SymfdiError its
    linearization raised), ``poles``, ``steady`` (u, y, how), per design ``error_poles``
    and ``bias``."""

    lin: Any
    poles: list | None = None
    steady: tuple | None = None
    error_poles: dict | None = None
    bias: dict | None = None

    def linear(self):
        if isinstance(self.lin, Exception):
            raise self.lin
        return self.lin


def _jax_fns(ctx):
    """The chunk's compiled functions (cached on ``ctx``): the Jacobians and values of the
    plant's equations at a stack of points, and the closed-loop Newton iteration."""
    fns = ctx.__dict__.get("_batched_fns")
    if fns is not None:
        return fns
    import jax
    import jax.numpy as jnp
    from jax import lax

    jp = ctx.spec.symbolic.jax()
    w0 = jnp.zeros(len(ctx.spec.symbolic.faults))

    def lin(x, u, d, p):
        args = (x, u, d, w0, p)
        return tuple(jax.jacfwd(fn, i)(*args) for fn in (jp.f, jp.h) for i in range(4)) + \
            (jp.f(*args), jp.h(*args))

    def newton(x, xr, u_ref, d, p, K):
        F = lambda x: jp.f(x, u_ref - K @ (x - xr), d, w0, p)     # noqa: E731

        def body(c):
            k, x, _ = c
            step = jnp.linalg.solve(jax.jacfwd(F)(x), -F(x))
            xn = x + step
            return k + 1, xn, jnp.linalg.norm(step) <= pt.NEWTON_RTOL * (
                1.0 + jnp.linalg.norm(xn))
        _, x, _ = lax.while_loop(lambda c: (c[0] < pt.NEWTON_STEPS) & ~c[2], body,
                                 (0, x, False))
        u = u_ref - K @ (x - xr)
        args = (x, u, d, w0, p)
        return x, u, jp.f(*args), jp.h(*args), jax.jacfwd(jp.f, 0)(*args), \
            jax.jacfwd(jp.f, 1)(*args)
    fns = ctx._batched_fns = (jax.jit(jax.vmap(lin)),
                              jax.jit(jax.vmap(newton, in_axes=(0, None, 0, 0, 0, None))))
    return fns


def _padded(n: int) -> int:
    """The batch size a chunk of n points is run at: the next power of two (at least 8),
    so that a sweep compiles its batched functions for a few sizes only."""
    return max(8, 1 << (n - 1).bit_length())


def _stack(rows):
    """The rows stacked per argument, padded by repeating the last (:func:`_padded`)."""
    rows = list(rows) + [rows[-1]] * (_padded(len(rows)) - len(rows))
    return [np.stack(v) for v in zip(*rows)]


def _linearizations(ctx, plants) -> list[PointParts]:
    """Each plant's linearization as :meth:`SymbolicPlant.linearize` makes it (the
    equilibrium solved by CasADi, the kinks refused), the Jacobians from one vmapped
    JAX call."""
    from symfdi.models.linear import LinearModel

    sym = ctx.spec.symbolic
    parts, todo = [], []
    for k, plant in enumerate(plants):
        try:
            point = plant.equilibrium()
            plant._refuse_kinks(point)
        except SymfdiError as exc:
            parts.append(PointParts(exc))
            continue
        parts.append(PointParts(point))
        todo.append(k)
    if not todo:
        return parts
    vec = lambda point, names: np.array([point.get(s, 0.0) for s in names])  # noqa: E731
    rows = [(vec(parts[k].lin, sym.states), vec(parts[k].lin, sym.inputs),
             vec(parts[k].lin, sym.unknown_inputs), plants[k].parameter_vector) for k in todo]
    lin_fn, _ = _jax_fns(ctx)
    out = [np.asarray(a) for a in lin_fn(*_stack(rows))]
    for j, k in enumerate(todo):
        A, B, E_d, E_f, C, D, _, D_f, F, y = (a[j] for a in out)
        mats = {"A": A, "B": B, "E_d": E_d, "E_f": E_f, "C": C, "D": D, "D_f": D_f}
        if not all(np.all(np.isfinite(M)) for M in mats.values()):
            try:      # linearize's own refusal, with its message (or its finite result)
                parts[k] = PointParts(plants[k].linearize())
            except SymfdiError as exc:
                parts[k] = PointParts(exc)
            continue
        plant, point = plants[k], parts[k].lin
        parts[k].lin = LinearModel.from_matrices(
            A, B, C, D, E_d, E_f, D_f, states=plant.states, inputs=plant.inputs,
            unknown_inputs=plant.unknown_inputs, faults=plant.faults, outputs=plant.outputs,
            name=plant.name, sample_time=plant.sample_time, operating_point=point,
            parameters=dict(plant.parameters),
            output_point=dict(zip(plant.outputs, y.tolist())),
            equilibrium_residual=dict(zip(plant.states, F.tolist())))
    return parts


def _steady_states(ctx, plants, parts) -> None:
    """Each point's steady state (:func:`symfdi.uncertainty.point.steady_state`), the
    closed-loop Newton iterations of the chunk in one vmapped call."""
    starts = {}
    for k, part in enumerate(parts):
        if isinstance(part.lin, Exception):
            continue
        s = pt.steady_start(plants[k], part.lin, ctx.K, ctx.x_op, poles=part.poles)
        if isinstance(s, tuple):
            part.steady = s
        else:
            starts[k] = s
    if not starts:
        return
    sym = ctx.spec.symbolic
    first = next(iter(starts.values()))
    rows = [(s["x"], s["u_ref"], np.array([s["op"].get(k, 0.0) for k in sym.unknown_inputs]),
             plants[k].parameter_vector) for k, s in starts.items()]
    X, U_ref, Dd, P = _stack(rows)
    _, newton = _jax_fns(ctx)
    out = [np.asarray(a) for a in newton(X, first["x_ref"], U_ref, Dd, P, first["K"])]
    for j, k in enumerate(starts):
        x, u, f, y, A, B = (a[j] for a in out)
        parts[k].steady = pt.closed_loop_verdict(x, u, f, y, A, B, first["K"])


def _observers(ctx, parts) -> None:
    """Each design's error poles and bias at every point of the chunk: its error matrices
    stacked (vmapped), one eigenvalue call; its steady-state equations factored once."""
    import jax

    from symfdi.uncertainty.sensitivity import _error_matrix

    ok = [p for p in parts if not isinstance(p.lin, Exception)]
    for part in ok:
        part.error_poles, part.bias = {}, {}
    if not ok:
        return
    A = np.stack([p.lin.A for p in ok])
    C = np.stack([p.lin.C for p in ok])
    for d in ctx.designs:
        E = _error_matrix(d)
        if E is None:
            for part in ok:
                part.error_poles[d.name] = pt.error_poles(d, pt.model_for(d, part.lin))
        else:
            fn = ctx.__dict__.setdefault("_batched_err", {}).get(d.name)
            if fn is None:
                fn = ctx._batched_err[d.name] = jax.jit(jax.vmap(E))
            for part, z in zip(ok, batched_poles(list(np.asarray(fn(A, C))))):
                part.error_poles[d.name] = z
        steady = [p for p in ok if p.steady[0] is not None]
        if steady:
            pl = d.plant
            u_op = np.array([pl.operating_point.get(k, 0.0) for k in pl.inputs])
            y_op = np.array([pl.output_point.get(k, 0.0) for k in pl.outputs])
            DU = np.stack([np.asarray(p.steady[0], dtype=float) - u_op for p in steady], 1)
            DY = np.stack([np.asarray(p.steady[1], dtype=float) - y_op for p in steady], 1)
            for part, b in zip(steady, pt.bias_columns(d, DU, DY, ctx.signals[d.name])):
                part.bias[d.name] = b


def chunk_parts(ctx, plants) -> list[PointParts]:
    """:class:`PointParts` of every plant of a chunk (module docstring)."""
    parts = _linearizations(ctx, plants)
    lins = [p for p in parts if not isinstance(p.lin, Exception)]
    for p, z in zip(lins, batched_poles([p.lin.A for p in lins])):
        p.poles = z
    _steady_states(ctx, plants, parts)
    _observers(ctx, parts)
    return parts
