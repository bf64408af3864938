"""Designs as python-control systems (``control.StateSpace``).

:func:`to_control` gives the observer of a linear design — ``luenberger``,
``kalman`` (continuous, and discrete as the one-step predictor
x̂[k+1|k] = A x̂ + B u + L (y − C x̂ − D u) with L = A K), ``uio`` — as a
state-space system with inputs ``[u; y]`` and output ``x̂``, following
:mod:`symfdi.observers.form` (the matrices of its common form).  Which kinds
are linear, and how their form is built, the registry says
(:mod:`symfdi.observers.registry`): a kind added with ``symfdi.register_kind``
with ``linear = True`` is taken too.
:func:`plant_to_control` gives the plant with inputs ``[u; d; f]`` and
output ``y``.  Signal names are the plant's: the observer's inputs are named
like the plant's inputs and outputs, so ``control.interconnect`` connects
them by name; its outputs are ``<state>_hat``.

On absolute signals
-------------------
A design's matrices act on deviations from the plant's operating point
(x − x_op, u − u_op, y − y_op), so ``to_control(design)`` is the observer in
deviation coordinates: subtract u_op and y_op from the signals, add x_op to
the output.  ``to_control(design, coordinates="absolute")`` instead returns
the observer on the signals as the plant gives them, with the offsets (and
the equilibrium residual) as one extra constant input named ``one`` that is
to be fed the value 1; its output is x̂ in absolute units.  Start it at
:func:`initial_state` (x̂(0) = x_op)::

    sys = to_control(design, coordinates="absolute")
    U = np.vstack([u, y, np.ones(len(t))])           # [u; y; 1], absolute
    x_hat = control.forced_response(sys, t, U, X0=initial_state(design)).outputs

python-control is imported when these functions are called, not before.
"""

from __future__ import annotations

import numpy as np

from symfdi.errors import NotAvailableError, SpecError
from symfdi.export.operating import check_coordinates, observer_offsets
from symfdi.observers.base import Design
from symfdi.observers.form import observer_form
from symfdi.observers.registry import get_kind, kinds

__all__ = ["to_control", "plant_to_control", "initial_state", "ONE"]

#: name of the constant input of ``to_control(design, coordinates="absolute")``
ONE = "one"


def _dt(design: Design):
    return design.sample_time if design.time == "discrete" else 0


def measurement_names(design: Design) -> list[str]:
    """Names of the observer's ``y`` inputs: the plant's outputs, or
    ``<output>_meas`` for all of them when an output is named like an input."""
    pl = design.plant
    if set(pl.outputs) & set(pl.inputs):
        return [f"{o}_meas" for o in pl.outputs]
    return list(pl.outputs)


def to_control(design: Design, coordinates: str = "deviation"):
    """The observer of a linear design as a ``control.StateSpace``.

    Inputs ``[u; y]`` (names: the plant's inputs, then
    :func:`measurement_names`), outputs the state estimate ``x̂`` (names
    ``<state>_hat``) and, for ``fdo-hinf``, after it the residual
    r = V (y − C x̂ − D u) (names ``r1`` … ``rp``), sample time ``design.sample_time`` for a discrete
    design (0: continuous).  A discrete ``kalman`` design is the predictor:
    its state and output are x̂[k|k−1].

    ``coordinates="deviation"`` (default): u, y, x̂ and the state are
    deviations from the operating point (the residual term, zero at an exact
    equilibrium, is left out: a StateSpace has no constant term).
    ``coordinates="absolute"``: the signals as the plant gives them, plus the
    input :data:`ONE` (feed it 1) carrying the offsets and the equilibrium
    residual (module docstring, :mod:`symfdi.export.operating`); start it at
    :func:`initial_state`.

    Raises
    ------
    SpecError
        For a sliding-mode kind (nonlinear: use
        :func:`symfdi.export.equations.observer_rhs` or the C export), the
        recursive Kalman filter (``steady = false``: time-varying), or a
        design lacking the matrices of its kind.
    """
    form = _linear_form(design)
    check_coordinates(coordinates)
    control = _control()

    pl = design.plant
    states = ([f"{s}_hat" for s in pl.states] if _state_is_estimate(form)
              else [f"z_{s}" for s in pl.states])
    inputs = list(pl.inputs) + measurement_names(design)
    B, D = np.hstack([form.B_u, form.B_y]), np.hstack([form.D_xu, form.D_xy])
    C_o, outputs = form.C_x, [f"{s}_hat" for s in pl.states]
    if form.V is not None:            # fdo-hinf: the residual r = V (y − C x̂ − D u) too
        Pi, C = form.residual_map, np.asarray(pl.C)
        C_o = np.vstack([C_o, -Pi @ C @ form.C_x])
        D = np.vstack([D, np.hstack([-Pi @ (C @ form.D_xu + pl.D),
                                     Pi @ (np.eye(pl.p) - C @ form.D_xy)])])
        outputs += [f"r{i + 1}" for i in range(pl.p)]
    if coordinates == "absolute":
        if ONE in inputs:
            raise SpecError(f"design {design.name!r}: a plant signal is named {ONE!r}, the "
                            "name of the constant input of the absolute-coordinates system; "
                            "rename it, or use coordinates='deviation'", key="coordinates")
        off = observer_offsets(design, "absolute", form)
        k_o = np.zeros(len(outputs))
        if form.V is not None:
            k_o[form.n:] = -form.residual_map @ off.k_y
        B, D = np.hstack([B, off.k_z[:, None]]), np.hstack([D, k_o[:, None]])
        inputs.append(ONE)
    return control.ss(form.A_z, B, C_o, D, _dt(design), inputs=inputs,
                      outputs=outputs, states=states, name=design.name)


def initial_state(design: Design, coordinates: str = "absolute") -> np.ndarray:
    """The state of :func:`to_control` (or of the C code) that starts the observer at
    x̂(0) = x_op (0 in deviation coordinates; for the UIO when y(0) = y_op)."""
    return observer_offsets(design, coordinates).z0


def _linear_form(design: Design):
    """The form of a design whose kind the registry calls linear (no injection)."""
    if not get_kind(design.kind).linear:
        linear = ", ".join(k for k in kinds() if get_kind(k).linear)
        raise SpecError(f"design {design.name!r} of kind {design.kind!r} is nonlinear (a "
                        f"switched injection) and has no StateSpace form; python-control "
                        f"takes the linear kinds {linear}. Use "
                        f"symfdi.export.equations.observer_rhs or the C export", key="kind")
    form = observer_form(design)
    if form.time_varying:
        raise SpecError(f"design {design.name!r} is the recursive Kalman filter (steady = false): "
                        "its gain K_k changes every sample with the covariance P_k, so it has "
                        "no time-invariant StateSpace form; use the C export or symfdi "
                        "simulate, or design it with steady = true (the steady-state "
                        "predictor, whose L the design also holds)", key="steady")
    if not form.is_linear:
        raise SpecError(f"design {design.name!r}: kind {design.kind!r} is registered as linear "
                        "but its form has an injection; python-control takes linear forms "
                        "only", key="kind")
    return form


def _state_is_estimate(form) -> bool:
    """Whether the observer state z is x̂ itself (x̂ = z: C_x = I, D_xu = D_xy = 0),
    so that the states are named ``<state>_hat``; otherwise ``z_<state>`` (the UIO)."""
    return (np.array_equal(form.C_x, np.eye(form.n)) and not np.any(form.D_xu)
            and not np.any(form.D_xy))


def plant_to_control(design: Design):
    """The plant of ``design`` as a ``control.StateSpace``.

    dx/dt (or x[k+1]) = A x + B u + E_d d + E_f f, y = C x + D u + D_f f;
    inputs ``[u; d; f]``, outputs ``y``, states and signals named as in the
    plant, sample time as the design's.
    """
    control = _control()

    pl = design.plant
    names = list(pl.inputs) + list(pl.unknown_inputs) + list(pl.faults)
    if len(set(names)) != len(names):
        dup = sorted({s for s in names if names.count(s) > 1})
        raise SpecError(f"the plant's inputs, unknown inputs and faults share the name(s) "
                        f"{', '.join(dup)}; python-control needs distinct signal names",
                        key="plant")
    B = np.hstack([pl.B, pl.E_d, pl.E_f])
    D = np.hstack([pl.D, np.zeros((pl.p, pl.E_d.shape[1])), pl.D_f])
    return control.ss(pl.A, B, pl.C, D, _dt(design), inputs=names, outputs=list(pl.outputs),
                      states=list(pl.states), name=pl.name)


def _control():
    """python-control, imported on first use (the ``control`` extra)."""
    try:
        import control
    except ModuleNotFoundError:  # pragma: no cover - the test extra installs it
        raise NotAvailableError("python-control is not installed; install symfdi[control] "
                                "(pip install 'symfdi[control]')", key="to_control") from None
    return control
