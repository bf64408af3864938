"""Read a scheduled observer back (docs/scheduling.md): :func:`load_scheduled`.

* ``NAME.json`` (schema ``symfdi.scheduled/1``) holds every grid point's full
  design (``points``, schema ``symfdi.design/2``): they are read with
  :func:`symfdi.load_design`'s reader and assembled again
  (:func:`~symfdi.scheduling.observer.assemble`), so the observer comes back
  whole — ``designs``, arrays bit for bit, the frozen-observer check and the
  comparison;
* ``NAME.npz`` and ``NAME.mat`` hold the arrays only: the observer comes back
  without ``designs`` (``plant`` is None) but runs the same (``step``, ``at``,
  ``point``, ``transfer``, :func:`symfdi.simulation.scheduled.run_scheduled`),
  with the stored frozen-observer records and comparison.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from symfdi._numerics import freeze
from symfdi.errors import SpecError
from symfdi.scheduling.observer import ScheduledObserver, assemble

__all__ = ["load_scheduled"]

_SCHEMA = "symfdi.scheduled/1"


def load_scheduled(path: str | os.PathLike) -> ScheduledObserver:
    """The :class:`ScheduledObserver` in a ``.json``, ``.npz`` or ``.mat`` written by
    ``symfdi schedule`` (module docstring); a file of another kind is
    :class:`SpecError` (exit 2) naming it."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in (".json", ".npz", ".mat"):
        raise SpecError(f"cannot tell the format from the extension {p.suffix!r}; expected "
                        ".json, .npz or .mat", file=str(p))
    if not p.is_file():
        raise SpecError("no such file", file=str(p))
    if ext == ".json":
        return _from_json(p)
    raw = _npz(p) if ext == ".npz" else _mat(p)
    return _from_arrays(p, raw)


def _from_json(p: Path) -> ScheduledObserver:
    from symfdi.export._json import design_from_json

    try:
        doc = json.loads(p.read_bytes())
    except ValueError as exc:
        raise SpecError(f"is not valid JSON: {exc}", file=str(p)) from None
    if not isinstance(doc, dict) or doc.get("schema") != _SCHEMA:
        raise SpecError(f"is not a scheduled observer (schema {_SCHEMA!r}); a single design "
                        "is read with symfdi.load_design", key="schema", file=str(p))
    designs = [design_from_json(json.dumps(d), str(p)) for d in doc["points"]]
    var = doc["variable"]
    obs = assemble(doc["name"], var["name"], var["role"], doc["grid"], designs, check=False)
    return _with(obs, comparison=doc.get("comparison"))


def _with(obs: ScheduledObserver, **kw) -> ScheduledObserver:
    import dataclasses

    return dataclasses.replace(obs, **kw)


def _npz(p: Path) -> dict[str, Any]:
    import zipfile

    try:
        with np.load(p, allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise SpecError(f"cannot read as .npz: {exc}", file=str(p)) from None
    out: dict[str, Any] = {k: (str(v) if v.dtype.kind == "U" and v.ndim == 0 else
                               [str(s) for s in v] if v.dtype.kind == "U" else v)
                           for k, v in raw.items()}
    out["sample_time"] = raw["sample_time"].reshape(-1) if "sample_time" in raw else None
    return out


def _mat(p: Path) -> dict[str, Any]:
    import scipy.io
    from scipy.io.matlab import MatReadError

    try:
        raw = scipy.io.loadmat(p, squeeze_me=False, chars_as_strings=True)
    except (OSError, ValueError, NotImplementedError, TypeError, MatReadError) as exc:
        raise SpecError(f"cannot read as .mat: {exc}", file=str(p)) from None
    out: dict[str, Any] = {}
    for k, v in raw.items():
        if k.startswith("__"):
            continue
        if v.dtype.kind == "U":
            out[k] = str(v[0]) if v.size else ""
        elif v.dtype == object:
            out[k] = [str(c[0]) if np.size(c) else "" for c in v.reshape(-1)]
        else:
            out[k] = v
    names = out.get("array_names", [])
    for k in names:                    # back to grid-first (the export's inverse)
        a = np.asarray(out[k], dtype=float)
        out[k] = (np.moveaxis(a, -1, 0) if a.ndim == 3 else
                  a.reshape(-1) if k == "delta" else a.T)
    out["grid"] = np.asarray(out["grid"], dtype=float).reshape(-1)
    out["sample_time"] = np.asarray(out.get("sample_time", np.zeros(0))).reshape(-1)
    return out


def _from_arrays(p: Path, raw: dict[str, Any]) -> ScheduledObserver:
    if raw.get("schema") != _SCHEMA:
        raise SpecError(f"is not a scheduled observer (schema {_SCHEMA!r}); a single design "
                        "is read with symfdi.load_design", key="schema", file=str(p))
    try:
        arrays = {k: freeze(np.ascontiguousarray(raw[k], dtype=float))
                  for k in raw["array_names"]}
        ts = raw["sample_time"]
        info = {"time": raw["time"], "sample_time": float(ts[0]) if np.size(ts) else None}
        return ScheduledObserver(
            raw["name"], raw["kind"], raw["variable"], raw["role"],
            freeze(np.asarray(raw["grid"], dtype=float).reshape(-1)), raw["rule"], (),
            MappingProxyType(arrays), raw["law"] or None,
            tuple(_record(r) for r in json.loads(raw["stability"])),
            json.loads(raw["comparison"]), MappingProxyType(info))
    except (KeyError, ValueError, TypeError, IndexError) as exc:
        raise SpecError(f"is not a complete scheduled observer ({type(exc).__name__}: "
                        f"{exc}); write it again with symfdi schedule", file=str(p)) from None


def _record(r: dict[str, Any]) -> dict[str, Any]:
    """A frozen-observer record with its poles complex again (stored as [re, im])."""
    return {**r, "poles": [complex(*z) if isinstance(z, list) else complex(z)
                           for z in r["poles"]]}
