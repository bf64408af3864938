"""The seed-reproduction notebooks run top to bottom (their cells assert their claims).

Each notebook is executed with nbclient on the ``python3`` kernel of the
environment running the tests (the virtual environment's ipykernel), in the
notebooks folder, writing its figures to a temporary folder
(``SYMFDI_FIGURES``) so that the committed figures are left alone.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ["dc_motor_observers.ipynb", "dc_motor_robust_smo.ipynb", "wheelchair_smo.ipynb",
         "fault_isolation.ipynb"]


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name, tmp_path, monkeypatch):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    monkeypatch.setenv("SYMFDI_FIGURES", str(tmp_path / "figures"))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    # the kernelspec's "python" is replaced by this interpreter (sys.executable) by
    # jupyter_client, so the kernel runs in the environment of the tests
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    t0 = time.perf_counter()
    client.execute()
    assert sys.executable
    print(f"\n{name}: {time.perf_counter() - t0:.1f} s")
    figures = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert figures, "the notebook saved no figure"
    committed = {p.name for p in (NOTEBOOKS / "figures").glob("*.png")}
    assert set(figures) <= committed, set(figures) - committed   # every figure is committed
    # the claims of the reproduction ledger (docs/reproduction.md) are those committed
    for path in (tmp_path / "figures").glob("*.claims.json"):
        committed_claims = json.loads((NOTEBOOKS / "figures" / path.name).read_text(encoding="utf-8"))
        assert json.loads(path.read_text(encoding="utf-8")) == committed_claims, (
            f"{path.name} changed: copy it to notebooks/figures/ and run notebooks/ledger.py")
