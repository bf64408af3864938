"""The ``[scenario]`` table of a spec, checked into a :class:`Scenario`.

Every key is checked here, before anything runs or is written; each bad value
raises :class:`~symfdi.errors.SpecError` with its dotted key
(``scenario.faults[0].start``) and what is expected.  The keys are documented
in ``docs/scenario.md``.

The parser is table-driven (:data:`_SECTIONS`): one short reader per section
(timing, the run, signals, noise, faults, per-observer settings, threshold,
controller, isolation, units), each taking its table and a :class:`Context`
(the plant and the fields read before it) and returning fields of the
:class:`Scenario`.  A reader raises keys relative to its table, with the
typed readers of :mod:`symfdi._validate`; :func:`parse_scenario` locates them
once (``scenario.``, the file).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from symfdi._io import read_input
from symfdi._validate import (boolean, bounded, check_keys, choice, integer, located, matrix,
                              number, per_name, string, table)
from symfdi.errors import SpecError
from symfdi.models.linear import LinearModel
from symfdi.simulation.signals import FaultProfile, Signal

__all__ = ["Scenario", "FaultSpec", "ThresholdSpec", "ObserverSettings", "IsolationSpec",
           "parse_scenario", "SIGNALS", "FAULT_KINDS", "MAX_VALUE", "MAX_TIME", "MAX_SAMPLES",
           "MAX_SUBSTEPS", "MAX_RUNS", "MAX_SEED"]

# Ranges of the scenario's numbers (docs/scenario.md, "Limits").  They keep every
# intermediate finite in float64 (a squared magnitude, 1e200, and sums of many of
# them stay far below 1.8e308; frequency x time stays below 1e120) and every sample
# index, count and seed within int64 / the PRNG's 32-bit seed.
#: Largest magnitude of a signal value, fault size, noise std, state or threshold.
MAX_VALUE = 1e100
#: Largest time [s]: sample time, duration, switching and fault times, filters, windows.
MAX_TIME = 1e9
#: Most samples of one run.
MAX_SAMPLES = 10**9
#: Most internal steps per sample (the engine's automatic choice is capped the same).
MAX_SUBSTEPS = 5000
#: Most Monte-Carlo realizations (realization indices are 32-bit).
MAX_RUNS = 10**8
#: Largest seed (seeds feed numpy's and JAX's generators; 32 bits).
MAX_SEED = 2**32 - 1

#: The residual signals an observer can be evaluated on.
SIGNALS = ("output", "injection", "fault", "unexplained_injection", "sensor_fault",
           "residual")
FAULT_KINDS = ("abrupt", "incipient", "intermittent")
_FAULT_ALIASES = {"additive": "abrupt", "step": "abrupt", "ramp": "incipient"}
_SIGNAL_TYPES = ("constant", "step", "sine", "piecewise", "csv", "noise")

_TOP_KEYS = ("model", "sample_time", "duration", "samples", "observers", "initial_state",
             "seed", "substeps", "evaluate_from", "confirm", "inputs", "unknown_inputs",
             "noise", "faults", "threshold", "controller", "observer", "isolation", "units",
             "plots")


@dataclass(frozen=True)
class FaultSpec:
    """One injected fault: where it enters and its time course.

    ``target`` is ``actuator`` or ``sensor``; ``route`` says how it enters the
    simulation: ``fault`` (a fault channel of the plant, E_f / D_f, index
    ``index`` in ``plant.faults``), ``input`` (added to input ``index``) or
    ``output`` (added to output ``index``).
    """

    channel: str
    target: str
    route: str
    index: int
    profile: FaultProfile


@dataclass(frozen=True)
class ThresholdSpec:
    """How thresholds are set: ``fixed`` (``value``), ``fault_free`` (``margin`` ×
    the peak of the fault-free run) or ``monte_carlo`` (the (1 − ``false_alarm_rate``)
    quantile of the per-run peaks over ``runs`` fault-free noise realizations)."""

    mode: str
    value: float | None = None
    false_alarm_rate: float = 0.01
    runs: int = 200
    margin: float = 2.0


@dataclass(frozen=True)
class ObserverSettings:
    """Per-observer settings: the residual ``signal``, a fixed ``threshold``, the
    time constant ``filter`` of the equivalent-injection low-pass filter [s] and
    the ``initial_estimate`` (state name → absolute value)."""

    signal: str = "output"
    threshold: float | None = None
    filter: float = 0.0
    initial_estimate: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class IsolationSpec:
    """A decision table: for each fault hypothesis, which observers' residuals are
    expected to alarm (1) and which to stay below threshold (0); alarms are
    collected over ``window`` seconds after the first detection."""

    signatures: Mapping[str, Mapping[str, int]]
    window: float


@dataclass(frozen=True, eq=False)
class Scenario:
    """A checked scenario (see docs/scenario.md)."""

    plant: LinearModel                      # the continuous (or discrete) linear plant
    symbolic: Any                           # SymbolicPlant or None
    model: str                              # "nonlinear" | "linear"
    sample_time: float
    samples: int
    observers: tuple[str, ...] | None       # None: every design given
    initial_state: Mapping[str, float]
    seed: int
    substeps: int | None
    evaluate_from: float
    confirm: int
    inputs: Mapping[str, Signal]
    unknown_inputs: Mapping[str, Signal]
    measurement_std: np.ndarray             # (p,)
    process_std: np.ndarray                 # (n,)
    noise_seed: int
    faults: tuple[FaultSpec, ...]
    threshold: ThresholdSpec
    controller: Mapping[str, Any] | None
    settings: Mapping[str, ObserverSettings]
    isolation: IsolationSpec | None
    units: Mapping[str, str]
    plots: bool = True
    file: str | None = None
    length_key: str = "scenario.samples"    # the key that set the length (for messages)

    @property
    def t(self) -> np.ndarray:
        return np.arange(self.samples) * self.sample_time

    @property
    def noisy(self) -> bool:
        return bool(np.any(self.measurement_std > 0) or np.any(self.process_std > 0)
                    or any(s.kind == "noise" for s in self.unknown_inputs.values())
                    or any(s.kind == "noise" for s in self.inputs.values()))

    def onset_sample(self) -> int | None:
        """The first sample at which any fault is active (None without faults)."""
        if not self.faults:
            return None
        return min(f.profile.onset_sample(self.sample_time) for f in self.faults)

    def setting(self, name: str) -> ObserverSettings:
        return self.settings.get(name, ObserverSettings())

    def without_faults(self) -> "Scenario":
        import dataclasses
        return dataclasses.replace(self, faults=())


# -- what a section reader knows ----------------------------------------------------
#: The value a section reader gets for a table the scenario does not give (when
#: an absent table differs from an empty one).
ABSENT = object()


class Context:
    """What a section reader knows: the plant (``symbolic``, ``sampled``), the
    observers of the spec (``known``), the folder of relative CSV paths and the
    fields read by the sections before it (``ctx.sample_time``, ``ctx.samples``,
    ...), given as keywords when a reader is called alone."""

    def __init__(self, plant: LinearModel, *, symbolic: Any = None, sampled: Any = None,
                 known: Sequence[str] = (), base_dir: str | Path | None = None, **fields):
        self.plant, self.symbolic, self.sampled = plant, symbolic, sampled
        self.known = tuple(known)
        self.base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
        self.fields = dict(fields)

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["fields"][name]
        except KeyError:
            raise AttributeError(name) from None

    @property
    def active(self) -> list[str]:
        """The observers simulated: those listed in ``observers``, else all."""
        obs = self.fields.get("observers")
        return list(obs) if obs is not None else list(self.known)

    @property
    def t_last(self) -> float:
        """The last sample instant [s]."""
        return (self.samples - 1) * self.sample_time


# -- numbers within the scenario's ranges (docs/scenario.md, "Limits") ---------------
def _number(v: Any, key: str | None = None, **kw) -> float:
    """A finite number of magnitude at most ``MAX_VALUE`` (or ``bound``)."""
    return number(v, key, **{"bound": MAX_VALUE, **kw})


def _time(v: Any, key: str | None = None, **kw) -> float:
    """A time [s] within ``MAX_TIME``."""
    return number(v, key, bound=MAX_TIME, unit=" s", **kw)


def _seed(v: Any, key: str | None = None) -> int:
    return integer(v, key, maximum=MAX_SEED)


def _state_values(value: Any, plant: LinearModel,
                  start: Mapping[str, float] | None = None) -> dict[str, float]:
    """A table state → value (absolute), over ``start``."""
    out = dict(start or {})
    for k, v in table(value).items():
        if k not in plant.states:
            raise SpecError(f"{k!r} is not a state (states: {', '.join(plant.states)})", key=k)
        out[k] = _number(v, k)
    return out


# -- timing: model, sample_time, duration / samples ------------------------------------
def read_timing(raw: Mapping[str, Any], ctx: Context) -> dict[str, Any]:
    """``model``, ``sample_time`` and the run's length (``duration`` or ``samples``)."""
    model = _model(raw, ctx)
    ts = _sample_time(raw, ctx)
    return {"model": model, "sample_time": ts, "samples": _samples(raw, ts),
            "length_key": "duration" if "duration" in raw else "samples"}


def _model(raw: Mapping[str, Any], ctx: Context) -> str:
    default = "nonlinear" if ctx.symbolic is not None else "linear"
    model = choice(raw.get("model", default), "model", ("nonlinear", "linear"),
                   "must be 'nonlinear' or 'linear'")
    if model == "nonlinear" and ctx.symbolic is None:
        raise SpecError("the plant has no equations (it was given as matrices); use "
                        "model = 'linear'", key="model")
    if ctx.plant.is_discrete and model == "nonlinear":
        raise SpecError("a discrete plant is simulated by its linear model; use "
                        "model = 'linear'", key="model")
    return model


def _sample_time(raw: Mapping[str, Any], ctx: Context) -> float:
    """The grid period: given, else the plant's (a discrete plant's, its sampled
    model's, its equations')."""
    plant = ctx.plant
    if "sample_time" in raw:
        ts = _time(raw["sample_time"], "sample_time", positive=True)
        if plant.is_discrete and abs(ts - plant.sample_time) > 1e-12 * ts:
            raise SpecError(f"the plant is discrete with sample time {plant.sample_time:g} s; "
                            f"the scenario must use it, got {ts:g}", key="sample_time")
        return ts
    if plant.is_discrete:
        return float(plant.sample_time)
    if ctx.sampled is not None:
        return float(ctx.sampled.sample_time)
    if getattr(ctx.symbolic, "sample_time", None) is not None:
        return float(ctx.symbolic.sample_time)
    raise SpecError("is required: the plant has no sample_time", key="sample_time")


def _samples(raw: Mapping[str, Any], ts: float) -> int:
    """``samples``, or ``floor(duration/Ts) + 1``; at least 2, at most ``MAX_SAMPLES``."""
    if ("duration" in raw) == ("samples" in raw):
        raise SpecError("give exactly one of duration (seconds) or samples (count)",
                        key="duration")
    if "samples" in raw:
        return integer(raw["samples"], "samples", minimum=2, maximum=MAX_SAMPLES)
    steps = _time(raw["duration"], "duration", positive=True) / ts + 1e-9
    if not steps < MAX_SAMPLES:
        raise SpecError(f"gives {steps + 1:.4g} samples at {ts:g} s, more than the "
                        f"{MAX_SAMPLES:g} allowed; shorten the run or raise sample_time",
                        key="duration")
    samples = int(math.floor(steps)) + 1
    if samples < 2:
        raise SpecError(f"gives {samples} sample(s) at {ts:g} s; at least 2 are needed",
                        key="duration")
    return samples


# -- the run: observers, seed, substeps, evaluate_from, confirm, initial_state, plots --
def read_run(raw: Mapping[str, Any], ctx: Context) -> dict[str, Any]:
    """The observers simulated, the seeds and step counts, the alarm window and
    confirmation, the initial state and whether to draw figures."""
    obs = _observer_list(raw["observers"], ctx.known) if "observers" in raw else None
    seed = _seed(raw.get("seed", 0), "seed")
    substeps = None
    if "substeps" in raw:
        substeps = integer(raw["substeps"], "substeps", minimum=1, maximum=MAX_SUBSTEPS)
    evaluate_from = _time(raw.get("evaluate_from", 0.0), "evaluate_from", nonneg=True)
    if evaluate_from > ctx.t_last * (1 + 1e-12):
        raise SpecError(f"{evaluate_from:g} s is after the last sample ({ctx.t_last:g} s); the "
                        f"allowed range is [0, {ctx.t_last:g}] s", key="evaluate_from")
    confirm = integer(raw.get("confirm", 1), "confirm", minimum=1, maximum=ctx.samples,
                      why=" (the run's samples)")
    plant = ctx.plant
    x0 = {s: float(plant.operating_point.get(s, 0.0)) for s in plant.states}
    if "initial_state" in raw:
        with located("initial_state"):
            x0 = _state_values(raw["initial_state"], plant, x0)
    return {"observers": obs, "seed": seed, "substeps": substeps,
            "evaluate_from": evaluate_from, "confirm": confirm,
            "initial_state": MappingProxyType(x0),
            "plots": boolean(raw.get("plots", True), "plots")}


def _observer_list(v: Any, known: Sequence[str]) -> tuple[str, ...]:
    if not isinstance(v, (list, tuple)) or not v or not all(isinstance(s, str) for s in v):
        raise SpecError(f"must be a non-empty list of observer names, got {v!r:.60}",
                        key="observers")
    for i, s in enumerate(v):
        if s not in known:
            raise SpecError(f"{s!r} is not an observer of the spec (observers: "
                            f"{', '.join(known) or 'none'})", key=f"observers[{i}]")
    if len(set(v)) != len(v):
        raise SpecError("lists an observer twice", key="observers")
    return tuple(v)


# -- signals: [scenario.inputs], [scenario.unknown_inputs] ------------------------------
def read_inputs(value: Any, ctx: Context) -> dict[str, Any]:
    """``[scenario.inputs]``: a signal per input."""
    return {"inputs": _signals(value, ctx.plant.inputs, "inputs", ctx)}


def read_unknown_inputs(value: Any, ctx: Context) -> dict[str, Any]:
    """``[scenario.unknown_inputs]``: a signal per unknown input."""
    return {"unknown_inputs": _signals(value, ctx.plant.unknown_inputs, "unknown inputs", ctx)}


def _signals(value: Any, names: Sequence[str], what: str, ctx: Context) -> Mapping[str, Signal]:
    out = {}
    for j, (k, v) in enumerate(table(value).items()):
        if k not in names:
            raise SpecError(f"{k!r} is not one of the plant's {what} "
                            f"({', '.join(names) or 'none'})", key=k)
        with located(k):
            out[k] = read_signal(v, seed=ctx.seed + 1000 + j, base_dir=ctx.base_dir)
    return MappingProxyType(out)


def read_signal(v: Any, *, seed: int = 0, base_dir: str | Path | None = None) -> Signal:
    """One signal: a number (a constant) or a table with a ``type``
    (docs/scenario.md, "Signals"); a noise signal without its own seed draws
    from ``seed``, a CSV path is relative to ``base_dir``."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return Signal.constant(_number(v))
    tbl = table(v)
    typ = choice(tbl.get("type"), "type", _SIGNAL_TYPES,
                 f"type must be one of {', '.join(_SIGNAL_TYPES)}")
    check_keys(tbl, ("type",) + _SIGNAL_KEYS[typ])
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    return _SIGNAL_READERS[typ](tbl, seed=seed, base_dir=base)


def _entry(tbl: Mapping[str, Any], k: str, typ: str, default: float | None = None,
           **kw) -> float:
    """Number ``k`` of a signal table of type ``typ``; required without ``default``."""
    if k in tbl:
        return _number(tbl[k], k, **kw)
    if default is None:
        raise SpecError(f"is required for a signal of type {typ!r}", key=k)
    return default


def _constant(tbl, **_) -> Signal:
    return Signal("constant", value=_entry(tbl, "value", "constant"))


def _step(tbl, **_) -> Signal:
    return Signal("step", initial=_entry(tbl, "initial", "step", 0.0),
                  final=_entry(tbl, "final", "step"),
                  time=_entry(tbl, "time", "step", 0.0, nonneg=True, bound=MAX_TIME, unit=" s"))


def _sine(tbl, **_) -> Signal:
    return Signal("sine", amplitude=_entry(tbl, "amplitude", "sine"),
                  frequency=_entry(tbl, "frequency", "sine", nonneg=True),
                  phase=_entry(tbl, "phase", "sine", 0.0),
                  offset=_entry(tbl, "offset", "sine", 0.0))


def _noise(tbl, *, seed: int, **_) -> Signal:
    s = _seed(tbl["seed"], "seed") if "seed" in tbl else seed
    return Signal("noise", std=_entry(tbl, "std", "noise", nonneg=True),
                  mean=_entry(tbl, "mean", "noise", 0.0), seed=s)


def _interpolation(tbl: Mapping[str, Any]) -> str:
    return choice(tbl.get("interpolation", "hold"), "interpolation", ("hold", "linear"),
                  "must be 'hold' or 'linear'")


def _piecewise(tbl, **_) -> Signal:
    interp = _interpolation(tbl)
    times, values = tbl.get("times"), tbl.get("values")
    for k, arr in (("times", times), ("values", values)):
        if not isinstance(arr, (list, tuple)) or not arr:
            raise SpecError(f"must be a non-empty list of numbers, got {arr!r:.60}", key=k)
    tt = [_time(x, f"times[{i}]") for i, x in enumerate(times)]
    vv = [_number(x, f"values[{i}]") for i, x in enumerate(values)]
    if len(tt) != len(vv):
        raise SpecError(f"times has {len(tt)} entries but values has {len(vv)}; give one "
                        "value per breakpoint", key="values")
    if any(b <= a for a, b in zip(tt, tt[1:])):
        raise SpecError("must be strictly increasing", key="times")
    return Signal("piecewise", times=tuple(tt), values=tuple(vv), interpolation=interp)


def _csv(tbl, *, base_dir: Path, **_) -> Signal:
    interp = _interpolation(tbl)
    fname = string(tbl.get("file"), "file",
                   expected="must be the path of a CSV file (relative to the spec)")
    column = string(tbl.get("column"), "column", expected="must name a column of the CSV file")
    tcol = string(tbl.get("time_column", "t"), "time_column",
                  expected="must name a column of the CSV file")
    path = Path(fname)
    if not path.is_absolute():
        path = base_dir / path
    tt, vv = _csv_columns(path, tcol, column)
    return Signal("samples", times=tuple(tt), values=tuple(vv), interpolation=interp,
                  source=f"{path.name}:{column}")


def _csv_rows(path: Path) -> list[list[str]]:
    """The rows of a CSV file, read as a regular UTF-8 file of at most 16 MiB."""
    if not path.exists():
        raise SpecError(f"CSV file {str(path)!r} does not exist", key="file")
    raw = read_input(path, what="CSV file", key="file")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SpecError(f"CSV file {path.name!r} is not UTF-8 text ({exc.reason} at byte "
                        f"{exc.start})", key="file") from None
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if not rows:
        raise SpecError(f"CSV file {str(path)!r} is empty", key="file")
    return rows


def _csv_columns(path: Path, tcol: str, column: str) -> tuple[list[float], list[float]]:
    """The columns ``tcol`` and ``column`` of a CSV file with a header row (blank
    rows skipped)."""
    rows = _csv_rows(path)
    head = [h.strip() for h in rows[0]]
    for k, c in (("time_column", tcol), ("column", column)):
        if c not in head:
            raise SpecError(f"CSV file {path.name!r} has no column {c!r} (columns: "
                            f"{', '.join(head)})", key=k)
    it, iv = head.index(tcol), head.index(column)
    tt, vv = [], []
    for r, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            tt.append(float(row[it]))
            vv.append(float(row[iv]))
        except (ValueError, IndexError):
            raise SpecError(f"CSV file {path.name!r} line {r}: not a number in column "
                            f"{tcol!r} or {column!r}", key="file") from None
    _check_samples(path.name, tcol, tt, vv)
    return tt, vv


def _check_samples(name: str, tcol: str, tt: list[float], vv: list[float]) -> None:
    if not tt:
        raise SpecError(f"CSV file {name!r} has no data rows", key="file")
    if not all(np.isfinite(tt)) or not all(np.isfinite(vv)):
        raise SpecError(f"CSV file {name!r} contains non-finite values", key="file")
    if max(map(abs, tt)) > MAX_TIME or max(map(abs, vv)) > MAX_VALUE:
        raise SpecError(f"CSV file {name!r} has a time beyond +-{MAX_TIME:g} s or a value "
                        f"beyond +-{MAX_VALUE:g} (the allowed ranges)", key="file")
    if any(b <= a for a, b in zip(tt, tt[1:])):
        raise SpecError(f"CSV file {name!r}: column {tcol!r} must be strictly increasing",
                        key="time_column")


#: The keys and the reader of each signal type.
_SIGNAL_KEYS = {"constant": ("value",), "step": ("initial", "final", "time"),
                "sine": ("amplitude", "frequency", "phase", "offset"),
                "piecewise": ("times", "values", "interpolation"),
                "csv": ("file", "column", "time_column", "interpolation"),
                "noise": ("std", "mean", "seed")}
_SIGNAL_READERS = {"constant": _constant, "step": _step, "sine": _sine,
                   "piecewise": _piecewise, "csv": _csv, "noise": _noise}


# -- noise: [scenario.noise] ----------------------------------------------------------
def read_noise(value: Any, ctx: Context) -> dict[str, Any]:
    """``[scenario.noise]``: measurement std per output, process std per state, seed."""
    tbl = table(value)
    check_keys(tbl, ("measurement", "process", "seed"))
    plant = ctx.plant
    meas, proc = np.zeros(plant.p), np.zeros(plant.n)
    if "measurement" in tbl:
        meas = per_name(tbl["measurement"], plant.outputs, "measurement", "outputs",
                        bound=MAX_VALUE, nonneg=True)
    if "process" in tbl:
        proc = per_name(tbl["process"], plant.states, "process", "states", bound=MAX_VALUE,
                        nonneg=True)
    nseed = _seed(tbl["seed"], "seed") if "seed" in tbl else ctx.seed
    return {"measurement_std": meas, "process_std": proc, "noise_seed": nseed}


# -- faults: [[scenario.faults]] -------------------------------------------------------
_FAULT_KEYS = ("channel", "target", "kind", "size", "start", "start_sample", "end",
               "duration", "period", "duty")


def read_faults(raw: Mapping[str, Any], ctx: Context) -> dict[str, Any]:
    """``[[scenario.faults]]``: each fault, starting within the run."""
    v = raw.get("faults", [])
    if not isinstance(v, (list, tuple)):
        raise SpecError("must be an array of tables ([[scenario.faults]])", key="faults")
    out = []
    for i, f in enumerate(v):
        with located(f"faults[{i}]"):
            out.append(_within_run(read_fault(f, ctx.plant), ctx))
    return {"faults": tuple(out)}


def _within_run(fs: FaultSpec, ctx: Context) -> FaultSpec:
    """``fs``, refused if it starts after the last sample or ends before it starts."""
    p, ts = fs.profile, ctx.sample_time
    if p.start is not None and p.start > ctx.t_last * (1 + 1e-12):
        raise SpecError(f"the fault starts at {p.start:g} s, after the last sample "
                        f"({ctx.t_last:g} s) of the run", key="start")
    k0 = p.onset_sample(ts)
    if k0 >= ctx.samples:
        raise SpecError(f"the fault starts at sample {k0}, after the last sample "
                        f"{ctx.samples - 1} of the run",
                        key="start_sample" if p.start_sample is not None else "start")
    if p.end is not None and p.end <= p.onset(ts):
        raise SpecError(f"must be after the start ({p.onset(ts):g} s)", key="end")
    return fs


def read_fault(v: Any, plant: LinearModel) -> FaultSpec:
    """One ``[[scenario.faults]]`` table: channel, kind, size and time course."""
    tbl = table(v)
    check_keys(tbl, _FAULT_KEYS)
    ch, target, route, j = _fault_channel(tbl, plant)
    kind = _fault_kind(tbl)
    if "size" not in tbl:
        raise SpecError("is required: the fault's magnitude (in the channel's units)",
                        key="size")
    size = _number(tbl["size"], "size")
    if ("start" in tbl) == ("start_sample" in tbl):
        raise SpecError("give exactly one of start (seconds) or start_sample (sample index)",
                        key="start")
    start = _time(tbl["start"], "start", nonneg=True) if "start" in tbl else None
    start_k = integer(tbl["start_sample"], "start_sample") if "start_sample" in tbl else None
    end = _time(tbl["end"], "end", positive=True) if "end" in tbl else None
    prof = FaultProfile(kind, size, start=start, start_sample=start_k, end=end,
                        **_fault_shape(tbl, kind))
    return FaultSpec(ch, target, route, j, prof)


def _fault_channel(tbl: Mapping[str, Any], plant: LinearModel) -> tuple[str, str, str, int]:
    """The channel, its target (actuator, sensor or mixed), route and index."""
    ch = tbl.get("channel")
    if not isinstance(ch, str):
        raise SpecError("is required: the name of a fault channel, an input (actuator fault) "
                        f"or an output (sensor fault); got {ch!r:.60}", key="channel")
    if ch in plant.faults:
        j = plant.faults.index(ch)
        act = bool(np.any(np.asarray(plant.E_f)[:, j] != 0))
        sen = bool(np.any(np.asarray(plant.D_f)[:, j] != 0))
        target = "actuator" if act and not sen else ("sensor" if sen and not act else "mixed")
        route = "fault"
    elif ch in plant.inputs:
        j, target, route = plant.inputs.index(ch), "actuator", "input"
    elif ch in plant.outputs:
        j, target, route = plant.outputs.index(ch), "sensor", "output"
    else:
        raise SpecError(f"{ch!r} is not a fault channel, input or output of the plant (faults: "
                        f"{', '.join(plant.faults) or 'none'}; inputs: "
                        f"{', '.join(plant.inputs) or 'none'}; outputs: "
                        f"{', '.join(plant.outputs)})", key="channel")
    if "target" in tbl:
        tg = choice(tbl["target"], "target", ("actuator", "sensor"),
                    "must be 'actuator' or 'sensor'")
        if target != "mixed" and tg != target:
            raise SpecError(f"channel {ch!r} is a{'n' if target == 'actuator' else ''} "
                            f"{target} channel, not a{'n' if tg == 'actuator' else ''} {tg} "
                            "one", key="target")
        target = tg
    return ch, target, route, j


def _fault_kind(tbl: Mapping[str, Any]) -> str:
    kind = tbl.get("kind", "abrupt")
    kind = _FAULT_ALIASES.get(kind, kind) if isinstance(kind, str) else kind
    return choice(kind, "kind", FAULT_KINDS,
                  f"must be one of {', '.join(FAULT_KINDS)} (or additive, step, ramp)")


def _fault_shape(tbl: Mapping[str, Any], kind: str) -> dict[str, float]:
    """``duration`` of an incipient fault, ``period`` and ``duty`` of an intermittent one."""
    shape = {"duration": 0.0, "period": 0.0, "duty": 0.5}
    if kind == "incipient":
        shape["duration"] = _required_time(tbl, "duration", "an incipient fault: the ramp "
                                           "time [s] to full size")
    _only(tbl, ("duration",), "incipient", kind)
    if kind == "intermittent":
        shape["period"] = _required_time(tbl, "period", "an intermittent fault: the on/off "
                                         "period [s]")
        if "duty" in tbl:
            shape["duty"] = _number(tbl["duty"], "duty")
            if not 0 < shape["duty"] <= 1:
                raise SpecError(f"must be in (0, 1], got {shape['duty']!r}", key="duty")
    _only(tbl, ("period", "duty"), "intermittent", kind)
    return shape


def _required_time(tbl: Mapping[str, Any], k: str, what: str) -> float:
    if k not in tbl:
        raise SpecError(f"is required for {what}", key=k)
    return _time(tbl[k], k, positive=True)


def _only(tbl: Mapping[str, Any], keys: Sequence[str], owner: str, kind: str) -> None:
    """Refuse ``keys`` that apply to faults of kind ``owner`` only."""
    for k in keys:
        if k in tbl and kind != owner:
            raise SpecError(f"applies to {owner} faults only (this fault is {kind})", key=k)


# -- per-observer settings: [scenario.observer.NAME] -----------------------------------
def read_settings(value: Any, ctx: Context) -> dict[str, Any]:
    """``[scenario.observer.NAME]`` for observers of the spec."""
    out = {}
    for name, st in table(value).items():
        if name not in ctx.known:
            raise SpecError(f"{name!r} is not an observer of the spec (observers: "
                            f"{', '.join(ctx.known) or 'none'})", key=name)
        with located(name):
            out[name] = read_observer_settings(st, ctx.plant)
    return {"settings": MappingProxyType(out)}


def read_observer_settings(v: Any, plant: LinearModel) -> ObserverSettings:
    """One observer's ``signal``, ``threshold``, ``filter`` and ``initial_estimate``."""
    st = table(v)
    check_keys(st, ("signal", "threshold", "filter", "initial_estimate"))
    sig = choice(st.get("signal", "output"), "signal", SIGNALS)
    thr = _number(st["threshold"], "threshold", positive=True) if "threshold" in st else None
    flt = _time(st.get("filter", 0.0), "filter", nonneg=True)
    est = {}
    if "initial_estimate" in st:
        with located("initial_estimate"):
            est = _state_values(st["initial_estimate"], plant)
    return ObserverSettings(sig, thr, flt, MappingProxyType(est))


# -- threshold: [scenario.threshold] ---------------------------------------------------
_THRESHOLD_MODES = ("fixed", "fault_free", "monte_carlo")


def read_threshold(value: Any, ctx: Context) -> dict[str, Any]:
    """``[scenario.threshold]``: the mode (by default from ``value`` and the noise)
    and its numbers."""
    tbl = table(value)
    check_keys(tbl, ("mode", "value", "false_alarm_rate", "runs", "margin"))
    fixed = _number(tbl["value"], "value", positive=True) if "value" in tbl else None
    noisy = _noisy(ctx)
    default = "fixed" if fixed is not None else ("monte_carlo" if noisy else "fault_free")
    mode = choice(tbl.get("mode", default), "mode", _THRESHOLD_MODES,
                  "must be 'fixed', 'fault_free' or 'monte_carlo'")
    if mode == "fixed" and fixed is None:
        _every_observer_has_a_threshold(ctx)
    far = _number(tbl.get("false_alarm_rate", 0.01), "false_alarm_rate")
    if not 0 < far < 1:
        raise SpecError(f"must be in (0, 1), got {far!r}", key="false_alarm_rate")
    runs = integer(tbl.get("runs", 200), "runs", minimum=10, maximum=MAX_RUNS)
    margin = _number(tbl.get("margin", 2.0), "margin")
    if margin < 1:
        raise SpecError(f"must be >= 1, got {margin!r}", key="margin")
    if mode == "monte_carlo" and not noisy:
        raise SpecError("mode 'monte_carlo' needs noise ([scenario.noise] or a noise signal); "
                        "without noise every run is the same, use 'fault_free'", key="mode")
    return {"threshold": ThresholdSpec(mode, fixed, far, runs, margin)}


def _noisy(ctx: Context) -> bool:
    signals = list(ctx.unknown_inputs.values()) + list(ctx.inputs.values())
    return bool(np.any(ctx.measurement_std > 0) or np.any(ctx.process_std > 0)
                or any(s.kind == "noise" for s in signals))


def _every_observer_has_a_threshold(ctx: Context) -> None:
    missing = [o for o in ctx.active if ctx.settings.get(o, ObserverSettings()).threshold is None]
    if missing:
        raise SpecError("mode 'fixed' needs value (or a threshold for every observer under "
                        f"[scenario.observer.NAME]); missing for {', '.join(missing)}",
                        key="value")


# -- state feedback: [scenario.controller] ---------------------------------------------
def read_controller(value: Any, ctx: Context) -> dict[str, Any]:
    """``[scenario.controller]``: u = u_ref − K (x − x_op), K given or a discrete LQR."""
    if value is ABSENT:
        return {"controller": None}
    tbl = table(value)
    check_keys(tbl, ("kind", "K", "Q", "R"))
    kind = tbl.get("kind", "lqr" if "K" not in tbl else "gain")
    if kind == "gain":
        return {"controller": _gain(tbl, ctx.plant)}
    choice(kind, "kind", ("lqr", "gain"), "must be 'lqr' or 'gain'")
    return {"controller": _lqr(tbl, ctx)}


def _gain(tbl: Mapping[str, Any], plant: LinearModel) -> Mapping[str, Any]:
    if "K" not in tbl:
        raise SpecError("is required for kind 'gain': the m x n feedback matrix", key="K")
    for k in ("Q", "R"):
        if k in tbl:
            raise SpecError("applies to kind 'lqr' only", key=k)
    K = matrix(tbl["K"], "K", (plant.m, plant.n), allow_diagonal=False)
    return MappingProxyType({"kind": "gain", "K": bounded(K, "K", MAX_VALUE)})


def _lqr(tbl: Mapping[str, Any], ctx: Context) -> Mapping[str, Any]:
    """The discrete LQR gain of the plant's ZOH model at the sample time."""
    from symfdi.simulation.control import dlqr

    if "K" in tbl:
        raise SpecError("applies to kind 'gain' only", key="K")
    n, m = ctx.plant.n, ctx.plant.m
    Q = matrix(tbl.get("Q", 1.0), "Q", (n, n))
    R = matrix(tbl.get("R", 1.0), "R", (m, m))
    Q, R = bounded(Q, "Q", MAX_VALUE), bounded(R, "R", MAX_VALUE)
    try:
        K = dlqr(ctx.plant, ctx.sample_time, Q, R)
    except SpecError:
        raise
    except (np.linalg.LinAlgError, ValueError, FloatingPointError):
        K = None
    if K is None or not np.all(np.isfinite(K)):
        raise SpecError("the discrete LQR of these Q and R has no finite gain (Q and R too "
                        "far apart in scale?); rescale Q and R or give K", key="Q")
    return MappingProxyType({"kind": "lqr", "K": K, "Q": Q, "R": R})


# -- isolation: [scenario.isolation] ---------------------------------------------------
def read_isolation(value: Any, ctx: Context) -> dict[str, Any]:
    """``[scenario.isolation]``: the decision table and its window."""
    if value is ABSENT:
        return {"isolation": None}
    tbl = table(value)
    check_keys(tbl, ("signatures", "window"))
    window = _time(tbl.get("window", 0.5), "window", positive=True)
    with located("signatures"):
        signatures = _signatures(tbl.get("signatures"), ctx.active)
    return {"isolation": IsolationSpec(MappingProxyType(signatures), window)}


def _signatures(value: Any, active: Sequence[str]) -> dict[str, Mapping[str, int]]:
    """Hypothesis → observer → 0/1: the same observers in every row, no two rows alike."""
    sig = table(value)
    if not sig:
        raise SpecError("must list at least one fault hypothesis")
    out = {}
    for h, row in sig.items():
        with located(h):
            out[h] = MappingProxyType(_signature(row, active))
    if len({tuple(sorted(r)) for r in out.values()}) != 1:
        raise SpecError("every hypothesis must list the same observers")
    pats = [tuple(r[o] for o in sorted(r)) for r in out.values()]
    if len(set(pats)) != len(pats):
        raise SpecError("two hypotheses have the same signature, so they cannot be told apart")
    return out


def _signature(row: Any, active: Sequence[str]) -> dict[str, int]:
    out = {}
    for o, bit in table(row).items():
        if o not in active:
            raise SpecError(f"{o!r} is not a simulated observer ({', '.join(active)})", key=o)
        if bit not in (0, 1) or isinstance(bit, bool):
            raise SpecError(f"must be 0 (stays below threshold) or 1 (alarms), got {bit!r:.60}",
                            key=o)
        out[o] = int(bit)
    return out


# -- units: [scenario.units] -----------------------------------------------------------
def read_units(value: Any, ctx: Context) -> dict[str, Any]:
    """``[scenario.units]``: name → unit string, for the figures."""
    units = {k: string(v, k, expected="must be a unit string", empty=True)
             for k, v in table(value).items()}
    return {"units": MappingProxyType(units)}


# -- the parser ------------------------------------------------------------------------
#: The sections of ``[scenario]`` in the order they are read (a reader may use the
#: fields read before it): the table the section reads (``None``: keys of
#: ``[scenario]`` itself), its reader (keys relative to that table) and the value
#: it reads when the table is absent.
_SECTIONS = (
    (None, read_timing, None),
    (None, read_run, None),
    ("inputs", read_inputs, {}),
    ("unknown_inputs", read_unknown_inputs, {}),
    ("noise", read_noise, {}),
    (None, read_faults, None),
    ("observer", read_settings, {}),
    ("threshold", read_threshold, {}),
    ("controller", read_controller, ABSENT),
    ("isolation", read_isolation, ABSENT),
    ("units", read_units, {}),
)


def read_sections(raw: Mapping[str, Any], ctx: Context) -> dict[str, Any]:
    """Every section of the ``[scenario]`` table ``raw`` into the fields of a
    :class:`Scenario` (keys of errors relative to ``[scenario]``)."""
    table(raw)
    check_keys(raw, _TOP_KEYS)
    for name, read, absent in _SECTIONS:
        if name is None:
            ctx.fields.update(read(raw, ctx))
            continue
        with located(name):
            ctx.fields.update(read(raw.get(name, absent), ctx))
    return ctx.fields


def _plant_of(spec):
    plant = getattr(spec, "plant", None)
    if not isinstance(plant, LinearModel):
        raise TypeError("spec must provide .plant (a LinearModel)")
    return plant


def parse_scenario(raw: Mapping[str, Any] | None, spec, *,
                   observers: Sequence[str] | None = None, symbolic: Any = "spec",
                   file: str | None = None) -> Scenario:
    """Check the raw ``[scenario]`` table against ``spec`` and build a :class:`Scenario`.

    Parameters
    ----------
    raw : mapping
        The ``[scenario]`` table as read from TOML.
    spec : Spec
        The loaded spec (``.plant``, ``.symbolic``, ``.sampled``, ``.observers``,
        ``.file``); any object with these attributes will do.
    observers : sequence of str, optional
        The observer names that may be simulated (default: the spec's observers).
    symbolic : SymbolicPlant, optional
        A nonlinear plant to simulate instead of the spec's (e.g. with an
        uncertainty the designs do not model).
    file : str, optional
        The spec file, for messages and relative CSV paths (default ``spec.file``).

    Raises
    ------
    SpecError
        For every bad key or value, with the key (``scenario.faults[0].start``).
    """
    file = file if file is not None else getattr(spec, "file", None)
    file = str(file) if file is not None else None
    plant = _plant_of(spec)
    if symbolic == "spec":
        symbolic = getattr(spec, "symbolic", None)
    known = list(observers) if observers is not None else \
        [o.name for o in getattr(spec, "observers", ())]
    ctx = Context(plant, symbolic=symbolic, sampled=getattr(spec, "sampled", None),
                  known=known, base_dir=_base_dir(file))
    with located(file=file), located("scenario"):
        if raw is None:
            raise SpecError("the spec has no [scenario] table; add one (see docs/scenario.md)")
        fields = read_sections(raw, ctx)
    fields["length_key"] = f"scenario.{fields['length_key']}"
    return Scenario(plant=plant, symbolic=symbolic, file=file, **fields)


def _base_dir(file) -> Path:
    return Path(file).resolve().parent if file else Path.cwd()
