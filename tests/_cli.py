"""Helpers shared by the command-line tests."""

from __future__ import annotations

from pathlib import Path

from symfdi.cli import main


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    """Write a spec file into ``tmp_path`` and return its path."""
    path = tmp_path / name
    path.write_text(text)
    return path


def run(args, capsys):
    """Run the CLI in-process; return (exit code, stdout, stderr)."""
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


#: A two-state plant given by matrices, the starting point of many CLI specs.
MATRICES = """
[plant]
name = "toy"
A = [[0.0, 1.0], [-2.0, -3.0]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0]]
"""

#: The same plant with both states measured, sampled at 10 ms (simulation specs).
MEASURED = """
[plant]
name = "toy"
A = [[0.0, 1.0], [-2.0, -3.0]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0], [0.0, 1.0]]
sample_time = 0.01
"""


def luenberger(poles: str = "[-5.0, -6.0]") -> str:
    """An ``[observers.lo]`` Luenberger table with the given poles (TOML text)."""
    return f'\n[observers.lo]\nkind = "luenberger"\npoles = {poles}\n'
