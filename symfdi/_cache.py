"""The user cache of ``symfdi simulate``: designs by the content of their spec, and
JAX's persistent compilation cache.

Where: ``$SYMFDI_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/symfdi``, else
``~/.cache/symfdi``; ``SYMFDI_CACHE_DIR=off`` (or ``0``, ``none``, empty)
turns both caches off.  Two folders below it: ``designs/`` (one pickle per
spec content, the newest ``MAX_DESIGNS`` kept) and ``jax/`` (JAX's own files).

A design entry is keyed by a SHA-256 of everything a design is a function of
(the registry's contract: ``design(model, name, options)``): per observer its
name, kind, time and options and the whole linear model it is designed on
(matrices, names, operating point, sample time), plus the versions of Python,
symfdi, numpy, scipy, slycot, cvxpy, clarabel, casadi and jax and the size and
modification time of every symfdi source file.  A changed spec (or library, or
source file) gives another key, so a stale design is never returned; an entry
that cannot be read, or holds another key, is ignored and written again.
"""

from __future__ import annotations

import copyreg
import functools
import hashlib
import io
import os
import pickle
import sys
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable

__all__ = ["cache_dir", "cached", "canonical", "content_key", "ENV", "MAX_DESIGNS"]

#: The environment variable that moves (a folder) or turns off (``off``) the cache.
ENV = "SYMFDI_CACHE_DIR"
#: Design entries kept (the least recently written are removed beyond this).
MAX_DESIGNS = 64
_OFF = {"", "0", "off", "none", "false", "no"}
_LIBRARIES = ("numpy", "scipy", "slycot", "cvxpy", "clarabel", "casadi", "jax", "jaxlib")


def cache_dir(sub: str) -> Path | None:
    """The folder ``sub`` of the cache (not created), or None when the cache is off."""
    env = os.environ.get(ENV)
    if env is not None:
        return None if env.strip().lower() in _OFF else Path(env).expanduser() / sub
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "symfdi" / sub


def _proxy(d: dict) -> MappingProxyType:
    return MappingProxyType(d)


class _Pickler(pickle.Pickler):
    """Pickles the read-only mappings of designs and specs as their dicts."""

    dispatch_table = copyreg.dispatch_table.copy()
    dispatch_table[MappingProxyType] = lambda m: (_proxy, (dict(m),))


def _dumps(obj: Any) -> bytes:
    buf = io.BytesIO()
    _Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    return buf.getvalue()


@functools.cache
def _environment() -> tuple:
    """Python, the libraries' versions and the state of symfdi's own sources."""
    from importlib.metadata import PackageNotFoundError, version

    def ver(name):
        try:
            return version(name)
        except PackageNotFoundError:
            return None

    root = Path(__file__).resolve().parent
    sources = []
    for p in sorted(root.rglob("*.py")):
        st = p.stat()
        sources.append((str(p.relative_to(root)), st.st_size, st.st_mtime_ns))
    from symfdi import __version__
    return (sys.version, __version__, tuple((n, ver(n)) for n in _LIBRARIES), tuple(sources))


def canonical(obj: Any):
    """``obj`` as nested tuples of plain values, the same for equal content however
    it was built: arrays by dtype, shape and C-ordered bytes, mappings sorted by key,
    dataclasses by type name and fields (a pickle of an object graph depends on how
    its parts are shared and laid out: a design read from the cache pickles
    differently from the same design just computed).  Key its ``repr``: equal
    tuples may still pickle differently (shared objects are memoized).
    TypeError for anything else."""
    import dataclasses

    import numpy as np

    if obj is None or isinstance(obj, (bool, int, float, complex, str, bytes)):
        return obj
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return ("ndarray", obj.dtype.str, obj.shape, np.ascontiguousarray(obj).tobytes())
    if isinstance(obj, (dict, MappingProxyType)):
        return ("map", tuple(sorted((repr(k), canonical(v)) for k, v in obj.items())))
    if isinstance(obj, (tuple, list)):
        return tuple(canonical(v) for v in obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return (type(obj).__qualname__,
                tuple(canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)))
    raise TypeError(f"no canonical form for {type(obj).__name__}")


def content_key(what: str, content: Any) -> str:
    """SHA-256 (hex) of ``content`` (pickled) with :func:`_environment`."""
    return hashlib.sha256(_dumps((what, _environment(), content))).hexdigest()


def _read(path: Path, key: str):
    try:
        with open(path, "rb") as fh:
            entry = pickle.load(fh)
        if isinstance(entry, dict) and entry.get("key") == key:
            return entry["value"], True
    except Exception:              # noqa: BLE001 - a corrupt or foreign entry is a miss
        pass
    return None, False


def _write(folder: Path, path: Path, key: str, value: Any) -> None:
    """Write the entry atomically, then keep the newest ``MAX_DESIGNS``; a cache that
    cannot be written (read-only, full) is only not written."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(_dumps({"key": key, "value": value}))
        os.replace(tmp, path)
        entries = sorted(folder.glob("*.pickle"), key=lambda p: p.stat().st_mtime_ns)
        for old in entries[:-MAX_DESIGNS]:
            old.unlink(missing_ok=True)
    except OSError:
        tmp.unlink(missing_ok=True)


def cached(sub: str, content: Any, compute: Callable[[], Any]) -> Any:
    """``compute()``, or its value stored under the key of ``content`` in the cache
    folder ``sub`` (written after computing; nothing when the cache is off)."""
    folder = cache_dir(sub)
    if folder is None:
        return compute()
    key = content_key(sub, content)
    path = folder / f"{key}.pickle"
    value, hit = _read(path, key)
    if hit:
        return value
    value = compute()
    _write(folder, path, key, value)
    return value
