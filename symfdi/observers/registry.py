"""The registry of observer kinds: the one place that knows them.

Each kind is an :class:`ObserverKind` record (an abstract base, as diffrax's
``AbstractSolver``): its name, its option keys (type, default, meaning),
whether it is designed in continuous time only, whether its observer is linear
(no switched injection), its existence conditions, its design, the builder of
its observer equations (:class:`~symfdi.observers.form.ObserverForm`) and the
text of those equations for reports and generated code.  Spec validation
(:mod:`symfdi.spec`), ``check``/``design`` (:mod:`symfdi.pipeline`), the
simulation (:mod:`symfdi.simulation.forms`) and every export
(:mod:`symfdi.export`) ask the registry; none of them lists kinds.

The built-in kinds are light records: the module implementing a kind (which
may import cvxpy or slycot) is imported when its conditions or design are
first asked for, so a Luenberger design never imports cvxpy.

>>> from symfdi.observers.registry import get_kind, kinds
>>> kinds()[:3]
('luenberger', 'kalman', 'uio')
>>> get_kind("smo-utkin").continuous_only, get_kind("smo-utkin").linear
(True, False)
>>> sorted(get_kind("luenberger").options)
['poles', 'speedup']
"""

from __future__ import annotations

import abc
import importlib
import re
from dataclasses import dataclass
from types import MappingProxyType, ModuleType
from typing import TYPE_CHECKING, Any, Callable, Mapping

from symfdi.errors import SpecError
from symfdi.observers import form as _form

if TYPE_CHECKING:  # pragma: no cover
    from symfdi.analysis.conditions import Condition
    from symfdi.models.linear import LinearModel
    from symfdi.observers.base import Design
    from symfdi.observers.form import ObserverForm

__all__ = ["Option", "ObserverKind", "register_kind", "unregister_kind", "get_kind", "kinds"]

#: What a kind name may be: the spec's ``kind = "..."``, a file-name-safe word.
KIND_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


@dataclass(frozen=True)
class Option:
    """One option key of a kind: its ``type`` (in words), its ``default``
    (None where there is none or it is derived from the plant) and its meaning."""

    type: str
    default: Any = None
    text: str = ""


class ObserverKind(abc.ABC):
    """One observer kind, as the registry knows it.

    Subclasses set the attributes (as class or instance attributes) and define
    the three methods; :func:`register_kind` adds an instance.

    Attributes
    ----------
    name : str
        The spec's ``kind`` (letters, digits, ``-`` and ``_``).
    options : Mapping[str, Option]
        The option keys of an ``[observers.NAME]`` table besides ``kind`` and
        ``time``.
    continuous_only : bool
        Designed in continuous time only: a discrete one is refused.
    linear : bool
        The observer is linear (no switched injection): python-control takes it.
    equations : str
        The observer equations in plain ASCII (comments of generated code).
    undecided : str
        What only the design's own solve decides, so that ``symfdi check``
        cannot (e.g. the feasibility of an LMI); empty when :meth:`validate`
        decides every refusal but a numerical breakdown.
    """

    name: str
    options: Mapping[str, Option] = MappingProxyType({})
    continuous_only: bool = False
    linear: bool = True
    equations: str = ""
    undecided: str = ""

    @abc.abstractmethod
    def conditions(self, plant: "LinearModel", options: Mapping[str, Any]
                   ) -> "tuple[Condition, ...]":
        """Every existence condition on ``plant``, holding or not; never raises for
        a failing one (``symfdi check``); a malformed option raises SpecError."""

    def validate(self, plant: "LinearModel", options: Mapping[str, Any]
                 ) -> "tuple[Condition, ...]":
        """The pre-solve step shared by ``check`` and ``design`` (:mod:`symfdi.pipeline`):
        every refusal the design can decide before solving.  Parses every option
        and raises SpecError for a malformed one or for one out of a bound the
        plant sets (a decay rate above what the invariant zeros allow, a pole
        list of the wrong length); returns the existence conditions, holding or
        not.  ``design`` runs only after it, with every condition holding.
        Default: :meth:`conditions`."""
        return tuple(self.conditions(plant, options))

    @abc.abstractmethod
    def design(self, plant: "LinearModel", name: str, options: Mapping[str, Any]) -> "Design":
        """The design called ``name``; a failing condition raises ConditionError.
        ``plant`` is the model the observer works on (continuous, or the ZOH model
        for ``time = "discrete"``)."""

    @abc.abstractmethod
    def form(self, design: "Design") -> "ObserverForm":
        """The matrices of the observer equations of ``design``
        (:mod:`symfdi.observers.form`)."""

    def available(self) -> bool:
        """Whether the kind can be used here (a built-in kind: its module imports)."""
        return True

    def __repr__(self) -> str:
        return f"<observer kind {self.name!r}>"


class _BuiltinKind(ObserverKind):
    """A built-in kind: a record whose module is imported on first use."""

    def __init__(self, name: str, module: str, form: Callable[["Design"], "ObserverForm"],
                 equations: str, options: Mapping[str, Option], *,
                 continuous_only: bool = False, linear: bool = True, undecided: str = ""):
        self.name, self.module, self._form = name, module, form
        self.equations, self.options = equations, MappingProxyType(dict(options))
        self.continuous_only, self.linear = continuous_only, linear
        self.undecided = undecided

    def implementation(self) -> ModuleType | None:
        """The module of the kind, or None when it is not installed."""
        try:
            return importlib.import_module(self.module)
        except ModuleNotFoundError as exc:
            if exc.name == self.module:
                return None
            raise

    def available(self) -> bool:
        return self.implementation() is not None

    def conditions(self, plant, options):
        return self.implementation().conditions(plant, options)

    def validate(self, plant, options):
        return tuple(self.implementation().validate(plant, options))

    def design(self, plant, name, options):
        return self.implementation().design(plant, name, options)

    def form(self, design):
        return self._form(design)


_REGISTRY: dict[str, ObserverKind] = {}


def register_kind(kind: ObserverKind) -> ObserverKind:
    """Add ``kind`` (an :class:`ObserverKind` instance) to the registry; returns it.

    From then on a spec may name it (``kind = "<name>"``) and ``check``,
    ``design``, ``simulate`` and every export take it.  A name already
    registered is refused (ValueError), as is a record that is not an
    ObserverKind or whose attributes have the wrong types.
    """
    if not isinstance(kind, ObserverKind):
        raise TypeError(f"register_kind takes an ObserverKind instance, got "
                        f"{type(kind).__name__}; subclass symfdi.observers.ObserverKind")
    name = getattr(kind, "name", None)
    if not isinstance(name, str) or not KIND_NAME.match(name):
        raise ValueError(f"observer kind name {name!r} is not valid: start with a letter, "
                         "then letters, digits, '-' or '_'")
    if name in _REGISTRY:
        raise ValueError(f"observer kind {name!r} is already registered; choose another "
                         "name (or unregister_kind it first)")
    bad = [a for a in ("continuous_only", "linear") if not isinstance(getattr(kind, a), bool)]
    bad += [a for a in ("equations", "undecided") if not isinstance(getattr(kind, a), str)]
    bad += [] if (isinstance(kind.options, Mapping)
                  and all(isinstance(v, Option) for v in kind.options.values())) else ["options"]
    if bad:
        raise TypeError(f"observer kind {name!r}: attribute(s) {', '.join(bad)} of the wrong "
                        "type (bool, bool, str, str, mapping of Option)")
    clash = sorted({"kind", "time"} & set(kind.options))
    if clash:
        raise ValueError(f"observer kind {name!r}: option key(s) {', '.join(clash)} are "
                         "common to every kind; leave them out of options")
    _REGISTRY[name] = kind
    return kind


def unregister_kind(name: str) -> None:
    """Remove a kind added with :func:`register_kind` (built-in kinds stay)."""
    kind = _REGISTRY.get(name)
    if kind is None:
        raise ValueError(f"observer kind {name!r} is not registered")
    if isinstance(kind, _BuiltinKind):
        raise ValueError(f"observer kind {name!r} is built in and cannot be unregistered")
    del _REGISTRY[name]


def get_kind(name: str) -> ObserverKind:
    """The record of kind ``name``; SpecError (key ``kind``) when none is registered."""
    kind = _REGISTRY.get(name) if isinstance(name, str) else None
    if kind is None:
        raise SpecError(f"unknown observer kind {name!r}; known kinds: {', '.join(kinds())}",
                        key="kind")
    return kind


def kinds() -> tuple[str, ...]:
    """The names of every registered kind, built-in ones first, in registration order."""
    return tuple(_REGISTRY)


# --------------------------------------------------------------------------
# the built-in kinds
# --------------------------------------------------------------------------

# The equations in plain ASCII, for comments of generated code (C, MATLAB).
# ybar = y - D u; e_y = C xhat - ybar; "'" is d/dt (or [k+1] when discrete).
_ES_EQUATIONS = ("xhat' = A xhat + B u - G_l e_y + G_n v,"
                 "  v = -rho P_0 e_y/(||P_0 e_y|| + delta),\n"
                 "e_y = C xhat + D u - y,  fhat = W v;  z = xhat")

_POLES = Option("list of numbers or [re, im] pairs", None,
                "the observer poles (both members of a complex pair)")
_SPEEDUP = Option("number", 10.0, "poles at speedup × the plant poles (used without poles)")
_OUTPUTS = Option("list of output names", None,
                  "the measured outputs the observer uses (default: all); its residual is "
                  "zero in the others")
_RHO = Option("number > 0", 1.0, "switching gain")
_DELTA_ES = Option("number >= 0", 0.01, "boundary layer of the switching law")
_DELTA_0 = Option("number >= 0", 0.0, "boundary layer of the switching law (0: discontinuous)")
_FAULTS = Option("list of fault names", None,
                 "the fault channels forming E_f (default: the actuator faults)")
_NOISE = "matrix, list (diagonal) or number (multiple of I)"
#: What ``check`` leaves to the LMI kinds' design: the conditions are necessary, the
#: solver decides whether the program (with its decay rate and margins) is feasible.
_LMI_UNDECIDED = "the feasibility of its LMI"
_LMI_METHOD = Option('"lmi" or "canonical"', "lmi",
                     "the LMI solved by Clarabel, or the canonical-form construction")

_BUILTINS = (
    _BuiltinKind(
        "luenberger", "symfdi.observers.luenberger", _form.luenberger_form,
        "xhat' = A xhat + B u + L (y - C xhat - D u);  z = xhat",
        {"poles": _POLES, "speedup": _SPEEDUP, "outputs": _OUTPUTS}),
    _BuiltinKind(
        "kalman", "symfdi.observers.kalman", _form.kalman_form,
        "continuous: xhat' = A xhat + B u + L (y - C xhat - D u), L = P C^T R^-1;\n"
        "discrete predictor: xhat[k+1|k] = A xhat[k|k-1] + B u[k]"
        " + L (y[k] - C xhat[k|k-1] - D u[k]), L = A K;  z = xhat",
        {"Q": Option(_NOISE, 1.0, "process-noise covariance"),
         "R": Option(_NOISE, 1.0, "measurement-noise covariance"),
         "G": Option("matrix n × g, or number", None, "noise input matrix (default I)"),
         "steady": Option("boolean", True, "true: the steady-state gain; false: the recursive "
                          "filter of Eqs 4.25–4.31 (discrete only)"),
         "P0": Option(_NOISE, 1.0, "initial covariance P[0|−1] of the recursive filter "
                      "(steady = false only)")}),
    _BuiltinKind(
        "uio", "symfdi.observers.uio", _form.uio_form,
        "z' = F z + T B u + K (y - D u),  xhat = z + H (y - D u)",
        {"poles": _POLES, "speedup": _SPEEDUP, "outputs": _OUTPUTS,
         "decouple": Option("list of fault names", None,
                            "fault channels added to E_d: the residual does not respond "
                            "to them")}),
    _BuiltinKind(
        "smo-utkin", "symfdi.observers.smo_utkin", _form.utkin_form,
        "z = T xhat = [x1hat; yhat],  z' = (T A T^-1) z + T B u + [L; -I] v"
        " (- T G_l e_y with G_l),\n"
        "v = M sgn_delta(C T^-1 z + D u - y),  sgn_delta(s)_i = s_i/(|s_i| + delta)"
        " (sgn(s_i) if delta = 0),\nxhat = T^-1 z,  fhat = W v",
        {"poles": Option(_POLES.type, None, "the n − p poles of the reduced error dynamics"),
         "M": Option("number > 0 or list of p numbers", 1.0, "switching gain"),
         "delta": _DELTA_0,
         "linear_poles": Option(_POLES.type, None,
                                "poles of A − G_l C: adds the linear output-error gain G_l "
                                "(thesis Eq 4.6, Table 4.2)"),
         "linear_speedup": Option("number", None,
                                  "G_l places A − G_l C at linear_speedup × the plant poles")},
        continuous_only=True, linear=False),
    _BuiltinKind(
        "smo-walcott-zak", "symfdi.observers.smo_walcott_zak", _form.walcott_zak_form,
        "xhat' = A xhat + B u - G e_y + v,"
        "  v = -rho P^-1 C^T F^T F e_y/(||F e_y|| + delta),\n"
        "e_y = C xhat + D u - y,  fhat = W v;  z = xhat",
        {"poles": _POLES, "speedup": _SPEEDUP,
         "rho": Option("number > 0", 1.0, "switching gain (default bound + eta with bound)"),
         "eta": Option("number > 0", 0.1, "reaching margin, rho >= bound + eta"),
         "bound": Option("number >= 0", None, "bound on the uncertainty, ||xi|| <= bound"),
         "delta": _DELTA_0,
         "E": Option('"E_f" or "E_d"', None, "the channels the observer is robust to"),
         "faults": _FAULTS, "method": _LMI_METHOD},
        continuous_only=True, linear=False, undecided=_LMI_UNDECIDED),
    _BuiltinKind(
        "smo-edwards-spurgeon", "symfdi.observers.smo_edwards_spurgeon",
        _form.edwards_spurgeon_form, _ES_EQUATIONS,
        {"sliding_poles": Option(_POLES.type, None, "the n − p − r sliding-motion poles"),
         "poles": Option(_POLES.type, None, "the p poles of A22s"),
         "rho": _RHO, "delta": _DELTA_ES, "faults": _FAULTS,
         "sensor_estimate": Option("boolean", False,
                                   "also export W_s, the sensor-fault estimate of the "
                                   "wheelchair paper's Eq 15")},
        continuous_only=True, linear=False),
    _BuiltinKind(
        "smo-tan-edwards", "symfdi.observers.smo_tan_edwards", _form.edwards_spurgeon_form,
        _ES_EQUATIONS,
        {"alpha": Option("number >= 0", None, "decay rate of the LMI design"),
         "rho": _RHO, "delta": _DELTA_ES, "faults": _FAULTS, "method": _LMI_METHOD},
        continuous_only=True, linear=False, undecided=_LMI_UNDECIDED),
    _BuiltinKind(
        "fdo-hinf", "symfdi.observers.fdo_hinf", _form.fdo_hinf_form,
        "xhat' = A xhat + B u + L (y - C xhat - D u),  r = V (y - C xhat - D u);  z = xhat",
        {"band": Option("[omega_1, omega_2] in rad/s", None,
                        "the fault band of the H- index (default [0, slowest plant pole "
                        "modulus])"),
         "alpha": Option("number >= 0", 0.0, "decay rate: eig(A − L C) with Re < −alpha"),
         "radius": Option("number > 0", None,
                          "eig(A − L C) in |lambda| < radius (default 10 × the fastest "
                          "plant pole modulus)"),
         "iterations": Option("integer 0 … 100", 10, "alternating V / L LMI steps"),
         "faults": Option("list of fault names", None,
                          "the faults of G_rf (default: the actuator faults, else all)"),
         "noise": Option(_NOISE, None, "measurement noise D_n declared as a disturbance "
                         "(y += D_n n; default none)"),
         "energy": Option("number > 0", 1.0, "bound delta_d on ||d||_2 of the threshold"),
         "amplitude": Option("number > 0", None,
                             "bound on sup_t ||d(t)||_2: the threshold is the peak-to-peak "
                             "bound times it (not with energy)")},
        continuous_only=True, undecided=_LMI_UNDECIDED),
)

for _kind in _BUILTINS:
    register_kind(_kind)
del _kind
