"""The public Python API: what ``symfdi design | check | simulate`` do, as functions.

Every name here is importable from :mod:`symfdi` directly (``symfdi.design``,
``symfdi.simulate``, …).  They take the same values a spec file holds — an
observer's options are exactly the keys of its ``[observers.NAME]`` table
(docs/spec.md), a scenario is the ``[scenario]`` table (docs/scenario.md) —
and run the same code as the command line, so a design made here is
bit-identical to the one ``symfdi design`` writes for the same spec.

A plant is either symbolic (:func:`plant_from_equations`,
:func:`builtin_plant`: nonlinear equations, linearized at their operating
point by ``plant.linearize()``) or linear (:func:`plant_from_matrices`, or
``plant.linearize()``); :func:`check`, :func:`design` and :func:`simulate`
take either (a symbolic plant is linearized at its operating point, and a
simulation then runs the nonlinear equations unless the scenario says
``model = "linear"``).

Notation as in the literature: A, B, C, D, E_d (unknown inputs), E_f
(faults); observer matrices L, F, T, K, H, G, P, G_l, G_n, P_0, W.
"""

from __future__ import annotations

import os
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

from symfdi.errors import SpecError

if TYPE_CHECKING:  # pragma: no cover
    import numpy as np

    from symfdi.analysis.conditions import Condition
    from symfdi.models.linear import LinearModel
    from symfdi.models.symbolic import SymbolicPlant
    from symfdi.observers.base import Design
    from symfdi.simulation.result import SimulationResult
    from symfdi.spec import Spec

__all__ = ["load_spec", "plant_from_equations", "plant_from_matrices", "builtin_plant",
           "check", "design", "simulate", "monte_carlo", "write_design", "analyze", "sweep",
           "schedule", "sensitivities"]


def load_spec(path: str | os.PathLike) -> "Spec":
    """Read and check a spec file and build its plant.

    Parameters
    ----------
    path : str or path-like
        A TOML spec file (docs/spec.md); a regular file of at most 16 MiB.

    Returns
    -------
    Spec
        ``.plant`` (the linear model), ``.sampled`` (its ZOH model when the plant
        has a ``sample_time``), ``.symbolic`` (the nonlinear plant, or None for
        matrices), ``.observers`` (name, kind, time and options of each
        ``[observers.NAME]``) and ``.scenario`` (the raw ``[scenario]`` table).

    Raises
    ------
    SpecError
        Naming the file and the dotted key of the first problem.

    Examples
    --------
    >>> spec = symfdi.load_spec("design/dc_motor.toml")
    >>> spec.plant.states, [o.name for o in spec.observers][:2]
    (('IA', 'omega'), ['luenberger', 'kalman'])
    """
    from symfdi.spec import load_spec as _load

    return _load(path)


def _plant_table(file: str, table: Mapping[str, Any]):
    """Build a plant through the spec reader (the same checks as a spec file)."""
    from symfdi.spec import spec_from_dict

    return spec_from_dict({"plant": dict(table)}, file=file)


def plant_from_equations(*, states: Sequence[str], outputs: Sequence[str],
                         dynamics: Mapping[str, Any], output_map: Mapping[str, Any],
                         inputs: Sequence[str] = (), parameters: Mapping[str, Any] | None = None,
                         operating_point: Mapping[str, Any] | None = None,
                         unknown_inputs: Sequence[str] = (), faults: Sequence[str] = (),
                         definitions: Mapping[str, Any] | None = None,
                         initial_guess: Mapping[str, Any] | None = None,
                         sample_time: float | None = None,
                         name: str = "plant") -> "SymbolicPlant":
    """A symbolic plant from its equations, as ``[plant]`` in equations form.

    Parameters
    ----------
    states, inputs, unknown_inputs, faults, outputs : sequence of str
        The names (``unknown_inputs`` d are decoupled by a UIO, ``faults`` f are
        zero at the operating point).
    dynamics : mapping
        dx/dt for every state, as an expression string (docs/spec.md lists the
        syntax: numbers, declared names, ``+ - * / **``, the usual functions).
    output_map : mapping
        y for every output.
    parameters, definitions, operating_point, initial_guess : mapping, optional
        As the tables of the same names: parameter values; named intermediate
        expressions (in order); the inputs, unknown inputs and any states to
        linearize at (missing states are solved for an equilibrium); start
        values of the equilibrium solve.
    sample_time : float, optional
        Seconds; discrete observers use the exact ZOH model.

    Returns
    -------
    SymbolicPlant
        With ``.linearize(operating_point=None)`` → :class:`LinearModel`.

    Examples
    --------
    A tank draining through an orifice, dh/dt = (q − a √h)/S, at q = 1:

    >>> tank = symfdi.plant_from_equations(
    ...     states=["h"], inputs=["q"], outputs=["h"], parameters={"S": 2.0, "a": 0.5},
    ...     dynamics={"h": "(q - a*sqrt(h))/S"}, output_map={"h": "h"},
    ...     operating_point={"q": 1.0}, initial_guess={"h": 1.0})
    >>> lin = tank.linearize()
    >>> lin.operating_point["h"], float(lin.A[0, 0])
    (4.0, -0.0625)
    """
    table: dict[str, Any] = {"name": name, "states": list(states), "inputs": list(inputs),
                             "unknown_inputs": list(unknown_inputs), "faults": list(faults),
                             "outputs": list(outputs), "dynamics": dict(dynamics),
                             "output_map": dict(output_map)}
    for key, value in (("parameters", parameters), ("definitions", definitions),
                       ("operating_point", operating_point), ("initial_guess", initial_guess),
                       ("sample_time", sample_time)):
        if value is not None:
            table[key] = value
    return _plant_table("plant_from_equations", table).symbolic


def _rows(M) -> Any:
    """A matrix argument as nested lists of Python numbers (what TOML gives)."""
    import numpy as np

    if M is None:
        return None
    a = np.asarray(M)
    if a.dtype == object or a.dtype.kind not in "biuf":
        return M  # left to the spec reader, which names what is wrong
    a = a.astype(float)
    if a.ndim == 1:
        a = a.reshape(1, -1) if a.size else a.reshape(0, 0)
    return a.tolist()


def plant_from_matrices(A, B=None, C=None, D=None, E_d=None, E_f=None, D_f=None, *,
                        states: Sequence[str] | None = None,
                        inputs: Sequence[str] | None = None,
                        unknown_inputs: Sequence[str] | None = None,
                        faults: Sequence[str] | None = None,
                        outputs: Sequence[str] | None = None, name: str = "plant",
                        time: str = "continuous",
                        sample_time: float | None = None) -> "LinearModel":
    """A linear model from its matrices, as ``[plant]`` in matrices form.

    dx/dt = A x + B u + E_d d + E_f f, y = C x + D u + D_f f (x[k+1] = … for
    ``time = "discrete"``, which needs ``sample_time``).  Missing matrices are
    zero blocks; a 1-D array is one row.

    Returns
    -------
    LinearModel

    Raises
    ------
    SpecError
        Naming the matrix and the expected and found shape.

    Examples
    --------
    >>> m = symfdi.plant_from_matrices([[0, 1], [-2, -3]], [[0], [1]], [[1, 0]])
    >>> m.n, m.m, m.p, m.time
    (2, 1, 1, 'continuous')
    """
    table: dict[str, Any] = {"name": name, "time": time}
    for key, M in (("A", A), ("B", B), ("C", C), ("D", D), ("E_d", E_d), ("E_f", E_f),
                   ("D_f", D_f)):
        if M is not None:
            table[key] = _rows(M)
    for key, names in (("states", states), ("inputs", inputs),
                       ("unknown_inputs", unknown_inputs), ("faults", faults),
                       ("outputs", outputs)):
        if names is not None:
            table[key] = list(names)
    if sample_time is not None:
        table["sample_time"] = sample_time
    return _plant_table("plant_from_matrices", table).plant


def builtin_plant(model: str, *, operating_point: Mapping[str, Any] | None = None,
                  sample_time: float | None = None, name: str | None = None,
                  **parameters: float) -> "SymbolicPlant":
    """A built-in plant: ``"dc_motor"`` (thesis Eqs 4.1–4.2, Table 4.1) or
    ``"wheelchair"`` (Khooban et al. 2012, Eqs 1–2, Table 2).

    Keyword arguments other than ``operating_point``, ``sample_time`` and
    ``name`` override parameters (e.g. ``J=0.02``); operating-point values are
    merged into the model's default point.

    Examples
    --------
    >>> motor = symfdi.builtin_plant("dc_motor", J=0.0192)
    >>> sorted(round(float(z.real), 3) for z in motor.linearize().poles())
    [-219.077, -3.815]
    """
    table: dict[str, Any] = {"model": model}
    if name is not None:
        table["name"] = name
    if parameters:
        table["parameters"] = dict(parameters)
    if operating_point is not None:
        table["operating_point"] = dict(operating_point)
    if sample_time is not None:
        table["sample_time"] = sample_time
    return _plant_table("builtin_plant", table).symbolic


# -- designs ----------------------------------------------------------------
_API_FILE = "<symfdi api>"


def _models(plant) -> tuple["LinearModel", "LinearModel | None", Any]:
    """(linear model, its sampled model or None, symbolic plant or None) of ``plant``,
    made as the spec reader makes them (so that designs are bit-identical)."""
    from symfdi.models.linear import LinearModel

    symbolic = None
    if not isinstance(plant, LinearModel):
        if not hasattr(plant, "linearize"):
            raise SpecError(f"must be a plant (symfdi.plant_from_equations, "
                            f"plant_from_matrices or builtin_plant), got "
                            f"{type(plant).__name__}", key="plant")
        symbolic, plant = plant, plant.linearize()
    sampled = None
    if not plant.is_discrete and plant.sample_time is not None:
        sampled = plant.discretize(plant.sample_time)
    return plant, sampled, symbolic


def _spec(plant, observers: Mapping[str, Mapping[str, Any]], scenario=None,
          file: str = _API_FILE) -> "Spec":
    from types import MappingProxyType

    from symfdi.spec import Spec
    from symfdi.spec import _observer_specs as observer_specs

    linear, sampled, symbolic = _models(plant)
    obs = observer_specs(observers, linear)
    return Spec(file=file, plant=linear, sampled=sampled, symbolic=symbolic, observers=obs,
                scenario=None if scenario is None else MappingProxyType(dict(scenario)))


def _one(plant, kind: str, name: str | None, options: Mapping[str, Any]):
    if not isinstance(kind, str):
        raise SpecError(f"must be the name of an observer kind, got {kind!r}", key="kind")
    name = kind if name is None else name
    spec = _spec(plant, {name: {"kind": kind, **options}})
    return spec, spec.observers[0]


def check(plant, kind: str, **options: Any) -> tuple["Condition", ...]:
    """Every existence condition of an observer of ``kind`` on ``plant``.

    A failing condition is returned (``holds`` false, ``detail`` with the
    numbers), never raised; a malformed option value raises SpecError, as
    ``symfdi check`` exits 2 on it.

    Parameters
    ----------
    plant : LinearModel or SymbolicPlant
    kind : str
        ``"luenberger"``, ``"kalman"``, ``"uio"``, ``"smo-utkin"``,
        ``"smo-walcott-zak"``, ``"smo-edwards-spurgeon"``, ``"smo-tan-edwards"``
        (or a kind added with :func:`register_kind`).
    **options
        The keys of an ``[observers.NAME]`` table, ``time`` included.

    Examples
    --------
    >>> motor = symfdi.builtin_plant("dc_motor")
    >>> [(c.name, c.holds) for c in symfdi.check(motor, "uio")]
    [('rank(C E_d) = rank(E_d)', True), ('(C, A1) detectable', True)]
    """
    from symfdi.pipeline import check_all

    spec, _ = _one(plant, kind, None, options)
    return check_all(spec)[0].conditions


def design(plant, kind: str, name: str | None = None, **options: Any) -> "Design":
    """Design one observer of ``kind`` on ``plant``.

    Parameters
    ----------
    plant : LinearModel or SymbolicPlant
    kind : str
        An observer kind (see :func:`check`).
    name : str, optional
        The design's name (default: the kind).
    **options
        The keys of an ``[observers.NAME]`` table (docs/spec.md), ``time``
        included: ``time="discrete"`` designs on the plant's ZOH model.

    Returns
    -------
    Design
        Immutable: ``.matrices`` (L, F, T, K, H, G, P, …), ``.conditions``,
        ``.report``, ``.observer_poles``, ``.plant``.

    Raises
    ------
    SpecError
        A malformed option (exit 2 on the command line).
    ConditionError
        A failing existence condition (exit 3); SolverError (a ConditionError)
        when the solver fails.

    Examples
    --------
    >>> motor = symfdi.builtin_plant("dc_motor")
    >>> lo = symfdi.design(motor, "luenberger", speedup=10)
    >>> A, C, L = lo.plant.A, lo.plant.C, lo.matrices["L"]
    >>> sorted(np.linalg.eigvals(A - L @ C).real.round(2).tolist())
    [-2190.77, -38.15]
    """
    from symfdi.pipeline import design_one

    spec, obs = _one(plant, kind, name, options)
    return design_one(spec, obs)


def simulate(plant, designs: "Design | Sequence[Design] | Mapping[str, Design]",
             scenario: Mapping[str, Any] | None = None, base_dir: str | os.PathLike | None = None,
             *, reuse: "SimulationResult | None" = None, backend: str = "auto",
             **limits: Any) -> "SimulationResult":
    """Run a scenario with the plant and the designed observers.

    Parameters
    ----------
    plant : LinearModel or SymbolicPlant
        The plant the designs were made for (a symbolic plant is simulated by
        its nonlinear equations unless the scenario says ``model = "linear"``).
    designs : Design, sequence or mapping of Design
        Each is addressed in the scenario by its name (``observer.NAME``).
    scenario : mapping
        The keys of a ``[scenario]`` table (docs/scenario.md).
    base_dir : path, optional
        Where relative ``csv`` signal files are found (default: the current
        folder).
    reuse : SimulationResult, optional
        An earlier result with the same designs, grid, model and observer
        settings: its simulator (compiled once) runs this scenario's signals
        (inputs, noise, faults, thresholds), which saves the set-up and the JAX
        compilation of a series of runs.
    backend : {"auto", "numpy", "jax"}, optional
        The engine of the run: ``numpy`` (the reference loop), ``jax`` (the same
        step jit-compiled and scanned, compiled once per simulator and kept by
        ``reuse``: worth it for a series of runs of sliding-mode observers, whose
        internal steps make the numpy loop slow) or ``auto`` (JAX for a nonlinear
        plant, numpy otherwise).
    **limits
        ``max_memory`` (bytes or a size such as ``"2G"``) and ``max_work``, as
        for ``symfdi simulate --max-memory``.

    Returns
    -------
    SimulationResult
        Traces, residuals, thresholds and alarms; ``.summary()`` is the
        table ``symfdi simulate`` prints, ``.plot(name)`` a figure, ``.write(dir)``
        the CSV and PNG files.

    Examples
    --------
    >>> motor = symfdi.builtin_plant("dc_motor", sample_time=0.001)
    >>> lo = symfdi.design(motor, "luenberger")
    >>> res = symfdi.simulate(motor, lo, {"samples": 200, "model": "linear",
    ...     "faults": [{"channel": "f_VA", "size": 0.5, "start_sample": 100}],
    ...     "threshold": {"value": 0.05}})
    >>> ev = res.evaluations["luenberger"]
    >>> ev.false_alarm, ev.detection_time >= 0.1
    (False, True)
    """
    from symfdi.observers.base import Design
    from symfdi.simulation.run import simulate as _simulate
    from symfdi.simulation.scenario import parse_scenario

    if backend not in ("auto", "numpy", "jax"):
        raise SpecError(f"unknown backend {backend!r}; use 'auto', 'numpy' or 'jax'",
                        key="backend")
    if isinstance(designs, Design):
        designs = [designs]
    elif isinstance(designs, Mapping):
        designs = list(designs.values())
    designs = list(designs)
    for d in designs:
        if not isinstance(d, Design):
            raise SpecError(f"must be designs (symfdi.design), got {type(d).__name__}",
                            key="designs")
    observers = {d.name: {"kind": d.kind, "time": d.time} for d in designs}
    file = str(Path(base_dir) / _API_FILE) if base_dir is not None else None
    spec = _spec(plant, {}, scenario, file=file or _API_FILE)
    spec = _with_observers(spec, observers)
    sc = parse_scenario(spec.scenario, spec, file=file)
    if reuse is not None:
        return _simulate(sc, designs, setup=reuse.setup.with_scenario(sc), backend=backend,
                         **limits)
    return _simulate(sc, designs, backend=backend, **limits)


#: The Monte-Carlo simulator of each result's set-up, compiled once (see monte_carlo).
_BATCHES: "weakref.WeakKeyDictionary[Any, Any]" = weakref.WeakKeyDictionary()


def monte_carlo(result: "SimulationResult", runs: int, *, seed: int = 0,
                faults: bool = False, max_memory: int | str | None = None
                ) -> dict[str, "np.ndarray"]:
    """Noise realizations of a simulated scenario, batched with JAX.

    Each realization redraws the scenario's measurement, process and
    unknown-input noise (``jax.random``, key ``seed`` folded with the run
    index) and keeps its inputs; the scenario's own run (numpy's generator) is
    not among them.  Every observer is evaluated as in ``result``: its
    scenario signal (``observer.NAME.signal``: the residual, the fault estimate
    or the injection), filtered as set.  The simulator is compiled once per
    result, for the fault-free runs and the faulty ones alike.

    Parameters
    ----------
    result : SimulationResult
        A run of :func:`simulate`.
    runs : int
        The number of realizations, at least 1.
    seed : int, optional
        The random key, in [0, 2**32 − 1]; the same seed gives the same noise.
    faults : bool, optional
        With the scenario's faults (default: fault-free).
    max_memory : int or str, optional
        Bytes or a size such as ``"2G"`` (default: half the available memory).

    Returns
    -------
    dict of str to ndarray
        Per observer, the norm ‖s_k‖ of its evaluated signal: (runs, samples).
        :func:`threshold_for_rate`, :func:`false_alarm_rate` and
        :func:`detection_delays` read these.

    Raises
    ------
    SpecError
        A bad ``runs`` or ``seed``, or the norms over the memory budget.

    Examples
    --------
    >>> motor = symfdi.builtin_plant("dc_motor", sample_time=0.001)
    >>> lo = symfdi.design(motor, "luenberger")
    >>> res = symfdi.simulate(motor, lo, {"samples": 50, "model": "linear",
    ...     "noise": {"measurement": {"IA": 0.01, "omega": 0.1}},
    ...     "threshold": {"value": 1.0}})
    >>> norms = symfdi.monte_carlo(res, 20, seed=1)
    >>> norms["luenberger"].shape
    (20, 50)
    >>> bool(np.array_equal(symfdi.monte_carlo(res, 20, seed=1)["luenberger"],
    ...                     norms["luenberger"]))
    True
    """
    from symfdi._validate import integer
    from symfdi.simulation.limits import memory_budget
    from symfdi.simulation.result import SimulationResult

    if not isinstance(result, SimulationResult):
        raise SpecError(f"must be a result of symfdi.simulate, got {type(result).__name__}",
                        key="result")
    runs = integer(runs, "runs", minimum=1)
    seed = integer(seed, "seed", maximum=2**32 - 1)
    setup = result.setup
    need = 2 * 8 * runs * setup.scenario.samples * max(1, len(setup.forms))
    budget, source = memory_budget(max_memory)
    if need > budget:
        raise SpecError(f"{runs} runs need about {need / 2**20:.3g} MiB for the norms, over the "
                        f"limit of {budget / 2**20:.3g} MiB ({source}); lower runs or give "
                        "a larger max_memory", key="runs")
    batch = _BATCHES.get(setup)
    if batch is None:
        batch = _BATCHES[setup] = setup.batch()
    return batch.run(runs, seed=seed, faults=setup.clean if faults else None, progress=False)


def _with_observers(spec: "Spec", observers: Mapping[str, Mapping[str, Any]]) -> "Spec":
    """``spec`` naming these observers (only their names, kinds and times matter to
    the scenario reader: the designs themselves are given)."""
    import dataclasses

    from symfdi.spec import ObserverSpec

    obs = tuple(ObserverSpec(name=n, kind=o["kind"], time=o["time"], options={})
                for n, o in observers.items())
    return dataclasses.replace(spec, observers=obs)


def write_design(design: "Design", path_or_dir: str | os.PathLike,
                 formats: str | Iterable[str] = ("json",)) -> list[Path]:
    """Write a design as ``symfdi design --format`` does, all files or none.

    ``path_or_dir`` is a folder (created if needed; files ``NAME.json``,
    ``NAME.npz``, ``NAME.mat``, ``NAME.c``/``.h``/``_main.c``) or, for a single
    format, the file itself (its suffix ``.json``, ``.npz`` or ``.mat`` gives the
    format).  Returns the paths written.

    Examples
    --------
    >>> import tempfile
    >>> lo = symfdi.design(symfdi.builtin_plant("dc_motor"), "luenberger")
    >>> out = Path(tempfile.mkdtemp())
    >>> [p.name for p in symfdi.write_design(lo, out, ("json", "mat"))]
    ['luenberger.json', 'luenberger.mat']
    >>> bool(np.array_equal(symfdi.load_design(out / "luenberger.mat").matrices["L"],
    ...                     lo.matrices["L"]))
    True
    """
    from symfdi.export import design_files, write_designs

    p = Path(path_or_dir)
    suffix = p.suffix.lower()
    if suffix in (".json", ".npz", ".mat"):
        fmt = suffix[1:]
        if isinstance(formats, str):
            formats = [f.strip() for f in formats.split(",")]
        if tuple(formats) not in (("json",), (fmt,)):
            raise SpecError(f"a file path {p.name!r} takes its one format from its suffix; "
                            f"give a folder to write {', '.join(formats)}", key="formats")
        from symfdi._files import write_files

        content = design_files(design, (fmt,))
        (data,) = content.values()
        return write_files({p.name: data}, p.parent)
    return write_designs([design], p, formats)


def analyze(plant, designs: "Design | Sequence[Design] | Mapping[str, Design]" = (), *,
            signals: Mapping[str, str] | None = None, bank: bool = True,
            scenario: Mapping[str, Any] | None = None):
    """Fault detectability, isolability, observer signatures and a proposed bank.

    What ``symfdi analyze`` computes (docs/diagnosis.md): for the plant's linear
    model (and its sampled model when a design is discrete), with the unknown
    inputs decoupled and without, which faults are detectable (normal ranks of
    the system pencil, [Varga2017] ch. 3), strongly detectable (the pencil at
    s = 0, z = 1), isolable from each other, which cannot be told apart and why,
    the single extra sensor that would fix each, a proposed observer bank, and
    for each design which faults its evaluated signal responds to.

    Parameters
    ----------
    plant : LinearModel or SymbolicPlant
    designs : Design, sequence or mapping of Design, optional
        Designs on ``plant`` whose signatures are computed.
    signals : mapping, optional
        Design name → the signal it is evaluated on (``"output"`` default,
        ``"injection"``, ``"fault"``, ``"unexplained_injection"``: as
        ``[scenario.observer.NAME] signal``).
    bank : bool, optional
        Propose (and design) an observer bank (default True), and check it by
        simulation (docs/diagnosis.md).
    scenario : mapping, optional
        The keys of a ``[scenario]`` table whose faults, noise and grid the
        bank's simulation check uses (default: a unit step of each fault
        channel, no noise).

    Returns
    -------
    Analysis
        ``.document()`` the JSON document of ``analysis.json``, ``.text()`` the
        printed report, ``.models[time].cases[case]`` the verdicts,
        ``.models[time].banks[case]["designs"]`` the proposed designs.

    Examples
    --------
    Two faults entering through the same column cannot be told apart:

    >>> m = symfdi.plant_from_matrices([[-1, 0], [1, -2]], C=[[0, 1]],
    ...     E_f=[[1, 2], [0, 0]], faults=["f_a", "f_b"])
    >>> case = symfdi.analyze(m, bank=False).models["continuous"].cases["decoupled"]
    >>> case.detectable["f_a"].holds, case.isolable[("f_a", "f_b")].holds
    (True, False)
    >>> case.groups[0][1]
    'f_a and f_b enter through the same column of E_f (parallel columns)'
    """
    from symfdi.diagnosis.analysis import analyze_models
    from symfdi.observers.base import Design

    linear, sampled, _ = _models(plant)
    if isinstance(designs, Design):
        designs = [designs]
    elif isinstance(designs, Mapping):
        designs = list(designs.values())
    for d in designs:
        if not isinstance(d, Design):
            raise SpecError(f"must be designs (symfdi.design), got {type(d).__name__}",
                            key="designs")
    return analyze_models(linear, sampled, list(designs), dict(signals or {}), bank=bank,
                          scenario=scenario)


def sweep(spec: "str | os.PathLike | Spec", table: Mapping[str, Any] | None = None):
    """The spec's designs at every point of a parameter / operating-point sweep.

    What ``symfdi sweep`` computes (docs/sweep.md): every observer of the spec
    is designed at nominal and held fixed (and, with ``redesign = true``,
    re-designed at each point); at each point of the sweep the plant is
    rebuilt from its equations with the point's parameter and operating-point
    values and linearized, and the result records its poles and equilibrium,
    each design's error-dynamics poles on it (eig(A(θ) − L C(θ)) for a
    Luenberger observer, the sliding motion for a sliding-mode observer
    [Edwards1998]), the steady-state fault-free bias of its evaluated signal,
    and, when the spec has a scenario, whether its faults are still detected
    without a false alarm under the nominal thresholds.

    Parameters
    ----------
    spec : str, path-like or Spec
        A spec file (or one read by :func:`load_spec`) whose plant is given
        as equations or a built-in model.
    table : mapping, optional
        The keys of a ``[sweep]`` table, used instead of the spec's own.

    Returns
    -------
    SweepResult
        ``.nominal`` and ``.points`` (one record per point, as in
        ``sweep.json``), ``.summary()`` the lines ``symfdi sweep`` prints,
        ``.write(dir)`` the JSON, CSV and PNG files.

    Raises
    ------
    SpecError
        A bad ``[sweep]`` key (named as ``sweep.KEY``), or no sweep at all.

    Examples
    --------
    The DC motor's inertia at three values, without simulating the scenario:

    >>> res = symfdi.sweep("design/dc_motor.toml", {"detection": False,
    ...     "parameters": {"J": {"values": [0.017, 0.0192, 0.021]}}})
    >>> len(res.points), res.points[1]["parameters"]
    (3, {'J': 0.0192})
    >>> poles = res.points[1]["observers"]["luenberger"]["error_poles"]
    >>> [round(z.real, 2) for z in poles]
    [-2190.77, -38.15]
    >>> res.points[1]["observers"]["luenberger"]["bias_norm"] < 1e-9
    True
    """
    from symfdi.spec import Spec
    from symfdi.uncertainty import sweep_spec

    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    return sweep_spec(spec, table)


def schedule(spec: "str | os.PathLike | Spec", table: Mapping[str, Any] | None = None):
    """Gain-scheduled observers over a grid of operating points (docs/scheduling.md).

    What ``symfdi schedule`` computes: every observer of the spec (or those the
    ``[schedule]`` names) designed at every grid value of the scheduling
    variable (a state held at the value, the other states and the inputs of
    ``solve`` solved for an equilibrium; or an input set to it), assembled into
    one scheduled observer per observer — Luenberger and Kalman models, gains
    and operating points interpolated linearly in the variable, UIO and
    sliding-mode designs switched to the nearest grid point — with the
    frozen observers checked stable along the grid (at grid points and
    midpoints; this does not prove stability while the variable moves), and,
    with a scenario, the false alarms of the fixed and the scheduled observer
    on the same fault-free run of the nonlinear plant moving across the grid.

    Parameters
    ----------
    spec : str, path-like or Spec
        A spec file (or one read by :func:`load_spec`) whose plant is given as
        equations or a built-in model.
    table : mapping, optional
        The keys of a ``[schedule]`` table, used instead of the spec's own.

    Returns
    -------
    ScheduleResult
        ``.observers`` (name → ScheduledObserver: ``.grid``, ``.rule``,
        ``.arrays``, ``.step(sigma, z, u, y)``, ``.stability``), ``.comparison``,
        ``.summary()``, ``.write(dir, formats)`` (JSON, npz, mat, C).

    Raises
    ------
    SpecError
        A bad ``[schedule]`` key (named as ``schedule.KEY``), or none at all.
    ConditionError
        A grid point without an equilibrium or where a design fails, or a
        frozen observer that is not stable (exit 3, naming the point).

    Examples
    --------
    >>> res = symfdi.schedule("design/three_tank.toml", {"variable": "h1",
    ...     "values": [0.3, 0.45], "solve": ["Q1"], "compare": False})
    >>> lo = res.observers["luenberger"]
    >>> lo.rule, lo.grid.tolist()
    ('linear', [0.3, 0.45])
    >>> all(r["stable"] for r in lo.stability)
    True
    """
    from symfdi.scheduling import schedule_spec
    from symfdi.spec import Spec

    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    return schedule_spec(spec, table)


def sensitivities(spec: "str | os.PathLike | Spec"):
    """The derivatives, at the nominal point, of the plant's poles and of each design's
    error poles, steady fault-free bias, fault gain and gains at the scenario's sine
    input frequencies in every plant parameter.

    Computed by JAX through the plant's equations (equilibrium by the
    implicit-function theorem, linearization, the nominal design's error
    dynamics; eigenvalue derivatives of simple eigenvalues from their left and
    right eigenvectors) — docs/sweep.md, :mod:`symfdi.uncertainty.sensitivity`.

    Returns
    -------
    Sensitivities
        ``.rows`` (one per quantity: value and derivative per parameter),
        ``.ranking()`` (per group, the parameters by ‖p ∂q/∂p‖), ``.table()``,
        ``.write(dir)`` (sensitivity.json, sensitivity.csv).

    Raises
    ------
    SpecError
        A plant not given as equations.
    ConditionError
        The equilibrium is not isolated (∂F/∂x over the solved states singular).
    """
    from symfdi.spec import Spec
    from symfdi.uncertainty import sensitivities as run

    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    return run(spec)
