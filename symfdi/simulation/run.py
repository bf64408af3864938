"""Scenario + designs → one simulated run, thresholds, decisions (:func:`simulate`).

This is the layer between a checked :class:`~symfdi.simulation.scenario.Scenario`
and the engine: it builds the plant callables (CasADi functions of the
symbolic plant for numpy, its JAX functions for batched runs), the
exogenous signals on the grid, the state-feedback controller, the observers'
simulation forms, and then evaluates every observer's residual against its
threshold and applies the decision table.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from symfdi.errors import NonFiniteError, SpecError
from symfdi.observers.base import Design
from symfdi.simulation.engine import Engine, Exogenous, Trace
from symfdi.simulation.forms import SimulationForm, observer_form
from symfdi.simulation.residuals import (evaluate, isolate, residual_signal, signal_map,
                                         threshold_for_rate)
from symfdi.simulation.scenario import Scenario

__all__ = ["Setup", "prepare", "simulate", "exogenous", "monte_carlo", "MonteCarlo",
           "check_finite"]


@dataclass(frozen=True, eq=False)
class Setup:
    """Everything a run needs, prepared once (engine, signals, initial values)."""

    scenario: Scenario
    engine: Engine
    forms: tuple[SimulationForm, ...]
    base: Exogenous                 # deterministic signals + the scenario's own noise draw
    clean: Exogenous                # deterministic signals (faults included), no noise
    x0: np.ndarray
    xhat0: Mapping[str, np.ndarray]
    noise_model: Any

    @property
    def fault_free(self) -> Exogenous:
        """The deterministic signals without faults and without noise."""
        c = self.clean
        return c.replace(f_in=np.zeros_like(c.f_in), f=np.zeros_like(c.f),
                         f_y=np.zeros_like(c.f_y))

    def with_scenario(self, scenario: Scenario) -> "Setup":
        """This setup (its engine, compiled once) for a scenario that differs only in its
        signals: inputs, unknown inputs, noise, faults, initial state, thresholds,
        isolation.  The grid, model, observers, their settings and the controller must
        be the same (checked)."""
        old = self.scenario
        for key in ("sample_time", "samples", "model", "observers", "substeps", "controller",
                    "filters"):
            if key == "controller":
                a, b = old.controller, scenario.controller
                same = (a is None) == (b is None) and (a is None or
                                                       np.array_equal(a["K"], b["K"]))
            elif key == "filters":     # the engine filters the injection: same filters
                same = all(old.setting(fm.name).filter == scenario.setting(fm.name).filter
                           for fm in self.forms)
            else:
                same = getattr(old, key) == getattr(scenario, key)
            if not same:
                raise SpecError(f"differs from the run whose simulator is reused in {key!r}; "
                                "only the signals (inputs, unknown inputs, noise, faults, "
                                "initial state, thresholds, isolation) may change",
                                key=f"scenario.{key}", file=scenario.file)
        base = exogenous(scenario)
        clean = exogenous(scenario, noise=False).replace(u_ref=base.u_ref)
        x0 = np.array([scenario.initial_state[s] for s in scenario.plant.states])
        xhat0 = {}
        for fm in self.forms:
            dp = fm.design.plant
            est = scenario.setting(fm.name).initial_estimate
            xhat0[fm.name] = np.array([est.get(s, scenario.initial_state.get(
                s, dp.operating_point.get(s, 0.0))) for s in dp.states])
        return Setup(scenario, self.engine, self.forms, base, clean, x0, xhat0,
                     self.noise_model)

    def batch(self, *, faults: bool = False):
        """A :class:`~symfdi.simulation.batch.BatchSimulator` of this scenario's
        noise realizations, fault-free unless ``faults``, evaluating every
        observer on its scenario signal."""
        from symfdi.simulation.batch import BatchSimulator

        return BatchSimulator(self.engine, self.clean if faults else self.fault_free,
                              self.noise_model, self.x0, self.xhat0, _signals(self))


def _select(scenario: Scenario, designs) -> list[Design]:
    if isinstance(designs, Mapping):
        designs = list(designs.values())
    designs = list(designs)
    by_name = {d.name: d for d in designs}
    if scenario.observers is None:
        return designs
    missing = [o for o in scenario.observers if o not in by_name]
    if missing:
        raise SpecError(f"no design for observer(s) {', '.join(missing)}",
                        key="scenario.observers", file=scenario.file)
    return [by_name[o] for o in scenario.observers]


def _plant_callables(symbolic):
    """numpy f(x, u, d, w) and h(x, u, d, w) from the symbolic plant's CasADi functions."""
    F, H = symbolic.casadi_functions()
    p = symbolic.parameter_vector

    def f(x, u, d, w):
        return F(x, u, d, w, p).full().ravel()

    def h(x, u, d, w):
        return H(x, u, d, w, p).full().ravel()

    return f, h


def _jax_callables(symbolic):
    jp = symbolic.jax()

    def f(x, u, d, w):
        return jp.f(x, u, d, w, jp.p)

    def h(x, u, d, w):
        return jp.h(x, u, d, w, jp.p)

    return f, h


def exogenous(scenario: Scenario, *, noise: bool = True, faults: bool = True) -> Exogenous:
    """The scenario's signals on the grid (absolute values), its noise drawn from
    ``numpy.random.default_rng(noise.seed)``."""
    P = scenario.plant
    t = scenario.t
    K = scenario.samples
    op = P.operating_point

    def column(sigs, name):
        sig = sigs.get(name)
        if sig is None:
            return np.full(K, op.get(name, 0.0))
        if sig.kind == "noise" and not noise:
            return np.full(K, sig.mean)
        return sig.evaluate(t)

    u = (np.column_stack([column(scenario.inputs, s) for s in P.inputs]) if P.m
         else np.zeros((K, 0)))
    d = (np.column_stack([column(scenario.unknown_inputs, s) for s in P.unknown_inputs])
         if P.unknown_inputs else np.zeros((K, 0)))
    f_in = np.zeros((K, P.m))
    f = np.zeros((K, P.E_f.shape[1]))
    f_y = np.zeros((K, P.p))
    if faults:
        for fs in scenario.faults:
            val = fs.profile.evaluate(t, scenario.sample_time)
            {"input": f_in, "fault": f, "output": f_y}[fs.route][:, fs.index] += val
    rng = np.random.default_rng(scenario.noise_seed)
    v = rng.standard_normal((K, P.p)) * scenario.measurement_std
    w = rng.standard_normal((K, P.n)) * scenario.process_std
    if not noise:
        v, w = np.zeros_like(v), np.zeros_like(w)
    return Exogenous(u, d, f_in, f, f_y, v, w)


def prepare(scenario: Scenario, designs, *, substeps: int | None = None,
            max_memory: int | str | None = None, max_work: int | None = None) -> Setup:
    """Build the engine, signals and initial values of ``scenario`` for ``designs``.

    The memory and work the simulation will need are checked first
    (:func:`~symfdi.simulation.limits.check_limits`, with ``max_memory`` bytes or a
    size such as ``"2G"``, ``max_work`` internal steps); every refusal names the
    spec file.
    """
    try:
        return _prepare(scenario, designs, substeps, max_memory, max_work)
    except SpecError as exc:
        raise (exc.located(file=scenario.file) if exc.file is None else exc) from None


def _prepare(scenario: Scenario, designs, substeps, max_memory, max_work) -> Setup:
    from symfdi.simulation.batch import NoiseModel
    from symfdi.simulation.limits import check_limits

    chosen = _select(scenario, designs)
    forms = tuple(observer_form(d) for d in chosen)
    for fm in forms:        # an evaluated signal the observer cannot give: refused now
        signal_map(fm, scenario.setting(fm.name).signal)
    P = scenario.plant
    nonlinear = jaxp = None
    y_op = None
    sym = scenario.symbolic
    if sym is not None:
        op = dict(P.operating_point)
        y_op = sym.evaluate(op)[1]
        if scenario.model == "nonlinear":
            nonlinear = _plant_callables(sym)
            jaxp = _jax_callables(sym)
    K_c = scenario.controller["K"] if scenario.controller is not None else None
    filters = {nm: st.filter for nm, st in scenario.settings.items()}
    engine = Engine(P, forms, scenario.sample_time, nonlinear=nonlinear, y_op=y_op, K_c=K_c,
                    substeps=scenario.substeps if substeps is None else substeps,
                    injection_filter=filters, jax_plant=jaxp)
    check_limits(scenario, engine, max_memory=max_memory, max_work=max_work)
    x0 = np.array([scenario.initial_state[s] for s in P.states])
    xhat0 = {}
    for fm in forms:
        dp = fm.design.plant
        est = scenario.setting(fm.name).initial_estimate
        # default: the observer starts at the plant's initial state (known initial condition)
        xhat0[fm.name] = np.array([est.get(s, scenario.initial_state.get(
            s, dp.operating_point.get(s, 0.0))) for s in dp.states])
    nd_std = np.array([scenario.unknown_inputs[s].std
                       if s in scenario.unknown_inputs
                       and scenario.unknown_inputs[s].kind == "noise" else 0.0
                       for s in P.unknown_inputs])
    noise_model = NoiseModel(scenario.measurement_std, scenario.process_std, nd_std)
    base = exogenous(scenario)
    # Monte-Carlo runs redraw measurement, process and unknown-input noise; the
    # inputs (known to every observer) are kept as drawn for the scenario
    clean = exogenous(scenario, noise=False).replace(u_ref=base.u_ref)
    return Setup(scenario, engine, forms, base, clean, x0, xhat0, noise_model)


def _first_nonfinite(quantities) -> tuple[int, str, float] | None:
    """``(k, name, value)`` of the earliest non-finite entry among ``(label, K × c array,
    column names)`` (the first listed wins a tie: the plant before the observers)."""
    best = None
    for label, arr, names in quantities:
        a = np.asarray(arr, dtype=float)
        if a.size == 0:
            continue
        bad = ~np.isfinite(a.reshape(a.shape[0], -1))
        rows = np.flatnonzero(bad.any(axis=1))
        if rows.size and (best is None or rows[0] < best[0]):
            k = int(rows[0])
            j = int(np.flatnonzero(bad[k])[0])
            best = (k, f"{label} {names[j]}".strip(), float(a.reshape(a.shape[0], -1)[k, j]))
    return best


def _nonfinite(sc: Scenario, what: str, k: int, name: str, value: float) -> NonFiniteError:
    """The exit-3 error of a run that overflowed at sample k (see :func:`check_finite`)."""
    return NonFiniteError(
        f"{what}: not finite from t = {k * sc.sample_time:g} s (sample {k} of {sc.samples}): "
        f"{name} = {value}; the plant or an observer diverges over this run (or its numbers "
        "overflow float64): shorten the run, stabilize the plant with [scenario.controller] "
        "or lower the signals; no result is reported", file=sc.file)


def check_finite(trace: Trace, setup: Setup, what: str = "the run") -> None:
    """Refuse (NonFiniteError, exit 3) a trace with a non-finite state, input, output or
    observer signal, naming the first time and quantity."""
    from symfdi.simulation.result import channel_names

    sc = setup.scenario
    P = sc.plant
    qs = [("plant state", trace.x, P.states), ("input", trace.u, P.inputs),
          ("measured output", trace.y, P.outputs)]
    for fm in setup.forms:
        ob, dp = trace.observers[fm.name], fm.design.plant
        qs += [(f"observer {fm.name!r} residual", ob["r"], [f"r_{o}" for o in dp.outputs]),
               (f"observer {fm.name!r} estimate", ob["xhat"], [f"xhat_{x}" for x in dp.states])]
        for key in ("v", "fhat"):
            if key in ob:
                names = channel_names(fm, key)
                if len(names) != ob[key].shape[1]:
                    names = tuple(str(j + 1) for j in range(ob[key].shape[1]))
                qs.append((f"observer {fm.name!r}", ob[key], [f"{key}_{c}" for c in names]))
    bad = _first_nonfinite(qs)
    if bad is not None:
        raise _nonfinite(sc, what, *bad)


def _check_norm(sc: Scenario, norm: np.ndarray, name: str, what: str) -> None:
    """Refuse an evaluated signal whose norm overflows (‖s‖² beyond float64)."""
    bad = _first_nonfinite([(f"observer {name!r} signal norm", norm[:, None], [""])])
    if bad is not None:
        raise _nonfinite(sc, what, *bad)


@dataclass(frozen=True, eq=False)
class MonteCarlo:
    """Fault-free (and optionally faulty) batched runs: per observer the per-run
    peak of ‖s‖ over the evaluation window and the chosen threshold."""

    runs: int
    peaks: Mapping[str, np.ndarray]
    thresholds: Mapping[str, float]
    false_alarm_rate: float
    seconds: float
    cached: bool = False            # read from the user cache (``seconds``: when computed)


def _signals(setup: Setup) -> list[tuple[str, str, np.ndarray, float]]:
    """Per observer: (name, base, M, a) with a = e^{−Ts/τ} the output-residual filter (0: none)."""
    out = []
    sc = setup.scenario
    for fm in setup.forms:
        st = sc.setting(fm.name)
        base, M, _ = signal_map(fm, st.signal)
        a = float(np.exp(-sc.sample_time / st.filter)) if (base == "r" and st.filter > 0) \
            else 0.0
        out.append((fm.name, base, M, a))
    return out


def _mc_content(setup: Setup, runs: int, rate: float, seed: int):
    """Everything the fault-free Monte-Carlo runs are a function of (the inputs of
    :meth:`Setup.batch` and of the engine it runs), as a key for :mod:`symfdi._cache`;
    None when the plant cannot be described so (then nothing is cached)."""
    sc, eng = setup.scenario, setup.engine
    sym = sc.symbolic if sc.model == "nonlinear" else None
    if sym is not None and not dataclasses.is_dataclass(sym):
        return None
    ff = setup.fault_free
    return ("monte-carlo", runs, rate, seed, sc.model, sc.sample_time, sc.samples,
            sc.evaluate_from, eng.substeps, sc.plant, sym,
            None if sc.controller is None else np.asarray(sc.controller["K"]),
            tuple(fm.design for fm in setup.forms),
            tuple(sc.setting(fm.name).filter for fm in setup.forms), _signals(setup),
            tuple(np.asarray(a) for a in (ff.u_ref, ff.d, ff.f_in, ff.f, ff.f_y)),
            dataclasses.astuple(setup.noise_model), setup.x0, dict(setup.xhat0))


def monte_carlo(setup: Setup, runs: int, *, rate: float, seed: int | None = None,
                progress: bool | None = None, cache: bool = False) -> MonteCarlo:
    """Thresholds for a per-run false-alarm ``rate`` from ``runs`` fault-free realizations.

    ``cache``: keep the result in the user cache (:mod:`symfdi._cache`, folder
    ``montecarlo/``), keyed by everything the runs depend on (:func:`_mc_content`:
    grid, model, designs, filters, signals, fault-free signals, noise model, initial
    values, runs, seed, rate; the library versions and symfdi's sources), so that a
    second ``symfdi simulate`` of a scenario whose fault-free part is unchanged
    (another fault, say) neither imports JAX nor runs the realizations again; a
    run that diverges is refused as without the cache, and not stored.
    """
    sc = setup.scenario
    seed = sc.noise_seed + 1 if seed is None else seed
    compute = lambda: _monte_carlo(setup, runs, rate, seed, progress)   # noqa: E731
    if not cache:
        return compute()
    from symfdi._cache import cached, canonical

    try:
        content = repr(canonical(_mc_content(setup, runs, rate, seed)))   # see canonical
    except (TypeError, RecursionError):
        content = None                     # not describable: computed every time
    if content is None:
        return compute()
    fresh = []
    mc = cached("montecarlo", content, lambda: fresh.append(1) or compute())
    return mc if fresh else dataclasses.replace(mc, cached=True)


def _monte_carlo(setup: Setup, runs: int, rate: float, seed: int, progress) -> MonteCarlo:
    """:func:`monte_carlo` computed (JAX, :meth:`BatchSimulator.run`)."""
    import time

    from symfdi._progress import activity

    sc = setup.scenario
    bs = setup.batch(faults=False)
    chunk = min(runs, 500)
    t0 = time.perf_counter()
    # a bar over the chunks when there are more than 2 (batch.run), else one status line
    few = -(-runs // chunk) <= 2
    with activity(f"Monte-Carlo thresholds: {runs} fault-free runs",
                  progress if few else False):
        norms = bs.run(runs, seed=seed, chunk=chunk, progress=progress)
    secs = time.perf_counter() - t0
    for nm, n in norms.items():     # a diverging realization must not set a threshold
        bad = ~np.isfinite(n)
        if bad.any():
            i = int(np.flatnonzero(bad.any(axis=1))[0])
            k = int(np.flatnonzero(bad[i])[0])
            raise _nonfinite(sc, f"fault-free Monte-Carlo realization {i} of {runs}", k,
                             f"observer {nm!r} signal norm", float(n[i, k]))
    k0 = int(np.ceil(sc.evaluate_from / sc.sample_time - 1e-9))
    peaks = {nm: np.max(n[:, k0:], axis=1) for nm, n in norms.items()}
    thr = {nm: threshold_for_rate(p, rate) for nm, p in peaks.items()}
    return MonteCarlo(runs, peaks, thr, rate, secs)


def _thresholds(setup: Setup, fault_free: Trace | None, progress,
                cache: bool = False) -> tuple[dict, dict, Any]:
    sc = setup.scenario
    spec = sc.threshold
    k0 = int(np.ceil(sc.evaluate_from / sc.sample_time - 1e-9))
    values, sources = {}, {}
    need = []
    for fm in setup.forms:
        st = sc.setting(fm.name)
        if st.threshold is not None:
            values[fm.name], sources[fm.name] = st.threshold, "fixed (observer)"
        elif spec.mode == "fixed":
            values[fm.name], sources[fm.name] = spec.value, "fixed"
        else:
            need.append(fm)
    mc = None
    if need and spec.mode == "fault_free":
        for fm in need:
            st = sc.setting(fm.name)
            s, _ = residual_signal(fault_free.observers[fm.name], fm, st.signal,
                                   filter=st.filter, sample_time=sc.sample_time)
            _check_norm(sc, np.linalg.norm(s, axis=1), fm.name, "the fault-free run")
            peak = float(np.max(np.linalg.norm(s[k0:], axis=1))) if s.shape[0] > k0 else 0.0
            scale = float(np.max(np.abs(s))) if s.size else 0.0
            floor = 1e-9 * max(1.0, scale) + 1e-12
            values[fm.name] = spec.margin * peak + floor
            sources[fm.name] = f"{spec.margin:g} x fault-free peak"
    elif need:
        mc = monte_carlo(setup, spec.runs, rate=spec.false_alarm_rate, progress=progress,
                         cache=cache)
        for fm in need:
            values[fm.name] = mc.thresholds[fm.name]
            sources[fm.name] = (f"Monte-Carlo: per-run false-alarm rate "
                                f"{spec.false_alarm_rate:g} over {spec.runs} fault-free runs")
    return values, sources, mc


def simulate(scenario: Scenario, designs: Sequence[Design] | Mapping[str, Design] | None = None,
             *, setup: Setup | None = None, progress: bool | None = None,
             max_memory: int | str | None = None, max_work: int | None = None,
             cache: bool = False, backend: str = "auto"):
    """Run the scenario once with ``designs``; thresholds, detections and isolation.

    ``progress``: True shows progress on stderr, False hides it, None (default)
    shows it only on a terminal outside CI (:mod:`symfdi._progress`).

    ``setup`` (from :func:`prepare` or :meth:`Setup.with_scenario`) reuses an
    engine already built (and compiled) for these designs.  ``max_memory``
    (bytes, or a size such as ``"2G"``; default half the available memory) and
    ``max_work`` (internal steps) bound the simulation, checked before it runs.
    ``cache``: Monte-Carlo thresholds kept in the user cache (:func:`monte_carlo`;
    ``symfdi simulate`` sets it).
    ``backend``: the engine of the run (and of its fault-free run), as
    :meth:`~symfdi.simulation.engine.Engine.run`: ``numpy``, ``jax`` (compiled once per
    engine, so a ``setup`` reused keeps it) or ``auto``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SpecError
        Over the memory budget or the work limit (exit 2).
    NonFiniteError
        When a run (or a Monte-Carlo threshold run) overflows (exit 3).
    """
    from symfdi._progress import activity, wanted
    from symfdi.simulation.limits import check_limits
    from symfdi.simulation.result import SimulationResult

    if setup is None:
        setup = prepare(scenario, designs, max_memory=max_memory, max_work=max_work)
    else:
        if setup.scenario is not scenario:
            setup = setup.with_scenario(scenario)
        check_limits(scenario, setup.engine, max_memory=max_memory, max_work=max_work)
    eng = setup.engine
    long_run = scenario.samples * max(1, eng.substeps) > 200_000
    # a long run shows the engine's bar over the samples, a shorter one a status line
    prog = wanted(progress) and (progress is True or long_run)
    line = False if prog else progress
    quiet = lambda: np.errstate(over="ignore", invalid="ignore")  # divergence: refused below
    with quiet(), activity(f"simulating {scenario.samples} samples", line):
        trace = eng.run(setup.x0, setup.xhat0, setup.base, progress=prog, backend=backend)
    check_finite(trace, setup)
    fault_free = None
    needs_ff = scenario.threshold.mode == "fault_free" and any(
        scenario.setting(fm.name).threshold is None for fm in setup.forms)
    if needs_ff and scenario.faults:
        with quiet(), activity("simulating the fault-free run", line):
            fault_free = eng.run(setup.x0, setup.xhat0, setup.base.replace(
                f_in=np.zeros_like(setup.base.f_in), f=np.zeros_like(setup.base.f),
                f_y=np.zeros_like(setup.base.f_y)), progress=prog,
                backend=backend)
        check_finite(fault_free, setup, "the fault-free run")
    elif needs_ff:
        fault_free = trace
    thresholds, sources, mc = _thresholds(setup, fault_free, progress, cache)
    onset = scenario.onset_sample()
    start = int(np.ceil(scenario.evaluate_from / scenario.sample_time - 1e-9))
    evals, norms, signals = {}, {}, {}
    for fm in setup.forms:
        st = scenario.setting(fm.name)
        sig = st.signal
        s, labels = residual_signal(trace.observers[fm.name], fm, sig, filter=st.filter,
                                    sample_time=scenario.sample_time)
        signals[fm.name] = (s, labels)
        norms[fm.name] = np.linalg.norm(s, axis=1)
        _check_norm(scenario, norms[fm.name], fm.name, "the run")
        raw = (trace.observers[fm.name]["r"],
               tuple(f"r_{o}" for o in fm.design.plant.outputs))
        evals[fm.name] = evaluate(fm.name, fm.kind, sig, labels, s, thresholds[fm.name],
                                  sources[fm.name], sample_time=scenario.sample_time,
                                  onset=onset, start=start, confirm=scenario.confirm, raw=raw)
    iso = None
    if scenario.isolation is not None:
        iso = isolate(evals, norms, scenario.isolation.signatures, scenario.isolation.window,
                      sample_time=scenario.sample_time, confirm=scenario.confirm)
    return SimulationResult(scenario=scenario, setup=setup, trace=trace, fault_free=fault_free,
                            evaluations=evals, signals=signals, isolation=iso, monte_carlo=mc)
