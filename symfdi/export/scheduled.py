"""Export of a scheduled observer (docs/scheduling.md): one observer over a grid of a
scheduling variable σ, in JSON, npz, mat and C.

The object exported is a :class:`symfdi.scheduling.ScheduledObserver` (read here
by its attributes only: export sits below the scheduling workflow).  Every format
carries the grid, the operating point of every grid point, the arrays the
observer runs on per grid point and the rule that turns them into the observer at
σ (``"linear"`` interpolation, or the ``"nearest"`` grid point):

* ``NAME.json`` — schema ``symfdi.scheduled/1`` (the JSON Schema is
  ``symfdi/export/scheduled.schema.json``): ``variable``, ``grid``, ``rule``,
  ``interpolation`` (the rule in words), ``operating_points`` (x_op, u_op,
  d_op, y_op, residual by name per point), ``arrays`` (name → one entry per
  grid point), ``stability`` (the frozen-observer check) and ``caveat``,
  ``comparison`` (the fixed-vs-scheduled false alarms, or null), and ``points``:
  the full design of every grid point (schema ``symfdi.design/2``,
  :mod:`symfdi.export._json`);
* ``NAME.npz`` — every array stacked over the grid on the **first** axis
  (``L[k]`` is grid point k), ``grid``, and the strings;
* ``NAME.mat`` — every matrix as a 3-D array with the grid on the **last** axis
  (``L(:,:,k)`` is grid point k in MATLAB), every vector as a column per grid
  point (``x_op(:,k)``);
* ``NAME.c``, ``NAME.h``, ``NAME_main.c`` — C99 of the observer at σ:
  ``<id>_step(sigma, z, u, y, z_out, x_hat, r)`` (z_out is z[k+1] when
  discrete, dz/dt when continuous), ``<id>_point(sigma)`` (the nearest grid
  point) and ``<id>_transfer(i, j, z, u, y, z_to)`` (the state at point j with
  the same estimate, for a switch of the nearest rule; a copy for the linear
  rule), the same arithmetic as :meth:`ScheduledObserver.step`.
"""

from __future__ import annotations

import io
import json
import zipfile
from typing import Any, Iterable

import numpy as np

from symfdi import __version__
from symfdi.errors import SpecError
from symfdi.export import FORMATS, _formats
from symfdi.export._common import NAME_LISTS, check_design, check_file_name, json_safe
from symfdi.export.equations import c_identifier

__all__ = ["SCHEMA", "FORMATS", "scheduled_files", "scheduled_json", "interpolation_text"]

SCHEMA = "symfdi.scheduled/1"


def interpolation_text(obs) -> str:
    """The rule of ``obs`` in words (the JSON's ``interpolation``)."""
    if obs.rule == "linear":
        return ("linear in sigma between the two grid points around it, sigma clamped to "
                "[grid[0], grid[-1]]: M(sigma) = (1 - w) M[j] + w M[j+1], w = (sigma - "
                "grid[j]) / (grid[j+1] - grid[j]), for every array; the observer at sigma "
                "is x_hat' = r_op + A dx + B du + L e (x_hat[k+1] = x_op + ... when "
                "discrete), dx = x_hat - x_op, du = u - u_op, e = y - y_op - C dx - D du, "
                "r = e")
    return ("nearest grid point (the lower one at a tie, sigma clamped to the grid): the "
            "common form of that point's design in absolute coordinates, z' = A_z z + B_u u "
            "+ B_y y + k_z + G_v Gamma phi(S (C_e z + D_e u - y + k_e)), x_hat = C_x z + "
            "D_xu u + D_xy y, r = y - C x_hat - D u - k_y; at a switch from point i to j, "
            "z_j = C_x_inv[j] (x_hat - D_xu[j] u - D_xy[j] y) keeps x_hat")


def _check(obs) -> None:
    check_file_name(obs.name)
    for d in obs.designs:
        check_design(d)
    for k, a in obs.arrays.items():
        if not np.all(np.isfinite(a)):
            raise SpecError(f"scheduled observer {obs.name!r}: array {k} is not finite",
                            key=f"arrays.{k}")


def scheduled_files(obs, formats: str | Iterable[str] = ("json",)) -> dict[str, bytes]:
    """Every file of the scheduled observer ``obs`` in ``formats``; writes nothing."""
    fmts = _formats(formats)
    _check(obs)
    out: dict[str, bytes] = {}
    for f in fmts:
        if f == "json":
            out[f"{obs.name}.json"] = (json.dumps(scheduled_json(obs), indent=1,
                                                  allow_nan=False) + "\n").encode()
        elif f == "npz":
            out[f"{obs.name}.npz"] = _npz(obs)
        elif f == "mat":
            out[f"{obs.name}.mat"] = _mat(obs)
        else:
            out.update(c_sources(obs))
    return out


# -- JSON -------------------------------------------------------------------------------
def _op(pl) -> dict[str, dict[str, float]]:
    return {"x_op": dict(zip(pl.states, map(float, pl.x_op))),
            "u_op": dict(zip(pl.inputs, map(float, pl.u_op))),
            "d_op": dict(zip(pl.unknown_inputs, map(float, pl.d_op))),
            "y_op": dict(zip(pl.outputs, map(float, pl.y_op))),
            "residual": dict(zip(pl.states, map(float, pl.residual_op)))}


def scheduled_json(obs) -> dict[str, Any]:
    """The JSON object of ``obs`` (schema ``symfdi.scheduled/1``)."""
    from symfdi.export._json import design_to_json

    pl = obs.plant
    key = f"scheduled.{obs.name}"
    return {
        "schema": SCHEMA, "symfdi_version": __version__, "name": obs.name,
        "kind": obs.kind, "time": obs.time, "sample_time": obs.sample_time,
        "variable": {"name": obs.variable, "role": obs.role},
        "grid": [float(g) for g in obs.grid], "rule": obs.rule,
        "interpolation": interpolation_text(obs),
        "names": {k: list(getattr(pl, k)) for k in NAME_LISTS},
        "law": obs.law,
        "operating_points": [{"value": float(g), **_op(d.plant)}
                             for g, d in zip(obs.grid, obs.designs)],
        "arrays": {k: json_safe(np.asarray(a), f"{key}.arrays.{k}", obs.name)
                   for k, a in obs.arrays.items()},
        "stability": json_safe([dict(r) for r in obs.stability], f"{key}.stability",
                               obs.name),
        "caveat": obs.caveat,
        "comparison": json_safe(obs.comparison, f"{key}.comparison", obs.name),
        "points": [design_to_json(d) for d in obs.designs],
    }


# -- npz and mat ---------------------------------------------------------------------------
def _strings(obs) -> dict[str, Any]:
    pl = obs.plant
    out: dict[str, Any] = {"schema": SCHEMA, "symfdi_version": __version__, "name": obs.name,
                           "kind": obs.kind, "time": obs.time, "rule": obs.rule,
                           "variable": obs.variable, "role": obs.role,
                           "law": obs.law or "", "interpolation": interpolation_text(obs),
                           "caveat": obs.caveat, "array_names": list(obs.arrays)}
    for k in NAME_LISTS:
        out[k] = list(getattr(pl, k))
    out["stability"] = json.dumps(json_safe([dict(r) for r in obs.stability]),
                                  allow_nan=False)
    out["comparison"] = json.dumps(json_safe(obs.comparison), allow_nan=False)
    return out


def _npz(obs) -> bytes:
    """Arrays grid-first (``L[k]``), strings as numpy strings; no pickles, fixed stamps."""
    values: dict[str, np.ndarray] = {"grid": np.asarray(obs.grid, dtype=float),
                                     "sample_time": np.array(
                                         [] if obs.sample_time is None else [obs.sample_time])}
    values.update({k: np.asarray(a, dtype=float) for k, a in obs.arrays.items()})
    for k, v in _strings(obs).items():
        values[k] = (np.array(v, dtype=str) if not isinstance(v, list) else
                     np.array(v, dtype=str) if v else np.zeros((0,), dtype="<U1"))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
        for k, arr in values.items():
            info = zipfile.ZipInfo(f"{k}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w") as fp:
                np.lib.format.write_array(fp, arr, allow_pickle=False)
    return buf.getvalue()


def _mat(obs) -> bytes:
    """Matrices rows × cols × grid (``L(:,:,k)``), vectors entries × grid, the grid a row."""
    import scipy.io

    out: dict[str, Any] = {"grid": np.asarray(obs.grid, dtype=float).reshape(1, -1),
                           "sample_time": np.zeros((0, 0)) if obs.sample_time is None
                           else np.array([[obs.sample_time]])}
    for k, a in obs.arrays.items():
        a = np.asarray(a, dtype=float)
        out[k] = np.moveaxis(a, 0, -1) if a.ndim == 3 else (
            a.T if a.ndim == 2 else a.reshape(1, -1))
    for k, v in _strings(obs).items():
        if isinstance(v, list):
            cell = np.empty((1, len(v)), dtype=object)
            for i, sv in enumerate(v):
                cell[0, i] = sv
            out[k] = cell
        else:
            out[k] = v
    buf = io.BytesIO()
    scipy.io.savemat(buf, out, format="5", do_compression=False, oned_as="row")
    return buf.getvalue()


# -- C ------------------------------------------------------------------------------------
def _c_array(cid: str, k: str, a: np.ndarray) -> str:
    flat = [repr(float(v)) for v in np.asarray(a, dtype=float).reshape(-1)] + ["0.0"]
    body = ",\n  ".join(", ".join(flat[i:i + 4]) for i in range(0, len(flat), 4))
    return f"static const double {cid}_{k}[{len(flat)}] = {{\n  {body}\n}};\n"


_HELPERS = """
/* out[i] += sgn * sum_k M[i*cols + k] x[k] */
static void mv_add(double *out, const double *M, const double *x, int rows, int cols,
                   double sgn) {
  int i, k;
  for (i = 0; i < rows; ++i) {
    double acc = 0.0;
    for (k = 0; k < cols; ++k) acc += M[i * cols + k] * x[k];
    out[i] += sgn * acc;
  }
}
"""

_SEGMENT = """
/* sigma (clamped to the grid) lies between grid[*j] and grid[*j + 1] at weight *w */
static void segment(double sigma, int *j, double *w) {
  const int n = %(N)d;
  double s = sigma;
  *j = 0;
  *w = 0.0;
  if (n < 2) return;
  if (s < %(cid)s_grid[0]) s = %(cid)s_grid[0];
  if (s > %(cid)s_grid[n - 1]) s = %(cid)s_grid[n - 1];
  while (*j < n - 2 && s >= %(cid)s_grid[*j + 1]) ++*j;
  *w = (s - %(cid)s_grid[*j]) / (%(cid)s_grid[*j + 1] - %(cid)s_grid[*j]);
}

int %(cid)s_point(double sigma) {
  int j;
  double w;
  segment(sigma, &j, &w);
  return w > 0.5 ? j + 1 : j;
}
"""


def _shape(a: np.ndarray) -> tuple[int, int]:
    """(rows, cols) of one grid point's entry (a vector is rows × 1, a scalar 1 × 1)."""
    s = np.shape(a)[1:]
    return (int(s[0]) if s else 1), (int(s[1]) if len(s) > 1 else 1)


def _linear_body(obs, cid: str) -> str:
    n_z, m, p, n = obs.sizes
    sizes = {k: _shape(a) for k, a in obs.arrays.items()}
    decl = "".join(f"  double {k}[{r * c + 1}];\n" for k, (r, c) in sizes.items())
    lerp = "".join(f"  lerp({k}, {cid}_{k}, {r * c}, j, w);\n" for k, (r, c) in sizes.items())
    x_op = "  for (i = 0; i < %d; ++i) z_out[i] += x_op[i];\n" % n if obs.time == "discrete" \
        else ""
    return f"""
static void lerp(double *out, const double *a, int size, int j, double w) {{
  int i;
  for (i = 0; i < size; ++i)
    out[i] = w == 0.0 ? a[j * size + i] : (1.0 - w) * a[j * size + i] + w * a[(j + 1) * size + i];
}}

void {cid}_step(double sigma, const double *z, const double *u, const double *y,
{" " * (len(cid) + 10)}double *z_out, double *x_hat, double *r) {{
{decl}  double dx[{n + 1}], du[{m + 1}];
  int i, j;
  double w;
  segment(sigma, &j, &w);
{lerp}  for (i = 0; i < {n}; ++i) dx[i] = z[i] - x_op[i];
  for (i = 0; i < {m}; ++i) du[i] = u[i] - u_op[i];
  for (i = 0; i < {p}; ++i) r[i] = y[i] - y_op[i];
  mv_add(r, C, dx, {p}, {n}, -1.0);
  mv_add(r, D, du, {p}, {m}, -1.0);
  for (i = 0; i < {n}; ++i) {{ z_out[i] = r_op[i]; x_hat[i] = z[i]; }}
  mv_add(z_out, A, dx, {n}, {n}, 1.0);
  mv_add(z_out, B, du, {n}, {m}, 1.0);
  mv_add(z_out, L, r, {n}, {p}, 1.0);
{x_op}}}

void {cid}_transfer(int from, int to, const double *z, const double *u, const double *y,
{" " * (len(cid) + 14)}double *z_to) {{
  int i;
  (void)from; (void)to; (void)u; (void)y;
  for (i = 0; i < {n_z}; ++i) z_to[i] = z[i];
}}
"""


def _nearest_body(obs, cid: str) -> str:
    n_z, m, p, n = obs.sizes
    sz = {k: _shape(a) for k, a in obs.arrays.items()}
    at = "".join(f"  const double *{k} = {cid}_{k} + j * {r * c};\n"
                 for k, (r, c) in sz.items())
    inj = ""
    if obs.law is not None:
        nv, ns = sz["Gamma"][0], sz["S"][0]
        phi = ("""  for (i = 0; i < %(ns)d; ++i)
    phi[i] = *delta > 0.0 ? s[i] / (fabs(s[i]) + *delta)
                          : (s[i] > 0.0 ? 1.0 : (s[i] < 0.0 ? -1.0 : 0.0));
""" if obs.law == "sign" else """  for (i = 0; i < %(ns)d; ++i) ns += s[i] * s[i];
  ns = sqrt(ns);
  for (i = 0; i < %(ns)d; ++i)
    phi[i] = *delta > 0.0 ? s[i] / (ns + *delta) : (ns > 0.0 ? s[i] / ns : 0.0);
""") % {"ns": ns}
        phi = "".join("  " + line + "\n" for line in phi.splitlines())
        inj = f"""  {{
    double e[{p + 1}], s[{ns + 1}], phi[{ns + 1}], v[{nv + 1}], ns = 0.0;
    for (i = 0; i < {p}; ++i) e[i] = k_e[i] - y[i];
    mv_add(e, C_e, z, {p}, {n_z}, 1.0);
    mv_add(e, D_e, u, {p}, {m}, 1.0);
    for (i = 0; i < {ns}; ++i) s[i] = 0.0;
    mv_add(s, S, e, {ns}, {p}, 1.0);
{phi}    for (i = 0; i < {nv}; ++i) v[i] = 0.0;
    mv_add(v, Gamma, phi, {nv}, {ns}, 1.0);
    mv_add(z_out, G_v, v, {n_z}, {nv}, 1.0);
    (void)ns;
  }}
"""
    unused = " ".join(f"(void){k};" for k in ("C_x_inv", "z0"))
    return f"""
void {cid}_step(double sigma, const double *z, const double *u, const double *y,
{" " * (len(cid) + 10)}double *z_out, double *x_hat, double *r) {{
  const int j = {cid}_point(sigma);
{at}  int i;
  {unused}
  for (i = 0; i < {n_z}; ++i) z_out[i] = k_z[i];
  mv_add(z_out, A_z, z, {n_z}, {n_z}, 1.0);
  mv_add(z_out, B_u, u, {n_z}, {m}, 1.0);
  mv_add(z_out, B_y, y, {n_z}, {p}, 1.0);
{inj}  for (i = 0; i < {n}; ++i) x_hat[i] = 0.0;
  mv_add(x_hat, C_x, z, {n}, {n_z}, 1.0);
  mv_add(x_hat, D_xu, u, {n}, {m}, 1.0);
  mv_add(x_hat, D_xy, y, {n}, {p}, 1.0);
  for (i = 0; i < {p}; ++i) r[i] = y[i] - k_y[i];
  mv_add(r, C, x_hat, {p}, {n}, -1.0);
  mv_add(r, D, u, {p}, {m}, -1.0);
}}

void {cid}_transfer(int from, int to, const double *z, const double *u, const double *y,
{" " * (len(cid) + 14)}double *z_to) {{
  double x[{n + 1}];
  int i;
  for (i = 0; i < {n}; ++i) x[i] = 0.0;
  mv_add(x, {cid}_C_x + from * {n * n_z}, z, {n}, {n_z}, 1.0);
  mv_add(x, {cid}_D_xu + from * {n * m}, u, {n}, {m}, 1.0);
  mv_add(x, {cid}_D_xy + from * {n * p}, y, {n}, {p}, 1.0);
  mv_add(x, {cid}_D_xu + to * {n * m}, u, {n}, {m}, -1.0);
  mv_add(x, {cid}_D_xy + to * {n * p}, y, {n}, {p}, -1.0);
  for (i = 0; i < {n_z}; ++i) z_to[i] = 0.0;
  mv_add(z_to, {cid}_C_x_inv + to * {n_z * n}, x, {n_z}, {n}, 1.0);
}}
"""


def _ascii(text: str) -> str:
    return text.encode("ascii", "backslashreplace").decode("ascii").replace("*/", "* /")


def c_sources(obs) -> dict[str, bytes]:
    """``NAME.c``, ``NAME.h`` and ``NAME_main.c`` of the scheduled observer ``obs``."""
    cid = c_identifier(obs.name)
    up = cid.upper()
    n_z, m, p, n = obs.sizes
    N = len(obs.grid)
    out_name = "z_next" if obs.time == "discrete" else "z_dot"
    pl = obs.plant
    head = _ascii(
        f"/* symfdi scheduled observer {obs.name} (kind {obs.kind}, {obs.time}), schema "
        f"{SCHEMA}.\n"
        f" * Scheduling variable sigma = {obs.variable} ({obs.role}), {N} grid points; rule "
        f"{obs.rule}:\n *   " + interpolation_text(obs).replace("; ", ";\n *   ") + ".\n"
        f" * {cid}_step(sigma, z, u, y, z_out, x_hat, r): z_out = {out_name}; u ("
        f"{', '.join(pl.inputs) or '-'}) and y ({', '.join(pl.outputs)}) as the plant gives "
        "them (absolute).\n"
        f" * Caveat: {obs.caveat}.\n * Generated by symfdi; do not edit.\n") + " */\n"
    guard = f"SYMFDI_SCHEDULED_{up}_H"
    grid = ", ".join(repr(float(g)) for g in obs.grid)
    hdr = (head + f"#ifndef {guard}\n#define {guard}\n\n"
           f"#define {up}_NZ {n_z}  /* observer state z */\n"
           f"#define {up}_NU {m}  /* known inputs u */\n"
           f"#define {up}_NY {p}  /* measurements y */\n"
           f"#define {up}_NX {n}  /* state estimate x_hat */\n"
           f"#define {up}_NPOINTS {N}  /* grid points of {_ascii(obs.variable)} */\n"
           f"#define {up}_GRID {{{grid}}}\n"
           f'#define {up}_SCHEMA "{SCHEMA}"\n#define {up}_RULE "{obs.rule}"\n\n'
           f"int {cid}_point(double sigma);\n"
           f"void {cid}_step(double sigma, const double *z, const double *u, const double *y,"
           f" double *z_out, double *x_hat, double *r);\n"
           f"void {cid}_transfer(int from, int to, const double *z, const double *u, "
           f"const double *y, double *z_to);\n\n#endif /* {guard} */\n")
    arrays = _c_array(cid, "grid", obs.grid) + "".join(
        _c_array(cid, k, a) for k, a in obs.arrays.items())
    body = _linear_body(obs, cid) if obs.rule == "linear" else _nearest_body(obs, cid)
    src = (head + f'#include <math.h>\n#include "{_ascii(obs.name)}.h"\n\n' + arrays
           + _HELPERS + _SEGMENT % {"N": N, "cid": cid} + body)
    main = f"""/* {_ascii(obs.name)}_main.c: reads sigma, z ({n_z}), u ({m}), y ({p}) from stdin,
 * prints {out_name}, x_hat and r of {cid}_step, and the nearest grid point.
 * Build: cc -std=c99 -o {cid}_main {_ascii(obs.name)}_main.c {_ascii(obs.name)}.c -lm
 */
#include <stdio.h>
#include "{_ascii(obs.name)}.h"

int main(void) {{
  double in[1 + {up}_NZ + {up}_NU + {up}_NY + 1], z_out[{up}_NZ + 1], x_hat[{up}_NX + 1];
  double r[{up}_NY + 1];
  int i;
  for (i = 0; i < 1 + {up}_NZ + {up}_NU + {up}_NY; ++i)
    if (scanf("%lf", &in[i]) != 1) {{
      fprintf(stderr, "expected {1 + n_z + m + p} numbers: sigma, z, u, y\\n");
      return 1;
    }}
  {cid}_step(in[0], in + 1, in + 1 + {up}_NZ, in + 1 + {up}_NZ + {up}_NU, z_out, x_hat, r);
  printf("{out_name}");
  for (i = 0; i < {up}_NZ; ++i) printf(" %.17g", z_out[i]);
  printf("\\nx_hat");
  for (i = 0; i < {up}_NX; ++i) printf(" %.17g", x_hat[i]);
  printf("\\nr");
  for (i = 0; i < {up}_NY; ++i) printf(" %.17g", r[i]);
  printf("\\npoint %d\\n", {cid}_point(in[0]));
  return 0;
}}
"""
    return {f"{obs.name}.c": src.encode(), f"{obs.name}.h": hdr.encode(),
            f"{obs.name}_main.c": main.encode()}
