"""Batched Monte-Carlo runs with JAX: ``lax.scan`` over time, ``vmap`` over realizations.

The step is the engine's own (:mod:`symfdi.simulation.engine`, written against
an array namespace), traced with ``jax.numpy`` in float64 (inside
``jax.enable_x64``), scanned over the K samples and mapped over a batch of
noise realizations (or of fault scenarios).  Realization ``i`` draws its
measurement noise, process noise and white-noise unknown inputs from
``jax.random.fold_in(PRNGKey(seed), i)``; :meth:`BatchSimulator.noise` returns
the same arrays so that a plain numpy loop can replay any realization
(:meth:`BatchSimulator.run_numpy`), which the tests use to check the batched
statistics.

A recursive Kalman filter (``steady = false``) carries its covariance in its
discrete observer state (z = [x̂[k|k−1]; vec P[k|k−1]], :mod:`symfdi.simulation.engine`),
so the scan updates P with x̂ in every realization (P does not depend on the data;
for the few states of a plant the repeated work is small).

Returned per observer: the norm ‖s_k‖ of its evaluated signal (R × K), from
which false-alarm rates and detection delays are computed
(:mod:`symfdi.simulation.residuals`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from symfdi.simulation.engine import Engine, Exogenous

__all__ = ["BatchSimulator", "NoiseModel", "scan_run", "jax_trace", "compilation_cache"]

#: Compilations shorter than this are not written to the persistent cache.
CACHE_MIN_COMPILE_S = 0.1
#: Size limit of the persistent compilation cache (JAX removes the least recently used
#: entries beyond it; it can only when the ``filelock`` package is installed).
CACHE_MAX_BYTES = 512 * 2**20


def compilation_cache() -> None:
    """Turn on JAX's persistent compilation cache in the user cache folder
    (``jax/`` of :func:`symfdi._cache.cache_dir`), so that a second ``symfdi
    simulate`` of the same scenario loads the compiled scan instead of compiling it
    again (seconds); left as it is when the cache is off or the user set
    ``jax_compilation_cache_dir`` (``JAX_COMPILATION_CACHE_DIR``) already."""
    import jax

    from symfdi._cache import cache_dir

    folder = cache_dir("jax")
    if folder is None or jax.config.jax_compilation_cache_dir is not None:
        return
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    try:                       # JAX bounds the cache's size only with filelock
        import filelock  # noqa: F401
    except ImportError:
        return
    jax.config.update("jax_compilation_cache_max_size", CACHE_MAX_BYTES)


def _scan(f, init, xs, length=None):
    from jax import lax
    return lax.scan(f, init, xs, length=length)


def scan_run(eng: Engine, X0, zd0, filt0, xs, collect, aux0=()):
    """``lax.scan`` of the engine's sample step over the exogenous arrays ``xs``.

    ``collect(X, zd, w, y, residuals, estimates, ν_prev, aux)`` returns the
    per-sample output and its own carried state ``aux`` (initially ``aux0``);
    ν_prev is the (filtered) injection averaged over the previous sample, as
    :meth:`Engine.run` records it.
    """
    import jax.numpy as jnp
    from jax import lax

    def body(carry, ex_k):
        X, zd, filt, nu_prev, aux = carry
        (Xn, zd_n, filt_n), (wv, y, rs, xh) = eng.step(jnp, _scan, X, zd, filt, ex_k)
        out, aux_n = collect(X, zd, wv, y, rs, xh, nu_prev, aux)
        return (Xn, zd_n, filt_n, filt_n, aux_n), out

    init = (jnp.asarray(X0), tuple(jnp.asarray(z) for z in zd0), jnp.asarray(filt0),
            jnp.zeros(eng.NV), aux0)
    _, out = lax.scan(body, init, xs)
    return out


def jax_trace(eng: Engine, x0, xhat0: dict, ex: Exogenous):
    """One run traced with JAX (jit + scan); the same :class:`Trace` as :meth:`Engine.run`.

    The compiled function is kept on the engine, so further runs of the same
    engine (other faults, noise, initial states) do not compile again.
    """
    import jax
    import jax.numpy as jnp

    compilation_cache()
    with jax.enable_x64(True):
        X0, zd0, filt0 = eng.initial(x0, xhat0, ex)
        fn = getattr(eng, "_jax_trace_fn", None)
        if fn is None:
            n_off = 0.0 if eng.nonlinear is not None else eng.x_op
            (s_uc, *_), _ = eng._w_slices()

            def collect(X, zd, wv, y, rs, xh, nu_prev, aux):
                return (X[:eng.n] + n_off, wv[s_uc], y, tuple(rs), tuple(xh), nu_prev), aux

            @jax.jit
            def fn(X0, zd0, filt0, xs):
                return scan_run(eng, X0, zd0, filt0, xs, collect)

            eng._jax_trace_fn = fn
        xs = tuple(jnp.asarray(a) for a in (ex.u_ref, ex.d, ex.f_in, ex.f, ex.f_y, ex.v, ex.w))
        out = fn(jnp.asarray(X0), tuple(jnp.asarray(z) for z in zd0), jnp.asarray(filt0), xs)
        xs_, us, ys, rs, xh, nu = jax.tree_util.tree_map(np.asarray, out)
    return eng._trace(ex, xs_, us, ys, list(rs), list(xh), nu)


@dataclass(frozen=True, eq=False)
class NoiseModel:
    """Standard deviations of the random signals of one realization: measurement
    (p,), process (n,), unknown inputs (nd,; white noise around ``Exogenous.d``)."""

    measurement: np.ndarray
    process: np.ndarray
    unknown: np.ndarray


class BatchSimulator:
    """Monte-Carlo realizations of one scenario.

    Parameters
    ----------
    engine : Engine
    base : Exogenous
        The deterministic signals (noise arrays are replaced per realization).
    noise : NoiseModel
    x0, xhat0 :
        Initial plant state (absolute) and estimates, as for :meth:`Engine.run`.
    signals : sequence of (name, base, M[, a])
        For each observer evaluated: ``base`` ``"r"`` or ``"v"``, the matrix
        M of :func:`~symfdi.simulation.residuals.signal_map` and the factor
        a = e^{−Ts/τ} of a low-pass filter of an output residual (0: none).
    """

    def __init__(self, engine: Engine, base: Exogenous, noise: NoiseModel, x0, xhat0: dict,
                 signals: Sequence[tuple[str, str, np.ndarray]]):
        self.engine = engine
        self.base = base
        self.noise_model = noise
        self.x0 = np.asarray(x0, dtype=float)
        self.xhat0 = dict(xhat0)
        names = [fm.name for fm in engine.forms]
        sig = [tuple(s) + (0.0,) * (4 - len(s)) for s in signals]
        self.signals = [(names.index(nm), b, np.asarray(M, dtype=float), float(a))
                        for nm, b, M, a in sig]
        self.names = [s[0] for s in sig]
        self._compiled = {}

    # -- noise ---------------------------------------------------------------
    @staticmethod
    def _keys(seed: int, idx):
        import jax
        base = jax.random.PRNGKey(seed)
        return jax.vmap(lambda i: jax.random.fold_in(base, i))(idx)

    def _noise_one(self, key):
        import jax
        import jax.numpy as jnp
        K = self.base.samples
        nm = self.noise_model
        k1, k2, k3 = jax.random.split(key, 3)
        v = jax.random.normal(k1, (K, len(nm.measurement)), dtype=jnp.float64) * nm.measurement
        w = jax.random.normal(k2, (K, len(nm.process)), dtype=jnp.float64) * nm.process
        d = jax.random.normal(k3, (K, len(nm.unknown)), dtype=jnp.float64) * nm.unknown
        return v, w, d

    def noise(self, seed: int, runs: Sequence[int]) -> list[tuple[np.ndarray, ...]]:
        """The (v, w, d_noise) arrays of the given realizations, as numpy."""
        import jax
        compilation_cache()
        with jax.enable_x64(True):
            fn = jax.jit(lambda s, i: jax.vmap(self._noise_one)(self._keys(s, i)))
            v, w, d = (np.asarray(a) for a in fn(seed, np.asarray(runs, dtype=np.uint32)))
        return [(v[i], w[i], d[i]) for i in range(len(runs))]

    # -- the traced run ----------------------------------------------------------
    def _run_one(self, v, w, dn, f_in, f, f_y):
        import jax.numpy as jnp

        eng = self.engine
        b = self.base
        X0, zd0, filt0 = eng.initial(self.x0, self.xhat0, b)    # independent of the noise
        signals = self.signals

        def collect(X, zd, wv, y, rs, xh, nu_prev, aux):
            outs, new = [], []
            for (i, base, M, a), sf in zip(signals, aux):
                s = rs[i] @ M.T if base == "r" else nu_prev[eng.nu_slices[i]] @ M.T
                if a > 0:                       # low-pass filtered output residual
                    s = a * sf + (1 - a) * s
                new.append(s)
                outs.append(jnp.sqrt(jnp.sum(s * s)))
            return (jnp.stack(outs) if outs else jnp.zeros(0)), tuple(new)

        aux0 = tuple(jnp.zeros(M.shape[0]) for _, _, M, _ in signals)

        xs = (jnp.asarray(b.u_ref), jnp.asarray(b.d) + dn, jnp.asarray(f_in), jnp.asarray(f),
              jnp.asarray(f_y), v, w)
        out = scan_run(eng, X0, zd0, filt0, xs, collect, aux0)
        return out.T          # (n_signals, K)

    def _compiled_fn(self, fault_batched: bool):
        import jax
        if fault_batched in self._compiled:
            return self._compiled[fault_batched]
        compilation_cache()
        fa = 0 if fault_batched else None

        def one(key, f_in, f, f_y):
            v, w, dn = self._noise_one(key)
            return self._run_one(v, w, dn, f_in, f, f_y)

        @jax.jit
        def fn(seed, idx, f_in, f, f_y):
            keys = self._keys(seed, idx)
            return jax.vmap(one, in_axes=(0, fa, fa, fa))(keys, f_in, f, f_y)

        self._compiled[fault_batched] = fn
        return fn

    def run(self, runs: int, *, seed: int = 0, first: int = 0, chunk: int = 500,
            faults: Exogenous | Sequence[Exogenous] | None = None,
            progress: bool | None = None) -> dict[str, np.ndarray]:
        """``runs`` realizations (indices ``first …``); returns name → norms (R × K).

        ``faults``: None (the base signals' faults for every run), one
        Exogenous (its faults for every run), or a sequence of Exogenous (one
        fault scenario per realization, mapped with vmap).  Realizations are
        run in chunks of ``chunk`` (one compilation serves all: the last chunk
        is padded); a tqdm progress bar is shown for more than 2 chunks (or when
        ``progress`` is True) on a terminal outside CI, never when ``progress`` is
        False (:func:`symfdi._progress.wanted`).
        """
        import jax
        import jax.numpy as jnp

        out = np.zeros((len(self.signals), runs, self.base.samples))
        chunk = max(1, min(chunk, runs))
        n_chunks = math.ceil(runs / chunk)
        it = range(n_chunks)
        if progress or n_chunks > 2:
            from symfdi._progress import bar
            it = bar(it, desc="Monte-Carlo", unit="chunk", show=progress)
        batched = faults is not None and not isinstance(faults, Exogenous)
        if batched and len(faults) != runs:
            raise ValueError(f"{len(faults)} fault scenarios for {runs} runs")
        with jax.enable_x64(True):
            fn = self._compiled_fn(batched)
            for c in it:
                lo, hi = c * chunk, min(runs, (c + 1) * chunk)
                idx = np.arange(first + lo, first + lo + chunk).astype(np.uint32)
                if batched:
                    sel = [faults[min(j, runs - 1)] for j in range(lo, lo + chunk)]
                    f_in = jnp.stack([s.f_in for s in sel])
                    f = jnp.stack([s.f for s in sel])
                    f_y = jnp.stack([s.f_y for s in sel])
                else:
                    src = faults if isinstance(faults, Exogenous) else self.base
                    f_in, f, f_y = src.f_in, src.f, src.f_y
                res = np.asarray(fn(seed, idx, f_in, f, f_y))    # (chunk, S, K)
                out[:, lo:hi] = np.moveaxis(res[:hi - lo], 0, 1)
        return {nm: out[j] for j, nm in enumerate(self.names)}

    def run_numpy(self, runs: Sequence[int], *, seed: int = 0,
                  faults: Exogenous | None = None) -> dict[str, np.ndarray]:
        """The same realizations by a plain per-run numpy loop (:meth:`Engine.run`)."""
        from symfdi.simulation.residuals import lowpass

        eng = self.engine
        src = faults if faults is not None else self.base
        out = {nm: np.zeros((len(runs), self.base.samples)) for nm in self.names}
        for j, (v, w, dn) in enumerate(self.noise(seed, runs)):
            ex = self.base.replace(v=v, w=w, d=self.base.d + dn, f_in=src.f_in, f=src.f,
                                   f_y=src.f_y)
            tr = eng.run(self.x0, self.xhat0, ex)
            for (i, base, M, a), nm in zip(self.signals, self.names):
                s = tr.observers[eng.forms[i].name]["r" if base == "r" else "v"] @ M.T
                if a > 0:
                    s = lowpass(s, a)
                out[nm][j] = np.linalg.norm(s, axis=1)
        return out
