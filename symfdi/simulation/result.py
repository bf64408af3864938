"""The result of a simulated scenario: traces, evaluations, CSV and PNG output.

Files written by :meth:`SimulationResult.write` (``symfdi simulate``):

* ``NAME.csv`` per observer: ``t`` [s], ``sample``, the measured outputs, the
  estimates ŷ, the residuals r = y − ŷ, for sliding-mode observers the
  equivalent injection ν and the fault estimate f̂ (and, for a design with W_s,
  the sensor-fault estimate f̂₀ = W_s ν of [Khooban2012] Eq 15), the evaluated signal's
  norm, the threshold and the alarm flag; every channel column is named by
  its channel (:func:`channel_names`: ``r_IA``, ``v_omega``, ``fhat_f_VA``);
* ``NAME.png`` per observer: the residual channels over time and the evaluated
  signal's norm against the threshold, the fault onset and the detection marked;
* ``plant.csv``: the applied inputs, the true faults, the measured outputs and
  the plant state;
* ``summary.csv``: one row per observer (ranges, threshold, detection).

Figures use matplotlib's Agg canvas directly (no pyplot, no backend change).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from symfdi.simulation.engine import Trace
from symfdi.simulation.residuals import Evaluation, Isolation, confirmed_alarms, sensor_map
from symfdi.simulation.scenario import Scenario

__all__ = ["SimulationResult", "channel_names", "fmt_seconds", "fmt_delay"]


def _fmt(x: float | None, digits: int = 4) -> str:
    if x is None:
        return "-"
    return f"{x:.{digits}g}"


def fmt_seconds(x: float) -> str:
    """A time in seconds with 4 significant digits, never in exponent form below 1e9 s
    (``0.109``, ``1013``, ``12345``)."""
    x = float(x)
    if x == 0 or not np.isfinite(x):
        return f"{x:g}"
    digits = max(4, int(np.floor(np.log10(abs(x)))) + 1)
    return f"{x:.{digits}g}"


def fmt_delay(delay: float, duration: float) -> str:
    """A detection delay in the run's own time scale: milliseconds for a sub-second
    delay in a run shorter than 100 s (``9 ms``), else seconds (``13 s`` on a 1000 s
    run, never ``1.3e+04 ms``)."""
    if abs(delay) < 1.0 and duration < 100.0:
        return f"{delay * 1e3:.4g} ms"
    return f"{fmt_seconds(delay)} s"


def channel_names(form, key: str) -> tuple[str, ...]:
    """The channel names of the trace's ``key`` of one observer's simulation form:
    ``v`` (the equivalent injection) and ``fhat`` (the fault estimate f̂ = W v).

    The injection is named by the outputs when it has one entry per output (v = Γ
    φ(S e_y) for the Utkin, Edwards–Spurgeon and Tan–Edwards kinds), by the states
    when it enters the state equation directly (G_v = I, Walcott–Żak); the fault
    estimate by the design's fault channels (its report's ``fault_channels`` or
    ``channels``).  Anything else is numbered from 1.
    """
    dp, rep = form.design.plant, form.design.report
    if key == "v":
        nv = form.n_v
        G = form.G_v
        if G is not None and G.shape == (dp.n, nv) and np.array_equal(G, np.eye(dp.n)):
            names = dp.states
        else:
            names = dp.outputs if nv == dp.p else ()
        return tuple(names) if len(names) == nv else tuple(str(j + 1) for j in range(nv))
    q = 0 if form.W is None else form.W.shape[0]
    for cand in (rep.get("fault_channels"), rep.get("channels"), dp.faults):
        if isinstance(cand, (list, tuple)) and len(cand) == q:
            return tuple(str(c) for c in cand)
    return tuple(str(j + 1) for j in range(q))


def _signal_labels(form, ev) -> tuple[str, ...]:
    """The evaluated signal's channels, named as in the observer's CSV."""
    if ev.signal == "fault":
        return tuple(f"fhat_{c}" for c in channel_names(form, "fhat"))
    if ev.signal == "injection":
        return tuple(f"v_{c}" for c in channel_names(form, "v"))
    return tuple(ev.labels)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """One run of a scenario (see the module docstring)."""

    scenario: Scenario
    setup: Any
    trace: Trace
    fault_free: Trace | None
    evaluations: Mapping[str, Evaluation]
    signals: Mapping[str, tuple[np.ndarray, tuple[str, ...]]]
    isolation: Isolation | None
    monte_carlo: Any = None

    # -- views ----------------------------------------------------------------
    @property
    def t(self) -> np.ndarray:
        return self.trace.t

    def residual(self, name: str) -> np.ndarray:
        """r = y − ŷ of observer ``name`` (K × p_i)."""
        return self.trace.observers[name]["r"]

    def fault_signal(self) -> np.ndarray:
        """The injected faults (K × number of scenario faults)."""
        sc = self.scenario
        if not sc.faults:
            return np.zeros((sc.samples, 0))
        return np.column_stack([f.profile.evaluate(self.t, sc.sample_time) for f in sc.faults])

    def table(self) -> list[dict[str, Any]]:
        """One dict per observer: ranges, threshold and detection (as in summary.csv)."""
        rows = []
        for nm, ev in self.evaluations.items():
            rows.append({
                "observer": nm, "kind": ev.kind, "signal": ev.signal,
                "evaluated": " ".join(_signal_labels(
                    next(f for f in self.setup.forms if f.name == nm), ev)),
                **{f"{lab}_min": lo for lab, (lo, hi) in ev.ranges.items()},
                **{f"{lab}_max": hi for lab, (lo, hi) in ev.ranges.items()},
                "peak_before_onset": ev.peak_before, "threshold": ev.threshold,
                "threshold_source": ev.threshold_source, "false_alarm": ev.false_alarm,
                "detection_time": ev.detection_time, "delay": ev.delay,
                "delay_samples": ev.delay_samples})
        return rows

    # -- text ------------------------------------------------------------------
    def summary(self) -> str:
        """The table ``symfdi simulate`` prints (:meth:`summary_lines`, one string)."""
        return "\n".join(self.summary_lines())

    def summary_lines(self) -> list[str]:
        """Per-observer residual ranges and detection times, for the command line."""
        sc = self.scenario
        eng = self.setup.engine
        P = sc.plant
        dur = (sc.samples - 1) * sc.sample_time
        how = ("exact ZOH" if sc.model == "linear" else "RK4")
        lines = [f"scenario: {sc.samples} samples at {sc.sample_time:g} s ({dur:g} s), "
                 f"{sc.model} plant {P.name!r} ({how}, {eng.substeps} internal step(s) per "
                 "sample)"]
        for nm, hl in eng.layer_resolution().items():
            if hl == float("inf"):
                lines.append(f"{nm}: discontinuous injection sampled every h = "
                             f"{eng.Ts / eng.substeps:.3g} s")
            elif hl <= 0.5 + 1e-12:
                lines.append(f"{nm}: boundary layer resolved (h * Lip = {hl:.2g})")
            else:
                lines.append(f"{nm}: boundary layer thinner than the internal step "
                             f"(h * Lip = {hl:.2g}): it acts as the discontinuous law; "
                             "raise scenario.substeps to resolve it")
        if sc.controller is not None:
            lines.append(f"state feedback: {sc.controller['kind']} gain K = "
                         + np.array2string(np.asarray(sc.controller['K']), precision=4))
        for f in sc.faults:
            lines.append(f"fault: {f.channel} ({f.target}) {f.profile.describe(sc.sample_time)}")
        if not sc.faults:
            lines.append("fault: none (fault-free run)")
        if sc.noisy:
            lines.append("noise: measurement std " + _vec(sc.measurement_std, P.outputs)
                         + "; process std " + _vec(sc.process_std, P.states)
                         + f"; seed {sc.noise_seed}")
        rows = []
        for nm, ev in self.evaluations.items():
            rng = "; ".join(f"{lab} [{_fmt(lo, 3)}, {_fmt(hi, 3)}]"
                            for lab, (lo, hi) in ev.ranges.items())
            if ev.signal != "output":
                rng += "; evaluated " + self._evaluated(nm)
            if ev.detection_time is not None:
                det = (f"{fmt_seconds(ev.detection_time)} s (delay "
                       f"{fmt_delay(ev.delay, dur)}, {ev.delay_samples} samples)")
            elif sc.faults:
                det = "not detected"
            else:
                det = "-"
            fa = "FALSE ALARM at " + _fmt(ev.first_false_alarm) + " s" if ev.false_alarm else "no"
            rows.append([nm, ev.kind, ev.signal, rng, _fmt(ev.threshold, 3),
                         _fmt(ev.peak_before, 3), fa, det])
        lines.append("")
        lines += _table(rows, ["observer", "kind", "signal", "residual r = y - yhat: [min, max]",
                               "threshold", "signal peak before onset", "false alarm",
                               "detected"])
        lines.append("")
        for nm, ev in self.evaluations.items():
            lines.append(f"threshold {nm}: {ev.threshold_source}")
        if self.isolation is not None:
            lines.append(self.isolation.describe())
        if self.monte_carlo is not None:
            mc = self.monte_carlo
            when = (f"from the user cache (computed in {mc.seconds:.3g} s)"
                    if getattr(mc, "cached", False) else f"in {mc.seconds:.3g} s")
            lines.append(f"Monte-Carlo: {mc.runs} fault-free runs x {sc.samples} samples "
                         f"{when}")
        return lines

    def _evaluated(self, nm: str) -> str:
        """What observer ``nm`` is judged on when it is not its output residual: the
        channels of the evaluated signal and their ranges over the evaluation window
        (``fhat_f_VA [-0.01, 0.52]``)."""
        sc, ev = self.scenario, self.evaluations[nm]
        fm = next(f for f in self.setup.forms if f.name == nm)
        s, _ = self.signals[nm]
        k0 = int(np.ceil(sc.evaluate_from / sc.sample_time - 1e-9))
        win = np.asarray(s, dtype=float)[k0:]
        labels = _signal_labels(fm, ev)
        if not win.shape[0] or len(labels) != win.shape[1]:
            return f"‖{ev.signal}‖"
        return "; ".join(f"{lab} [{_fmt(float(win[:, j].min()), 3)}, "
                         f"{_fmt(float(win[:, j].max()), 3)}]" for j, lab in enumerate(labels))

    # -- files -----------------------------------------------------------------
    def write(self, out_dir: str | Path) -> list[Path]:
        """Write the CSV and PNG files of the module docstring, all or nothing; returns
        the paths.

        Every file's bytes are made in memory first (:meth:`files`), then written
        by :func:`symfdi._files.write_files` (temporary files renamed into place,
        SIGINT/SIGTERM deferred over the renames).
        """
        from symfdi._files import write_files
        from symfdi._progress import activity

        names = list(self.evaluations)
        with activity("making the CSV and PNG files"):
            files = self.files()
        return write_files(files, out_dir, owners=output_files(names, self.scenario.plots),
                           file=self.scenario.file)

    def files(self) -> dict[str, bytes]:
        """Every output file as ``{file name: bytes}`` (nothing is written)."""
        files = {"plant.csv": self._plant_csv()}
        for nm in self.evaluations:
            files[f"{nm}.csv"] = self._observer_csv(nm)
            if self.scenario.plots:
                buf = io.BytesIO()
                self.plot(nm, buf)
                files[f"{nm}.png"] = buf.getvalue()
        files["summary.csv"] = self._summary_csv()
        return files

    def _plant_csv(self) -> bytes:
        sc, tr = self.scenario, self.trace
        P = sc.plant
        cols = [("t", tr.t), ("sample", np.arange(sc.samples))]
        cols += [(f"u_{s}", tr.u[:, i]) for i, s in enumerate(P.inputs)]
        fs = self.fault_signal()
        cols += [(f"fault_{f.channel}", fs[:, j]) for j, f in enumerate(sc.faults)]
        cols += [(f"y_{s}", tr.y[:, i]) for i, s in enumerate(P.outputs)]
        cols += [(f"x_{s}", tr.x[:, i]) for i, s in enumerate(P.states)]
        return _csv_bytes(cols)

    def _observer_csv(self, nm: str) -> bytes:
        sc, tr = self.scenario, self.trace
        ob = tr.observers[nm]
        ev = self.evaluations[nm]
        fm = next(f for f in self.setup.forms if f.name == nm)
        outs = fm.design.plant.outputs
        y = ob["yhat"] + ob["r"]
        cols = [("t", tr.t), ("sample", np.arange(sc.samples))]
        cols += [(f"y_{s}", y[:, i]) for i, s in enumerate(outs)]
        cols += [(f"yhat_{s}", ob["yhat"][:, i]) for i, s in enumerate(outs)]
        cols += [(f"r_{s}", ob["r"][:, i]) for i, s in enumerate(outs)]
        cols += [(f"xhat_{s}", ob["xhat"][:, i]) for i, s in enumerate(fm.design.plant.states)]
        for key in ("v", "fhat"):
            if key in ob:
                names = channel_names(fm, key)
                if len(names) != ob[key].shape[1]:
                    names = tuple(str(j + 1) for j in range(ob[key].shape[1]))
                cols += [(f"{key}_{c}", ob[key][:, j]) for j, c in enumerate(names)]
        if "v" in ob and "W_s" in fm.design.matrices:      # Eq 15: f0_hat = W_s nu_eq
            f0 = ob["v"] @ sensor_map(fm, f"observers.{nm}").T
            cols += [(f"f0hat_{s}", f0[:, i]) for i, s in enumerate(outs)]
        s, _ = self.signals[nm]
        norm = np.linalg.norm(s, axis=1)
        cols += [("signal_norm", norm), ("threshold", np.full(sc.samples, ev.threshold)),
                 ("alarm", confirmed_alarms(norm, ev.threshold, sc.confirm).astype(int))]
        return _csv_bytes(cols)

    def _summary_csv(self) -> bytes:
        rows = self.table()
        keys = list(dict.fromkeys(k for r in rows for k in r))
        fh = io.StringIO(newline="")
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
        return fh.getvalue().encode()

    def plot(self, nm: str, path=None):
        """The residual figure of observer ``nm``; saved as PNG when ``path`` (a file name
        or a binary file object) is given.

        Every text that comes from the spec (names, units) is drawn as plain text,
        never as matplotlib mathtext or LaTeX, and an axis whose data reach beyond
        1e100 in magnitude is drawn in units of a power of ten (matplotlib's limits
        and ticks overflow near the float64 maximum).
        """
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        with matplotlib.rc_context({"text.usetex": False}):
            fig = Figure(figsize=(8, 5.5))
            FigureCanvasAgg(fig)
            # fixed margins (room for two-line axis labels): a layout engine measures every
            # text first and took 40 % of the time of each figure
            fig.subplots_adjust(**_MARGINS)
            self._draw(nm, *fig.subplots(2, 1, sharex=True))
            if path is None:
                return fig
            fig.savefig(path, dpi=110, format="png")
        return Path(path) if isinstance(path, (str, Path)) else path

    def _draw(self, nm: str, ax1, ax2) -> None:
        sc, tr = self.scenario, self.trace
        ev = self.evaluations[nm]
        fm = next(f for f in self.setup.forms if f.name == nm)
        outs = fm.design.plant.outputs
        units = sc.units
        ts, t_unit = _axis_scale(tr.t)
        t = _scaled(tr.t, ts)
        r = tr.observers[nm]["r"]
        rs, r_unit = _axis_scale(r)
        for i, s in enumerate(outs):
            u = units.get(s)
            ax1.plot(t, _scaled(r[:, i], rs), lw=0.9,
                     label=_plain(f"{s}" + (f" [{u}]" if u else "")))
        common = {units.get(s) for s in outs}
        one = common.pop() if len(common) == 1 and None not in common else None
        ax1.set_ylabel(_plain(f"residual r = y − ŷ{r_unit} [{one}]") if one is not None
                       else f"residual r = y − ŷ{r_unit}\n[units of each output]")
        ax1.legend(loc="best", fontsize=8)
        ax1.set_title(_plain(f"{nm} ({fm.kind}): residual"))
        s, labels = self.signals[nm]
        norm = np.hypot.reduce(s, axis=1) if s.shape[1] else np.zeros(s.shape[0])
        ns, n_unit = _axis_scale(norm, ev.threshold)
        sig_name = {"output": "‖r‖", "injection": "‖ν_eq‖", "fault": "‖f̂‖",
                    "unexplained_injection": "‖(I − W⁺W) ν_eq‖",
                    "sensor_fault": "‖f̂₀‖", "residual": "‖V (y − ŷ)‖"}[ev.signal]
        tau = sc.setting(nm).filter
        extra = f", low-pass τ = {tau:g} s" if tau > 0 else ""
        ax2.plot(t, _scaled(norm, ns), lw=0.9, color="C0",
                 label=f"{sig_name} ({ev.signal}{extra})")
        ax2.axhline(_scaled(ev.threshold, ns), color="C3", ls="--", lw=1.0,
                    label=f"threshold {ev.threshold:.3g}")
        onset = sc.onset_sample()
        for ax in (ax1, ax2):
            if onset is not None:
                ax.axvline(_scaled(onset * sc.sample_time, ts), color="k", ls=":", lw=1.0)
        if onset is not None:
            ax2.plot([], [], color="k", ls=":", label=f"fault onset {onset * sc.sample_time:g} s")
        if ev.detection_time is not None:
            ax2.plot([_scaled(ev.detection_time, ts)],
                     [_scaled(norm[ev.detection_sample], ns)], "v", color="C3",
                     label=f"detected {ev.detection_time:.4g} s")
        ax2.set_xlabel(f"time t [s]{t_unit}")
        if ev.signal in ("output", "sensor_fault", "residual"):
            common = {units.get(o) for o in outs}
            unit = common.pop() if len(common) == 1 and None not in common else \
                "units of the outputs"
        elif ev.signal == "fault":
            fl = [lab[len("fhat_"):] for lab in _signal_labels(fm, ev)]
            common = {units.get(f) for f in fl}
            unit = common.pop() if len(common) == 1 and None not in common else \
                "units of the faults"
        else:
            unit = "units of the injection"
        ax2.set_ylabel(_plain(f"{sig_name}{n_unit}\n[{unit}]"))
        ax2.legend(loc="best", fontsize=8)


#: Margins of the residual figure (fractions of its 8 x 5.5 in).
_MARGINS = {"left": 0.11, "right": 0.98, "bottom": 0.09, "top": 0.95, "hspace": 0.12}


def _plain(text: str) -> str:
    """``text`` drawn literally by matplotlib: every ``$`` escaped, so no mathtext."""
    return text.replace("$", r"\$")


def _axis_scale(*values) -> tuple[float, str]:
    """(power of ten, label suffix) bringing the largest finite |value| beyond 1e100 to
    order one; (1, "") for data of ordinary size."""
    big = 0.0
    for v in values:
        a = np.abs(np.asarray(v, dtype=float))
        a = a[np.isfinite(a)]
        big = max(big, float(a.max()) if a.size else 0.0)
    if big <= 1e100:
        return 1.0, ""
    e = int(np.floor(np.log10(big)))
    return 10.0 ** e, f" (× 1e{e})"


def _scaled(v, scale: float):
    """``v / scale`` with non-finite values left out of the figure (NaN)."""
    a = np.asarray(v, dtype=float)
    out = np.where(np.isfinite(a), a / scale, np.nan)
    return out if out.ndim else float(out)


def _vec(v, names) -> str:
    return ", ".join(f"{n} {x:g}" for n, x in zip(names, v))


def output_files(observers, plots: bool = True) -> dict[str, str]:
    """The observer files of :meth:`SimulationResult.write`, each with the key it comes
    from (``observers.NAME``); ``plant.csv`` and ``summary.csv`` are written too."""
    exts = (".csv", ".png") if plots else (".csv",)
    return {f"{nm}{e}": f"observers.{nm}" for nm in observers for e in exts}


def _csv_bytes(cols) -> bytes:
    """Columns as CSV; floats in shortest round-trip form, integer columns as integers."""
    arrays = [np.asarray(v) for _, v in cols]
    fmts = [(lambda x: str(int(x))) if np.issubdtype(a.dtype, np.integer)
            or np.issubdtype(a.dtype, np.bool_) else (lambda x: repr(float(x))) for a in arrays]
    fh = io.StringIO(newline="")
    w = csv.writer(fh)
    w.writerow([c for c, _ in cols])
    for k in range(len(arrays[0]) if arrays else 0):
        w.writerow([f(a[k]) for f, a in zip(fmts, arrays)])
    return fh.getvalue().encode()


def _table(rows, header) -> list[str]:
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()
    return [line(header), line(["-" * w for w in widths])] + [line(r) for r in rows]
