"""Sweeps on a Dask distributed cluster (docs/sweep.md, ``symfdi sweep --scheduler``).

The chunks of :func:`symfdi.uncertainty.sweep.run_sweep` (a fixed number of
points each, whatever the number of workers) are sent to an existing cluster;
every worker reads the spec file itself, designs the observers once per spec
(cached in the worker) and evaluates its chunks with the same batched code
(:mod:`symfdi.uncertainty.batched`, the same batch shapes) as an in-process run,
so the records are the same bit for bit.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any, Mapping, Sequence

from symfdi.errors import SpecError

__all__ = ["map_chunks", "require_dask"]

_CACHE: dict[tuple[str, str], Any] = {}
_LOCK = threading.Lock()


def require_dask():
    """``dask.distributed``, or a SpecError saying how to install it."""
    try:
        import dask.distributed as dd
    except ImportError:
        raise SpecError("needs dask.distributed, which is not installed; install it with "
                        "pip install 'symfdi[dask]', or leave out --scheduler to run in "
                        "this process", key="--scheduler") from None
    return dd


def map_chunks(scheduler: str, spec, table: Mapping[str, Any] | None,
               chunks: Sequence[range]) -> list[list[dict[str, Any]]]:
    """The records of every chunk, computed on the cluster at ``scheduler``, in order."""
    dd = require_dask()
    if not spec.file or not Path(spec.file).is_file():
        raise SpecError("a sweep on a cluster needs the spec as a file the workers can "
                        f"read, got {spec.file!r}", key="--scheduler")
    file = str(Path(spec.file).resolve())
    raw = None if table is None else json.dumps(dict(table), sort_keys=True)
    client = dd.Client(scheduler, set_as_default=False)
    try:
        futures = client.map(_chunk, [file] * len(chunks), [raw] * len(chunks),
                             [(c.start, c.stop) for c in chunks], pure=False)
        return client.gather(futures)
    finally:
        client.close()


def _chunk(file: str, raw: str | None, bounds: tuple[int, int]):
    """On a worker: the records of points ``bounds`` of the spec at ``file``."""
    from symfdi.uncertainty.sweep import context, evaluate_chunk

    with _LOCK:   # one chunk at a time per worker process (CasADi's work memory is shared)
        ctx = _CACHE.get((file, raw or ""))
        if ctx is None:
            from symfdi.spec import load_spec

            ctx = context(load_spec(file), None if raw is None else json.loads(raw))
            _CACHE.clear()
            _CACHE[(file, raw or "")] = ctx
        return evaluate_chunk(ctx, range(*bounds))
