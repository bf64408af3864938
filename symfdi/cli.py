"""The ``symfdi`` command line (docs/cli.md).

    symfdi design SPEC [--out DIR] [--format json,npz,mat,c] [--keep-going] [--only NAMES]
    symfdi check SPEC [--only NAMES]
    symfdi simulate SPEC [--out DIR] [--max-memory SIZE]
    symfdi show SPEC [--json]
    symfdi analyze SPEC [--out DIR]
    symfdi sweep SPEC [--out DIR] [--scheduler ADDRESS] [--sensitivities]
    symfdi schedule SPEC [--out DIR] [--format json,npz,mat,c]

Exit codes: 0 success, 2 bad input (one message on stderr naming the file,
the key and the problem), 3 a failing existence condition, 130 / 143 after
SIGINT / SIGTERM (one line; output files all new or as they were, see
:mod:`symfdi._files`).  No traceback is shown unless ``--debug`` is given.
Only the modules a spec needs are imported, so a matrices-only Luenberger
design does not load casadi, jax or cvxpy.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Sequence

from symfdi import __version__
from symfdi._format import fmt_complex
from symfdi._progress import activity
from symfdi.errors import (SpecError, SymfdiError, SymfdiWarning, WeakenedDesignWarning,
                           one_line)

__all__ = ["main"]

FORMATS = ("json", "npz", "mat", "c")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="symfdi", description="Design state observers and "
                                "fault-detection observers from a TOML spec.")
    p.add_argument("--version", action="version", version=f"symfdi {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(sp):
        sp.add_argument("spec", help="design-spec file (TOML)")
        sp.add_argument("--debug", action="store_true", help="show a traceback on errors")

    d = sub.add_parser("design", help="design every observer and export it")
    common(d)
    d.add_argument("--out", help="output folder (default build/<plant name>)")
    d.add_argument("--format", default="json",
                   help=f"comma-separated formats out of {','.join(FORMATS)} (default json)")
    d.add_argument("--c-coordinates", choices=("absolute", "deviation"), default="absolute",
                   help="the C code's u, y and x_hat: as the plant gives them (absolute, "
                   "default) or deviations from the operating point")
    d.add_argument("--keep-going", action="store_true", help="write the designs that "
                   "succeed even when others fail (exit 3, or 2, naming those)")
    d.add_argument("--strict", action="store_true", help="treat a warning of any design as "
                   "an error: exit 3, nothing written")
    c = sub.add_parser("check", help="print every existence condition")
    common(c)
    for sp in (d, c):
        sp.add_argument("--only", metavar="NAME[,NAME]", help="only these observers")
    s = sub.add_parser("simulate", help="run the spec's [scenario]")
    common(s)
    s.add_argument("--out", help="output folder (default build/<plant name>/simulation)")
    s.add_argument("--max-memory", metavar="SIZE", help="memory budget of the simulation, "
                   "e.g. 2G or 512M (default: half the available memory)")
    sh = sub.add_parser("show", help="print the equilibrium and the linear model the "
                        "designs work on")
    common(sh)
    sh.add_argument("--json", action="store_true", help="print the same as JSON")
    an = sub.add_parser("analyze", help="fault detectability, isolability, the observers' "
                        "signatures and a proposed bank; writes analysis.json")
    common(an)
    an.add_argument("--out", help="output folder (default build/<plant name>)")
    sw = sub.add_parser("sweep", help="run the spec's [sweep]: the designs at every point of "
                        "a parameter / operating-point sweep; writes sweep.json, sweep.csv, plots")
    common(sw)
    sw.add_argument("--out", help="output folder (default build/<plant name>/sweep)")
    sw.add_argument("--scheduler", metavar="ADDRESS", help="run the points on the Dask "
                    "cluster at ADDRESS (e.g. tcp://host:8786; needs symfdi[dask])")
    sw.add_argument("--sensitivities", action="store_true", help="also the derivatives of "
                    "the nominal poles and biases in every parameter, ranked; writes "
                    "sensitivity.json, sensitivity.csv")
    sc = sub.add_parser("schedule", help="run the spec's [schedule]: every observer designed "
                        "over a grid of operating points, exported as one scheduled observer")
    common(sc)
    sc.add_argument("--out", help="output folder (default build/<plant name>/schedule)")
    sc.add_argument("--format", default="json",
                    help=f"comma-separated formats out of {','.join(FORMATS)} (default json)")
    return p


class _UsageError(SpecError):
    pass


def _formats(text: str) -> tuple[str, ...]:
    fmts = tuple(f.strip().lower() for f in text.split(",") if f.strip())
    bad = [f for f in fmts if f not in FORMATS]
    if not fmts or bad:
        raise _UsageError(f"unknown format(s) {', '.join(bad) or repr(text)}; expected a "
                          f"comma-separated list of {', '.join(FORMATS)}", key="--format")
    return tuple(dict.fromkeys(fmts))


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header] + rows) for i in range(len(header))]
    line = lambda r: "  ".join(str(c).ljust(w) for c, w in zip(r, widths)).rstrip()
    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in rows])


def _accuracy(report) -> str:
    """The design's own measure of how well it met its defining equations."""
    if isinstance(report.get("pole_error"), float):
        return f"pole err {report['pole_error']:.1e}"
    if isinstance(report.get("riccati_residual"), float):
        return f"Riccati res {report['riccati_residual']:.1e}"
    margins = report.get("margins")
    if isinstance(margins, dict) and isinstance(margins.get("lyapunov_max_eig"), float):
        return f"Lyapunov max eig {margins['lyapunov_max_eig']:.2g}"
    return "-"


def _design_summary(spec, designs, written) -> str:
    plant = spec.plant
    head = (f"plant {plant.name}: n = {plant.n}, m = {plant.m}, p = {plant.p}, "
            f"{plant.time}" + (f", sample_time = {spec.sampled.sample_time:g} s"
                               if spec.sampled is not None else "")
            + "\nplant poles: " + ", ".join(fmt_complex(z, imag_tol=1e-12) for z in sorted(
                plant.poles(), key=lambda z: (z.real, z.imag))))
    rows = []
    for d in designs:
        poles = sorted(d.observer_poles, key=lambda z: (z.real, z.imag))
        kappa = d.report.get("kappa")
        rows.append([d.name, d.kind, d.time,
                     ", ".join(fmt_complex(z, imag_tol=1e-12) for z in poles) or "-",
                     _accuracy(d.report),
                     f"{kappa:.3g}" if isinstance(kappa, float) else "-",
                     f"{sum(c.holds for c in d.conditions)}/{len(d.conditions)}"])
    table = _table(rows, ["observer", "kind", "time", "observer poles", "accuracy",
                          "kappa", "conditions"])
    files = "\n".join(f"wrote {p}" for p in written)
    return f"{head}\n\n{table}\n\n{files}"


class _StrictFailure(SymfdiError):
    """``--strict`` with a design that carries warnings (exit 3)."""

    exit_code = 3


def _print_warnings(designs) -> None:
    """Each design warning as one line ``symfdi: warning: NAME: CODE: message`` on stderr."""
    for d in designs:
        for w in getattr(d, "warnings", ()):
            print(f"symfdi: warning: {d.name}: {w.code}: {one_line(w.message)}", file=sys.stderr)


def _refuse_warnings(spec, designs) -> None:
    """``--strict``: print the warnings and refuse (exit 3) before anything is written."""
    names = [d.name for d in designs if getattr(d, "warnings", ())]
    if names:
        _print_warnings(designs)
        count = sum(len(d.warnings) for d in designs)
        raise _StrictFailure(f"{spec.file}: --strict: {count} warning(s) ({', '.join(names)}); "
                             "nothing written (without --strict they are written)")


def _only(text: str | None) -> tuple[str, ...] | None:
    """``--only NAME[,NAME]``: the observer names (None: every observer)."""
    if text is None:
        return None
    return tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))


def _check_report(checks) -> str:
    """The conditions' table, what only solving decides, and the verdict line (the
    errors themselves go to stderr, one line per failing observer)."""
    rows = []
    for chk in checks:
        for c in chk.conditions:
            rows.append([chk.name, chk.kind, c.name, "holds" if c.holds else "FAILS", c.detail])
    out = [_table(rows, ["observer", "kind", "condition", "", "numbers"]), ""]
    undecided = [f"{c.name} ({c.undecided})" for c in checks if c.holds and c.undecided]
    if undecided:
        out.append("not decided without solving (symfdi design solves): "
                   + ", ".join(undecided))
    failed = sum(not c.holds for chk in checks for c in chk.conditions)
    refused = [c.name for c in checks if c.error is not None]
    verdict = [f"{failed} condition(s) fail"] if failed else []
    verdict += [f"not checked (see the errors): {', '.join(refused)}"] if refused else []
    out.append("; ".join(verdict) or "all conditions hold")
    return "\n".join(out)


def _default_out(spec, *extra: str) -> Path:
    """``build/<plant name>``; the name must then be a single, plain folder name."""
    name = spec.plant.name
    if (name in (".", "..") or Path(name).name != name or "\\" in name
            or any(ord(ch) < 32 for ch in name)):
        raise SpecError(f"the plant name {name!r} cannot be the default output folder "
                        "build/<plant name> (it must be a plain folder name: no /, \\, "
                        "control characters, . or ..); rename the plant or give --out",
                        file=spec.file, key="plant.name")
    return Path("build", name, *extra)


def _run(args) -> int:
    from symfdi.spec import load_spec

    if args.command == "design":
        formats = _formats(args.format)
        from symfdi import pipeline
        from symfdi.export import write_designs

        spec = pipeline.select(load_spec(args.spec), _only(args.only))
        out = Path(args.out) if args.out else _default_out(spec)
        with activity(f"designing {len(spec.observers)} observer(s)"):
            if args.keep_going:   # every observer tried, the successes written, then errors
                designs, errors = pipeline.design_each(spec)
            else:                 # every observer tried, nothing written unless all succeed
                designs, errors = pipeline.design_all(spec), ()
        if args.strict:
            _refuse_warnings(spec, designs)
        written = write_designs(designs, out, formats, file=spec.file,
                                c_coordinates=args.c_coordinates) if designs else []
        if designs:
            print(_design_summary(spec, designs, written))
            sys.stdout.flush()
            _print_warnings(designs)
        pipeline.raise_errors(errors)
        return 0
    if args.command == "check":
        from symfdi import pipeline

        full = load_spec(args.spec)
        checks = pipeline.check_each(pipeline.select(full, _only(args.only)))
        errors = [e for e in (c.failure() for c in checks) if e is not None]
        try:        # the [scenario] table, as simulate reads it
            pipeline.check_scenario(full)
        except SpecError as exc:
            errors.append(exc)
        print(_check_report(checks))
        pipeline.raise_errors(errors)
        return 0
    if args.command == "simulate":
        from symfdi.simulation.limits import parse_size

        max_memory = None if args.max_memory is None else parse_size(args.max_memory)
        spec = load_spec(args.spec)
        from symfdi.pipeline import design_all_cached
        from symfdi.simulation import simulate_spec

        out = Path(args.out) if args.out else _default_out(spec, "simulation")
        with activity(f"designing {len(spec.observers)} observer(s)"):
            designs = design_all_cached(spec)   # user cache: symfdi._cache
        result = simulate_spec(spec, designs, out, max_memory=max_memory, cache=True)
        print("\n".join(result.summary_lines()))
        sys.stdout.flush()
        _print_warnings(designs)
        return 0
    if args.command == "show":
        from symfdi.show import model_view, view_json, view_text

        view = model_view(load_spec(args.spec))
        print(view_json(view) if args.json else view_text(view))
        return 0
    if args.command == "analyze":
        from symfdi.diagnosis import analyze_spec, write_analysis

        spec = load_spec(args.spec)
        out = Path(args.out) if args.out else _default_out(spec)
        with activity(f"analyzing {spec.plant.name} and {len(spec.observers)} observer(s)"):
            analysis = analyze_spec(spec)
        written = write_analysis(analysis, out, file=spec.file)
        print(analysis.text() + "\n".join(f"wrote {p}" for p in written))
        return 0
    if args.command == "sweep":
        from symfdi.uncertainty import sweep_spec

        spec = load_spec(args.spec)
        out = Path(args.out) if args.out else _default_out(spec, "sweep")
        from symfdi._files import check_names

        check_names(out, ("sweep.json", "sweep.csv"), file=spec.file)
        if args.scheduler:
            from symfdi.uncertainty.distributed import require_dask

            require_dask()
        with activity(f"sweeping {spec.plant.name}"):
            result = sweep_spec(spec, scheduler=args.scheduler)
        files, table = result.files(), ""
        if args.sensitivities:
            from symfdi.uncertainty import sensitivities

            sens = sensitivities(spec)
            files, table = {**files, **sens.files()}, "\n\n" + sens.table()
        from symfdi._files import write_files

        written = write_files(files, out, file=spec.file)
        print(result.summary() + table + "\n\n" + "\n".join(f"wrote {p}" for p in written))
        return 0
    if args.command == "schedule":
        from symfdi.scheduling import schedule_spec

        formats = _formats(args.format)
        spec = load_spec(args.spec)
        out = Path(args.out) if args.out else _default_out(spec, "schedule")
        from symfdi._files import check_names

        check_names(out, (), file=spec.file)
        with activity(f"scheduling the observers of {spec.plant.name}"):
            result = schedule_spec(spec)
        written = result.write(out, formats)
        print(result.summary() + "\n\n" + "\n".join(f"wrote {p}" for p in written))
        return 0
    raise AssertionError(args.command)  # argparse restricts the choices


def _show_warning(message, category, filename, lineno, file=None, line=None):
    """Print a warning as one line ``symfdi: warning: ...`` on stderr."""
    print(f"symfdi: warning: {one_line(str(message))}", file=sys.stderr)


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread like KeyboardInterrupt for SIGINT."""


def _raise_terminated(signum, frame):
    raise _Terminated


@contextmanager
def _sigterm_raises():
    """SIGTERM unwinds (temporary files removed) instead of killing the process."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code (130 after SIGINT,
    143 after SIGTERM, each with one line on stderr)."""
    args = _parser().parse_args(argv)
    try:
        with warnings.catch_warnings(), _sigterm_raises():
            if not args.debug:  # stderr carries one message line, not numpy's warnings
                warnings.simplefilter("ignore")
                warnings.showwarning = _show_warning
            warnings.simplefilter("always", SymfdiWarning)   # a degraded design says so
            if args.command in ("design", "simulate", "analyze", "sweep",
                                "schedule"):   # Design.warnings
                warnings.simplefilter("ignore", WeakenedDesignWarning)
            return _run(args)
    except (KeyboardInterrupt, _Terminated) as exc:
        if args.debug:
            raise
        sigint = isinstance(exc, KeyboardInterrupt)
        print(f"symfdi: {'interrupted (SIGINT)' if sigint else 'terminated (SIGTERM)'}; "
              "output files are either all new or as they were", file=sys.stderr)
        return 130 if sigint else 143
    except SymfdiError as exc:
        if args.debug:
            raise
        for err in getattr(exc, "errors", None) or (exc,):   # ObserverFailures: one each
            print(f"symfdi: error: {err}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:
        if args.debug:
            raise
        print(f"symfdi: error: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # a defect of symfdi, not of the input
        if args.debug:
            raise
        print(f"symfdi: internal error: {type(exc).__name__}: {exc} (this is a bug; rerun "
              f"with --debug for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
