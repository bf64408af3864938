"""Spec → designs: every observer of a spec designed in memory, in order.

Nothing is written here.  ``check`` and ``design`` share one pre-solve step per
observer, the registry's :meth:`~symfdi.observers.registry.ObserverKind.validate`
(every option parsed, the existence conditions, the bounds the plant sets), so
that ``check`` refuses whatever ``design`` would refuse before solving, with the
same message; ``design`` then solves.  Every observer is tried: :func:`check_each`
and :func:`design_each` return each one's outcome, :func:`check_all` and
:func:`design_all` raise its error (:class:`ObserverFailures` for several, each
located in the spec file under ``observers.NAME``), so that the CLI writes all
files or none unless asked to keep going.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from symfdi._numerics import single_blas_thread
from symfdi.errors import (ConditionError, NotAvailableError, SolverError, SpecError,
                           SymfdiError)
from symfdi.observers import Design, ObserverKind, get_kind

if TYPE_CHECKING:  # pragma: no cover
    from symfdi.analysis.conditions import Condition
    from symfdi.spec import ObserverSpec, Spec

__all__ = ["design_all", "design_all_cached", "design_each", "design_one", "check_all",
           "check_each", "check_scenario", "select", "raise_errors", "ObserverCheck",
           "ObserverFailures"]


@dataclass(frozen=True)
class ObserverCheck:
    """What ``check`` decided for one observer of a spec: its existence conditions,
    or the ``error`` (a located SpecError, a numerical breakdown) that stopped the
    pre-solve step; ``undecided`` says what only its design's solve decides."""

    name: str
    kind: str
    conditions: tuple["Condition", ...]
    error: SymfdiError | None = None
    undecided: str = ""

    @property
    def holds(self) -> bool:
        return self.error is None and all(c.holds for c in self.conditions)

    def failure(self) -> SymfdiError | None:
        """The error ``design`` gives this observer before solving (None: none)."""
        if self.error is not None:
            return self.error
        failed = [c for c in self.conditions if not c.holds]
        return ConditionError(self.name, failed, self.conditions) if failed else None


class ObserverFailures(SymfdiError):
    """Several observers of a spec failed; ``errors`` holds each one's error (in the
    spec's order), ``designs`` the designs that succeeded.  Exit 2 when any is bad
    input, else 3; the CLI prints one line per error."""

    def __init__(self, errors: Sequence[SymfdiError], designs: Sequence[Design] = ()):
        self.errors, self.designs = tuple(errors), tuple(designs)
        self.exit_code = 2 if any(e.exit_code == 2 for e in self.errors) else 3
        super().__init__("; ".join(str(e) for e in self.errors))


def raise_errors(errors: Sequence[SymfdiError], designs: Sequence[Design] = ()) -> None:
    """Raise the one error, or :class:`ObserverFailures` for several."""
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise ObserverFailures(errors, designs)


def select(spec: "Spec", only: Sequence[str] | None) -> "Spec":
    """The spec restricted to the observers named in ``only`` (None: all of them),
    in the spec's order; an unknown name is refused listing the spec's names."""
    if only is None:
        return spec
    names = [o.name for o in spec.observers]
    unknown = [n for n in only if n not in names]
    if unknown or not only:
        raise SpecError(f"unknown observer(s) {', '.join(unknown) or '(none given)'}; the "
                        f"spec's observers are {', '.join(names) or '(none)'}", key="--only")
    return dataclasses.replace(spec, observers=tuple(o for o in spec.observers
                                                     if o.name in only))


def _kind(spec: "Spec", obs: "ObserverSpec") -> ObserverKind:
    """The registry's record of the observer's kind (:mod:`symfdi.observers.registry`)."""
    try:
        kind = get_kind(obs.kind)
    except SpecError as exc:
        raise exc.located(file=spec.file, prefix=f"observers.{obs.name}") from None
    if not kind.available():
        raise NotAvailableError(f"kind {obs.kind!r} is not available yet", file=spec.file,
                                key=f"observers.{obs.name}.kind")
    return kind


def _breakdown(obs: "ObserverSpec", exc: np.linalg.LinAlgError) -> SolverError:
    """A LAPACK failure (an SVD or eigenvalue iteration that did not converge, as on
    data of extreme magnitude) is a solver failure of that observer, not a crash."""
    from symfdi.analysis.conditions import Condition

    return SolverError(obs.name, [Condition(
        "numerical solution", False,
        f"numpy/LAPACK: {exc}; check the scaling of the plant matrices")])


def _located(spec: "Spec", obs: "ObserverSpec", exc: Exception) -> SymfdiError:
    """``exc`` as the error of observer ``obs``: a SpecError located in the spec file
    under ``observers.NAME``, a ConditionError named after the observer, a LAPACK
    failure as a solver failure; anything else is re-raised (a defect)."""
    if isinstance(exc, SpecError):
        return exc.located(file=spec.file, prefix=f"observers.{obs.name}")
    if isinstance(exc, ConditionError):
        return exc if exc.observer == obs.name else type(exc)(obs.name, exc.failed, exc.report)
    if isinstance(exc, np.linalg.LinAlgError):
        return _breakdown(obs, exc)
    raise exc


def _validate(spec: "Spec", obs: "ObserverSpec", kind: ObserverKind) -> tuple["Condition", ...]:
    try:
        model = spec.model_for(obs)
        with single_blas_thread(model.n):
            return tuple(kind.validate(model, obs.options))
    except (SpecError, np.linalg.LinAlgError) as exc:
        raise _located(spec, obs, exc) from None


def design_one(spec: "Spec", obs: "ObserverSpec") -> Design:
    """Design one observer of ``spec``: the pre-solve step (the kind's ``validate``,
    as ``check`` runs it), its conditions required, then the solve; errors carry the
    file and key.  Both steps run their dense linear algebra on one BLAS thread
    (:func:`symfdi._numerics.single_blas_thread`, from order
    ``SINGLE_THREAD_MIN_N`` on): with the default of one thread per core and
    per library, the SVDs and eigendecompositions of the conditions made
    ``symfdi.design`` at n = 100 1.2–5× slower on 2 cores (Luenberger 0.76 s
    against 0.18 s)."""
    kind = _kind(spec, obs)
    conds = _validate(spec, obs, kind)       # model_for's errors located there
    model = spec.model_for(obs)
    with single_blas_thread(model.n):
        failed = [c for c in conds if not c.holds]
        if failed:
            raise ConditionError(obs.name, failed, conds)
        try:
            return kind.design(model, obs.name, obs.options)
        except (SpecError, ConditionError, np.linalg.LinAlgError) as exc:
            raise _located(spec, obs, exc) from None


def design_each(spec: "Spec") -> tuple[tuple[Design, ...], tuple[SymfdiError, ...]]:
    """Design every observer of ``spec``: (the designs that succeeded, the errors of
    the others), each in the spec's order."""
    designs, errors = [], []
    for obs in spec.observers:
        try:
            designs.append(design_one(spec, obs))
        except SymfdiError as exc:
            errors.append(exc)
    return tuple(designs), tuple(errors)


def design_all(spec: "Spec") -> tuple[Design, ...]:
    """Design every observer of ``spec``; all of them, or raise (every observer is
    tried: one error is raised itself, several as :class:`ObserverFailures`)."""
    designs, errors = design_each(spec)
    raise_errors(errors, designs)
    return designs


def design_all_cached(spec: "Spec") -> tuple[Design, ...]:
    """:func:`design_all`, kept in the user cache by the content the designs depend on
    (:mod:`symfdi._cache`: every observer's name, kind, time, options and model, and
    the versions of symfdi and its libraries), so that ``symfdi simulate`` run again
    on an unchanged spec does not design (nor import a solver) again.  A design
    that fails is not stored; the warnings are in each design's ``warnings``."""
    from symfdi._cache import cached

    content = [(o.name, o.kind, o.time, o.options, spec.model_for(o)) for o in spec.observers]
    return cached("designs", content, lambda: design_all(spec))


def check_each(spec: "Spec") -> tuple[ObserverCheck, ...]:
    """The pre-solve step of every observer of ``spec`` (:class:`ObserverCheck`: its
    conditions, holding or not, or the error that stopped it); never raises for one."""
    out = []
    for obs in spec.observers:
        try:
            kind = _kind(spec, obs)
            chk = ObserverCheck(obs.name, obs.kind, _validate(spec, obs, kind),
                                undecided=kind.undecided)
        except SymfdiError as exc:
            chk = ObserverCheck(obs.name, obs.kind, (), exc)
        out.append(chk)
    return tuple(out)


def check_all(spec: "Spec") -> tuple[ObserverCheck, ...]:
    """Every existence condition of every observer of ``spec``, holding or not; a bad
    option (or a breakdown) of any observer is raised (several: :class:`ObserverFailures`)."""
    checks = check_each(spec)
    raise_errors([c.error for c in checks if c.error is not None])
    return checks


def check_scenario(spec: "Spec"):
    """The spec's ``[scenario]`` parsed as ``simulate`` parses it
    (:func:`symfdi.simulation.scenario.parse_scenario`); None when it has none."""
    if spec.scenario is None:
        return None
    from symfdi.simulation.scenario import parse_scenario

    return parse_scenario(spec.scenario, spec)
