"""The command line: exit codes, messages and all-or-nothing output (docs/cli.md)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from symfdi.cli import main
from tests._cli import MATRICES, run, write

REPO = Path(__file__).resolve().parents[1]


LUENBERGER = """
[observers.lo]
kind = "luenberger"
poles = [-10.0, -12.0]
"""

KALMAN = """
[observers.ko]
kind = "kalman"
Q = [[1.0, 0.0], [0.0, 1.0]]
R = [[0.1]]
"""




def test_design_writes_json_and_summary(tmp_path, capsys):
    spec = write(tmp_path, MATRICES + LUENBERGER + KALMAN)
    out_dir = tmp_path / "out"
    code, out, err = run(["design", spec, "--out", out_dir], capsys)
    assert code == 0, err
    assert "lo" in out and "luenberger" in out and "kalman" in out
    doc = json.loads((out_dir / "lo.json").read_text())
    assert doc["schema"] == "symfdi.design/2" and doc["kind"] == "luenberger"
    A, C, L = (np.array(doc["plant"]["A"]), np.array(doc["plant"]["C"]),
               np.array(doc["matrices"]["L"]))
    assert sorted(np.linalg.eigvals(A - L @ C).real) == pytest.approx([-12.0, -10.0], rel=1e-10)
    ko = json.loads((out_dir / "ko.json").read_text())
    P = np.array(ko["matrices"]["P"])
    # P solves the filter CARE A P + P A' - P C' R^-1 C P + Q = 0 (independent: scipy on the dual)
    P_ref = sla.solve_continuous_are(A.T, C.T, np.eye(2), np.array([[0.1]]))
    np.testing.assert_allclose(P, P_ref, rtol=1e-10)


def test_default_out_dir_is_build_plant_name(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    spec = write(tmp_path, MATRICES + LUENBERGER)
    code, _, err = run(["design", spec], capsys)
    assert code == 0, err
    assert (tmp_path / "build" / "toy" / "lo.json").is_file()


def test_check_all_hold_exit_0(tmp_path, capsys):
    spec = write(tmp_path, MATRICES + LUENBERGER)
    code, out, _ = run(["check", spec], capsys)
    assert code == 0
    assert "holds" in out and "all conditions hold" in out


UIO_KER_C = """
[plant]
name = "kerc"
A = [[-1.0, 1.0], [0.0, -2.0]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0]]
E_d = [[0.0], [1.0]]

[observers.uio]
kind = "uio"
poles = [-5.0]
"""


def test_failing_condition_exit_3_nothing_written(tmp_path, capsys):
    spec = write(tmp_path, UIO_KER_C)
    out_dir = tmp_path / "out"
    code, out, err = run(["design", spec, "--out", out_dir], capsys)
    assert code == 3
    assert "uio" in err and "rank(C E_d)" in err and "rank(E_d) = 1" in err
    assert "Traceback" not in err
    assert not out_dir.exists() or not any(out_dir.iterdir())
    code, out, _ = run(["check", spec], capsys)
    assert code == 3
    assert "FAILS" in out


def test_bad_second_observer_leaves_nothing(tmp_path, capsys):
    bad = """
[observers.lo2]
kind = "luenberger"
poles = [-1.0, -2.0, -3.0]
"""
    spec = write(tmp_path, MATRICES + LUENBERGER + bad)
    out_dir = tmp_path / "out"
    code, _, err = run(["design", spec, "--out", out_dir], capsys)
    assert code == 2
    assert str(spec) in err and "observers.lo2.poles" in err and "3 pole(s)" in err
    assert not out_dir.exists() or not any(out_dir.iterdir())


@pytest.mark.parametrize("text, needle", [
    ("[plant\nA = 1", "TOML"),
    (MATRICES + '[observers.x]\nkind = "magic"\n', "magic"),
    (MATRICES.replace("-3.0", "nan") + LUENBERGER, "nan"),
])
def test_bad_spec_exit_2_with_file(tmp_path, capsys, text, needle):
    spec = write(tmp_path, text)
    code, _, err = run(["design", spec, "--out", tmp_path / "out"], capsys)
    assert code == 2
    assert str(spec) in err and needle in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_missing_file_and_bad_format(tmp_path, capsys):
    code, _, err = run(["design", tmp_path / "nope.toml"], capsys)
    assert code == 2 and "nope.toml" in err
    spec = write(tmp_path, MATRICES + LUENBERGER)
    code, _, err = run(["design", spec, "--format", "json,xls"], capsys)
    assert code == 2 and "--format" in err and "xls" in err


def test_console_script_and_light_imports(tmp_path):
    """The installed command runs a matrices spec without importing casadi, jax, cvxpy or
    scipy.optimize."""
    spec = write(tmp_path, MATRICES + LUENBERGER + KALMAN)
    probe = ("import sys, runpy; sys.argv = ['symfdi', 'design', %r, '--out', %r];"
             "from symfdi.cli import main; code = main(sys.argv[1:]);"
             "heavy = [m for m in ('casadi', 'jax', 'cvxpy', 'scipy.optimize') if m in sys.modules];"
             "print('HEAVY', heavy); sys.exit(code)") % (str(spec), str(tmp_path / "o"))
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         cwd=tmp_path, env={**os.environ, "PYTHONWARNINGS": "ignore"})
    assert res.returncode == 0, res.stderr
    assert "HEAVY []" in res.stdout
    exe = Path(sys.executable).with_name("symfdi")
    res = subprocess.run([str(exe), "check", str(spec)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_demo_spec_designs(tmp_path, capsys):
    code, out, err = run(["design", REPO / "design" / "dc_motor.toml", "--out", tmp_path], capsys)
    assert code == 0, err
    assert (tmp_path / "luenberger.json").is_file()


def test_internal_error_is_one_line_exit_1(tmp_path, capsys, monkeypatch):
    """A defect inside symfdi is reported in one line with exit 1, traceback only with --debug."""
    import symfdi.pipeline

    def broken(spec):
        raise ZeroDivisionError("simulated defect")

    monkeypatch.setattr(symfdi.pipeline, "design_all", broken)
    spec = write(tmp_path, MATRICES + LUENBERGER)
    code, _, err = run(["design", spec, "--out", tmp_path / "o"], capsys)
    assert code == 1 and "internal error: ZeroDivisionError: simulated defect" in err
    assert err.count("\n") == 1
    with pytest.raises(ZeroDivisionError):
        main(["design", str(spec), "--out", str(tmp_path / "o"), "--debug"])


# -- SIGINT / SIGTERM: one line, 130 / 143, the output set all new or as it was ------------

FOUR = MATRICES + "".join(f'\n[observers.o{i}]\nkind = "luenberger"\n' for i in range(1, 5))

#: runs the CLI in a subprocess whose writer sends itself a signal after step (phase, 2)
_SIGNALLER = """
import os, signal, sys
import symfdi._files as files
phase, sig = sys.argv[1], getattr(signal, sys.argv[2])
files._after_step = lambda ph, i: os.kill(os.getpid(), sig) if (ph, i) == (phase, 2) else None
from symfdi.cli import main
sys.exit(main(sys.argv[3:]))
"""


def _signalled(tmp_path, phase, sig, *args):
    return subprocess.run([sys.executable, "-c", _SIGNALLER, phase, sig, *map(str, args)],
                          capture_output=True, text=True, cwd=tmp_path,
                          env={**os.environ, "PYTHONWARNINGS": "ignore"})


@pytest.mark.parametrize("sig, code", [("SIGINT", 130), ("SIGTERM", 143)])
@pytest.mark.parametrize("phase", ["temp", "rename"])
def test_signal_while_writing_gives_all_files_or_none(tmp_path, phase, sig, code):
    """A signal while the temporaries are written commits nothing (an earlier run's file
    is kept); one during the renames is deferred until every file is in place."""
    spec = write(tmp_path, FOUR)
    out = tmp_path / "o"
    out.mkdir()
    (out / "o1.json").write_text("earlier run")
    res = _signalled(tmp_path, phase, sig, "design", spec, "--out", out)
    assert res.returncode == code, res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert sig in res.stderr
    names = sorted(p.name for p in out.iterdir())      # hidden temporaries included
    if phase == "temp":
        assert names == ["o1.json"] and (out / "o1.json").read_text() == "earlier run"
    else:
        assert names == [f"o{i}.json" for i in range(1, 5)]
        assert json.loads((out / "o1.json").read_text())["name"] == "o1"


def test_signal_before_the_commit_leaves_no_new_folder(tmp_path):
    spec = write(tmp_path, FOUR)
    res = _signalled(tmp_path, "temp", "SIGTERM", "design", spec, "--out", tmp_path / "a" / "b")
    assert res.returncode == 143 and "Traceback" not in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]


def test_sigterm_outside_the_writer_is_one_line_and_143(tmp_path):
    """SIGTERM (and SIGINT) at any other time: no traceback, 143 (130), --debug re-raises."""
    spec = write(tmp_path, FOUR)
    probe = ("import os, signal, sys, symfdi.pipeline as p\n"
             "p.design_all = lambda spec: os.kill(os.getpid(), getattr(signal, sys.argv[1]))\n"
             "from symfdi.cli import main\nsys.exit(main(sys.argv[2:]))\n")
    for sig, code in (("SIGTERM", 143), ("SIGINT", 130)):
        res = subprocess.run([sys.executable, "-c", probe, sig, "design", str(spec)],
                             capture_output=True, text=True, cwd=tmp_path)
        assert res.returncode == code and res.stderr.count("\n") == 1, res.stderr
        assert "Traceback" not in res.stderr
    res = subprocess.run([sys.executable, "-c", probe, "SIGINT", "design", str(spec),
                          "--debug"], capture_output=True, text=True, cwd=tmp_path)
    assert "KeyboardInterrupt" in res.stderr
    assert not (tmp_path / "build").exists()


def test_too_long_observer_name_is_refused_before_writing(tmp_path, capsys):
    """A name within the file system's limit writes (the temporary names are short); one
    whose file name is over it is refused naming observers.NAME, with nothing written."""
    import os as _os

    limit = _os.pathconf(tmp_path, "PC_NAME_MAX")
    fits, over = "L" * (limit - len("_main.c")), "M" * (limit - len(".json") + 1)
    spec = write(tmp_path, MATRICES + f'\n[observers.{fits}]\nkind = "luenberger"\n')
    code, _, err = run(["design", spec, "--out", tmp_path / "o", "--format", "json,c"], capsys)
    assert code == 0, err
    assert (tmp_path / "o" / f"{fits}_main.c").is_file()
    spec = write(tmp_path, MATRICES + f'\n[observers.lo]\nkind = "luenberger"\n'
                                      f'\n[observers.{over}]\nkind = "luenberger"\n')
    code, _, err = run(["design", spec, "--out", tmp_path / "p"], capsys)
    assert code == 2 and f"{spec}: observers.{over}: " in err and "limit" in err
    assert err.count("\n") == 1 and not (tmp_path / "p").exists()


def test_clashing_c_identifiers_exit_2(tmp_path, capsys):
    spec = write(tmp_path, MATRICES + '\n[observers.a-b]\nkind = "luenberger"\n'
                                      '\n[observers.a_b]\nkind = "luenberger"\n')
    code, _, err = run(["design", spec, "--out", tmp_path / "o", "--format", "c"], capsys)
    assert code == 2 and f"{spec}: observers.a_b: " in err and "'a-b' and 'a_b'" in err
    assert not (tmp_path / "o").exists()


def test_sigint_while_simulate_commits_gives_every_file(tmp_path):
    spec = write(tmp_path, MATRICES + LUENBERGER + '\n[scenario]\nmodel = "linear"\n'
                 'samples = 50\nsample_time = 0.01\n[scenario.threshold]\nvalue = 1.0\n')
    out = tmp_path / "o"
    res = _signalled(tmp_path, "rename", "SIGINT", "simulate", spec, "--out", out)
    assert res.returncode == 130 and "Traceback" not in res.stderr, res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["lo.csv", "lo.png", "plant.csv",
                                                     "summary.csv"]
    res = _signalled(tmp_path, "temp", "SIGINT", "simulate", spec, "--out", tmp_path / "p")
    assert res.returncode == 130 and not (tmp_path / "p").exists()


# -- every failing observer reported; --keep-going, --only (issue 14 §3) ---------------

THREE = MATRICES + """
[observers.good]
kind = "luenberger"
[observers.badpoles]
kind = "luenberger"
poles = [1.0, -2.0]
[observers.nodetect]
kind = "uio"
"""


def test_design_and_check_name_every_failing_observer(tmp_path, capsys):
    spec = write(tmp_path, THREE)
    for argv in (["design", spec, "--out", tmp_path / "o"], ["check", spec]):
        code, _, err = run(argv, capsys)
        lines = err.strip().splitlines()
        assert code == 2, err              # a bad input among them: 2
        assert len(lines) == 2 and lines[0].startswith(f"symfdi: error: {spec}: "
                                                       "observers.badpoles.poles: ")
        assert "observers.nodetect: a UIO needs unknown inputs" in lines[1]
    assert not (tmp_path / "o").exists()   # nothing written without --keep-going


def test_keep_going_writes_the_designs_that_succeed(tmp_path, capsys):
    spec = write(tmp_path, THREE)
    code, out, err = run(["design", spec, "--out", tmp_path / "o", "--keep-going"], capsys)
    assert code == 2 and err.count("symfdi: error: ") == 2
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["good.json"]
    assert "wrote" in out and "good.json" in out
    text = (MATRICES + '\n[observers.good]\nkind = "luenberger"\n'
            '\n[observers.k1]\nkind = "kalman"\nR = 0.0\n'
            '\n[observers.k2]\nkind = "kalman"\nQ = -1.0\n')
    spec = write(tmp_path, text)
    code, _, err = run(["design", spec, "--out", tmp_path / "p", "--keep-going"], capsys)
    assert code == 3 and err.count("symfdi: error: ") == 2     # conditions only: 3
    assert "error: k1: R > 0 fails" in err and "error: k2: Q ≥ 0 fails" in err
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["good.json"]


def test_only_designs_and_checks_a_subset(tmp_path, capsys):
    spec = write(tmp_path, THREE)
    code, out, err = run(["design", spec, "--out", tmp_path / "o", "--only", "good"], capsys)
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["good.json"]
    code, out, _ = run(["check", spec, "--only", "good"], capsys)
    assert code == 0 and "badpoles" not in out and "all conditions hold" in out
    for argv in (["design", spec, "--only", "good,nope"], ["check", spec, "--only", "x"]):
        code, _, err = run(argv, capsys)
        assert code == 2 and err.count("\n") == 1
        assert "--only: unknown observer(s)" in err and "good, badpoles, nodetect" in err


def test_check_reads_the_scenario(tmp_path, capsys):
    spec = write(tmp_path, MATRICES + LUENBERGER + '\n[scenario]\nduration = -1.0\n')
    code, out, err = run(["check", spec], capsys)
    assert code == 2 and err.count("\n") == 1 and f"{spec}: scenario." in err
    assert "holds" in out               # the observers were checked all the same


def test_check_names_what_only_solving_decides(tmp_path, capsys):
    code, out, err = run(["check", REPO / "design" / "dc_motor.toml"], capsys)
    assert code == 0, err
    assert "not decided without solving (symfdi design solves): rsmo (the feasibility of " \
           "its LMI)" in out
