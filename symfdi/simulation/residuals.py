"""Residual generation, evaluation against thresholds, detection and isolation.

Residual generation (thesis §4.6): the output estimation error r = y − ŷ of
each observer, per channel and as its Euclidean norm ‖r‖.  A sliding-mode
observer keeps r ≈ 0 while it slides, so it is evaluated on its equivalent
output injection ν_eq instead (Edwards, Spurgeon & Patton 2000): the
``signal`` of an observer is one of

* ``output``: r = y − ŷ;
* ``injection``: ν_eq;
* ``fault``: the actuator-fault estimate f̂ = W ν_eq ([Edwards2000]);
* ``sensor_fault``: the sensor-fault estimate f̂₀ = W_s ν_eq of [Khooban2012] Eq 15
  (an Edwards–Spurgeon design with ``sensor_estimate = true``), one entry per
  output: the offset y − C x of a slowly varying sensor fault;
* ``unexplained_injection``: (I − W⁺W) ν_eq, the part of the injection that
  no actuator fault along the design's E_f explains (≈ 0 under such faults,
  ≠ 0 under sensor faults) — the residual of an SMO in a bank.

Evaluation: an alarm at sample k when ‖s_k‖ > τ for ``confirm`` consecutive
samples; the detection time is the first confirmed alarm at or after the
fault onset (all ``confirm`` samples after it), a false alarm is a confirmed
alarm in the evaluation window before it.  Thresholds are fixed, or chosen
from fault-free runs: the (1 − α) quantile of the per-run peak ‖s‖ over
Monte-Carlo realizations gives a per-run false-alarm rate α.  Isolation
compares the pattern of alarms of a bank of observers with a decision table
(one signature per fault hypothesis).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from symfdi.errors import NonFiniteError, SpecError
from symfdi.simulation.forms import SimulationForm

__all__ = ["signal_map", "sensor_map", "residual_signal", "lowpass", "Evaluation", "evaluate", "confirmed_alarms",
           "threshold_for_rate", "false_alarm_rate", "detection_delays", "Isolation",
           "isolate"]


def signal_map(form: SimulationForm, signal: str) -> tuple[str, np.ndarray, tuple[str, ...]]:
    """``(base, M, labels)``: the signal is M @ base with base ``"r"`` or ``"v"``.

    Raises
    ------
    SpecError
        When the signal needs an injection (a non-SMO) or W (a design without it).
    """
    dp = form.design.plant
    key = f"scenario.observer.{form.name}.signal"
    if signal == "output":
        return "r", np.eye(dp.p), tuple(f"r_{s}" for s in dp.outputs)
    if signal == "residual":              # fdo-hinf: the trace's r is V (y − ŷ) already
        if getattr(form, "V", None) is None:
            raise SpecError(f"signal 'residual' needs a residual weight V (kind fdo-hinf); "
                            f"{form.name!r} is of kind {form.kind!r} (use 'output')", key=key)
        return "r", np.eye(dp.p), tuple(f"r{i + 1}" for i in range(dp.p))
    if form.injection is None:
        raise SpecError(f"signal {signal!r} needs a sliding-mode observer; {form.name!r} is "
                        f"of kind {form.kind!r} (use 'output')", key=key)
    nv = form.n_v
    if signal == "injection":
        return "v", np.eye(nv), tuple(f"v_{j + 1}" for j in range(nv))
    if signal == "sensor_fault":
        return "v", sensor_map(form, key), tuple(f"f0hat_{s}" for s in dp.outputs)
    if form.W is None:
        raise SpecError(f"signal {signal!r} needs the fault reconstruction matrix W, which "
                        f"design {form.name!r} does not export", key=key)
    W = form.W
    if signal == "fault":
        q = W.shape[0]
        names = dp.faults if len(dp.faults) == q else tuple(f"f{j + 1}" for j in range(q))
        return "v", W, tuple(f"fhat_{s}" for s in names)
    if signal == "unexplained_injection":
        M = np.eye(nv) - np.linalg.pinv(W) @ W
        return "v", M, tuple(f"v_perp_{j + 1}" for j in range(nv))
    raise SpecError(f"unknown signal {signal!r}", key=key)


def sensor_map(form: SimulationForm, key: str | None = None) -> np.ndarray:
    """W_s (p × n_v) of a design, f̂₀ = W_s ν_eq ([Khooban2012] Eq 15); SpecError (at
    ``key``) when the design does not export it."""
    W_s = form.design.matrices.get("W_s")
    if W_s is None:
        raise SpecError(f"signal 'sensor_fault' needs the sensor-fault estimate matrix W_s, "
                        f"which design {form.name!r} (kind {form.kind!r}) does not export; "
                        "design it as smo-edwards-spurgeon with sensor_estimate = true",
                        key=key)
    W_s = np.asarray(W_s, dtype=float)
    if W_s.shape != (form.design.plant.p, form.n_v):
        raise SpecError(f"design {form.name!r}: W_s must have shape "
                        f"{(form.design.plant.p, form.n_v)}, got {W_s.shape}", key=key)
    return W_s


#: Up to this many samples :func:`lowpass` runs its own loop (about 2 µs a sample)
#: instead of importing scipy.signal (0.3–0.6 s, most of it scipy.stats).
LOWPASS_LOOP_MAX = 20_000


def lowpass(x: np.ndarray, a: float) -> np.ndarray:
    """First-order low-pass filter along axis 0: y_k = a y_{k−1} + (1 − a) x_k, y_{−1} = 0
    (a = e^{−Ts/τ}; the same recursion the engine applies to the equivalent injection).
    The loop rounds as scipy.signal.lfilter does (the same two products and one sum
    per sample), which longer signals use."""
    if a <= 0:
        return np.asarray(x)
    x = np.asarray(x, dtype=float)
    if x.shape[0] > LOWPASS_LOOP_MAX:
        from scipy.signal import lfilter

        return lfilter([1.0 - a], [1.0, -a], x, axis=0)
    y, b, prev = np.empty_like(x), 1.0 - a, np.zeros(x.shape[1:])
    for k in range(x.shape[0]):
        prev = y[k] = b * x[k] + a * prev
    return y


def residual_signal(obs: Mapping[str, np.ndarray], form: SimulationForm, signal: str, *,
                    filter: float = 0.0, sample_time: float | None = None
                    ) -> tuple[np.ndarray, tuple[str, ...]]:
    """The K × c evaluated signal of one observer's trace and its channel labels.

    ``filter`` (time constant [s]) low-pass filters an output residual; signals built
    on the injection are filtered in the engine already (ν_eq in the trace).
    """
    base, M, labels = signal_map(form, signal)
    s = obs["r"] if base == "r" else obs["v"]
    s = s @ M.T
    if base == "r" and filter > 0:
        s = lowpass(s, float(np.exp(-sample_time / filter)))
    return s, labels


def confirmed_alarms(norm: np.ndarray, threshold: float, confirm: int = 1) -> np.ndarray:
    """Boolean (…, K): ‖s‖ > τ at this sample and the ``confirm − 1`` before it."""
    a = np.asarray(norm) > threshold
    if confirm <= 1:
        return a
    c = np.cumsum(a, axis=-1, dtype=np.int64)
    pad = np.zeros(c.shape[:-1] + (confirm,), dtype=np.int64)
    prev = np.concatenate([pad, c], axis=-1)[..., :c.shape[-1]]
    return (c - prev) >= confirm


@dataclass(frozen=True)
class Evaluation:
    """One observer's residual against its threshold.

    ``ranges`` maps each channel label to (min, max) over the evaluation
    window of the output residual r = y − ŷ (as simulated, unfiltered); ``peak_before`` is max ‖s‖ before the onset (whole
    window without fault), ``detection_sample``/``delay`` are None when the
    fault is missed (or there is none).
    """

    name: str
    kind: str
    signal: str
    labels: tuple[str, ...]
    threshold: float
    threshold_source: str
    ranges: Mapping[str, tuple[float, float]]
    peak_before: float
    peak_after: float | None
    false_alarm: bool
    first_false_alarm: float | None
    detection_sample: int | None
    detection_time: float | None
    delay: float | None
    delay_samples: int | None


def evaluate(name: str, kind: str, signal: str, labels, s: np.ndarray, threshold: float,
             source: str, *, sample_time: float, onset: int | None, start: int,
             confirm: int, raw: tuple[np.ndarray, tuple[str, ...]] | None = None) -> Evaluation:
    """Evaluate the signal ``s`` (K × c) of one run (see the module docstring).

    ``ranges`` are those of ``raw = (r, labels)`` when given (the unfiltered
    output residual), else of ``s``.
    """
    s = np.asarray(s, dtype=float)
    K = s.shape[0]
    norm = np.linalg.norm(s, axis=1)
    a = confirmed_alarms(norm, threshold, confirm)
    end_pre = K if onset is None else onset
    win = slice(start, K)
    rs, rl = (s, labels) if raw is None else (np.asarray(raw[0], dtype=float), raw[1])
    ranges = {lab: (float(np.min(rs[win, j])), float(np.max(rs[win, j])))
              for j, lab in enumerate(rl)} if K > start else {}
    pre = norm[start:end_pre]
    peak_before = float(np.max(pre)) if pre.size else 0.0
    fa_idx = np.flatnonzero(a[start:end_pre])
    false_alarm = bool(fa_idx.size)
    first_fa = float((start + fa_idx[0]) * sample_time) if false_alarm else None
    det = dt = delay = dk = None
    peak_after = None
    if onset is not None and onset < K:
        peak_after = float(np.max(norm[onset:]))
        cand = np.flatnonzero(a[onset + confirm - 1:]) if onset + confirm - 1 < K else []
        if len(cand):
            det = int(onset + confirm - 1 + cand[0])
            dt = det * sample_time
            dk = det - onset
            delay = dk * sample_time
    return Evaluation(name, kind, signal, tuple(labels), float(threshold), source, ranges,
                      peak_before, peak_after, false_alarm, first_fa, det, dt, delay, dk)


def threshold_for_rate(peaks: np.ndarray, rate: float) -> float:
    """The threshold whose per-run false-alarm rate over these fault-free peaks is ≤ ``rate``.

    The ``ceil((1 − rate) N)``-th smallest peak (an order statistic, so that
    at most ``floor(rate N)`` runs exceed it).
    """
    p = np.sort(np.asarray(peaks, dtype=float).ravel())
    N = p.size
    if N == 0:
        raise ValueError("no fault-free runs")
    if not np.all(np.isfinite(p)):     # sort puts NaN last: it would hide a diverged run
        raise NonFiniteError(f"{int(np.sum(~np.isfinite(p)))} of the {N} fault-free peaks "
                             "are not finite (diverged runs); no threshold can be set")
    k = int(np.ceil((1.0 - rate) * N - 1e-9))
    k = min(max(k, 1), N)
    return float(p[k - 1])


def false_alarm_rate(norms: np.ndarray, thresholds: Sequence[float], *, start: int = 0,
                     end: int | None = None, confirm: int = 1) -> np.ndarray:
    """Per-run false-alarm rate for each threshold: the fraction of (fault-free)
    runs (rows of ``norms``, R × K) with a confirmed alarm in ``[start, end)``."""
    n = np.asarray(norms)[:, start:end]
    return np.array([float(np.mean(np.any(confirmed_alarms(n, t, confirm), axis=1)))
                     for t in np.atleast_1d(thresholds)])


def detection_delays(norms: np.ndarray, thresholds: Sequence[float], onset: int, *,
                     confirm: int = 1) -> np.ndarray:
    """Detection delay in samples (R × G; −1 where missed) for faulty runs."""
    n = np.asarray(norms)[:, onset:]
    out = np.full((n.shape[0], len(np.atleast_1d(thresholds))), -1, dtype=np.int64)
    for g, t in enumerate(np.atleast_1d(thresholds)):
        a = confirmed_alarms(n, t, confirm)
        a[:, :confirm - 1] = False
        hit = np.any(a, axis=1)
        first = np.argmax(a, axis=1)
        out[:, g] = np.where(hit, first, -1)
    return out


@dataclass(frozen=True)
class Isolation:
    """The decision of a decision table: ``pattern`` (observer → 0/1 observed
    alarm in the window), the matching ``hypothesis`` (None if no or several
    signatures match) and the window used."""

    pattern: Mapping[str, int]
    hypothesis: str | None
    candidates: tuple[str, ...]
    window: tuple[float, float] | None

    def describe(self) -> str:
        if self.window is None:
            return "isolation: no alarm, nothing to isolate"
        pat = ", ".join(f"{k}={v}" for k, v in self.pattern.items())
        if self.hypothesis:
            return (f"isolation: pattern ({pat}) in [{self.window[0]:.4g}, {self.window[1]:.4g}] "
                    f"s matches hypothesis {self.hypothesis!r}")
        return f"isolation: pattern ({pat}) matches no single hypothesis"


def isolate(evaluations: Mapping[str, Evaluation], norms: Mapping[str, np.ndarray],
            signatures: Mapping[str, Mapping[str, int]], window: float, *,
            sample_time: float, confirm: int = 1) -> Isolation:
    """Apply a decision table after the bank's first detection.

    ``norms`` are the observers' ‖s‖ traces; an observer's bit is 1 when it has
    a confirmed alarm between the first detection of any observer of the table
    and ``window`` seconds later.
    """
    obs = sorted(next(iter(signatures.values())))
    dets = [evaluations[o].detection_sample for o in obs
            if evaluations[o].detection_sample is not None]
    if not dets:
        return Isolation({o: 0 for o in obs}, None, (), None)
    k0 = min(dets)
    span = window / sample_time          # samples in the window; at most the run's
    K = len(next(iter(norms.values())))
    k1 = k0 + (K if not span < K else int(round(span)))
    pattern = {}
    for o in obs:
        a = confirmed_alarms(norms[o], evaluations[o].threshold, confirm)
        pattern[o] = int(np.any(a[k0:k1 + 1]))
    cands = tuple(h for h, row in signatures.items() if all(row[o] == pattern[o] for o in obs))
    return Isolation(pattern, cands[0] if len(cands) == 1 else None, cands,
                     (k0 * sample_time, k1 * sample_time))
