"""The validation toolkit: typed readers of spec values, shared by the spec reader
(:mod:`symfdi.spec`), the plant readers (:mod:`symfdi.models.symbolic`), the
observer options (:mod:`symfdi.observers._options`) and the scenario
(:mod:`symfdi.simulation.scenario`).

Every reader takes the value and its ``key`` *relative to the table being
read* (``"poles"``, ``"measurement"``) and raises
:class:`~symfdi.errors.SpecError` with that key and a one-line message naming
what is expected.  The full dotted key and the file are added once, where a
table is read (:func:`located`): a reader never needs to know where its table
sits in the spec.

Types: a boolean is never a number (TOML's ``true`` is not 1), a string is not
a list of names, a table key must hold a table (``""``, ``false``, ``0`` or
``[]`` are refused, not read as absent).  Ranges: every number is finite
(TOML has ``nan`` and ``inf`` and unbounded integers); readers take a bound
where a range keeps a later computation finite.

This module sits at the bottom of the package: it imports only
:mod:`symfdi.errors` (and numpy).
"""

from __future__ import annotations

import contextlib
import math
import sys
from typing import Any, Iterable, Iterator, Mapping, Sequence

import numpy as np

from symfdi.errors import SpecError

__all__ = ["EPS", "BIG", "located", "number", "positive", "sample_time", "integer",
           "boolean", "string", "choice", "table", "unknown_keys", "check_keys",
           "per_name", "number_array", "matrix", "bounded", "complex_list"]

#: Machine epsilon of float64.
EPS = sys.float_info.epsilon
#: √(largest float): the product of two numbers of at most this magnitude stays finite.
BIG = math.sqrt(sys.float_info.max)


@contextlib.contextmanager
def located(prefix: str | None = None, *, file: str | None = None) -> Iterator[None]:
    """Inside the block, a :class:`SpecError` gets ``prefix.`` before its key and
    ``file`` where it has none (:meth:`SpecError.located`)."""
    try:
        yield
    except SpecError as exc:
        raise exc.located(file=file, prefix=prefix) from None


# -- scalars -------------------------------------------------------------------
def number(v: Any, key: str | None = None, what: str = "", *, bound: float | None = None,
           positive: bool = False, nonneg: bool = False, unit: str = "") -> float:
    """``v`` as a finite float; booleans, strings and other types are refused.

    ``what`` names the entry inside the key (``"entry [0][1] "``); ``positive``
    asks for > 0, ``nonneg`` for >= 0; ``bound`` for a magnitude at most
    ``bound``, the message then names the allowed range (in ``unit``)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SpecError(f"{what}must be a number, got {v!r:.60}", key=key)
    lo = "(0" if positive else ("[0" if nonneg else f"[{-(bound or 0):g}")
    allowed = f"the allowed range is {lo}, {bound:g}]{unit}" if bound is not None else ""
    try:
        v = float(v)
    except OverflowError:      # a Python int beyond float64
        raise SpecError(f"{what}is too large ({allowed})" if allowed else
                        f"{what}must be a finite number, got an integer too large for a "
                        "float (at most about 1.8e308)", key=key) from None
    if not math.isfinite(v):
        raise SpecError(f"{what}must be finite, got {v!r}", key=key)
    if positive and v <= 0:
        raise SpecError(f"{what}must be > 0, got {v!r}", key=key)
    if nonneg and v < 0:
        raise SpecError(f"{what}must be >= 0, got {v!r}", key=key)
    if bound is not None and abs(v) > bound:
        raise SpecError(f"{what}{v:g} is out of range: {allowed}", key=key)
    return v


def positive(v: Any, key: str | None = None, *, allow_zero: bool = False,
             maximum: float = BIG) -> float:
    """A number > 0 (>= 0 with ``allow_zero``) and at most ``maximum`` (default
    :data:`BIG`, so that a gain times a matrix entry or a signal stays finite)."""
    x = number(v, key, positive=not allow_zero, nonneg=allow_zero)
    if x > maximum:
        raise SpecError(f"must be at most {maximum:.3g}, got {x:g}"
                        + (" (√ of the largest float: products with it must stay finite)"
                           if maximum == BIG else ""), key=key)
    return x


def sample_time(v: Any, key: str | None = "sample_time") -> float:
    """A sample time [s]: a finite number > 0."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SpecError(f"must be a number (seconds), got {v!r:.60}", key=key)
    x = number(v, key)
    if not x > 0:
        raise SpecError(f"must be > 0 (seconds), got {v!r}", key=key)
    return x


def integer(v: Any, key: str | None = None, *, minimum: int = 0, maximum: int | None = None,
            why: str = "") -> int:
    """An integer in [minimum, maximum]; ``why`` explains the maximum."""
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"must be an integer, got {v!r:.60}", key=key)
    if v < minimum:
        raise SpecError(f"must be >= {minimum}, got {v!r}", key=key)
    if maximum is not None and v > maximum:
        raise SpecError(f"{v} is out of range: the allowed range is [{minimum}, {maximum}]"
                        f"{why}", key=key)
    return int(v)


def boolean(v: Any, key: str | None = None) -> bool:
    """``true`` or ``false`` (not 0, 1 or a string)."""
    if not isinstance(v, bool):
        raise SpecError(f"must be true or false, got {v!r:.60}", key=key)
    return v


def string(v: Any, key: str | None = None, *, expected: str = "must be a non-empty string",
           empty: bool = False) -> str:
    """A string (non-empty unless ``empty``); ``expected`` is the message's start."""
    if not isinstance(v, str) or (not v and not empty):
        raise SpecError(f"{expected}, got {v!r:.60}", key=key)
    return v


def choice(v: Any, key: str | None, options: Sequence[str], expected: str | None = None) -> str:
    """One of the strings ``options`` (a list or table is refused, not hashed);
    ``expected`` is the message's start (default ``must be one of a, b``)."""
    if not isinstance(v, str) or v not in options:
        expected = expected or f"must be one of {', '.join(options)}"
        raise SpecError(f"{expected}, got {v!r:.60}", key=key)
    return v


# -- tables --------------------------------------------------------------------
def table(v: Any, key: str | None = None) -> dict[str, Any]:
    """A table (``""``, ``false``, ``0``, ``[]`` are refused rather than read as an
    absent table)."""
    if not isinstance(v, Mapping):
        raise SpecError(f"must be a table (name = value), got {v!r:.60}", key=key)
    return dict(v)


def unknown_keys(tbl: Mapping[str, Any], allowed: Iterable[str]) -> list[str]:
    """The keys of ``tbl`` not in ``allowed``, in the order written."""
    allowed = set(allowed)
    return [k for k in tbl if k not in allowed]


def check_keys(tbl: Mapping[str, Any], allowed: Sequence[str], *, what: str = "key",
               where: str = "") -> None:
    """Refuse the first key of ``tbl`` not in ``allowed``, keyed by it and listing
    the allowed keys: ``unknown {what} 'k'{where}; allowed: a, b``."""
    bad = unknown_keys(tbl, allowed)
    if bad:
        raise SpecError(f"unknown {what} {bad[0]!r}{where}; allowed: {', '.join(allowed)}",
                        key=bad[0])


def per_name(v: Any, names: Sequence[str], key: str, what: str, **kw) -> np.ndarray:
    """One number per name: a number (all), a list (one per name, in order) or a
    table name → number (the others 0); each through :func:`number` with ``kw``.
    ``what`` names the names in messages (``"outputs"``)."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return np.full(len(names), number(v, key, **kw))
    if isinstance(v, (list, tuple)):
        if len(v) != len(names):
            raise SpecError(f"lists {len(v)} value(s) but there are {len(names)} {what} "
                            f"({', '.join(names)})", key=key)
        return np.array([number(x, f"{key}[{i}]", **kw) for i, x in enumerate(v)])
    if isinstance(v, Mapping):
        out = np.zeros(len(names))
        for k, x in v.items():
            if k not in names:
                raise SpecError(f"{k!r} is not one of the {what} ({', '.join(names)})",
                                key=f"{key}.{k}")
            out[list(names).index(k)] = number(x, f"{key}.{k}", **kw)
        return out
    raise SpecError(f"must be a number, a list with one value per {what[:-1]} or a table "
                    f"name = value, got {v!r:.60}", key=key)


# -- arrays --------------------------------------------------------------------
def number_array(value: Any, key: str | None) -> np.ndarray:
    """Nested lists of numbers as a float array; every entry goes through
    :func:`number` (so ``[true, 0.01]`` is refused, not read as ``[1, 0.01]``)."""
    def walk(v, path):
        if isinstance(v, (list, tuple)):
            return [walk(x, f"{path}[{i}]") for i, x in enumerate(v)]
        return number(v, key, f"entry {path} " if path else "")

    rows = walk(value, "")
    try:
        return np.array(rows, dtype=float)
    except ValueError:      # ragged
        raise SpecError(f"must be a matrix (rows as lists of equal length), got "
                        f"{value!r:.60}", key=key) from None


def matrix(value: Any, key: str | None, shape: tuple[int, int], *,
           allow_diagonal: bool = True) -> np.ndarray:
    """A matrix of ``shape``; for a square shape, a list of numbers of the right
    length is a diagonal (``allow_diagonal``) and a single number a multiple of
    the identity."""
    r, c = shape
    if not isinstance(value, (list, tuple)) and r == c:
        return number(value, key) * np.eye(r)
    if not isinstance(value, (list, tuple)):
        raise SpecError(f"must be a matrix (rows as lists), got {value!r:.60}", key=key)
    a = number_array(value, key)
    if a.ndim == 1 and allow_diagonal and r == c and a.size == r:
        a = np.diag(a)
    if a.shape != (r, c):
        raise SpecError(f"must have shape {r}x{c}, got {'x'.join(map(str, a.shape))}", key=key)
    return a


def bounded(M: np.ndarray, key: str | None, bound: float) -> np.ndarray:
    """``M`` with every entry's magnitude at most ``bound``."""
    big = np.abs(M) > bound
    if np.any(big):
        i = np.unravel_index(int(np.argmax(big)), M.shape)
        raise SpecError(f"entry {list(map(int, i))} = {M[i]:g} is out of range: the allowed "
                        f"range is [{-bound:g}, {bound:g}]", key=key)
    return M


def complex_list(value: Any, key: str | None, what: str = "values") -> np.ndarray:
    """A list of complex numbers, each a number or ``[re, im]`` (``what`` names
    the list in messages)."""
    if not isinstance(value, (list, tuple)):
        raise SpecError(f"must be a list of {what} (numbers or [re, im]), got {value!r:.60}",
                        key=key)
    out = []
    for i, v in enumerate(value):
        if isinstance(v, (list, tuple)):
            if len(v) != 2:
                raise SpecError(f"entry {i} must be a number or [re, im], got {v!r:.60}",
                                key=key)
            out.append(complex(number(v[0], key, f"entry {i} "),
                               number(v[1], key, f"entry {i} ")))
        else:
            out.append(complex(number(v, key, f"entry {i} "), 0.0))
    return np.array(out, dtype=complex)


def linear_grid(tbl: Mapping[str, Any], maximum: int) -> np.ndarray:
    """The grid of a ``range = [low, high]`` with ``points`` (≥ 2, ≤ ``maximum``) values
    of a spec table (the ``[sweep]`` and ``[schedule]`` tables), evenly spaced."""
    r = tbl["range"]
    if not isinstance(r, list) or len(r) != 2:
        raise SpecError(f"must be [low, high], got {r!r:.60}", key="range")
    lo, hi = number(r[0], "range[0]"), number(r[1], "range[1]")
    if not lo < hi:
        raise SpecError(f"must be [low, high] with low < high, got [{lo:g}, {hi:g}]",
                        key="range")
    if "points" not in tbl:
        raise SpecError("is required with range: the number of grid values (>= 2)",
                        key="points")
    return np.linspace(lo, hi, integer(tbl["points"], "points", minimum=2, maximum=maximum))
