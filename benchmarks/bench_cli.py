"""Section 2: whole-process latency of ``symfdi design`` against a plain
scipy script doing the same (benchmarks/plain_scipy_design.py), and what
dominates the import time of the CLI.

The spec is a matrices plant (the placement benchmark problem of size n,
one input) with a Luenberger observer at the benchmark poles and a Kalman
observer with its defaults (Q = I, R = I, G = I).  Both programs run as
fresh processes of the same interpreter; the time is the best of several
runs, wall clock from this process.

Second, the equations of the DC motor (design/dc_motor.toml's plant) with its
Luenberger observer and its discrete Kalman observer, against
benchmarks/octave_design.m doing the same steps in Octave (hand-coded
Jacobian, place, c2d, dlqe, JSON files), when ``octave`` is on the PATH, with
the bare imports of Python + numpy + scipy.linalg + CasADi (what any Python
program doing this needs) beside them.

Every Python process reads compiled bytecode, as an installed package does:
``PYTHONPYCACHEPREFIX`` points at a temporary folder filled by one warm-up run
(the source tree stays free of ``__pycache__``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._common import Section, fmt, observer_problem, table

NS = (10, 40)
REPEAT = 5
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _cli() -> list[str] | None:
    exe = Path(sys.executable).with_name("symfdi")
    if exe.exists():
        return [str(exe)]
    try:
        import symfdi.cli  # noqa: F401
    except Exception:          # noqa: BLE001
        return None
    return [sys.executable, "-m", "symfdi.cli"]


def _toml_matrix(M) -> str:
    return "[" + ", ".join("[" + ", ".join(repr(float(x)) for x in row) + "]" for row in M) + "]"


def write_spec(path: Path, n: int) -> None:
    A, C, poles = observer_problem(n)
    B = np.random.default_rng(1).standard_normal((n, 1))
    pl = [repr(float(z.real)) if z.imag == 0 else f"[{float(z.real)!r}, {float(z.imag)!r}]"
          for z in poles]
    path.write_text(f"""[plant]
name = "bench{n}"
A = {_toml_matrix(A)}
B = {_toml_matrix(B)}
C = {_toml_matrix(C)}

[observers.lo]
kind = "luenberger"
poles = [{", ".join(pl)}]

[observers.kf]
kind = "kalman"
""")


#: The environment of the timed processes (``_use_pycache``).
ENV = dict(os.environ)
ROUNDS_EQUATIONS = 7
FLOOR = "import numpy, scipy.linalg, casadi"


def _use_pycache(folder: Path) -> None:
    """Compiled bytecode for every timed process, written under ``folder``."""
    ENV.clear()
    ENV.update({k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"})
    ENV["PYTHONPYCACHEPREFIX"] = str(folder)


def _time(cmd, cwd, out_dir) -> tuple[float, int, str]:
    shutil.rmtree(out_dir, ignore_errors=True)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=ENV)
    return time.perf_counter() - t0, p.returncode, (p.stderr or "")[-300:]


def write_equation_spec(path: Path) -> None:
    """design/dc_motor.toml's plant (equations) with its Luenberger observer and its
    discrete Kalman observer only (what benchmarks/octave_design.m does)."""
    text = (ROOT / "design" / "dc_motor.toml").read_text()
    plant = text[:text.index("\n[observers.")]
    path.write_text(plant + """
[observers.luenberger]
kind = "luenberger"
speedup = 10

[observers.kalman]
kind = "kalman"
time = "discrete"
Q = [1.7e-4, 6.8e-6]
R = [1.0e-4, 1.0e-2]
""")


def _equations(cli, work: Path) -> dict:
    """Best (and median) of ``ROUNDS_EQUATIONS`` interleaved rounds: ``symfdi design``
    of the equation spec, the Octave script (when on the PATH), the bare imports."""
    spec = work / "dc_motor_lk.toml"
    write_equation_spec(spec)
    cmds = {"symfdi": (cli + ["design", str(spec), "--out", str(work / "e1")], work / "e1"),
            "floor": ([sys.executable, "-c", FLOOR], work / "e0")}
    octave = shutil.which("octave")
    if octave:
        cmds["octave"] = ([octave, "--no-gui", "--norc", "-q", str(HERE / "octave_design.m"),
                           str(work / "e2")], work / "e2")
    times = {k: [] for k in cmds}
    rcs = {}
    for _ in range(ROUNDS_EQUATIONS):
        for k, (cmd, out) in cmds.items():
            t, rcs[k], err = _time(cmd, work, out)
            times[k].append(t)
    d = {k: {"best": min(v), "median": float(np.median(v)), "rc": rcs[k]}
         for k, v in times.items()}
    if octave:
        d["ratio"] = d["symfdi"]["best"] / d["octave"]["best"]
        d["floor_ratio"] = d["floor"]["best"] / d["octave"]["best"]
    d["imports"], d["imports_total"] = _design_importtime(spec, work)
    return d


def importtime(cli_cmd_module: str = "symfdi.cli", top: int = 12):
    """Parse ``python -X importtime -c 'import symfdi.cli'`` (µs)."""
    p = subprocess.run([sys.executable, "-X", "importtime", "-c", f"import {cli_cmd_module}"],
                       capture_output=True, text=True, env=ENV)
    rows = []
    for line in p.stderr.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        _, self_us, cum_us, name = line.split("|", 0)[0], *line[12:].split("|")
        rows.append((int(self_us), int(cum_us), name.rstrip()))
    total = next((c for s, c, nm in rows if nm.strip() == cli_cmd_module), None)
    return total, sorted(rows, key=lambda r: -r[1])[:top], sorted(rows, key=lambda r: -r[0])[:top]


def _design_importtime(spec: Path, cwd: Path, top: int = 10):
    """Top-level imports of a whole ``symfdi design`` run (self+children, µs)."""
    code = ("import sys; from symfdi.cli import main; "
            f"sys.exit(main(['design', {str(spec)!r}, '--out', {str(cwd / 'imp')!r}]))")
    p = subprocess.run([sys.executable, "-X", "importtime", "-c", code], capture_output=True,
                       text=True, cwd=cwd, env=ENV)
    rows = []
    for line in p.stderr.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        parts = line[12:].split("|")
        name = parts[2].rstrip()
        depth = (len(name) - len(name.lstrip()) - 1) // 2
        rows.append((int(parts[0]), int(parts[1]), name.strip(), depth))
    tops = [r for r in rows if r[3] == 0]   # imports made by the run itself, not nested
    return sorted(tops, key=lambda r: -r[1])[:top], sum(r[1] for r in rows if r[3] == 0)


def run() -> Section:
    sec = Section("CLI latency (whole process)")
    cli = _cli()
    if cli is None:
        sec.text = "not measured: module missing (symfdi/cli.py)"
        return sec
    work = Path(tempfile.mkdtemp(prefix="symfdi_bench_cli_"))
    rows, data = [], []
    _use_pycache(work / "pycache")
    try:
        eq = _equations(cli, work)      # its first round also fills the bytecode cache
        for n in NS:
            spec = work / f"bench{n}.toml"
            write_spec(spec, n)
            ts, tp = [], []
            rc_s = rc_p = 0
            err = ""
            for _ in range(REPEAT):   # interleaved, so that load changes hit both
                t, rc_s, e = _time(cli + ["design", str(spec), "--out", str(work / "o1")], work,
                                   work / "o1")
                ts.append(t)
                err = err or (e if rc_s else "")
                t, rc_p, _ = _time([sys.executable, str(HERE / "plain_scipy_design.py"),
                                    str(spec), str(work / "o2")], work, work / "o2")
                tp.append(t)
            d = {"n": n, "symfdi": min(ts), "symfdi_median": float(np.median(ts)),
                 "scipy_script": min(tp), "scipy_median": float(np.median(tp)),
                 "rc": rc_s, "error": err}
            d["ratio"] = d["symfdi"] / d["scipy_script"]
            data.append(d)
            target = 1.5 if n == 10 else 0.5
            rows.append([n, fmt(d["symfdi"]), fmt(d["symfdi_median"]), fmt(d["scipy_script"]),
                         fmt(d["scipy_median"]), fmt(d["ratio"], ".2f"),
                         f"≤ {target} {'✅' if d['ratio'] <= target and rc_s == 0 else '❌'}"
                         + (f" (exit {rc_s}: {err.strip()[-120:]})" if rc_s else "")])
            print(f"  cli n={n}: symfdi {d['symfdi']:.3g}s, scipy script "
                  f"{d['scipy_script']:.3g}s", flush=True)
        total, by_cum, by_self = importtime()
        design_tops, _ = _design_importtime(work / "bench10.toml", work)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    sec.data = {"latency": data, "import_symfdi_cli_us": total,
                "import_top_cumulative": by_cum, "design_run_imports": design_tops,
                "equations": eq}
    sec.text = "\n".join([
        "`symfdi design spec.toml` (matrices plant, Luenberger at the benchmark poles + "
        "Kalman with defaults) against `python benchmarks/plain_scipy_design.py` doing the "
        f"same with scipy (place_poles, solve_continuous_are, json.dump); best and median of "
        f"{REPEAT} interleaved runs of fresh processes.",
        "",
        table(["n", "symfdi [s]", "symfdi median", "scipy script [s]", "scipy median",
               "ratio (best)", "target"], rows),
        "",
        f"`python -X importtime -c \"import symfdi.cli\"`: {fmt((total or 0) / 1e3, '.1f')} ms "
        "(the CLI imports its subcommands lazily). Largest cumulative imports:",
        "",
        table(["module", "cumulative [ms]", "self [ms]"],
              [[f"`{nm.strip()}`", fmt(c / 1e3, ".1f"), fmt(s / 1e3, ".1f")]
               for s, c, nm in by_cum[:8]]),
        "",
        "A whole `symfdi design` run of the n = 10 spec imports (top level, cumulative):",
        "",
        table(["module", "cumulative [ms]"],
              [[f"`{nm}`", fmt(c / 1e3, ".1f")] for s, c, nm, _ in design_tops]),
        "",
        *_equations_text(eq),
    ])
    return sec


def _equations_text(eq: dict) -> list[str]:
    rows = [[name, fmt(eq[k]["best"]), fmt(eq[k]["median"]),
             fmt(eq[k]["best"] / eq["octave"]["best"], ".2f") if "octave" in eq else "–",
             str(eq[k]["rc"])]
            for k, name in (("symfdi", "`symfdi design` (equations: CasADi Jacobian)"),
                            ("octave", "Octave 7 script `benchmarks/octave_design.m`"),
                            ("floor", f"`python -c \"{FLOOR}\"` alone"))
            if k in eq]
    verdict = (f"{'✅' if eq['ratio'] <= 2.5 and eq['symfdi']['rc'] == 0 else '❌'} symfdi / "
               f"Octave = {eq['ratio']:.2f} (target ≤ 2.5); the bare Python imports alone are "
               f"{eq['floor_ratio']:.2f}× the Octave script"
               if "ratio" in eq else "Octave not on the PATH: not compared")
    return [
        "The DC motor from its equations (design/dc_motor.toml's plant, Luenberger at 10× "
        "the plant poles, discrete Kalman on the 1 ms ZOH model) against an Octave script "
        "doing the same steps (Jacobian coded by hand, `place`, `c2d`, `dlqe`, JSON "
        f"files); best and median of {ROUNDS_EQUATIONS} interleaved rounds of fresh "
        "processes:",
        "",
        table(["program", "best [s]", "median [s]", "best / Octave", "exit"], rows),
        "",
        f"- {verdict}.",
        "",
        "What that `symfdi design` run imports (top level, cumulative; "
        f"`python -X importtime`, {eq['imports_total'] / 1e3:.0f} ms in all):",
        "",
        table(["module", "cumulative [ms]"],
              [[f"`{nm}`", fmt(c / 1e3, ".1f")] for s, c, nm, _ in eq["imports"]]),
    ]
